"""``ucs-run --colmap-output``: the maps as a COLMAP dense workspace, kept in step with the maps."""

from __future__ import annotations

import numpy as np
import pytest

from ucsnet_deploy.formats.colmap_dense import depth_map_path, read_array, read_fusion_cfg
from ucsnet_deploy.formats.pfm import read_pfm
from ucsnet_deploy.runtime.cli import main
from ucsnet_deploy.synth.scene import synthesize


@pytest.fixture(scope="module")
def colmap_run(exported, tmp_path_factory):
    work = tmp_path_factory.mktemp("colmap-output")
    synthesize(work / "scan", seed=41, views=3, width=160, height=128)
    out = work / "out"
    assert main([str(work / "scan"), "--model", str(exported), "--out", str(out), "--no-progress",
                 "--colmap-output"]) == 0
    return work, out / "scan"


def test_colmap_output_holds_every_view_s_depth_as_the_pfm_has_it(colmap_run):
    _, out = colmap_run
    ws = out / "colmap"
    names = read_fusion_cfg(ws / "stereo" / "fusion.cfg")
    assert len(names) == 3
    for vid, name in enumerate(sorted(names)):
        depth = read_array(depth_map_path(ws, name))
        pfm = read_pfm(out / "depth" / f"{vid:08d}.pfm")
        assert depth.shape[:2] == pfm.shape
        kept = depth > 0  # low-confidence depth is left out (0, COLMAP's "no depth")
        assert kept.mean() > 0.2, "almost no depth was kept: the comparison below would be vacuous"
        np.testing.assert_allclose(depth[kept], pfm[kept], rtol=1e-6)


def test_colmap_output_is_removed_when_the_maps_change_without_it(colmap_run, exported):
    work, out = colmap_run
    assert (out / "colmap").is_dir()
    # Other options redo every view: the workspace would describe maps that are gone.
    assert main([str(work / "scan"), "--model", str(exported), "--out", str(out.parent), "--no-progress",
                 "--views", "2"]) == 0
    assert not (out / "colmap").exists()
