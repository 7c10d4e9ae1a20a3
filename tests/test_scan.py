"""Reading scans in the published layout: every user error names its file (and line)."""

from __future__ import annotations

import re

import cv2
import numpy as np
import pytest

from ucsnet_deploy.common.errors import ScanError
from ucsnet_deploy.formats import find_scans, open_scan, select_sources
from ucsnet_deploy.common.config import UCSNetConfig
from ucsnet_deploy.formats.base import Camera
from ucsnet_deploy.formats.images import load_image, network_size, resize_for_network
from ucsnet_deploy.formats.mvsnet import find_image, read_cam, read_pair, write_cam
from ucsnet_deploy.formats.pfm import read_pfm, write_pfm

CAM_LINES = [
    "extrinsic",
    "0.970263 0.00747983 0.241939 -191.02",
    "-0.0147429 0.999493 0.0282234 3.28832",
    "-0.241605 -0.030951 0.969881 22.5401",
    "0.0 0.0 0.0 1.0",
    "",
    "intrinsic",
    "2892.33 0 823.204",
    "0 2883.18 619.072",
    "0 0 1",
    "",
    "425 2.5",
]


def write_lines(path, lines):
    path.write_text("\n".join(lines) + "\n")
    return path


def cam_with(tmp_path, line0: int, text: str | None):
    """A cam file with 0-based line ``line0`` replaced (``None``: the file ends before it)."""
    lines = list(CAM_LINES)
    if text is None:
        lines = lines[:line0]
    else:
        lines[line0] = text
    return write_lines(tmp_path / "00000000_cam.txt", lines)


def assert_names(exc_info, path, line=None):
    msg = str(exc_info.value)
    expected = f"{path}:{line}" if line is not None else str(path)
    assert expected in msg, msg
    if line is not None:  # and not some other line of the same file
        assert re.search(re.escape(str(path)) + r":(\d+)", msg).group(1) == str(line), msg


# --------------------------------------------------------------------------------------------
# pair.txt

PAIR_LINES = ["2", "0", "2 1 310.5 2 120.25", "1", "1 0 300.0"]


def test_read_pair_returns_ids_and_scores_in_file_order(tmp_path):
    p = write_lines(tmp_path / "pair.txt", PAIR_LINES)
    assert read_pair(p) == [(0, [(1, 310.5), (2, 120.25)]), (1, [(0, 300.0)])]


def test_read_pair_truncated_file_names_file_and_line(tmp_path):
    p = write_lines(tmp_path / "pair.txt", ["3"] + PAIR_LINES[1:])
    with pytest.raises(ScanError, match="truncated") as e:
        read_pair(p)
    assert_names(e, p, 5)


def test_read_pair_count_smaller_than_entries_names_the_extra_line(tmp_path):
    p = write_lines(tmp_path / "pair.txt", ["1"] + PAIR_LINES[1:])
    with pytest.raises(ScanError, match="announces 1 reference") as e:
        read_pair(p)
    assert_names(e, p, 4)


@pytest.mark.parametrize("line0, text, what", [
    (1, "0.5", "integer"),
    (2, "2 x 310.5 2 120.25", "integer"),
    (2, "3 1 310.5 2 120.25", "announces 3 source views"),
    (2, "2 1 310.5 2", "announces 2 source views"),
    (2, "2 1 abc 2 120.25", "number"),
    (0, "two", "integer"),
])
def test_read_pair_bad_entry_names_file_line_and_expectation(tmp_path, line0, text, what):
    lines = list(PAIR_LINES)
    lines[line0] = text
    p = write_lines(tmp_path / "pair.txt", lines)
    with pytest.raises(ScanError, match=what) as e:
        read_pair(p)
    assert_names(e, p, line0 + 1)


def test_select_sources_takes_the_first_n_minus_one_or_all_available():
    entry = (7, [(3, 9.0), (1, 8.0), (4, 7.0), (9, 6.0), (2, 5.0)])
    assert select_sources(entry, 5) == (7, [3, 1, 4, 9])
    assert select_sources((7, [(3, 9.0), (1, 8.0)]), 5) == (7, [3, 1])


# --------------------------------------------------------------------------------------------
# Cameras


def test_read_cam_parses_matrices_and_two_value_depth_line(tmp_path):
    cam = read_cam(write_lines(tmp_path / "c.txt", CAM_LINES))
    assert cam.extrinsic.shape == (4, 4) and cam.extrinsic.dtype == np.float64
    assert cam.extrinsic[0, 3] == -191.02 and cam.intrinsic[1, 2] == 619.072
    assert (cam.depth_min, cam.depth_interval, cam.depth_num, cam.depth_max) == (425.0, 2.5, None, None)
    assert UCSNetConfig().depth_range(cam) == pytest.approx((425, 425 + 1.06 * 191.5 * 2.5))


def test_read_cam_parses_four_value_depth_line(tmp_path):
    cam = read_cam(cam_with(tmp_path, 11, "0.5 0.005 256 2.25"))
    assert (cam.depth_min, cam.depth_interval, cam.depth_num, cam.depth_max) == (0.5, 0.005, 256, 2.25)


@pytest.mark.parametrize("line0, text, what", [
    (0, "extrinsics", "expected 'extrinsic'"),
    (2, "-0.0147429 0.999493 0.0282234", "expected 4 numbers"),
    (8, "0 2883.18 abc", "expected a number"),
    (8, "0 2_883.18 619.072", "expected a number"),  # Python's float() reads 2_883.18; C's strtod does not
    (11, "4_25 2.5", "expected a number"),
    (11, "425 2.5 1_92", "DEPTH_NUM: expected a number"),
    (1, "nan 0.00747983 0.241939 -191.02", "finite"),
    (3, "-0.241605 -0.030951 inf 22.5401", "finite"),
    (4, "0 0 1 1", "not rigid"),
    (6, "", "expected 'intrinsic'"),
    (11, "0 2.5", "DEPTH_MIN must be > 0"),
    (11, "-425 2.5", "DEPTH_MIN must be > 0"),
    (11, "425 0", "DEPTH_INTERVAL must be > 0"),
    (11, "425 2.5 192 400", "DEPTH_MAX"),
    (11, "425", "DEPTH_INTERVAL"),
    (11, "425 2.5 192.5", "DEPTH_NUM"),
])
def test_read_cam_bad_value_names_file_line_and_expectation(tmp_path, line0, text, what):
    p = cam_with(tmp_path, line0, text)
    with pytest.raises(ScanError, match=re.escape(what)) as e:
        read_cam(p)
    assert_names(e, p, line0 + 1)


@pytest.mark.parametrize("keep", [3, 9, 11])
def test_read_cam_missing_line_names_the_first_missing_line(tmp_path, keep):
    p = cam_with(tmp_path, keep, None)
    with pytest.raises(ScanError, match="missing") as e:
        read_cam(p)
    assert_names(e, p, keep + 1)


def test_read_cam_singular_extrinsic_is_an_error(tmp_path):
    lines = list(CAM_LINES)
    lines[1:4] = ["1 0 0 5", "2 0 0 6", "0 0 1 7"]  # rows 1 and 2 parallel
    p = write_lines(tmp_path / "c.txt", lines)
    with pytest.raises(ScanError, match="singular") as e:
        read_cam(p)
    assert_names(e, p, 2)


@pytest.mark.parametrize("depth_num, depth_max", [(None, None), (192, 933.125)])
def test_write_cam_then_read_cam_gives_the_camera_back_exactly(tmp_path, depth_num, depth_max):
    rng = np.random.default_rng(1)
    q, _ = np.linalg.qr(rng.standard_normal((3, 3)))
    E = np.eye(4)
    E[:3, :3], E[:3, 3] = q, rng.standard_normal(3) * 123.456789
    K = np.array([[2892.3301234567, 0, 823.2041], [0, 2883.1799, 619.0718273], [0, 0, 1]])
    cam = Camera(E, K, 425.123456789012, 2.5000000001, depth_num, depth_max)
    p = tmp_path / "cams" / "00000003_cam.txt"
    write_cam(p, cam)
    back = read_cam(p)
    assert back == cam
    assert np.array_equal(back.extrinsic, E)
    assert [q.name for q in p.parent.iterdir()] == [p.name]  # atomic: no temporary left


def test_published_depth_max_is_the_published_formula():
    assert UCSNetConfig().depth_max(425.0, 2.5) == pytest.approx(425.0 + 1.06 * 191.5 * 2.5)


# --------------------------------------------------------------------------------------------
# PFM


def test_pfm_round_trip_single_and_three_channels(tmp_path):
    rng = np.random.default_rng(0)
    for shape in [(5, 7), (4, 6, 3)]:
        a = rng.standard_normal(shape).astype(np.float32)
        write_pfm(tmp_path / "x.pfm", a)
        back = read_pfm(tmp_path / "x.pfm")
        assert back.dtype == np.float32 and back.shape == shape
        assert np.array_equal(back, a)


def test_write_pfm_stores_rows_bottom_to_top_little_endian(tmp_path):
    a = np.zeros((3, 4), np.float32)
    a[0] = [1.5, 2.5, 3.5, 4.5]  # the top row differs from the others
    write_pfm(tmp_path / "d.pfm", a)
    data = (tmp_path / "d.pfm").read_bytes()
    header = b"Pf\n4 3\n-1\n"
    assert data.startswith(header)
    assert len(data) == len(header) + 3 * 4 * 4
    assert data[-16:] == np.array([1.5, 2.5, 3.5, 4.5], "<f4").tobytes()
    assert data[len(header):len(header) + 16] == bytes(16)


def test_read_pfm_reads_big_endian_positive_scale(tmp_path):
    a = np.arange(6, dtype=np.float32).reshape(2, 3)
    (tmp_path / "b.pfm").write_bytes(b"Pf\n3 2\n1.0\n" + np.flipud(a).astype(">f4").tobytes())
    assert np.array_equal(read_pfm(tmp_path / "b.pfm"), a)


@pytest.mark.parametrize("data, what", [
    (b"P6\n3 2\n-1\n" + bytes(24), "bad PFM header"),
    (b"Pf\n3 x\n-1\n" + bytes(24), "bad PFM header"),
    (b"Pf\n3 2\n0\n" + bytes(24), "non-zero scale"),
    (b"Pf\n3 2\n-1\n" + bytes(20), "truncated"),
    (b"PF\n3 2\n-1\n" + bytes(24), "truncated"),
])
def test_read_pfm_bad_file_names_file_and_problem(tmp_path, data, what):
    p = tmp_path / "bad.pfm"
    p.write_bytes(data)
    with pytest.raises(ScanError, match=what) as e:
        read_pfm(p)
    assert_names(e, p)


# --------------------------------------------------------------------------------------------
# Images


def test_load_image_is_rgb_float32_divided_by_255(tmp_path):
    bgr = np.zeros((4, 5, 3), np.uint8)
    bgr[..., 2] = 255  # red, as cv2 stores it
    bgr[0, 0] = (51, 102, 153)
    cv2.imwrite(str(tmp_path / "a.png"), bgr)
    img = load_image(tmp_path / "a.png")
    assert img.dtype == np.float32 and img.shape == (4, 5, 3)
    assert np.array_equal(img[1, 1], np.float32([1, 0, 0]))
    assert np.allclose(img[0, 0], np.float32([153, 102, 51]) / 255)


def test_load_image_corrupt_file_names_the_file(tmp_path):
    p = tmp_path / "00000000.jpg"
    p.write_bytes(b"\xff\xd8\xff\xe0 not really a jpeg")
    with pytest.raises(ScanError, match="not a readable image") as e:
        load_image(p)
    assert_names(e, p)


def test_find_image_prefers_jpg_then_png_else_names_the_missing_file(tmp_path):
    (tmp_path / "images").mkdir()
    (tmp_path / "images" / "00000004.png").write_bytes(b"x")
    assert find_image(tmp_path, 4).name == "00000004.png"
    (tmp_path / "images" / "00000004.jpg").write_bytes(b"x")
    assert find_image(tmp_path, 4).name == "00000004.jpg"
    with pytest.raises(ScanError, match="no such file") as e:
        find_image(tmp_path, 5)
    assert_names(e, tmp_path / "images" / "00000005.jpg")


# --------------------------------------------------------------------------------------------
# Resizing


def test_network_size_of_an_image_taller_than_the_maximum():
    # 1600x1200 into 1600x1184: scale = 1184/1200; width 1600 * 1184/1200 = 1578.67 -> 49 * 32
    assert network_size(1600, 1200, 1600, 1184, 32) == (1568, 1184)


def test_network_size_falls_back_to_the_width_scale_when_still_too_wide():
    # 2000x1000 into 1600x1200: 1200/1000 leaves it 2400 wide, so 1600/2000 = 0.8 -> 1600x800
    assert network_size(2000, 1000, 1600, 1200, 32) == (1600, 800)


def test_network_size_of_images_within_bounds_only_floors():
    assert network_size(1600, 1200, 1600, 1200, 32) == (1600, 1184)  # DTU as published
    assert network_size(1920, 1080, 1920, 1080, 32) == (1920, 1056)  # Tanks and Temples
    assert network_size(650, 490, 1600, 1200, 32) == (640, 480)


def test_network_size_too_small_is_a_scan_error():
    with pytest.raises(ScanError, match="too small for the network after resizing"):
        network_size(40, 31, 1600, 1200, 32)


def test_resize_for_network_resizes_rather_than_crops_and_scales_intrinsics():
    h, w = 490, 650
    ramp = np.broadcast_to((np.arange(w, dtype=np.float32) / (w - 1))[None, :, None], (h, w, 3))
    K = np.array([[700.0, 0, 324.5], [0, 710.0, 244.5], [0, 0, 1]])
    img, K2 = resize_for_network(np.ascontiguousarray(ramp), K, 1600, 1200, 32)
    assert img.shape == (480, 640, 3) and img.dtype == np.float32
    assert img[0, -1, 0] > 0.995  # a crop would end at 639/649 = 0.985
    X = np.array([31.0, -17.0, 500.0])
    u, v, z = K @ X
    u2, v2, z2 = K2 @ X
    assert u2 / z2 == pytest.approx(u / z * 640 / 650)
    assert v2 / z2 == pytest.approx(v / z * 480 / 490)
    assert np.array_equal(K, [[700.0, 0, 324.5], [0, 710.0, 244.5], [0, 0, 1]])  # input untouched


# --------------------------------------------------------------------------------------------
# Scan directories


def make_scan(root, ids=(0, 1, 2), pair_lines=None):
    (root / "images").mkdir(parents=True)
    (root / "cams").mkdir()
    for i in ids:
        cv2.imwrite(str(root / "images" / f"{i:08d}.png"), np.full((8, 8, 3), 40 * i, np.uint8))
        write_lines(root / "cams" / f"{i:08d}_cam.txt", CAM_LINES)
    if pair_lines is None:
        pair_lines = [str(len(ids))]
        for i in ids:
            others = [j for j in ids if j != i]
            pair_lines += [str(i), " ".join([str(len(others))] + [f"{j} {10.0 - j}" for j in others])]
    write_lines(root / "pair.txt", pair_lines)
    return root


def test_open_scan_reads_pairs_views_cameras_and_images(tmp_path):
    scan = open_scan(make_scan(tmp_path / "scan1"))
    assert scan.name == "scan1"
    assert scan.view_ids == [0, 1, 2]
    assert scan.pairs[0] == (0, [(1, 9.0), (2, 8.0)])
    assert scan.camera(2).depth_min == 425.0
    assert scan.image_path(1) == tmp_path / "scan1" / "images" / "00000001.png"


def test_open_scan_names_a_missing_image_and_the_pair_line_naming_it(tmp_path):
    root = make_scan(tmp_path / "s", pair_lines=["2", "0", "2 1 5.0 7 3.0", "1", "1 0 5.0"])
    with pytest.raises(ScanError) as e:
        open_scan(root)
    msg = str(e.value)
    assert "images/00000007.jpg" in msg and "no such file" in msg
    assert f"{root / 'pair.txt'}:3" in msg


def test_open_scan_names_a_missing_cam_file_and_the_pair_line_naming_it(tmp_path):
    root = make_scan(tmp_path / "s")
    (root / "cams" / "00000002_cam.txt").unlink()
    with pytest.raises(ScanError) as e:
        open_scan(root)
    msg = str(e.value)
    assert str(root / "cams" / "00000002_cam.txt") in msg
    assert f"{root / 'pair.txt'}:3" in msg  # first named as a source of view 0


def test_find_scans_one_scan_or_a_root_of_scans_sorted_by_name(tmp_path):
    make_scan(tmp_path / "root" / "scan_b")
    make_scan(tmp_path / "root" / "scan_a")
    (tmp_path / "root" / "notes").mkdir()
    assert [s.name for s in find_scans(tmp_path / "root")] == ["scan_a", "scan_b"]
    assert [s.name for s in find_scans(tmp_path / "root" / "scan_b")] == ["scan_b"]
    with pytest.raises(ScanError, match="neither a scan") as e:
        find_scans(tmp_path / "root" / "notes")
    assert_names(e, tmp_path / "root" / "notes")


@pytest.mark.parametrize("ratio", [3.0, 150.0, 600.0])
def test_a_converters_camera_reads_back_as_the_range_it_was_written_for_however_wide(tmp_path, ratio):
    """Converters (ucs-colmap, ucs-stereo) write the published rule's range; one over about 200x
    wide needs the four-value line, which ucs-run's ambiguity check takes."""
    from ucsnet_deploy.common.config import UCSNetConfig
    from ucsnet_deploy.formats.base import check_depth_range
    from ucsnet_deploy.formats.mvsnet import published_camera, read_cam, write_cam

    cfg = UCSNetConfig()
    d_min, d_max = 100.0, 100.0 * ratio
    interval = cfg.depth_interval(d_min, d_max)
    write_cam(tmp_path / "c.txt", published_camera(np.eye(4), np.diag([500.0, 500.0, 1.0]), d_min, interval))
    cam = read_cam(tmp_path / "c.txt")
    rng = cfg.depth_range(cam)
    assert rng == pytest.approx((d_min, d_max))
    check_depth_range(cam, rng, "the published rule")  # not refused as ambiguous
    assert cam.depth_values == (2 if interval < d_min else 4)
