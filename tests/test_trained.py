"""The bundled trained checkpoint, end to end: export, run with fusion, evaluate on a held-out
generated scene. These are the properties the demo shows, at a size that fits a test."""

import json

import numpy as np
import pytest

from ucsnet_deploy.models.bundled import bundled_checkpoint
from ucsnet_deploy.synth.seeds import HELD_OUT_SEED
from ucsnet_deploy.runtime import cli as run_cli
from ucsnet_deploy.runtime import eval_cli
from ucsnet_deploy.formats.ply import read_ply
from ucsnet_deploy.synth.scene import render_scene, synthesize

from shared_support import bundled_export
from test_fusion import surface_error

SEED = HELD_OUT_SEED + 1
SIZE = (320, 256)


@pytest.fixture(scope="module")
def trained_run(tmp_path_factory):
    ckpt = bundled_checkpoint()
    assert ckpt.is_file(), f"{ckpt}: the bundled checkpoint is missing"
    root = tmp_path_factory.mktemp("trained")
    (root / "export").symlink_to(bundled_export(tmp_path_factory))  # ucs-export of it, verified
    synthesize(root / "scene", seed=SEED, views=5, width=SIZE[0], height=SIZE[1])
    assert run_cli.main([str(root / "scene"), "--model", str(root / "export"), "--out", str(root / "out"),
                         "--fuse", "--no-progress"]) == 0
    assert eval_cli.main([str(root / "out" / "scene"), "--gt", str(root / "scene")]) == 0
    return root


def test_bundled_checkpoint_is_small_and_official(tmp_path):
    import torch

    ckpt = bundled_checkpoint()
    assert ckpt.stat().st_size <= 4 * 1024 * 1024
    obj = torch.load(ckpt, weights_only=True)
    assert {"epoch", "model"} <= set(obj)


def test_the_export_runs_the_bundled_weights_with_the_settings_their_provenance_states(trained_run):
    provenance = json.loads(bundled_checkpoint().with_suffix(".json").read_text())
    manifest = json.loads((trained_run / "export" / "manifest.json").read_text())
    assert manifest["checkpoint"]["inference"] == provenance["inference"]
    for key, value in provenance["inference"].items():
        assert manifest["model"][key] == value, key


def test_the_exported_graphs_compute_with_the_interval_scale_the_checkpoint_records(trained_run):
    """The bundled checkpoint records lambda 1.75 (not the published 1.5): its exported graphs'
    stage-1 interval is lambda * sigma with that lambda, 1.75 / 1.5 times what PyTorch gives with the
    published one (stage 1's planes, and so sigma, do not depend on lambda), and the later stages,
    which sample within those intervals, differ from it."""
    import dataclasses

    import torch

    from test_export import scene
    from ucsnet_deploy.backends.onnxruntime import OnnxRuntimeGraphs
    from ucsnet_deploy.models import load_model
    from ucsnet_deploy.runtime.pipeline import REFERENCE_OPS, infer_view

    manifest = json.loads((trained_run / "export" / "manifest.json").read_text())
    recorded = manifest["model"]["interval_scale"]
    assert recorded == 1.75 and manifest["checkpoint"]["inference"]["interval_scale"] == recorded
    images, K, E, dmin, dmax = scene(64, 96, 3, seed=4)
    graphs = OnnxRuntimeGraphs(trained_run / "export")
    got = infer_view(graphs, REFERENCE_OPS, graphs.features(images), range(3), K, E, dmin, dmax)
    model = load_model(bundled_checkpoint())
    published = load_model(bundled_checkpoint(), dataclasses.replace(model.config, interval_scale=1.5))
    with torch.no_grad():
        ref = published(torch.from_numpy(images)[None], torch.from_numpy(K)[None], torch.from_numpy(E)[None],
                        torch.tensor([dmin]), torch.tensor([dmax]))
    base = ref[0]["interval"][0].numpy()
    assert base.std() > 1e-3 * base.mean(), "flat intervals: the comparison is vacuous"
    np.testing.assert_allclose(got[0]["interval"], base * (recorded / 1.5), rtol=1e-4)
    assert not np.allclose(got[2]["depth"], ref[2]["depth"][0].numpy(), rtol=1e-3)


def test_held_out_depth_is_accurate_and_refines_stage_by_stage(trained_run):
    stages = json.loads((trained_run / "out" / "scene" / "eval.json").read_text())["stages"]
    med = [stages[s]["median_rel"] for s in ("stage1", "stage2", "stage3")]
    assert med[2] < med[1] < med[0], med
    assert med[2] < 0.02, med
    assert stages["stage3"]["within_2pct"] > 0.6


def test_fused_cloud_lies_on_the_generated_surfaces(trained_run):
    points, colours = read_ply(trained_run / "out" / "scene" / "fused.ply")
    assert len(points) > 10_000
    err = surface_error(points, render_scene(SEED, views=5, width=SIZE[0], height=SIZE[1]))
    assert np.median(err) < 0.01 and np.percentile(err, 90) < 0.03, (np.median(err), np.percentile(err, 90))
