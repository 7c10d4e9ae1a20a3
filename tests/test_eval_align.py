"""``ucs-eval --align``: a run in a frame of its own (a reconstruction from photos: another origin,
orientation and scale) is fitted to its ground truth's by the cameras, its depths scaled and its
cloud moved; cameras of other views are refused, not fitted."""

from __future__ import annotations

import json

import numpy as np
import pytest

from hostile_support import assert_one_line_error, run_tool
from ucsnet_deploy.common.errors import UcsError
from ucsnet_deploy.formats.base import Camera
from ucsnet_deploy.formats.mvsnet import cam_path, read_cam, write_cam
from ucsnet_deploy.formats.pfm import read_pfm, write_pfm
from ucsnet_deploy.formats.ply import write_ply
from ucsnet_deploy.formats.ply_reader import read_ply_points
from ucsnet_deploy.runtime.align import apply, camera_similarity

VIEWS = 4


def _rotation(rng) -> np.ndarray:
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q @ np.diag(np.sign(np.diag(r)))
    return q if np.linalg.det(q) > 0 else -q


#: The similarity from the run's frame to the ground truth's: X_gt = S R X_run + T.
S = 0.37
R = _rotation(np.random.default_rng(5))
T = np.array([3.0, -1.5, 40.0])


def _in_run_frame(extrinsic: np.ndarray) -> np.ndarray:
    """A ground-truth camera as the run's frame has it (same view, world moved and scaled)."""
    e = np.eye(4)
    e[:3, :3] = extrinsic[:3, :3] @ R
    e[:3, 3] = (extrinsic[:3, :3] @ T + extrinsic[:3, 3]) / S
    return e


@pytest.fixture(scope="module")
def scan(tmp_path_factory):
    root = tmp_path_factory.mktemp("align")
    from ucsnet_deploy.synth.cli import main as synth_main

    assert synth_main([str(root / "gt"), "--views", str(VIEWS), "--size", "160x128", "--seed", "4"]) == 0
    return root / "gt"


def _write_run(scan, run, extrinsic=_in_run_frame, error=1.0, report=False):
    """The run a perfect reconstruction in the run's frame would write: each view's depth the
    ground truth's in the run's unit (times ``error``), its cameras moved, the cloud moved."""
    for vid in range(VIEWS):
        cam = read_cam(cam_path(scan, vid))
        depth = read_pfm(scan / "depth_gt" / f"{vid:08d}.pfm") / S * error
        for suffix, k in (("_stage1", 4), ("_stage2", 2), ("", 1)):
            write_pfm(run / "depth" / f"{vid:08d}{suffix}.pfm", np.ascontiguousarray(depth[::k, ::k], np.float32))
            write_pfm(run / "interval" / f"{vid:08d}{suffix}.pfm", np.full(depth[::k, ::k].shape, 0.05 / S, np.float32))
            write_pfm(run / "confidence" / f"{vid:08d}{suffix}.pfm", np.full(depth[::k, ::k].shape, 0.9, np.float32))
        moved = Camera(extrinsic(np.asarray(cam.extrinsic, np.float64)), cam.intrinsic, cam.depth_min / S,
                       cam.depth_interval / S)
        write_cam(cam_path(run, vid), moved)
    gt = read_ply_points(scan / "gt_points.ply")
    in_run = (gt - T) @ R / S  # R^T (X - T) / S, row-wise
    write_ply(run / "fused.ply", in_run.astype(np.float32), np.zeros((len(gt), 3), np.uint8))
    if report:  # what the page (report.html, redrawn by ucs-eval) reads of a run
        views = [{"id": v, "size": [160, 128], "depth_range": [1.0, 100.0], "sources": [u for u in range(VIEWS) if u != v][:2]}
                 for v in range(VIEWS)]
        (run / "report.json").write_text(json.dumps({"scan": run.name, "views": views}))
    return run


def test_the_similarity_of_two_frames_is_recovered_from_the_cameras(scan):
    gt = {v: np.asarray(read_cam(cam_path(scan, v)).extrinsic, np.float64) for v in range(VIEWS)}
    run = {v: _in_run_frame(e) for v, e in gt.items()}
    fit = camera_similarity(run, gt)
    assert fit["scale"] == pytest.approx(S, rel=1e-9) and fit["views"] == list(range(VIEWS))
    np.testing.assert_allclose(fit["rotation"], R, atol=1e-9)
    np.testing.assert_allclose(fit["translation"], T, atol=1e-7)
    points = np.random.default_rng(1).normal(size=(10, 3))
    np.testing.assert_allclose(apply(fit, (points - T) @ R / S), points, atol=1e-9)
    two = camera_similarity({0: run[0], 2: run[2]}, gt)  # two views with a baseline suffice
    assert two["scale"] == pytest.approx(S, rel=1e-9)


def test_a_run_in_its_own_frame_is_scored_in_the_ground_truths_after_align(scan, tmp_path, capsys):
    run = _write_run(scan, tmp_path / "out" / "gt")
    argv = [str(run), "--gt", str(scan), "--points", str(scan / "gt_points.ply")]
    rc, out, err = run_tool("ucs-eval", argv, capsys)
    assert rc == 0, err
    unaligned = json.loads((run / "eval.json").read_text())
    # In its own unit the depths are 1 / S of the truth's: nothing within 2 %, and the note says why.
    assert unaligned["stages"]["stage3"]["within_2pct"] == 0.0
    assert "--align" in out and unaligned["ground_truth_cameras_differ"]
    rc, out, err = run_tool("ucs-eval", [*argv, "--align"], capsys)
    assert rc == 0, err
    aligned = json.loads((run / "eval.json").read_text())
    assert aligned["alignment"]["scale"] == pytest.approx(S, rel=1e-9)
    assert "aligned to the ground truth's frame: scale 0.37" in out
    assert aligned["stages"]["stage3"]["within_2pct"] == 1.0 and aligned["stages"]["stage3"]["median_rel"] < 1e-6
    diagonal = float(np.linalg.norm(np.ptp(read_ply_points(scan / "gt_points.ply"), axis=0)))
    assert aligned["points"]["accuracy"]["mean"] < 1e-5 * diagonal  # the same cloud, moved back (float32)
    assert "ground_truth_cameras_differ" not in aligned


def test_an_error_of_the_run_shows_through_the_alignment(scan, tmp_path, capsys):
    """Depths 3 % too far are 3 % too far once aligned: the fit comes from the cameras, not from
    the depths it scores."""
    run = _write_run(scan, tmp_path / "out" / "gt", error=1.03)
    rc, _, err = run_tool("ucs-eval", [str(run), "--gt", str(scan), "--align"], capsys)
    assert rc == 0, err
    stage3 = json.loads((run / "eval.json").read_text())["stages"]["stage3"]
    assert stage3["median_rel"] == pytest.approx(0.03, rel=1e-4) and stage3["within_2pct"] == 0.0


def test_cameras_no_similarity_fits_are_refused_in_one_line(scan, tmp_path, capsys):
    """The cameras of the views in another order (a run of another scan, or ids shuffled): no
    similarity takes them onto the truth's, and nothing is written."""
    def shuffled(e, state={"n": 0}):
        state["n"] += 1
        turn = np.eye(4)
        angle = np.radians(10 * state["n"])
        turn[:3, :3] = [[np.cos(angle), 0, np.sin(angle)], [0, 1, 0], [-np.sin(angle), 0, np.cos(angle)]]
        return turn @ _in_run_frame(e)

    run = _write_run(scan, tmp_path / "out" / "gt", extrinsic=shuffled)
    rc, _, err = run_tool("ucs-eval", [str(run), "--gt", str(scan), "--align"], capsys)
    assert_one_line_error(rc, err, "--align", "no similarity takes the run's cameras", "degrees")
    assert not (run / "eval.json").exists()


def test_align_needs_a_ground_truth_scan_with_cameras(scan, tmp_path, capsys):
    run = _write_run(scan, tmp_path / "out" / "gt")
    rc, _, err = run_tool("ucs-eval", [str(run), "--points", str(scan / "gt_points.ply"), "--align"], capsys)
    assert_one_line_error(rc, err, "--align", "--gt SCAN")
    rc, _, err = run_tool("ucs-eval", [str(run), "--gt", str(scan / "depth_gt"), "--align"], capsys)
    assert_one_line_error(rc, err, "--align", "no cams/")


def test_the_page_compares_the_aligned_depths_as_the_table_does(scan, tmp_path, capsys):
    """ucs-eval redraws RUN/report.html with the metrics: its error maps must be those of the
    aligned depths (the table's), and it says the run was aligned."""
    from ucsnet_deploy.web import html_report

    run = _write_run(scan, tmp_path / "out" / "gt", report=True)
    rc, out, err = run_tool("ucs-eval", [str(run), "--gt", str(scan), "--align"], capsys)
    assert rc == 0 and "report.html" in out, err
    page = (run / "report.html").read_text()
    assert 'id="eval-aligned"' in page and "times 0.37" in page
    evaluation = json.loads((run / "eval.json").read_text())
    report = json.loads((run / "report.json").read_text())
    errors = html_report._scan_scales(run, report, evaluation)["error"]
    assert errors[1] < 1e-4, errors  # unaligned, 1 / 0.37 - 1 = 170 %


def test_a_run_without_cameras_is_named_as_the_side_that_lacks_them(scan, tmp_path, capsys):
    run = _write_run(scan, tmp_path / "out" / "gt")
    for path in (run / "cams").iterdir():
        if path.name != "00000000_cam.txt":
            path.unlink()
    rc, _, err = run_tool("ucs-eval", [str(run), "--gt", str(scan), "--align"], capsys)
    assert_one_line_error(rc, err, "--align", "the run (", "1 of the run's 4 views")


def test_cameras_turned_about_one_point_are_refused_for_want_of_a_baseline(scan):
    """A panorama: every centre at one place up to noise (1e-4 of the scene's depth, as a
    reconstruction gives): the scale is unknown, and the message says so, not that the views differ."""
    rng = np.random.default_rng(3)
    gt, run = {}, {}
    for v in range(4):
        e = np.eye(4)
        e[:3, :3] = _rotation(rng)
        e[:3, 3] = -e[:3, :3] @ (np.array([1.0, 2.0, 3.0]) + rng.normal(scale=0.1, size=3))  # depth about 1000
        gt[v] = e
        run[v] = _in_run_frame(e)
        run[v][:3, 3] += rng.normal(scale=1e-4 * 1000 / S, size=3)  # the run's own noise, in its unit
    with pytest.raises(UcsError, match="all at one place"):
        camera_similarity(run, gt, depth=1000.0)
