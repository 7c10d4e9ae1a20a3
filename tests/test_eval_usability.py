"""ucs-eval as a new user meets it: report.html in the units eval.json records, a warning where
the fused and ground-truth clouds are of two scenes, the points table's labels true to the
options, and a scan or ucs-run's --out folder given as RUN named for what it is.

Runs are made by hand (:func:`test_eval_hostile.make_run`, with a report.json as ucs-run writes
it), so that the module needs no model."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest

from ucsnet_deploy.formats.ply import write_ply

from hostile_support import assert_one_line_error, run_tool
from test_eval_hostile import GT_DEPTH, H, W, make_run


def _eval(capsys, *argv):
    return run_tool("ucs-eval", [str(a) for a in argv], capsys)


def _with_report(run: Path, ids=(0,)) -> Path:
    """``run`` with the report.json the page is drawn from (the keys it reads)."""
    views = [{"id": vid, "size": [W, H], "depth_range": [GT_DEPTH / 2, GT_DEPTH * 2], "sources": [],
              "latency_ms": {"total": 10.0}, "peak_rss_mb": 100.0} for vid in ids]
    (run / "report.json").write_text(json.dumps({"scan": run.name, "views": views, "backend": "onnxruntime",
                                                 "precision": "fp32", "command_line": ["ucs-run"]}))
    return run


def _page(run: Path) -> str:
    return (run / "report.html").read_text(encoding="utf-8")


# --------------------------------------------------------------------------------------------
# 1. report.html in the units eval.json records


def test_report_html_states_the_units_that_eval_json_records(tmp_path, capsys):
    run, scan, _ = make_run(tmp_path)
    _with_report(run)
    rc, out, err = _eval(capsys, run, "--gt", scan, "--units", "mm")
    assert rc == 0, err
    assert "[mm]" in out and json.loads((run / "eval.json").read_text())["units"] == "mm"
    page = _page(run)
    assert "absolute errors and lengths in <span id=\"eval-units\">mm</span>" in page
    assert "depth [mm]" in page and "interval half-width [mm]" in page
    assert "scene units" not in page


def test_report_html_says_scene_units_where_eval_json_names_none(tmp_path, capsys):
    run, scan, _ = make_run(tmp_path)
    _with_report(run)
    rc, _, err = _eval(capsys, run, "--gt", scan)
    assert rc == 0, err
    assert json.loads((run / "eval.json").read_text())["units"] is None
    page = _page(run)
    assert "depth [scene units]" in page and "interval half-width [scene units]" in page
    assert '<span id="eval-units">scene units</span>' in page
    assert "[mm]" not in page


def test_an_eval_json_whose_units_are_not_a_string_is_refused_by_the_page_naming_the_key(tmp_path):
    from ucsnet_deploy.common.errors import UcsError
    from ucsnet_deploy.web.html_report import write_html_report

    run, _, _ = make_run(tmp_path)
    _with_report(run)
    (run / "eval.json").write_text(json.dumps({"units": 1000, "stages": {}}))
    with pytest.raises(UcsError, match=r"eval\.json: key 'units': expected .*string.*got 1000"):
        write_html_report(run)
    assert not (run / "report.html").exists()


# --------------------------------------------------------------------------------------------
# 2. clouds of two scenes: a warning, on stderr and in eval.json


def _sphere(n: int, radius: float, seed: int) -> np.ndarray:
    p = np.random.default_rng(seed).normal(size=(n, 3))
    return radius * p / np.linalg.norm(p, axis=1, keepdims=True) + GT_DEPTH


def _write(path: Path, points: np.ndarray) -> Path:
    write_ply(path, np.asarray(points, np.float32), np.zeros((len(points), 3), np.uint8))
    return path


def _points(run: Path) -> dict:
    return json.loads((run / "eval.json").read_text())["points"]


def _warnings(err: str) -> list[str]:
    return [line for line in err.splitlines() if line.startswith("warning: ")]


@pytest.fixture
def synth_scan(tmp_path_factory):
    from ucsnet_deploy.synth.scene import synthesize

    scan = tmp_path_factory.mktemp("synth") / "scan"
    synthesize(scan, seed=3, views=3, width=160, height=128, image_format="png", cloud=True)
    return scan


def _synth_run(tmp_path: Path, synth_scan: Path, noise: float, shift=(0.0, 0.0, 0.0)) -> Path:
    """A run whose fused cloud is the scan's ground-truth cloud with noise (mm) and shifted."""
    from ucsnet_deploy.formats.ply import read_ply

    gt = read_ply(synth_scan / "gt_points.ply").points.astype(np.float64)
    fused = gt + np.random.default_rng(0).normal(0, noise, gt.shape) + shift
    run = tmp_path / "out" / "scan"
    _write(run / "fused.ply", fused)
    return run


def test_a_fused_cloud_of_the_ground_truths_scene_gets_no_warning(synth_scan, tmp_path, capsys):
    pytest.importorskip("scipy.spatial")
    run = _synth_run(tmp_path, synth_scan, noise=5.0)  # 5 mm of noise: a poor reconstruction
    rc, _, err = _eval(capsys, run, "--points", synth_scan / "gt_points.ply", "--units", "mm")
    assert rc == 0, err
    assert not _warnings(err), err
    p = _points(run)
    assert p["warning"] is None and p["overlap"]["boxes_intersect"]
    assert p["overlap"]["median_accuracy_distance"] < p["overlap"]["limit"]


def test_a_fused_cloud_of_the_scene_moved_away_gets_a_warning_on_stderr_and_in_eval_json(synth_scan, tmp_path,
                                                                                         capsys):
    pytest.importorskip("scipy.spatial")
    run = _synth_run(tmp_path, synth_scan, noise=1.0, shift=(0.0, 0.0, 3000.0))
    rc, out, err = _eval(capsys, run, "--points", synth_scan / "gt_points.ply", "--units", "mm")
    assert rc == 0, err
    assert "accuracy" in out
    lines = _warnings(err)
    assert len(lines) == 1 and "do not overlap" in lines[0] and "same scene" in lines[0], err
    p = _points(run)
    assert p["warning"] == lines[0][len("warning: "):]
    assert p["overlap"]["boxes_intersect"] is False


@pytest.mark.parametrize("max_dist", [None, 20.0])
def test_clouds_whose_boxes_meet_but_whose_points_lie_apart_get_a_warning(tmp_path, capsys, max_dist):
    """Ground truth on a sphere of radius 100, the fused cloud inside it within 5 of its centre:
    the boxes intersect, the median accuracy distance (about 95) is over 10 % of the ground
    truth's diagonal (about 35); with --max-dist 20 the tree stops at 20, below that limit."""
    pytest.importorskip("scipy.spatial")
    run = tmp_path / "out" / "scan"
    _write(run / "fused.ply", _sphere(2000, 5.0, 1))
    gt = _write(tmp_path / "gt.ply", _sphere(20000, 100.0, 2))
    extra = [] if max_dist is None else ["--max-dist", max_dist]
    rc, _, err = _eval(capsys, run, "--points", gt, *extra)
    assert rc == 0, err
    lines = _warnings(err)
    assert len(lines) == 1 and "barely overlaps" in lines[0], err
    p = _points(run)
    assert p["overlap"]["boxes_intersect"] and p["overlap"]["median_beyond_limit"]
    assert p["warning"] == lines[0][len("warning: "):]
    if max_dist is None:
        assert p["overlap"]["median_accuracy_distance"] == pytest.approx(95.0, abs=0.5)
        assert "95" in lines[0]
    else:  # beyond the limit (the larger of --max-dist and 10 % of the diagonal): not measured
        assert p["overlap"]["median_accuracy_distance"] is None


def _double_ply(path: Path, points: np.ndarray) -> Path:
    """Binary little-endian, double x y z (as Open3D writes a float64 cloud)."""
    head = f"ply\nformat binary_little_endian 1.0\nelement vertex {len(points)}\n" \
        "property double x\nproperty double y\nproperty double z\nend_header\n"
    path.write_bytes(head.encode() + np.asarray(points, "<f8").tobytes())
    return path


@pytest.mark.parametrize("far", [1e30, 1e300])
def test_a_few_far_stray_ground_truth_points_do_not_hide_clouds_apart(tmp_path, capsys, far):
    """The case above with 20 ground-truth points (0.1 %) thrown far away, as a scanner's strays
    are: the ground truth's extent is that of its points, not of its strays, so the warning stands
    (and their squares, past float range at 1e300, print no NumPy warning)."""
    pytest.importorskip("scipy.spatial")
    run = tmp_path / "out" / "scan"
    _write(run / "fused.ply", _sphere(2000, 5.0, 1))
    stray = np.random.default_rng(3).choice([-far, far], size=(20, 3))
    gt = _double_ply(tmp_path / "gt.ply", np.concatenate([_sphere(20000, 100.0, 2), stray]))
    rc, _, err = _eval(capsys, run, "--points", gt)
    assert rc == 0, err
    lines = _warnings(err)
    assert len(lines) == 1 and "barely overlaps" in lines[0] and len(err.strip().splitlines()) == 1, err
    o = _points(run)["overlap"]
    assert o["ground_truth_diagonal"] == pytest.approx(2 * 100 * np.sqrt(3), rel=0.1)


def test_the_same_fused_cloud_inside_a_near_ground_truth_gets_no_warning(tmp_path, capsys):
    """The counterpart of the case above: fused points on the ground truth's sphere (1 off)."""
    pytest.importorskip("scipy.spatial")
    run = tmp_path / "out" / "scan"
    _write(run / "fused.ply", _sphere(2000, 101.0, 1))
    gt = _write(tmp_path / "gt.ply", _sphere(20000, 100.0, 2))
    rc, _, err = _eval(capsys, run, "--points", gt, "--max-dist", "20")
    assert rc == 0, err
    assert not _warnings(err), err
    assert _points(run)["warning"] is None and not _points(run)["overlap"]["median_beyond_limit"]


def test_a_sparse_ground_truth_of_the_same_scene_gets_no_warning(tmp_path, capsys):
    """40 ground-truth points in a cube: a fused point's nearest one lies about a tenth of the
    cube's diagonal away; the limit grows to 3 times the ground truth's point spacing."""
    pytest.importorskip("scipy.spatial")
    run, _, _ = make_run(tmp_path)
    rng = np.random.default_rng(5)
    gt = _write(tmp_path / "sparse.ply", rng.uniform(-1, 1, (40, 3)) + GT_DEPTH)
    rc, _, err = _eval(capsys, run, "--points", gt)
    assert rc == 0, err
    assert not _warnings(err), err
    o = _points(run)["overlap"]
    assert o["median_accuracy_distance"] > 0.1 * o["ground_truth_diagonal"]  # not vacuous: the spacing counts
    assert o["limit"] == pytest.approx(3 * o["ground_truth_spacing"])
    assert _points(run)["warning"] is None


# --------------------------------------------------------------------------------------------
# 2. the points table's labels


def test_without_max_dist_the_table_has_no_max_dist_column_and_says_none_is_applied(tmp_path, capsys):
    pytest.importorskip("scipy.spatial")
    run, _, gt_ply = make_run(tmp_path)
    rc, out, err = _eval(capsys, run, "--points", gt_ply)
    assert rc == 0, err
    assert "< max dist" not in out and "max dist none (every distance averaged)" in out
    assert _points(run)["max_dist"] is None and _points(run)["max_dist_default"] is False
    rc, out, err = _eval(capsys, run, "--points", gt_ply, "--max-dist", "0.5")
    assert rc == 0, err
    assert "< max dist" in out and "max dist 0.5 [depth units];" in out and "default" not in out


# --------------------------------------------------------------------------------------------
# 3. a scan, or ucs-run's --out folder, given as RUN


@pytest.mark.parametrize("flag", ["--gt", "--points"])
def test_a_scan_given_as_run_is_named_a_scan_that_ucs_run_reads(synth_scan, capsys, flag):
    before = sorted(os.listdir(synth_scan))
    target = synth_scan if flag == "--gt" else synth_scan / "gt_points.ply"
    rc, out, err = _eval(capsys, synth_scan, flag, target)
    line = assert_one_line_error(rc, err, f"RUN {synth_scan}", "a scan that ucs-run reads", "not its output",
                                 f"OUT/{synth_scan.name}", "--out OUT")
    assert "is the run folder" not in line and "fused.ply" not in line
    assert out == "" and sorted(os.listdir(synth_scan)) == before  # nothing written, no lock left


def test_ucs_runs_out_folder_given_as_run_names_the_scan_folders_inside(tmp_path, capsys):
    run, scan, _ = make_run(tmp_path)  # tmp/out/scan
    other = tmp_path / "out" / "scan2"
    (other / "depth").mkdir(parents=True)
    (tmp_path / "out" / "notes").mkdir()  # a folder of the user's, no scan's output: not named
    out_dir = tmp_path / "out"
    rc, printed, err = _eval(capsys, out_dir, "--gt", scan)
    line = assert_one_line_error(rc, err, f"RUN {out_dir}", "ucs-run's output folder", "OUT/<scan>",
                                 f"{out_dir / 'scan'}, {out_dir / 'scan2'}")
    assert "depth: missing" not in line and "notes" not in line
    assert printed == "" and not (out_dir / "eval.json").exists()

