"""``ucs-stereo PAIR --out SCAN``: a rectified pair in the Middlebury layout in, a 2-view scan out.

The pairs are written here from scenes whose geometry is known (a rendered rectified pair, and
the real Motorcycle pair scikit-image ships with its documented calibration), so the scan's
cameras and ground truth are checked against that geometry, not against the converter.
"""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest
from hostile_support import run_tool
from test_runtime import leftovers

from ucsnet_deploy.common.config import UCSNetConfig
from ucsnet_deploy.formats.mvsnet import read_cam, read_pair
from ucsnet_deploy.formats.pfm import read_pfm, write_pfm

W, H = 256, 192


def _matrix(K):
    return "[" + "; ".join(" ".join(repr(float(v)) for v in row) for row in K) + "]"


def write_pair_folder(folder, left, right, K0, K1, baseline, depth=None, gt_name="disp0.pfm", extra=""):
    """A pair folder in the Middlebury layout: disparity d = f * baseline / Z - doffs, inf where
    the depth is unknown."""
    folder.mkdir(parents=True, exist_ok=True)
    for name, img in (("im0.png", left), ("im1.png", right)):
        cv2.imwrite(str(folder / name), cv2.cvtColor(img, cv2.COLOR_RGB2BGR))
    doffs = float(K1[0, 2] - K0[0, 2])
    baseline = float(baseline)
    (folder / "calib.txt").write_text(
        f"cam0={_matrix(K0)}\ncam1={_matrix(K1)}\ndoffs={doffs!r}\nbaseline={baseline!r}\n"
        f"width={left.shape[1]}\nheight={left.shape[0]}\nndisp=64\nisint=0\n{extra}")
    if depth is not None:
        with np.errstate(divide="ignore"):
            disp = np.where(depth > 0, K0[0, 0] * baseline / depth - doffs, np.inf)
        write_pfm(folder / gt_name, disp.astype(np.float32))
    return folder


@pytest.fixture(scope="module")
def rendered():
    """A rendered rectified pair (synth.world's stereo family): images, cams, exact depth."""
    from ucsnet_deploy.synth.world import render_world

    s = render_world("stereo", 11, 2, W, H)
    relative = s.extrinsics[1] @ np.linalg.inv(s.extrinsics[0])  # left camera -> right camera
    assert np.allclose(relative[:3, :3], np.eye(3)) and np.allclose(relative[1:3, 3], 0)
    return s, -relative[0, 3]


@pytest.fixture(scope="module")
def converted(rendered, tmp_path_factory):
    s, baseline = rendered
    root = tmp_path_factory.mktemp("stereo")
    pair = write_pair_folder(root / "pair", s.images[0], s.images[1], s.intrinsics[0], s.intrinsics[1], baseline,
                             s.depths[0])
    from ucsnet_deploy.stereo.convert import convert_pair

    convert_pair(pair, root / "scan", sgbm=True)
    return root / "scan", s, baseline


def test_the_scan_has_the_pairs_cameras_with_the_left_camera_as_world(converted):
    scan, s, baseline = converted
    c0, c1 = read_cam(scan / "cams" / "00000000_cam.txt"), read_cam(scan / "cams" / "00000001_cam.txt")
    assert np.allclose(c0.extrinsic, np.eye(4))
    assert np.allclose(c1.extrinsic, s.extrinsics[1] @ np.linalg.inv(s.extrinsics[0]), atol=1e-9)
    assert np.allclose(c0.intrinsic, s.intrinsics[0]) and np.allclose(c1.intrinsic, s.intrinsics[1])
    assert read_pair(scan / "pair.txt") == [(0, [(1, 1.0)]), (1, [(0, 1.0)])]
    # The images are the pair's, untouched (PNG: lossless; 256x192 needs no crop).
    img = cv2.cvtColor(cv2.imread(str(scan / "images" / "00000001.png")), cv2.COLOR_BGR2RGB)
    assert np.array_equal(img, s.images[1])


def test_the_ground_truth_is_the_scenes_depth_and_the_range_covers_it(converted):
    scan, s, _ = converted
    gt = read_pfm(scan / "depth_gt" / "00000000.pfm")
    known = s.depths[0] > 0
    assert np.array_equal(gt > 0, known)
    assert np.allclose(gt[known], s.depths[0][known], rtol=1e-5)
    cam = read_cam(scan / "cams" / "00000000_cam.txt")
    d_max = UCSNetConfig().depth_max(cam.depth_min, cam.depth_interval)
    # Bounds from the ground truth (no vmin/vmax in this calib.txt), widened.
    assert cam.depth_min < gt[known].min() and d_max > gt[known].max()
    summary = json.loads((scan / "stereo.json").read_text())
    assert "ground truth" in summary["disparity_bounds_from"]
    assert (scan / "gt_points.ply").stat().st_size > 0


def test_sgbm_is_scored_on_the_ground_truth_with_its_holes_as_misses(converted):
    scan, s, _ = converted
    sgbm = read_pfm(scan / "sgbm" / "00000000.pfm")
    gt = s.depths[0]
    m = gt > 0
    rel = np.abs(sgbm[m] - gt[m]) / gt[m]
    summary = json.loads((scan / "stereo.json").read_text())["sgbm"]
    assert summary["all_gt_pixels"]["pixels"] == m.sum()
    assert summary["all_gt_pixels"]["within_2pct"] == pytest.approx((rel <= 0.02).mean())
    filled = sgbm[m] > 0
    assert summary["sgbm_filled"]["within_2pct"] == pytest.approx((rel[filled] <= 0.02).mean())
    assert 0 < summary["filled"] < 1 and summary["sgbm_filled"]["within_2pct"] > 0.5  # SGBM works on it


def test_downscaling_follows_the_pixel_grid_and_keeps_only_agreeing_blocks(rendered, tmp_path):
    from ucsnet_deploy.stereo.convert import convert_pair

    s, baseline = rendered
    depth = s.depths[0].copy()
    pair = write_pair_folder(tmp_path / "pair", s.images[0], s.images[1], s.intrinsics[0], s.intrinsics[1],
                             baseline, depth, extra="vmin=1\nvmax=60\n")
    convert_pair(pair, tmp_path / "scan", downscale=2)
    K = read_cam(tmp_path / "scan" / "cams" / "00000000_cam.txt").intrinsic
    # A point seen at full-resolution pixel u is seen at (u + 0.5) / 2 - 0.5 in the half-size image.
    X = np.array([0.3, -0.2, 1.0]) * 2000.0
    full = s.intrinsics[0] @ X
    half = K @ X
    assert np.allclose(half[:2] / half[2], (full[:2] / full[2] + 0.5) / 2 - 0.5)
    gt = read_pfm(tmp_path / "scan" / "depth_gt" / "00000000.pfm")
    assert gt.shape == (H // 2, W // 2)  # 128x96 is cropped to 128x96: nothing to crop
    blocks = depth.reshape(H // 2, 2, W // 2, 2).transpose(0, 2, 1, 3).reshape(H // 2, W // 2, 4)
    agree = (blocks > 0).all(-1) & (blocks.max(-1) - blocks.min(-1) <= 0.01 * blocks.mean(-1))
    assert np.array_equal(gt > 0, agree) and (~agree & (blocks > 0).any(-1)).any()  # edges dropped
    assert np.allclose(gt[agree], blocks.mean(-1)[agree], rtol=1e-5)
    img = cv2.cvtColor(cv2.imread(str(tmp_path / "scan" / "images" / "00000000.png")), cv2.COLOR_BGR2RGB)
    assert np.abs(img.astype(int) - np.rint(s.images[0].reshape(H // 2, 2, W // 2, 2, 3).mean((1, 3)))).max() <= 1
    summary = json.loads((tmp_path / "scan" / "stereo.json").read_text())
    assert summary["disparity_bounds"] == [1.0, 60.0] and "vmin/vmax" in summary["disparity_bounds_from"]


def test_a_size_off_the_networks_multiple_is_cropped_around_the_centre_moving_the_principal_point(
        rendered, tmp_path):
    from ucsnet_deploy.stereo.convert import convert_pair

    s, baseline = rendered
    l, r, d = s.images[0][:, :250], s.images[1][:, :250], s.depths[0][:, :250]
    K0, K1 = s.intrinsics[0].copy(), s.intrinsics[1].copy()
    pair = write_pair_folder(tmp_path / "pair", l, r, K0, K1, baseline, d)
    convert_pair(pair, tmp_path / "scan")
    gt = read_pfm(tmp_path / "scan" / "depth_gt" / "00000000.pfm")
    assert gt.shape == (192, 224)
    x0 = (250 - 224) // 2
    assert np.allclose(gt, np.where(d[:, x0:x0 + 224] > 0, d[:, x0:x0 + 224], 0), rtol=1e-5)
    K = read_cam(tmp_path / "scan" / "cams" / "00000000_cam.txt").intrinsic
    assert K[0, 2] == pytest.approx(K0[0, 2] - x0) and K[1, 2] == pytest.approx(K0[1, 2])


def test_the_real_motorcycle_pair_gives_the_pixels_and_ground_truth_validation_scores(tmp_path):
    """The same crop and the same depths as ucs-train --validate's real pair (its own reading of
    scikit-image's calibration), and SGBM as good on it as validation finds it."""
    skimage_data = pytest.importorskip("skimage.data", reason="scikit-image (the test extra) ships the pair")
    from ucsnet_deploy.stereo.convert import convert_pair
    from ucsnet_deploy.stereo.motorcycle import main as write_main
    from ucsnet_deploy.training.validate import motorcycle_pair

    left, right, disp = skimage_data.stereo_motorcycle()
    folder = tmp_path / "motorcycle"
    assert write_main([str(folder)]) == 0  # the folder the README's real-pair figures are of
    assert np.array_equal(cv2.cvtColor(cv2.imread(str(folder / "im1.png")), cv2.COLOR_BGR2RGB), right)
    known = np.isfinite(disp)
    assert np.array_equal(np.isfinite(read_pfm(folder / "disp0.pfm")), known)
    assert np.array_equal(read_pfm(folder / "disp0.pfm")[known], disp[known])
    summary = convert_pair(folder, tmp_path / "scan", sgbm=True)
    sample, extra = motorcycle_pair()
    gt = read_pfm(tmp_path / "scan" / "depth_gt" / "00000000.pfm")
    assert gt.shape == sample["depth_gt"].shape == (480, 736)
    assert np.array_equal(gt > 0, sample["depth_gt"] > 0)
    assert np.allclose(gt, sample["depth_gt"], rtol=1e-5)
    scanned = cv2.cvtColor(cv2.imread(str(tmp_path / "scan" / "images" / "00000000.png")), cv2.COLOR_BGR2RGB)
    assert np.array_equal(scanned, extra["left"])
    # SGBM searches this scene's disparities (its score depends on that range a little): it
    # fills most pixels and is right on most of those it fills, as validation finds.
    assert summary["sgbm"]["filled"] > 0.8 and summary["sgbm"]["sgbm_filled"]["within_2pct"] > 0.85


# --------------------------------------------------------------------------------------------
# What a user can get wrong: one line naming the file (and line), exit 2, nothing written


def refused(capsys, tmp_path, pair, *extra, expect, absent=()):
    """ucs-stereo PAIR refused in one line holding every piece of ``expect`` and none of
    ``absent``, nothing written; returns the line."""
    out = tmp_path / "scan"
    rc, _, err = run_tool("ucs-stereo", [pair, "--out", out, *extra], capsys)
    lines = err.strip().splitlines()
    assert rc == 2 and len(lines) == 1 and lines[0].startswith("error: ") and "Traceback" not in err, err
    for piece in expect:
        assert piece in lines[0], lines[0]
    for piece in absent:
        assert piece not in lines[0], lines[0]
    assert not out.exists() and not leftovers(tmp_path)
    return lines[0]


@pytest.fixture
def good_pair(rendered, tmp_path):
    s, baseline = rendered
    return write_pair_folder(tmp_path / "pair", s.images[0], s.images[1], s.intrinsics[0], s.intrinsics[1], baseline,
                             s.depths[0])


def _edit(path, old, new):
    text = path.read_text()
    assert old in text
    path.write_text(text.replace(old, new, 1))


def test_a_missing_calibration_key_is_named(good_pair, tmp_path, capsys):
    _edit(good_pair / "calib.txt", "baseline=", "baselin=")
    refused(capsys, tmp_path, good_pair, expect=["calib.txt", "missing baseline"])


@pytest.mark.parametrize("line, old, new", [(4, "baseline=", "Baseline="), (9, "vmin=", "Vmin=")])
def test_a_calibration_key_in_another_case_is_named_at_its_line_not_missed_or_ignored(good_pair, tmp_path, capsys,
                                                                                      line, old, new):
    """Keys are lower case, as Middlebury and ETH3D write them: a near-miss is named at its line
    (not reported as a missing baseline, nor a Vmin ignored for bounds from the ground truth)."""
    if old == "vmin=":
        (good_pair / "calib.txt").write_text((good_pair / "calib.txt").read_text() + "vmin=2\nvmax=60\n")
    _edit(good_pair / "calib.txt", old, new)
    refused(capsys, tmp_path, good_pair,
            expect=[f"calib.txt:{line}", f"found {new[:-1]!r}", "lower case", f"expected {old}"], absent=["missing"])


def test_a_malformed_matrix_names_its_line(good_pair, tmp_path, capsys):
    text = (good_pair / "calib.txt").read_text().splitlines()
    text[1] = "cam1=[281.6 0 138.5; 0 283.5]"
    (good_pair / "calib.txt").write_text("\n".join(text) + "\n")
    refused(capsys, tmp_path, good_pair, expect=["calib.txt:2", "cam1", "3x3"])


def test_cameras_that_are_not_a_rectified_pair_arerefused(rendered, tmp_path, capsys):
    s, baseline = rendered
    K1 = s.intrinsics[1].copy()
    K1[1, 2] += 3  # another principal row: epipolar lines are not the image rows
    pair = write_pair_folder(tmp_path / "pair", s.images[0], s.images[1], s.intrinsics[0], K1, baseline)
    refused(capsys, tmp_path, pair, "--disparity-range", "1,60", expect=["calib.txt:2", "rectified", "cy"])


def test_a_doffs_that_contradicts_the_principal_points_isrefused(good_pair, tmp_path, capsys):
    text = (good_pair / "calib.txt").read_text().splitlines()
    text[2] = "doffs=25"
    (good_pair / "calib.txt").write_text("\n".join(text) + "\n")
    refused(capsys, tmp_path, good_pair, expect=["calib.txt:3", "doffs", "cx"])


def test_a_width_that_is_not_the_images_isrefused(good_pair, tmp_path, capsys):
    _edit(good_pair / "calib.txt", f"width={W}", "width=300")
    refused(capsys, tmp_path, good_pair, expect=["calib.txt:5", "width=300", f"{W}"])


def test_ground_truth_of_another_size_isrefused(good_pair, tmp_path, capsys):
    write_pfm(good_pair / "disp0.pfm", np.ones((10, 10), np.float32))
    refused(capsys, tmp_path, good_pair, expect=["disp0.pfm", "10x10", f"{W}x{H}"])


def test_no_bounds_and_no_ground_truth_asks_for_the_disparity_range(good_pair, tmp_path, capsys):
    (good_pair / "disp0.pfm").unlink()
    refused(capsys, tmp_path, good_pair, expect=["calib.txt", "--disparity-range"])
    rc, out, _ = run_tool("ucs-stereo", [good_pair, "--out", tmp_path / "scan", "--disparity-range", "2,50"], capsys)
    assert rc == 0 and "--disparity-range" in out and not (tmp_path / "scan" / "depth_gt").exists()


def test_a_folder_without_the_pairs_files_names_them(tmp_path, capsys):
    (tmp_path / "pair").mkdir()
    (tmp_path / "pair" / "im0.png").write_bytes(b"")
    refused(capsys, tmp_path, tmp_path / "pair", expect=["im1.png", "calib.txt", "Middlebury"])


def test_the_scan_is_never_written_into_the_pair_or_over_someones_folder(good_pair, tmp_path, capsys):
    before = sorted(p.name for p in good_pair.iterdir())
    rc, _, err = run_tool("ucs-stereo", [good_pair, "--out", good_pair / "scan"], capsys)
    assert rc == 2 and "PAIR" in err and sorted(p.name for p in good_pair.iterdir()) == before
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "notes.txt").write_text("keep")
    rc, _, err = run_tool("ucs-stereo", [good_pair, "--out", mine], capsys)
    assert rc == 2 and "refusing to replace" in err and (mine / "notes.txt").read_text() == "keep"
    # A previous ucs-stereo scan is replaced as a whole.
    assert run_tool("ucs-stereo", [good_pair, "--out", tmp_path / "scan", "--sgbm"], capsys)[0] == 0
    assert run_tool("ucs-stereo", [good_pair, "--out", tmp_path / "scan"], capsys)[0] == 0
    assert not (tmp_path / "scan" / "sgbm").exists() and not leftovers(tmp_path)


def test_the_scan_runs_and_evaluates_against_its_ground_truth_pixel_for_pixel(converted, exported, tmp_path, capsys):
    scan, s, baseline = converted
    rc, _, err = run_tool("ucs-run", [scan, "--model", exported, "--out", tmp_path / "out", "--no-progress",
                                      "--threads", "1"], capsys)
    assert rc == 0, err
    depth = read_pfm(tmp_path / "out" / scan.name / "depth" / "00000000.pfm")
    assert depth.shape == (H, W)  # no resize: the run's pixels are the ground truth's
    rc, out, err = run_tool("ucs-eval", [tmp_path / "out" / scan.name, "--gt", scan], capsys)
    assert rc == 0, err
    result = json.loads((tmp_path / "out" / scan.name / "eval.json").read_text())
    stage3 = result["stages"]["stage3"]
    # Stage 3 per parallax bin: on a rectified pair a 2 % depth change moves a point by
    # (d + doffs) * (1 - 1 / 1.02) pixels, d its disparity (the right view has no ground truth,
    # so every pixel whose match lands in the right image counts as seen).
    bins = result["stage3_by_parallax"]
    assert result["stage3_by_parallax_occlusion_unchecked"] == [1] and "by parallax" in out
    gt = read_pfm(scan / "depth_gt" / "00000000.pfm")
    K0 = read_cam(scan / "cams" / "00000000_cam.txt").intrinsic
    u = np.broadcast_to(np.arange(W), (H, W))
    with np.errstate(divide="ignore"):
        shift = np.where(gt > 0, K0[0, 0] * baseline / gt, 0)  # d + doffs
    matched_u = u - (shift - (read_cam(scan / "cams" / "00000001_cam.txt").intrinsic[0, 2] - K0[0, 2]))
    parallax = np.where((gt > 0) & (matched_u > -0.5), shift * (1 - 1 / 1.02), 0)
    valid = (gt > 0) & np.isfinite(depth)
    p = parallax[valid]
    assert sum(b["pixels"] for b in bins.values()) == stage3["pixels"] == valid.sum()
    for lo, hi, name in ((0.5, 1.0, "0.5-1 px"), (1.0, 2.0, "1-2 px")):
        assert bins[name]["pixels"] == pytest.approx(((p >= lo) & (p < hi)).sum(), abs=2)
    # The bins decompose the overall figure.
    assert sum(b["share"] * b.get("within_2pct", 0) for b in bins.values()) == pytest.approx(stage3["within_2pct"])


def test_the_next_step_it_prints_for_the_point_cloud_runs(good_pair, exported, tmp_path, capsys):
    """The closing hint names the fusion options a two-view scan needs for ``--points`` (the
    default --fuse-min-views 2 is refused: each view has one source), and they work."""
    import shlex

    scan = tmp_path / "scan"
    rc, out, err = run_tool("ucs-stereo", [good_pair, "--out", scan], capsys)
    assert rc == 0, err
    hint = next(s for s in out.splitlines() if s.startswith("next:"))
    assert "--points" in hint and "gt_points.ply" in hint, hint
    fusion = shlex.split(hint.split("--points", 1)[1].split(":", 1)[1].split("each view")[0].strip(" ,("))
    assert fusion and fusion[0] == "run" and "--fuse" in fusion, hint
    options = fusion[fusion.index("--fuse"):]
    runs = tmp_path / "runs"
    common = [scan, "--model", exported, "--out", runs, "--no-progress", "--threads", "1", "--fuse"]
    rc, _, err = run_tool("ucs-run", common, capsys)  # the default is refused, as the hint says
    assert rc == 2 and "--fuse-min-views" in err, err
    rc, _, err = run_tool("ucs-run", [*common[:-1], *options], capsys)
    assert rc == 0, err
    rc, out, err = run_tool("ucs-eval", [runs / scan.name, "--points", scan / "gt_points.ply"], capsys)
    assert rc == 0 and "accuracy" in out.lower(), (out, err)


def test_the_next_step_hints_quote_paths_a_shell_would_split_and_only_those(good_pair, tmp_path, capsys):
    """A path with spaces or non-ASCII letters is quoted in the ``next:`` lines (ucs-stereo's and
    the Motorcycle writer's), so that pasted into a shell it is one argument; a plain one is not."""
    import shlex

    plain, odd = tmp_path / "plain", tmp_path / "out \u00fc" / "scan \u00e9"
    for out in (plain, odd):
        rc, stdout, err = run_tool("ucs-stereo", [good_pair, "--out", out], capsys)
        assert rc == 0, err
        hint = next(s for s in stdout.splitlines() if s.startswith("next:"))
        words = shlex.split(hint)
        assert words[1:3] == ["ucs-run", str(out)] and words[words.index("--gt") + 1] == str(out), hint
        assert words[words.index("--points") + 1] == f"{out / 'gt_points.ply'}:", hint
        assert (f"ucs-run {out} --model" in hint) == (out == plain), hint
    pytest.importorskip("skimage.data", reason="scikit-image (the test extra) ships the pair")
    from ucsnet_deploy.stereo.motorcycle import main as write_main

    folder = tmp_path / "moto \u00fc"
    capsys.readouterr()
    assert write_main([str(folder)]) == 0
    hint = next(s for s in capsys.readouterr().err.splitlines() if s.startswith("next:"))
    assert shlex.split(hint)[1:3] == ["ucs-stereo", str(folder)], hint


# --------------------------------------------------------------------------------------------
# Depth ranges: what ucs-run takes, whatever the bounds


def _eth3d_like(rendered, tmp_path, depth=True, extra="vmin=0\nvmax=0\n"):
    """The rendered pair with ETH3D's conventions: one principal point (doffs 0), vmin = vmax = 0."""
    s, baseline = rendered
    K = s.intrinsics[0].copy()
    return write_pair_folder(tmp_path / "pair", s.images[0], s.images[0], K, K, baseline,
                             s.depths[0] if depth else None, gt_name="disp0GT.pfm", extra=extra)


def _run_takes(scan):
    """The camera checks ucs-run applies to every view, with the depth range it would use."""
    from ucsnet_deploy.formats.base import check_depth_range

    for i in (0, 1):
        cam = read_cam(scan / "cams" / f"{i:08d}_cam.txt")
        check_depth_range(cam, UCSNetConfig().depth_range(cam), "the published rule")
    return read_cam(scan / "cams" / "00000000_cam.txt")


@pytest.mark.parametrize("bounds", ["2,60", "0.6,400"])
def test_wide_disparity_bounds_give_a_range_ucs_run_takes(rendered, tmp_path, capsys, bounds):
    pair = _eth3d_like(rendered, tmp_path, depth=False)
    rc, _, err = run_tool("ucs-stereo", [pair, "--out", tmp_path / "scan", f"--disparity-range={bounds}"], capsys)
    assert rc == 0, err
    cam = _run_takes(tmp_path / "scan")
    lo, hi = map(float, bounds.split(","))
    f, b = rendered[0].intrinsics[0][0, 0], rendered[1]
    d_max = UCSNetConfig().depth_max(cam.depth_min, cam.depth_interval)
    # The bounds' depths, each widened by 5 % of itself, are inside the written range.
    assert cam.depth_min <= f * b / hi / 1.05 + 1e-9 and d_max >= f * b / lo * 1.05 - 1e-6


def test_bounds_no_scene_spans_are_refused_naming_them(rendered, tmp_path, capsys):
    pair = _eth3d_like(rendered, tmp_path, depth=False)
    refused(capsys, tmp_path, pair, "--disparity-range=0.2,400",
             expect=["--disparity-range", "0.2-400", "1000 x"])
    refused(capsys, tmp_path, pair, "--disparity-range=0,60", expect=["--disparity-range", "infinitely far"])


def test_bounds_from_the_ground_truth_ignore_a_few_wrong_pixels(rendered, tmp_path, capsys):
    s, baseline = rendered
    pair = _eth3d_like(rendered, tmp_path)
    disp = read_pfm(pair / "disp0GT.pfm")
    disp[0, 0], disp[0, 1] = 1e6, 1e-4  # one pixel almost at the camera, one almost at infinity
    write_pfm(pair / "disp0GT.pfm", disp)
    rc, _, err = run_tool("ucs-stereo", [pair, "--out", tmp_path / "scan"], capsys)
    assert rc == 0 and "warning" not in err, err
    cam = _run_takes(tmp_path / "scan")
    gt = s.depths[0][s.depths[0] > 0]
    d_max = UCSNetConfig().depth_max(cam.depth_min, cam.depth_interval)
    assert d_max / cam.depth_min < 3 * gt.max() / gt.min()  # not stretched by the two pixels
    assert np.mean((gt >= cam.depth_min) & (gt <= d_max)) > 0.99


def test_a_range_that_leaves_ground_truth_out_is_warned_about(good_pair, tmp_path, capsys):
    s_depth = read_pfm(good_pair / "disp0.pfm")
    lo = float(np.quantile(s_depth[np.isfinite(s_depth)], 0.5))  # the farther half falls outside
    rc, _, err = run_tool("ucs-stereo", [good_pair, "--out", tmp_path / "scan", f"--disparity-range={lo},{lo + 30}"],
                          capsys)
    assert rc == 0 and "warning:" in err and "outside the depths the network searches" in err, err
    summary = json.loads((tmp_path / "scan" / "stereo.json").read_text())
    assert summary["ground_truth_in_range"] < 0.99


def test_reversed_vmin_vmax_arerefused(good_pair, tmp_path, capsys):
    with open(good_pair / "calib.txt", "a") as f:
        f.write("vmin=60\nvmax=5\n")
    refused(capsys, tmp_path, good_pair, expect=["calib.txt:10", "vmax=5", "vmin=60", "calib.txt:9"])


def test_a_zero_disparity_is_unknown_ground_truth(good_pair, tmp_path, capsys):
    disp = read_pfm(good_pair / "disp0.pfm")
    disp[5:9, 5:9] = 0
    write_pfm(good_pair / "disp0.pfm", disp)
    assert run_tool("ucs-stereo", [good_pair, "--out", tmp_path / "scan"], capsys)[0] == 0
    assert np.all(read_pfm(tmp_path / "scan" / "depth_gt" / "00000000.pfm")[5:9, 5:9] == 0)


def test_ground_truth_without_a_known_pixel_is_said_and_not_written(good_pair, tmp_path, capsys):
    write_pfm(good_pair / "disp0.pfm", np.full((H, W), np.inf, np.float32))
    rc, out, err = run_tool("ucs-stereo", [good_pair, "--out", tmp_path / "scan", "--disparity-range", "2,50"], capsys)
    assert rc == 0 and "no pixel has a known disparity" in err and "ground truth:" not in out
    assert not (tmp_path / "scan" / "depth_gt").exists() and not (tmp_path / "scan" / "gt_points.ply").exists()


def test_a_folder_holding_only_a_summary_file_is_not_taken_for_a_previous_scan(good_pair, tmp_path, capsys):
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "stereo.json").write_text("my notes")
    rc, _, err = run_tool("ucs-stereo", [good_pair, "--out", mine], capsys)
    assert rc == 2 and "refusing to replace" in err and (mine / "stereo.json").read_text() == "my notes"


def test_images_too_small_for_the_network_are_refused_without_blaming_an_option(rendered, tmp_path, capsys):
    s, baseline = rendered
    pair = write_pair_folder(tmp_path / "pair", s.images[0][:31], s.images[1][:31], s.intrinsics[0],
                             s.intrinsics[1], baseline, extra="vmin=2\nvmax=50\n")
    msg = refused(capsys, tmp_path, pair, expect=["im0.png", f"{W}x31", "32"])
    assert "--downscale" not in msg


def test_nonoccluded_keeps_the_ground_truth_where_the_mask_says_the_right_view_sees_it(good_pair, tmp_path, capsys):
    mask = np.full((H, W), 255, np.uint8)
    mask[:, :20] = 128  # occluded
    mask[:5] = 0  # unknown
    cv2.imwrite(str(good_pair / "mask0nocc.png"), mask)
    assert run_tool("ucs-stereo", [good_pair, "--out", tmp_path / "all"], capsys)[0] == 0
    assert run_tool("ucs-stereo", [good_pair, "--out", tmp_path / "nocc", "--nonoccluded"], capsys)[0] == 0
    full = read_pfm(tmp_path / "all" / "depth_gt" / "00000000.pfm")
    kept = read_pfm(tmp_path / "nocc" / "depth_gt" / "00000000.pfm")
    assert np.array_equal(kept, np.where(mask == 255, full, 0)) and (kept > 0).sum() < (full > 0).sum()
    assert json.loads((tmp_path / "nocc" / "stereo.json").read_text())["nonoccluded_only"] is True
    (good_pair / "mask0nocc.png").unlink()
    refused(capsys, tmp_path / "x", good_pair, "--nonoccluded", expect=["mask0nocc.png", "no such file"])


# --------------------------------------------------------------------------------------------
# ucs-train --validate --pair: the same pair scored in PyTorch beside SGBM


def test_validation_reads_a_pair_as_ucs_stereo_writes_it(converted, rendered, tmp_path):
    from ucsnet_deploy.training.validate import pair_samples

    scan, s, baseline = converted
    pair_dir = scan.parent / "pair"
    [(name, sample, sgbm)] = pair_samples([pair_dir])
    assert name == "pair"
    for i in (0, 1):
        cam = read_cam(scan / "cams" / f"{i:08d}_cam.txt")
        assert np.allclose(sample["intrinsics"][i], cam.intrinsic) and np.allclose(sample["extrinsics"][i], cam.extrinsic)
    assert np.array_equal(sample["depth_gt"], read_pfm(scan / "depth_gt" / "00000000.pfm"))
    cam = read_cam(scan / "cams" / "00000000_cam.txt")
    assert sample["depth_min"] == pytest.approx(cam.depth_min)
    assert sample["depth_max"] == pytest.approx(UCSNetConfig().depth_max(cam.depth_min, cam.depth_interval))
    assert sgbm == json.loads((scan / "stereo.json").read_text())["sgbm"]


def test_validate_scores_a_given_pair_beside_sgbm(converted, peaked_checkpoint, tmp_path):
    from ucsnet_deploy.training.validate import format_tables, main_validate

    scan, _, _ = converted
    [result] = main_validate([peaked_checkpoint], size=(64, 64), scenes=1, demo=False, pairs=[scan.parent / "pair"],
                             log=lambda *a: None)
    table = result["pairs"]["pair"]
    assert table["stage3"]["pixels"] == int((read_pfm(scan / "depth_gt" / "00000000.pfm") > 0).sum())
    assert "all_gt_pixels" in table["sgbm"]
    assert "pair pair" in format_tables(result, result["sgbm"])


def test_validate_refuses_a_pair_without_ground_truth_before_any_work(good_pair, peaked_checkpoint, tmp_path,
                                                                     capsys):
    from ucsnet_deploy.training import cli as train_cli

    (good_pair / "disp0.pfm").unlink()
    with open(good_pair / "calib.txt", "a") as f:
        f.write("vmin=2\nvmax=50\n")
    # A checkpoint --validate reads (it checks every one before any work): the pair is what is refused.
    rc = train_cli.main(["--validate", str(peaked_checkpoint), "--pair", str(good_pair)])
    err = capsys.readouterr().err
    assert rc == 2 and "--pair" in err and "no ground truth" in err and "Traceback" not in err
    assert train_cli.main([str(tmp_path / "run"), "--pair", str(good_pair)]) == 2
    assert "applies to --validate" in capsys.readouterr().err
