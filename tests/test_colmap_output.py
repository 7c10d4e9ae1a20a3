"""``ucs-run --colmap-output``: the maps as a COLMAP dense workspace, kept in step with the maps."""

from __future__ import annotations

from pathlib import Path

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


def fusion_text(ws):
    """``stereo/FUSION.txt``: its ``colmap stereo_fusion`` command line (split as a shell would)
    and its pycolmap code (the indented block after ``pycolmap:``)."""
    import shlex
    import textwrap

    text = (ws / "stereo" / "FUSION.txt").read_text()
    (command,) = [s.strip() for s in text.splitlines() if s.strip().startswith("colmap stereo_fusion")]
    block = text.split("\npycolmap:\n", 1)[1]
    code = []
    for line in block.splitlines():
        if line and not line.startswith("    "):
            break
        code.append(line)
    return shlex.split(command), textwrap.dedent("\n".join(code))


def test_the_workspace_says_how_colmap_fuses_it_as_ucs_run_does(colmap_run):
    from ucsnet_deploy.colmap.dense_output import fusion_options

    _, out = colmap_run
    ws = out / "colmap"
    argv, _ = fusion_text(ws)
    assert argv[:2] == ["colmap", "stereo_fusion"]
    flags = dict(zip(argv[2::2], argv[3::2]))
    assert len(argv) % 2 == 0 and len(flags) == (len(argv) - 2) // 2, argv  # one value for each option
    assert flags.pop("--workspace_path") == str(ws) and flags.pop("--workspace_format") == "COLMAP"
    assert flags.pop("--input_type") == "geometric"
    fused = Path(flags.pop("--output_path"))
    assert fused.suffix == ".ply" and ws not in fused.parents  # ucs-run would refuse to replace the workspace
    wanted = fusion_options()
    assert {k.removeprefix("--StereoFusion."): float(v) for k, v in flags.items()} == pytest.approx(wanted)
    assert all(k.startswith("--StereoFusion.") for k in flags)


@pytest.fixture(scope="module")
def trained_run(tmp_path_factory):
    """``colmap_run``'s scene through the bundled trained checkpoint: the shared ``exported``
    fixture's seeded weights give depth too inconsistent between views for fusion to keep much."""
    from ucsnet_deploy.export.exporter import export_checkpoint
    from ucsnet_deploy.models.bundled import bundled_checkpoint

    work = tmp_path_factory.mktemp("colmap-output-trained")
    synthesize(work / "scan", seed=41, views=3, width=160, height=128)
    export_checkpoint(bundled_checkpoint(), work / "export", verify=False, log=lambda m: None)
    run = ["--model", str(work / "export"), "--out", str(work / "out"), "--no-progress", "--colmap-output"]
    assert main([str(work / "scan"), *run]) == 0
    return work, work / "out" / "scan", run


def test_the_workspace_s_pycolmap_call_runs_and_fuses_far_more_than_colmap_s_defaults(trained_run):
    pycolmap = pytest.importorskip("pycolmap", reason="COLMAP's fusion needs pycolmap (the test extra)")
    from ucsnet_deploy.colmap.dense_output import fusion_options
    from ucsnet_deploy.formats.ply import read_ply

    work, out, run = trained_run
    ws = out / "colmap"
    argv, code = fusion_text(ws)
    fused = Path(dict(zip(argv[2::2], argv[3::2]))["--output_path"])
    assert set(fusion_options()) <= set(dir(pycolmap.StereoFusionOptions()))  # the CLI's --StereoFusion.<name>
    namespace = {}
    exec(compile(code, str(ws / "stereo" / "FUSION.txt"), "exec"), namespace)
    assert {k: getattr(namespace["options"], k) for k in fusion_options()} == pytest.approx(fusion_options())
    ours = len(read_ply(fused).points)
    defaults = pycolmap.stereo_fusion(str(work / "defaults.ply"), str(ws), output_type="PLY").num_points3D()
    print(f"COLMAP fused {ours} points with FUSION.txt's options, {defaults} with its defaults")
    assert ours > 2000 and ours > 10 * defaults
    # The fused cloud beside the workspace does not stop ucs-run from replacing it, FUSION.txt and all.
    before = (ws / "stereo" / "FUSION.txt").stat().st_ino
    assert main([str(work / "scan"), *run]) == 0
    assert (ws / "stereo" / "FUSION.txt").stat().st_ino != before and fused.is_file()


def test_colmap_output_is_removed_when_the_maps_change_without_it(colmap_run, exported):
    work, out = colmap_run
    assert (out / "colmap").is_dir()
    # Other options redo every view: the workspace would describe maps that are gone.
    assert main([str(work / "scan"), "--model", str(exported), "--out", str(out.parent), "--no-progress",
                 "--views", "2"]) == 0
    assert not (out / "colmap").exists()
