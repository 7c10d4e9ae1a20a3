"""ucs-eval on hand-made runs: every metric against a value worked out by hand."""

import json

import numpy as np
import pytest

from ucsnet_deploy.runtime import eval_cli
from ucsnet_deploy.runtime.evaluate import evaluate_run
from ucsnet_deploy.formats.pfm import write_pfm

GT_DEPTH = 100.0


def _make_run(tmp_path, size=(8, 8), ids=(0,), gt_size=None, depth_fn=None, interval=2.0):
    """A run whose every stage's depth is ``depth_fn(shape)`` and interval constant."""
    run, gt = tmp_path / "run" / "scan", tmp_path / "gt"
    h, w = size
    for vid in ids:
        name = f"{vid:08d}"
        gh, gw = gt_size or size
        write_pfm(gt / "depth_gt" / f"{name}.pfm", np.full((gh, gw), GT_DEPTH, np.float32))
        for suffix, s in (("_stage1", 4), ("_stage2", 2), ("", 1)):
            shape = (h // s, w // s)
            write_pfm(run / "depth" / f"{name}{suffix}.pfm", depth_fn(shape))
            write_pfm(run / "interval" / f"{name}{suffix}.pfm", np.full(shape, interval, np.float32))
    return run, gt


def _half_and_half(shape):
    """Half the pixels 0.5 % off the ground truth, half 3 % off."""
    d = np.full(shape, GT_DEPTH * 1.005, np.float32)
    d.reshape(-1)[: d.size // 2] = GT_DEPTH * 0.97
    return d


def test_metrics_equal_hand_computed_values(tmp_path):
    run, gt = _make_run(tmp_path, depth_fn=_half_and_half, interval=2.0)
    result = evaluate_run(run, gt)
    for stage in ("stage1", "stage2", "stage3"):
        m = result["stages"][stage]
        assert m["mean_abs"] == pytest.approx((0.5 + 3.0) / 2, rel=1e-5)
        assert m["mean_rel"] == pytest.approx((0.005 + 0.03) / 2, rel=1e-5)
        assert m["median_rel"] == pytest.approx((0.005 + 0.03) / 2, rel=1e-5)  # even count: midpoint
        assert m["within_1pct"] == pytest.approx(0.5)
        assert m["within_2pct"] == pytest.approx(0.5)
        assert m["within_5pct"] == pytest.approx(1.0)
        # An interval of half-width 2 covers the 0.5 error, not the 3.0 one; full length is 4.
        assert m["interval_coverage"] == pytest.approx(0.5)
        assert m["interval_mean_length"] == pytest.approx(4.0)


def test_pixels_without_ground_truth_are_not_counted(tmp_path):
    run, gt = _make_run(tmp_path, depth_fn=lambda s: np.full(s, GT_DEPTH * 1.1, np.float32))
    g = np.full((8, 8), GT_DEPTH, np.float32)
    g[:, :4] = 0  # half the map has no ground truth
    write_pfm(gt / "depth_gt" / "00000000.pfm", g)
    m = evaluate_run(run, gt)["stages"]["stage3"]
    assert m["pixels"] == 32
    assert m["median_rel"] == pytest.approx(0.1, rel=1e-5)


def test_ground_truth_at_image_size_is_brought_to_each_stage(tmp_path):
    # Ground truth at twice the run's size (same aspect ratio) is nearest-resampled.
    run, gt = _make_run(tmp_path, size=(8, 8), gt_size=(16, 16), depth_fn=_half_and_half)
    assert evaluate_run(run, gt)["stages"]["stage3"]["pixels"] == 64


def test_cli_prints_table_and_writes_json(tmp_path, capsys):
    run, gt = _make_run(tmp_path, depth_fn=_half_and_half)
    assert eval_cli.main([str(run), "--gt", str(gt)]) == 0
    out = capsys.readouterr().out
    assert "stage1" in out and "stage3" in out and "covered" in out
    data = json.loads((run / "eval.json").read_text())
    assert set(data["stages"]) == {"stage1", "stage2", "stage3"}


def test_missing_ground_truth_names_the_view(tmp_path, capsys):
    run, gt = _make_run(tmp_path, ids=(0, 3), depth_fn=_half_and_half)
    (gt / "depth_gt" / "00000003.pfm").unlink()
    assert eval_cli.main([str(run), "--gt", str(gt)]) != 0
    err = capsys.readouterr().err
    assert "00000003" in err and "ground truth" in err and "Traceback" not in err


def test_mismatched_sizes_name_the_view(tmp_path, capsys):
    run, gt = _make_run(tmp_path, ids=(5,), gt_size=(8, 24), depth_fn=_half_and_half)
    assert eval_cli.main([str(run), "--gt", str(gt)]) != 0
    err = capsys.readouterr().err
    assert "00000005" in err and "8" in err and "Traceback" not in err
