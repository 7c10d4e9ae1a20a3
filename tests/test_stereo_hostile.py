"""``ucs-stereo`` on pairs and options a user can get wrong: every scan it writes is one the scan
readers open and ``ucs-run`` takes; what it refuses is one line naming calib.txt's line, the
option or the file, exit 2; nothing is lost without a true message.

The pairs are small synthetic ones made here: a textured left image and its right view with
every pixel shifted by one known disparity (a fronto-parallel plane), so the depth and what SGBM
must find are known from the construction, not from the converter.
"""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest
from hostile_support import run_tool
from test_stereo import refused

from ucsnet_deploy.common.config import UCSNetConfig
from ucsnet_deploy.formats.pfm import read_pfm, write_pfm

F, CX, CY, DOFFS, BASELINE = 100.0, 60.0, 30.0, 5.0, 50.0
#: The plane's disparity (full-resolution pixels): its depth is F * BASELINE / (DISP + DOFFS).
DISP = 6.0
#: The ground truth's spread about DISP (rows from DISP - SPREAD to DISP + SPREAD): a scene whose
#: bounds from the ground truth are not one value.
SPREAD = 0.5


def gt_disparity(h, w):
    return np.broadcast_to(DISP + np.linspace(-SPREAD, SPREAD, h, dtype=np.float32)[:, None], (h, w)).copy()


def _texture(h, w, seed=3):
    rng = np.random.default_rng(seed)
    noise = rng.integers(0, 256, (h, w + 64, 3)).astype(np.float32)
    return np.clip(cv2.GaussianBlur(noise, (0, 0), 1.0) * 1.6 - 80, 0, 255).astype(np.uint8)


def make_pair(folder, w=128, h=64, f=F, baseline=BASELINE, disp=DISP, gt=True, calib_extra="", calib_edit=None):
    """A rectified pair whose right view sees every left pixel ``disp`` pixels to the left:
    ``im0``, ``im1``, ``calib.txt`` (no vmin/vmax unless ``calib_extra`` adds them) and, with
    ``gt``, ``disp0.pfm`` (:func:`gt_disparity`)."""
    folder.mkdir(parents=True, exist_ok=True)
    big = _texture(h, w)
    d = int(disp)
    left, right = big[:, :w], big[:, d:d + w]  # right(x) = left(x + d): x_left - x_right = d
    for name, img in (("im0.png", left), ("im1.png", right)):
        cv2.imwrite(str(folder / name), img)
    cam = lambda cx: f"[{f!r} 0 {cx!r}; 0 {f!r} {CY!r}; 0 0 1]"  # noqa: E731
    text = (f"cam0={cam(CX)}\ncam1={cam(CX + DOFFS)}\ndoffs={DOFFS!r}\nbaseline={baseline!r}\n"
            f"width={w}\nheight={h}\nndisp=64\n{calib_extra}")
    (folder / "calib.txt").write_text(calib_edit(text) if calib_edit else text)
    if gt:
        write_pfm(folder / "disp0.pfm", gt_disparity(h, w))
    return folder


def _converted(capsys, pair, out, *extra):
    rc, stdout, err = run_tool("ucs-stereo", [pair, "--out", out, *extra], capsys)
    assert rc == 0, err
    return json.loads((out / "stereo.json").read_text()), stdout, err


def _run_would_take(scan):
    """Open the scan with the project's reader and apply the checks ``ucs-run`` applies to each
    reference view and its source (the published rule's depth range)."""
    from ucsnet_deploy.formats.base import check_baseline, check_depth_range
    from ucsnet_deploy.formats.mvsnet import open_scan

    s = open_scan(scan)
    cams = {v: s.camera(v) for v in s.view_ids}  # the reader's own checks (check_geometry)
    for ref, sources in s.pairs:
        rng = UCSNetConfig().depth_range(cams[ref])
        check_depth_range(cams[ref], rng, "the published rule")
        for src, _ in sources:
            check_baseline(cams[ref], cams[src], rng[1], ref, src, s.pairs_source)
    return cams


# --------------------------------------------------------------------------------------------
# Every scan written is one ucs-run takes


def _calib(old, new):
    return lambda text: text.replace(old, new, 1)


CASES = {
    # name: (make_pair keywords, options, whether the scan is sound)
    "plain": ({}, [], True),
    "bounds given": ({"gt": False}, ["--disparity-range", "2,40"], True),
    "wide bounds": ({}, ["--disparity-range=0.5,300"], True),
    "tiny depths float32 holds": ({"baseline": 1e-30}, [], True),
    "huge bounds": ({}, ["--disparity-range", "1e300,1e301"], False),
    "bounds far beyond the baseline": ({}, ["--disparity-range", "1e10,1e11"], False),
    "baseline 1e15": ({"baseline": 1e15}, [], False),
    "baseline 1e27": ({"baseline": 1e27}, [], False),
    "baseline 1e-50": ({"baseline": 1e-50}, [], False),
    "focal 1e-300": ({"f": 1e-300}, [], False),
    "sgbm with a search wider than the image": ({}, ["--sgbm", "--disparity-range", "2,5000"], True),
    "only vmax": ({"calib_extra": "vmax=20\n"}, [], True),
}


@pytest.mark.parametrize("name", list(CASES))
def test_every_scan_written_opens_and_passes_the_checks_ucs_run_applies(name, tmp_path, capsys):
    kw, options, sound = CASES[name]
    pair = make_pair(tmp_path / "pair", **kw)
    out = tmp_path / "scan"
    rc, _, err = run_tool("ucs-stereo", [pair, "--out", out, *options], capsys)
    assert rc in (0, 2) and "Traceback" not in err and "internal error" not in err, err
    if rc == 0:
        cams = _run_would_take(out)
        assert set(cams) == {0, 1}
    else:
        lines = err.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("error: ") and not out.exists(), err
    # Not vacuous: the cases meant to be sound are written, the others refused.
    assert (rc == 0) == sound, err


# --------------------------------------------------------------------------------------------
# 1, 2: SGBM searches what the image allows


def test_sgbm_search_as_wide_as_the_image_is_clamped_said_and_still_scores(tmp_path, capsys):
    pair = make_pair(tmp_path / "pair")
    summary, out, err = _converted(capsys, pair, tmp_path / "scan", "--sgbm", "--disparity-range", "2,5000")
    width = summary["size"][0]
    lo, hi = summary["sgbm"]["disparities_searched"]
    # From the far end of the range searched (disparity 2 widened), in OpenCV's steps, inside the image.
    assert 0 <= lo <= 2 and hi < width - 1 and (hi - lo + 1) % 16 == 0, (lo, hi)
    assert "warning: --sgbm" in err and "clamped" in err and f"{width}-pixel-wide" in err, err
    assert "clamped" in summary["sgbm"]["search_clamped"]
    sgbm = read_pfm(tmp_path / "scan" / "sgbm" / "00000000.pfm")
    truth = F * BASELINE / (DISP + DOFFS)
    found = sgbm[sgbm > 0]
    assert found.size > 0 and np.median(np.abs(found - truth) / truth) < 0.02  # it still finds the plane
    assert summary["sgbm"]["all_gt_pixels"]["pixels"] == (read_pfm(tmp_path / "scan" / "depth_gt" / "00000000.pfm")
                                                          > 0).sum()


def test_sgbm_on_a_pair_narrower_than_its_disparities_is_clamped_not_an_internal_error(tmp_path, capsys):
    pair = make_pair(tmp_path / "pair", w=32, h=32, calib_extra="vmin=2\nvmax=64\n")
    summary, _, err = _converted(capsys, pair, tmp_path / "scan", "--sgbm")
    assert "warning: --sgbm" in err and summary["sgbm"]["disparities_searched"][1] < 32
    assert 0 < summary["sgbm"]["filled"] < 1


def test_sgbm_depth_takes_any_largest_disparity(tmp_path):
    from ucsnet_deploy.stereo.sgbm import search_width, sgbm_depth

    img = _texture(32, 64)[:, :64]
    for wanted in (1e301, float("inf"), float("nan"), 5000.0):
        depth = sgbm_depth(img, img, F, BASELINE, DOFFS, wanted)
        assert depth.shape == (32, 64) and np.isfinite(depth).all()
    for wanted, width in ((0.0, 64), (15.0, 64), (16.0, 64), (40.0, 736), (735.0, 736), (5000.0, 741)):
        num, clamped = search_width(wanted, width)
        assert num % 16 == 0 and 16 <= num < width
        assert clamped == (num < wanted + 1)  # clamped exactly where the disparity is not searched


def test_sgbm_with_bounds_no_depth_map_holds_names_the_option(tmp_path, capsys):
    pair = make_pair(tmp_path / "pair")
    refused(capsys, tmp_path, pair, "--sgbm", "--disparity-range", "1e300,1e301",
             expect=["--disparity-range", "1e+300", "float32"])


# --------------------------------------------------------------------------------------------
# 3: refused at conversion, as ucs-run and the scan readers would


def test_bounds_ucs_run_would_refuse_name_the_option_and_the_baseline(tmp_path, capsys):
    pair = make_pair(tmp_path / "pair")
    refused(capsys, tmp_path, pair, "--disparity-range", "1e10,1e11",
             expect=["calib.txt:4", "baseline", "--disparity-range", "cannot see the same points"])


def test_a_baseline_the_scan_readers_refuse_is_refused_naming_its_line(tmp_path, capsys):
    pair = make_pair(tmp_path / "pair", baseline=1e15)
    refused(capsys, tmp_path, pair, expect=["calib.txt:4", "baseline=1e+15", "beyond any scene's size"])


# --------------------------------------------------------------------------------------------
# 4: depths float32 cannot hold


@pytest.mark.parametrize("bounds", ["", "vmin=2\nvmax=20\n"])
@pytest.mark.parametrize("kw, line", [({"baseline": 1e-50}, "calib.txt:4"), ({"f": 1e-300}, "calib.txt:1")])
def test_depths_float32_cannot_hold_are_refused_naming_baseline_and_focal(kw, line, bounds, tmp_path, capsys):
    pair = make_pair(tmp_path / "pair", calib_extra=bounds, **kw)
    msg = refused(capsys, tmp_path, pair, expect=[line, "baseline", "focal length", "float32"],
                   absent=["no pixel has a known disparity"])
    assert "calib.txt:4" in msg and "calib.txt:1" in msg


# --------------------------------------------------------------------------------------------
# 5: mask0nocc.png read as the mask it must be


def _mask(h=64, w=128):
    m = np.full((h, w), 255, np.uint8)
    m[:, :30] = 128
    m[:4] = 0
    return m


@pytest.mark.parametrize("values, expect", [((0, 1), ["the value 1", "255"]), ((0, 0), ["no pixel is 255"])])
def test_an_unusable_mask_is_refused_naming_it_and_what_it_must_hold(values, expect, tmp_path, capsys):
    pair = make_pair(tmp_path / "pair")
    m = np.full((64, 128), values[1], np.uint8)
    m[:, :30] = values[0]
    cv2.imwrite(str(pair / "mask0nocc.png"), m)
    refused(capsys, tmp_path, pair, "--nonoccluded", expect=["mask0nocc.png", *expect, "128", "occluded"],
             absent=["disp0.pfm"])


def _kept(capsys, pair, out):
    _converted(capsys, pair, out, "--nonoccluded")
    return read_pfm(out / "depth_gt" / "00000000.pfm")


def test_a_grey_colour_or_widened_16_bit_mask_keeps_what_its_one_channel_says(tmp_path, capsys):
    pair = make_pair(tmp_path / "pair")
    m = _mask()
    cv2.imwrite(str(pair / "mask0nocc.png"), m)
    grey = _kept(capsys, pair, tmp_path / "grey")
    truth = F * BASELINE / (gt_disparity(64, 128) + DOFFS)
    assert np.allclose(grey[m == 255], truth[m == 255], rtol=1e-5) and (grey[m != 255] == 0).all()
    cv2.imwrite(str(pair / "mask0nocc.png"), np.dstack([m] * 3))
    assert np.array_equal(_kept(capsys, pair, tmp_path / "colour"), grey)
    cv2.imwrite(str(pair / "mask0nocc.png"), m.astype(np.uint16) * 257)  # 255 -> 65535, 128 -> 32896
    assert np.array_equal(_kept(capsys, pair, tmp_path / "wide"), grey)


def test_a_colour_mask_whose_channels_differ_or_a_16_bit_one_of_8_bit_values_isrefused(tmp_path, capsys):
    pair = make_pair(tmp_path / "pair")
    m = _mask()
    colour = np.dstack([m, m, np.where(m == 128, 255, m).astype(np.uint8)])
    cv2.imwrite(str(pair / "mask0nocc.png"), colour)
    refused(capsys, tmp_path, pair, "--nonoccluded", expect=["mask0nocc.png", "channels differ"])
    cv2.imwrite(str(pair / "mask0nocc.png"), m.astype(np.uint16))  # 255 stored as 255 of 65535
    refused(capsys, tmp_path, pair, "--nonoccluded", expect=["mask0nocc.png", "16-bit", "257"])


# --------------------------------------------------------------------------------------------
# 6: OpenCV's own log lines do not precede ours


@pytest.mark.parametrize("name, extra", [("im0.png", []), ("mask0nocc.png", ["--nonoccluded"])])
def test_a_corrupt_png_gives_our_one_line_and_none_of_opencvs(name, extra, tmp_path, capfd):
    pair = make_pair(tmp_path / "pair")
    cv2.imwrite(str(pair / "mask0nocc.png"), _mask())
    (pair / name).write_bytes(b"\x89PNG\r\n\x1a\nxx")
    before = cv2.utils.logging.getLogLevel()
    rc, _, err = run_tool("ucs-stereo", [pair, "--out", tmp_path / "scan", *extra], capfd)
    lines = err.strip().splitlines()
    assert rc == 2 and len(lines) == 1 and name in lines[0] and "[ WARN" not in err and "[ERROR" not in err, err
    assert cv2.utils.logging.getLogLevel() == before  # OpenCV's logging is left as it was


# --------------------------------------------------------------------------------------------
# 7: one of vmin/vmax


def test_a_lone_vmax_is_used_with_vmin_from_the_ground_truth(tmp_path, capsys):
    pair = make_pair(tmp_path / "pair", calib_extra="vmax=20\n")
    summary, _, _ = _converted(capsys, pair, tmp_path / "scan")
    lo, hi = summary["disparity_bounds"]
    assert hi == 20 and DISP - SPREAD <= lo < DISP - 0.9 * SPREAD  # the ground truth's smallest, a tail cut
    assert "vmax" in summary["disparity_bounds_from"] and "calib.txt:8" in summary["disparity_bounds_from"]
    assert "states no vmin/vmax" not in summary["disparity_bounds_from"]


def test_a_lone_vmin_without_ground_truth_says_what_is_missing(tmp_path, capsys):
    pair = make_pair(tmp_path / "pair", gt=False, calib_extra="vmin=2\n")
    refused(capsys, tmp_path, pair, expect=["calib.txt:8", "vmin=2", "vmax", "--disparity-range"],
             absent=["states no vmin/vmax"])


# --------------------------------------------------------------------------------------------
# 8, 9: the ground-truth file


def test_a_ground_truth_name_that_is_a_folder_isrefused(tmp_path, capsys):
    pair = make_pair(tmp_path / "pair", gt=False, calib_extra="vmin=2\nvmax=20\n")
    (pair / "disp0.pfm").mkdir()
    refused(capsys, tmp_path, pair, expect=["disp0.pfm", "folder"])


def test_no_ground_truth_written_is_recorded_as_none_with_the_true_reason(tmp_path, capsys):
    pair = make_pair(tmp_path / "pair", calib_extra="vmin=2\nvmax=20\n")
    write_pfm(pair / "disp0.pfm", np.full((64, 128), np.inf, np.float32))
    summary, out, err = _converted(capsys, pair, tmp_path / "scan")
    assert summary["ground_truth"] is None and "disp0.pfm" in summary["ground_truth_not_written"]
    assert "no pixel has a known disparity" in err and not (tmp_path / "scan" / "depth_gt").exists()


def test_ground_truth_lost_to_the_crop_is_said_as_such(tmp_path, capsys):
    # 140 pixels wide: the centred crop to 128 drops 6 columns on each side, where alone the
    # ground truth is known.
    pair = make_pair(tmp_path / "pair", w=140, calib_extra="vmin=2\nvmax=20\n")
    disp = np.full((64, 140), np.inf, np.float32)
    disp[:, :4] = DISP
    write_pfm(pair / "disp0.pfm", disp)
    summary, _, err = _converted(capsys, pair, tmp_path / "scan")
    assert summary["ground_truth"] is None and summary["size"] == [128, 64]
    assert "crop" in err and "no pixel has a known disparity" not in err, err


# --------------------------------------------------------------------------------------------
# 10: a PFM header with Windows line ends


def test_a_pfm_header_with_crlf_line_ends_is_named_as_such(tmp_path, capsys):
    from ucsnet_deploy.common.errors import ScanError

    pair = make_pair(tmp_path / "pair")
    data = np.full((64, 128), DISP, "<f4").tobytes()
    (pair / "disp0.pfm").write_bytes(b"Pf\r\n128 64\r\n-1\r\n" + data)
    with pytest.raises(ScanError, match="CR LF"):
        read_pfm(pair / "disp0.pfm")
    refused(capsys, tmp_path, pair, expect=["disp0.pfm", "CR LF"], absent=["trailing data"])
    # A payload that happens to start with the byte 0x0A after a plain LF header is still data.
    odd = np.frombuffer(b"\n\x00\x00\x00" + data[4:], "<f4")
    (pair / "disp0.pfm").write_bytes(b"Pf\n128 64\n-1\n" + odd.tobytes())
    assert read_pfm(pair / "disp0.pfm").shape == (64, 128)


def _negative_disparity_pair(folder, k=6, doffs=40.0, w=256, h=96):
    """A rectified pair whose right view sees every left pixel ``k`` pixels to the right
    (``x_left - x_right = -k``): far points and a large ``doffs`` (``depth = f B / (d + doffs)``)."""
    folder.mkdir(parents=True, exist_ok=True)
    big = _texture(h, w + k)
    cv2.imwrite(str(folder / "im0.png"), big[:, k:k + w])
    cv2.imwrite(str(folder / "im1.png"), big[:, :w])
    cam = lambda cx: f"[{F!r} 0 {cx!r}; 0 {F!r} {CY!r}; 0 0 1]"  # noqa: E731
    (folder / "calib.txt").write_text(f"cam0={cam(CX)}\ncam1={cam(CX + doffs)}\ndoffs={doffs!r}\nbaseline={BASELINE!r}\n"
                                      f"width={w}\nheight={h}\nndisp=64\nvmin={-k - 4}\nvmax={-k + 4}\n")
    write_pfm(folder / "disp0.pfm", np.full((h, w), -float(k), np.float32))
    return folder


def test_sgbm_searches_the_depth_range_s_disparities_negative_ones_included(tmp_path, capsys):
    """SGBM searches what the network searches: from the far end's disparity (here negative) to the
    near end's; a search from 0 would find none of this pair's (all at -6)."""
    summary, _, _ = _converted(capsys, _negative_disparity_pair(tmp_path / "pair"), tmp_path / "scan", "--sgbm")
    lo, hi = summary["sgbm"]["disparities_searched"]
    assert lo <= -6 <= hi, (lo, hi)
    assert summary["sgbm"]["all_gt_pixels"]["within_2pct"] > 0.9, summary["sgbm"]


@pytest.mark.parametrize("lo, hi, width, first", [
    (6.5, 63.8, 736, 6), (-10.0, -2.0, 256, -10), (0.0, 40.0, 736, 0), (float("nan"), 40.0, 736, 0),
    (50.0, 40.0, 736, 0), (-0.5, 15.0, 64, -1), (700.0, 900.0, 736, 700), (800.0, 900.0, 736, 736 - 1 - 32),
    (-3000.0, 40.0, 200, -(200 - 1 - 32)), (-200.0, 5.0, 160, -(160 - 1 - 32))])
def test_sgbm_search_range_starts_at_the_far_end_and_covers_the_near_end_where_the_width_allows(lo, hi, width, first):
    from ucsnet_deploy.stereo.sgbm import STEP, search_range

    got, num, clamped = search_range(lo, hi, width)
    assert got == first and num % STEP == 0 and num >= STEP
    assert got + num - 1 >= hi or clamped, (got, num, clamped)
    assert num <= width - max(got, 0) - 1, (got, num)  # columns are left to score


@pytest.mark.parametrize("width", [17, 32, 160, 256])
@pytest.mark.parametrize("lo", [-1e9, -3000.0, -300.0, -160.0, -10.0, 0.0, 1e9])
def test_sgbm_depth_runs_for_any_far_end_however_far_outside_the_image(width, lo):
    """A far end's disparity beyond the image's width either way (a large doffs) is clamped to a
    search OpenCV can run, not handed to it (it failed to allocate 1.8e19 bytes)."""
    from ucsnet_deploy.stereo.sgbm import search_range, sgbm_depth

    img = _texture(48, width)[:, :width]
    depth = sgbm_depth(img, img, F, BASELINE, 400.0, 5.0, lo)
    assert depth.shape == (48, width) and np.isfinite(depth).all()
    first, num, clamped = search_range(lo, 5.0, width)
    assert clamped or first == int(np.floor(lo)) or lo >= 5.0


# --------------------------------------------------------------------------------------------
# A pair file that is a link into --out: refused before anything is written

#: Each input ucs-stereo reads, and the file of a previous scan its link points to.
LINKED = {"im0.png": "images/00000000.png", "im1.png": "images/00000001.png", "disp0.pfm": "depth_gt/00000000.pfm",
          "calib.txt": "stereo.json", "mask0nocc.png": "images/00000000.png"}


def _tree_state(folder):
    """Every file under ``folder`` with its inode and bytes: what a replacement would change."""
    import os

    return {p.relative_to(folder).as_posix(): (os.stat(p).st_ino, p.read_bytes())
            for p in sorted(folder.rglob("*")) if p.is_file()}


@pytest.mark.parametrize("name", list(LINKED))
def test_a_pair_file_linked_into_out_is_refused_naming_the_link_its_target_and_out(name, tmp_path, capsys):
    """Replacing --out as a whole would write over (delete) the file the link points to, an input:
    refused in one line naming the link, where it resolves and --out, before anything is written
    (the mask is checked without --nonoccluded too: it is the pair's file all the same)."""
    pair = make_pair(tmp_path / "pair")
    out = tmp_path / "S"
    _converted(capsys, pair, out)
    linked = tmp_path / "lk"
    linked.mkdir()
    for other in ("im0.png", "im1.png", "calib.txt", "disp0.pfm"):
        if other != name:
            (linked / other).write_bytes((pair / other).read_bytes())
    target = out / LINKED[name]
    (linked / name).symlink_to(target)
    before = _tree_state(out)
    rc, _, err = run_tool("ucs-stereo", [linked, "--out", out, "--downscale", "2"], capsys)
    lines = err.strip().splitlines()
    assert rc == 2 and len(lines) == 1 and "Traceback" not in err, err
    for piece in (str(linked / name), str(target.resolve()), f"--out {out}"):
        assert piece in lines[0], lines[0]
    assert _tree_state(out) == before  # the link's target, and all of --out, untouched
    assert sorted(p.name for p in tmp_path.iterdir()) == ["S", "lk", "pair"]  # nothing half-written
    # A link that resolves apart from --out is read as before (the mask's: into S, apart from S2).
    (linked / name).unlink()
    (linked / name).symlink_to((pair / name) if name != "mask0nocc.png" else (out / LINKED[name]))
    assert run_tool("ucs-stereo", [linked, "--out", tmp_path / "S2", "--downscale", "2"], capsys)[0] == 0


# --------------------------------------------------------------------------------------------
# SGBM on a view narrower than its scene's disparities: what it outputs is what it says


def _narrow_pair(folder, calib_extra, w=32, h=32, disp=40):
    """A pair whose every pixel's disparity (``disp``) is beyond what a ``w``-pixel-wide view lets
    SGBM search (nor has its match inside the right image)."""
    make_pair(folder, w=w, h=h, disp=disp, gt=False, calib_extra=calib_extra)
    write_pfm(folder / "disp0.pfm", np.full((h, w), float(disp), np.float32))
    return folder


def test_sgbm_clamped_below_a_narrow_scenes_disparities_gives_no_depth_beyond_its_far_end(tmp_path, capsys):
    """The scene's far end is at disparity ~7, its points at 40, but a 32-pixel-wide view lets SGBM
    search only 0-15: what it finds below the far end (depths the scene does not have) is
    dropped, and the warning says what SGBM gives the points beyond its search (a wrong depth or a
    hole, not 'holes') and how many ground-truth pixels that is (here all)."""
    summary, stdout, err = _converted(capsys, _narrow_pair(tmp_path / "pair", "vmin=8\nvmax=64\n"), tmp_path / "scan",
                                      "--sgbm")
    record = summary["sgbm"]
    least = F * BASELINE / summary["depth_bounds"][1] - DOFFS  # the range's far end, as a disparity
    assert record["disparities_searched"][0] < np.floor(least) <= record["disparities_searched"][1], record
    sgbm = read_pfm(tmp_path / "scan" / "sgbm" / "00000000.pfm")
    found = F * BASELINE / sgbm[sgbm > 0].astype(np.float64) - DOFFS
    assert (found >= np.floor(least) - 1e-3).all(), np.unique(np.round(found))
    # Not vacuous: the same search, its output kept from its own start (a far end at 0), does find
    # disparities below the scene's far end, which the filter drops.
    from ucsnet_deploy.stereo.sgbm import sgbm_depth

    left, right = (cv2.cvtColor(cv2.imread(str(tmp_path / "pair" / n)), cv2.COLOR_BGR2RGB) for n in ("im0.png", "im1.png"))
    raw = sgbm_depth(left, right, F, BASELINE, DOFFS, F * BASELINE / summary["depth_bounds"][0] - DOFFS, 0.0)
    raw_found = F * BASELINE / raw[raw > 0].astype(np.float64) - DOFFS
    assert raw_found.size and (raw_found < np.floor(least) - 1e-3).any(), np.unique(np.round(raw_found))
    assert record["ground_truth_outside_kept"] == 1.0
    assert "100.0% of the ground-truth pixels have disparities outside" in err, err
    assert "cannot be matched" in err and "a wrong, farther depth" in err and "nearer points are holes" not in err, err
    assert f"SGBM fills {record['filled']:.1%}" in stdout


def test_sgbm_whose_whole_search_lies_below_the_far_end_leaves_holes_and_says_so(tmp_path, capsys):
    """Disparities 30-50 on a 32-pixel-wide view: the search (0-15) lies wholly below the scene's
    far end, so SGBM's output is all holes, as the warning says (it had filled part of the view
    with depths beyond the far end)."""
    summary, stdout, err = _converted(capsys, _narrow_pair(tmp_path / "pair", "vmin=30\nvmax=50\n"), tmp_path / "scan",
                                      "--sgbm")
    assert summary["sgbm"]["filled"] == 0.0
    assert not read_pfm(tmp_path / "scan" / "sgbm" / "00000000.pfm").any()
    assert "the whole view is holes" in err and "SGBM fills 0.0% of view 0" in stdout, err
    assert "it fills none of them" in stdout, stdout
