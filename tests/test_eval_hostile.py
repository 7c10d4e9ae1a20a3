"""ucs-eval on hostile inputs: empty or non-finite fused clouds, devices and FIFOs in place of
files, endless PLY headers, maps of the wrong size or channel count, a --json that is a folder,
and a run's own maps given as ground truth. Each ends in one line naming the file or flag and
what was expected, exit 2, nothing written, and eval.json, where written, is strict JSON.

Runs are made by hand (160x128 at stage 3, as ucs-run writes them at that size), so that every
case is exact and the module needs no model."""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import numpy as np
import pytest

from ucsnet_deploy.formats.pfm import write_pfm
from ucsnet_deploy.formats.ply import write_ply
from ucsnet_deploy.formats.ply_reader import read_ply_points

from hostile_support import Untouched, assert_one_line_error, run_child, run_tool

W, H = 160, 128
GT_DEPTH = 100.0
STAGES = (("_stage1", 4), ("_stage2", 2), ("", 1))


def _strict_json(path: Path):
    """``path`` parsed as strict JSON: NaN, Infinity and -Infinity are refused."""
    def refuse(name):
        raise AssertionError(f"{path}: holds {name}, which is not JSON")
    return json.loads(path.read_text(), parse_constant=refuse)


def _cloud(n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.uniform(-1, 1, (n, 3)).astype(np.float32) + np.float32(GT_DEPTH)


def make_run(root: Path, ids=(0,)) -> tuple[Path, Path, Path]:
    """``(RUN, GT scan, GT.ply)``: a run folder as ucs-run --fuse writes it (depth, confidence and
    interval per stage, fused.ply), a scan holding depth_gt/ and a ground-truth cloud."""
    run, scan = root / "out" / "scan", root / "gtscan"
    for vid in ids:
        name = f"{vid:08d}"
        write_pfm(scan / "depth_gt" / f"{name}.pfm", np.full((H, W), GT_DEPTH, np.float32))
        for suffix, s in STAGES:
            shape = (H // s, W // s)
            write_pfm(run / "depth" / f"{name}{suffix}.pfm", np.full(shape, GT_DEPTH * 1.01, np.float32))
            write_pfm(run / "confidence" / f"{name}{suffix}.pfm", np.full(shape, 0.9, np.float32))
            write_pfm(run / "interval" / f"{name}{suffix}.pfm", np.full(shape, 2.0, np.float32))
    write_ply(run / "fused.ply", _cloud(200, 1), np.zeros((200, 3), np.uint8))
    gt_ply = root / "gt_points.ply"
    write_ply(gt_ply, _cloud(300, 2), np.zeros((300, 3), np.uint8))
    return run, scan, gt_ply


@pytest.fixture
def made(tmp_path):
    return make_run(tmp_path)


def _eval(capsys, *argv):
    return run_tool("ucs-eval", [str(a) for a in argv], capsys)


# --------------------------------------------------------------------------------------------
# 1. empty and non-finite fused clouds; eval.json is strict JSON


@pytest.mark.parametrize("kind", ["empty", "nan", "inf"])
def test_a_fused_cloud_without_finite_points_is_refused(made, tmp_path, capsys, kind):
    pytest.importorskip("scipy.spatial")
    run, _, gt_ply = made
    if kind == "empty":
        pts = np.zeros((0, 3), np.float32)
    else:
        pts = _cloud(50, 3)
        pts[:, 1] = np.nan if kind == "nan" else np.inf
    write_ply(run / "fused.ply", pts, np.zeros((len(pts), 3), np.uint8))
    before = Untouched(tmp_path)
    rc, out, err = _eval(capsys, run, "--points", gt_ply)
    assert_one_line_error(rc, err, run / "fused.ply", "no finite points")
    assert "inf" not in out and "100" not in out
    before.check("ucs-eval")


def test_eval_json_is_strict_json_for_extreme_depths(made, capsys):
    # Depths near float32's largest value: means taken in float32 overflow to inf.
    run, scan, _ = made
    write_pfm(run / "depth" / "00000000.pfm", np.full((H, W), 3e38, np.float32))
    rc, _, err = _eval(capsys, run, "--gt", scan)
    assert rc == 0, err
    stage3 = _strict_json(run / "eval.json")["stages"]["stage3"]
    assert stage3["mean_abs"] == pytest.approx(3e38, rel=1e-6)
    assert stage3["median_abs"] == pytest.approx(3e38, rel=1e-6)


@pytest.mark.parametrize("bad", [np.inf, np.nan, -1.0])
def test_an_interval_map_with_non_finite_or_negative_half_widths_is_refused(made, tmp_path, capsys, bad):
    run, scan, _ = made
    iv = np.full((H, W), 2.0, np.float32)
    iv[:4] = bad
    path = run / "interval" / "00000000.pfm"
    write_pfm(path, iv)
    before = Untouched(tmp_path)
    rc, _, err = _eval(capsys, run, "--gt", scan)
    assert_one_line_error(rc, err, path, "expected")
    before.check("ucs-eval")


def test_undefined_cloud_metrics_are_null_not_nan(tmp_path):
    pytest.importorskip("scipy.spatial")
    from ucsnet_deploy.runtime.evaluate import write_json
    from ucsnet_deploy.runtime.points_eval import compare_clouds

    r = compare_clouds(np.zeros((0, 3)), _cloud(20, 4), max_dist=None)
    assert r["completeness"]["mean"] is None and r["overall"] is None
    write_json(tmp_path / "e.json", {"points": r})
    _strict_json(tmp_path / "e.json")


# --------------------------------------------------------------------------------------------
# 2. devices, FIFOs, endless headers, out of memory


def _child_eval(tmp_path, *argv):
    # A child with a time and memory cap: a reader that never stops must not take the machine.
    return run_child("ucs-eval", [str(a) for a in argv], tmp_path / "logs", timeout=60, rss_cap_mb=1500)


def _fifo(path: Path) -> Path:
    os.mkfifo(path)
    return path


@pytest.mark.parametrize("where", ["points-device", "points-fifo", "fused-device-link", "fused-fifo-link"])
def test_a_cloud_that_is_not_a_regular_file_is_refused(made, tmp_path, where):
    pytest.importorskip("scipy.spatial")
    run, _, gt_ply = made
    points, named = gt_ply, None
    if where == "points-device":
        points = named = Path("/dev/zero")
    elif where == "points-fifo":
        points = named = _fifo(tmp_path / "gt.fifo")
    else:
        target = Path("/dev/zero") if where == "fused-device-link" else _fifo(tmp_path / "fused.fifo")
        (run / "fused.ply").unlink()
        (run / "fused.ply").symlink_to(target)
        named = run / "fused.ply"
    r = _child_eval(tmp_path, run, "--points", points)
    assert r.killed_by_test is None, f"ucs-eval {r.killed_by_test}"
    assert_one_line_error(r.rc, r.stderr, named, "not a regular file")
    assert not (run / "eval.json").exists()


def test_clouds_linked_to_regular_files_are_read(made, tmp_path, capsys):
    pytest.importorskip("scipy.spatial")
    run, _, gt_ply = made
    (tmp_path / "elsewhere.ply").write_bytes((run / "fused.ply").read_bytes())
    (run / "fused.ply").unlink()
    (run / "fused.ply").symlink_to(tmp_path / "elsewhere.ply")
    link = tmp_path / "gt_link.ply"
    link.symlink_to(gt_ply)
    rc, out, err = _eval(capsys, run, "--points", link)
    assert rc == 0, err
    assert _strict_json(run / "eval.json")["points"]["fused_points"] == 200


def test_a_ground_truth_depth_map_that_is_a_fifo_is_refused(made, tmp_path):
    run, scan, _ = made
    gt = scan / "depth_gt" / "00000000.pfm"
    gt.unlink()
    _fifo(gt)
    r = _child_eval(tmp_path, run, "--gt", scan)
    assert r.killed_by_test is None, f"ucs-eval {r.killed_by_test}"
    assert_one_line_error(r.rc, r.stderr, gt, "not a regular file")


LONG_HEADERS = {
    # 5000 comment lines of 250 bytes (1.25 MB: within the header's line limit), then a valid header.
    "longer_than_a_mebibyte": b"ply\nformat ascii 1.0\n" + (b"comment " + b"x" * 241 + b"\n") * 5000
    + b"element vertex 1\nproperty float x\nproperty float y\nproperty float z\nend_header\n100 100 100\n",
    "a_line_without_end": b"ply\n" + b"a" * (8 << 20),
}


@pytest.mark.parametrize("case", LONG_HEADERS)
def test_a_ply_header_that_does_not_end_within_a_mebibyte_is_refused_in_a_short_line(case, made, tmp_path, capsys):
    pytest.importorskip("scipy.spatial")
    run, _, _ = made
    path = tmp_path / f"{case}.ply"
    path.write_bytes(LONG_HEADERS[case])
    rc, _, err = _eval(capsys, run, "--points", path)
    line = assert_one_line_error(rc, err, path, "header")
    assert "MiB" in line and len(line) < 500


def test_an_ascii_ply_announcing_more_vertices_than_its_bytes_is_refused(made, tmp_path, capsys):
    pytest.importorskip("scipy.spatial")
    run, _, _ = made
    path = tmp_path / "bomb.ply"
    path.write_bytes(b"ply\nformat ascii 1.0\nelement vertex 999999999999\nproperty float x\n"
                     b"property float y\nproperty float z\nend_header\n1 2 3\n")
    r = _child_eval(tmp_path, run, "--points", path)
    assert r.killed_by_test is None, f"ucs-eval {r.killed_by_test}"
    assert_one_line_error(r.rc, r.stderr, path, "999999999999")


def test_out_of_memory_advice_names_options_of_ucs_eval(made, capsys, monkeypatch):
    pytest.importorskip("scipy.spatial")
    from ucsnet_deploy.runtime import points_eval

    run, _, gt_ply = made

    def exhausted(*a, **k):
        raise MemoryError

    monkeypatch.setattr(points_eval, "compare_clouds", exhausted)
    rc, _, err = _eval(capsys, run, "--points", gt_ply)
    line = assert_one_line_error(rc, err, "out of memory", "--downsample", code=1)
    assert "--max-size" not in line and "--views" not in line
    assert not (run / "eval.json").exists()


# --------------------------------------------------------------------------------------------
# 3. every map checked for its channel count and its size against what it is compared with


def _three(shape):
    return np.full((*shape, 3), GT_DEPTH, np.float32)


CASES = {
    # name: (file under RUN, what is written, needles beyond the path)
    "interval-stage1-size": ("interval/00000000_stage1.pfm", lambda: np.full((10, 10), 2.0, np.float32),
                             ("10x10", "40x32", "depth/00000000_stage1.pfm")),
    "interval-stage3-size": ("interval/00000000.pfm", lambda: np.full((H // 2, W // 2), 2.0, np.float32),
                             ("80x64", "160x128")),
    "depth-stage2-3ch": ("depth/00000000_stage2.pfm", lambda: _three((H // 2, W // 2)),
                         ("3-channel", "1-channel")),
    "depth-stage3-3ch": ("depth/00000000.pfm", lambda: _three((H, W)), ("3-channel", "1-channel")),
    "interval-stage2-3ch": ("interval/00000000_stage2.pfm", lambda: _three((H // 2, W // 2)),
                            ("3-channel", "1-channel")),
    "depth-stage1-size": ("depth/00000000_stage1.pfm", lambda: np.full((10, 10), GT_DEPTH, np.float32),
                          ("10x10", "40x32", "depth/00000000.pfm")),
    "depth-stage2-size": ("depth/00000000_stage2.pfm", lambda: np.full((H, W), GT_DEPTH, np.float32),
                          ("160x128", "80x64")),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_a_map_of_the_wrong_size_or_channel_count_is_refused_naming_it(made, tmp_path, capsys, case):
    run, scan, _ = made
    rel, make, needles = CASES[case]
    write_pfm(run / rel, make())
    before = Untouched(tmp_path)
    rc, _, err = _eval(capsys, run, "--gt", scan)
    assert_one_line_error(rc, err, run / rel, "expected", *needles)
    before.check("ucs-eval")


def test_a_three_channel_ground_truth_is_refused(made, capsys):
    run, scan, _ = made
    path = scan / "depth_gt" / "00000000.pfm"
    write_pfm(path, _three((H, W)))
    rc, _, err = _eval(capsys, run, "--gt", scan)
    assert_one_line_error(rc, err, path, "3-channel")


# --------------------------------------------------------------------------------------------
# 4. a --json that cannot be written is refused before anything is computed


def test_a_json_that_is_a_directory_is_refused_before_computing(made, tmp_path, capsys):
    run, scan, _ = made
    target = tmp_path / "metrics"
    target.mkdir()
    before = Untouched(tmp_path)
    rc, out, err = _eval(capsys, run, "--gt", scan, "--json", target)
    assert_one_line_error(rc, err, "--json", target, "directory")
    assert out == ""  # no table: nothing was computed
    before.check("ucs-eval")


def test_a_json_under_a_file_is_refused_before_computing(made, tmp_path, capsys):
    run, scan, _ = made
    (tmp_path / "plain").write_text("x")
    rc, out, err = _eval(capsys, run, "--gt", scan, "--json", tmp_path / "plain" / "eval.json")
    assert_one_line_error(rc, err, "--json", tmp_path / "plain")
    assert out == ""


def test_a_runs_eval_json_that_is_a_directory_is_refused_before_computing(made, capsys):
    run, scan, _ = made
    (run / "eval.json").mkdir()
    rc, out, err = _eval(capsys, run, "--gt", scan)
    assert_one_line_error(rc, err, run / "eval.json", "directory")
    assert out == ""


def test_a_json_elsewhere_is_written(made, tmp_path, capsys):
    run, scan, _ = made
    rc, _, err = _eval(capsys, run, "--gt", scan, "--json", tmp_path / "new" / "m.json")
    assert rc == 0, err
    assert set(_strict_json(tmp_path / "new" / "m.json")["stages"]) == {"stage1", "stage2", "stage3"}


@pytest.mark.parametrize("content", [b'{"format": "ucsnet-deploy/export", "graphs": {}}', b"my notes\n", b"[1, 2]"])
def test_a_json_that_is_someone_elses_file_is_not_replaced(made, tmp_path, capsys, content):
    """An export's manifest.json given as --json by a slip of the hand stays as it was; an
    earlier metrics file there is replaced."""
    run, scan, gt_ply = made
    target = tmp_path / "export" / "manifest.json"
    target.parent.mkdir()
    target.write_bytes(content)
    rc, out, err = _eval(capsys, run, "--gt", scan, "--json", target)
    assert_one_line_error(rc, err, "--json", target, "not a metrics file ucs-eval wrote")
    assert target.read_bytes() == content and out == ""
    mine = tmp_path / "m.json"
    mine.write_bytes(b"")  # an empty file (mktemp's) is taken
    assert _eval(capsys, run, "--gt", scan, "--json", mine)[0] == 0
    first = mine.read_bytes()
    rc, _, err = _eval(capsys, run, "--points", gt_ply, "--json", mine)
    assert rc == 0, err  # its own earlier file: replaced
    assert mine.read_bytes() != first and "points" in _strict_json(mine)


@pytest.mark.parametrize("where_to", ["eval.json", "notes.json", "depth/m.json"])
def test_a_json_inside_another_runs_folder_is_refused(made, tmp_path, capsys, where_to):
    """Another run's page would draw these metrics as the figures of its own maps, and ucs-run,
    rerunning that folder, keeps its eval.json."""
    run, scan, _ = made
    other, _, _ = make_run(tmp_path / "second")
    (other / "records").mkdir()
    before = Untouched(other)
    target = other / where_to
    rc, out, err = _eval(capsys, run, "--gt", scan, "--json", target)
    assert_one_line_error(rc, err, "--json", target, f"inside {other}", "another scan's ucs-run output")
    assert out == "" and not target.exists()
    before.check()
    # A folder of the user's with a 'depth' in it is not taken for a run's.
    mine = tmp_path / "mine"
    (mine / "depth").mkdir(parents=True)
    rc, _, err = _eval(capsys, run, "--gt", scan, "--json", mine / "m.json")
    assert rc == 0, err


# --------------------------------------------------------------------------------------------
# 5. the run's own maps are not ground truth


@pytest.mark.parametrize("gt", ["RUN", "RUN/depth", "RUN/interval", "RUN/confidence", "link-to-RUN/depth"])
def test_a_ground_truth_inside_the_run_is_refused(made, tmp_path, capsys, gt):
    run, _, _ = made
    if gt.startswith("link"):
        path = tmp_path / "gt_link"
        path.symlink_to(run / "depth")
    else:
        path = run / gt[4:] if gt != "RUN" else run
    before = Untouched(tmp_path)
    rc, out, err = _eval(capsys, run, "--gt", path)
    assert_one_line_error(rc, err, "--gt", path)
    assert out == ""
    before.check("ucs-eval")


def test_the_runs_fused_cloud_as_ground_truth_cloud_is_refused(made, capsys):
    pytest.importorskip("scipy.spatial")
    run, _, _ = made
    rc, out, err = _eval(capsys, run, "--points", run / "fused.ply")
    assert_one_line_error(rc, err, "--points", run / "fused.ply")
    assert out == ""


def test_ground_truth_elsewhere_or_beside_the_runs_folders_is_accepted(made, tmp_path, capsys):
    run, scan, _ = made
    rc, _, err = _eval(capsys, run, "--gt", scan)  # a scan holding depth_gt/
    assert rc == 0, err
    rc, _, err = _eval(capsys, run, "--gt", scan / "depth_gt")  # a folder of <id>.pfm
    assert rc == 0, err
    # A folder of the user's own inside the run folder (not one ucs-run writes) is fine too.
    own = run / "my_gt"
    own.mkdir()
    (own / "00000000.pfm").write_bytes((scan / "depth_gt" / "00000000.pfm").read_bytes())
    rc, _, err = _eval(capsys, run, "--gt", own, "--json", tmp_path / "m.json")
    assert rc == 0, err
    stage3 = _strict_json(tmp_path / "m.json")["stages"]["stage3"]
    assert stage3["pixels"] == W * H and math.isclose(stage3["median_rel"], 0.01, rel_tol=1e-5)


# --------------------------------------------------------------------------------------------
# Counts that lie, values their type cannot hold, points dropped, coordinates far from the origin


def _ply_bytes(points: np.ndarray, announced: int | None = None, ascii_rows: list[str] | None = None,
               types: str = "float", extra_element: bytes = b"") -> bytes:
    n = len(points) if ascii_rows is None else len(ascii_rows)
    fmt = "ascii" if ascii_rows is not None else "binary_little_endian"
    head = (f"ply\nformat {fmt} 1.0\nelement vertex {n if announced is None else announced}\n"
            + "".join(f"property {types} {a}\n" for a in "xyz")).encode() + extra_element + b"end_header\n"
    if ascii_rows is not None:
        return head + "".join(r + "\n" for r in ascii_rows).encode()
    return head + np.asarray(points, "<f4").tobytes()


@pytest.mark.parametrize("case", ["binary", "ascii"])
def test_a_ply_announcing_fewer_vertices_than_it_holds_is_refused(made, tmp_path, capsys, case):
    """A header whose vertex count is lower than the data would measure a part of the cloud."""
    pytest.importorskip("scipy.spatial")
    run, _, _ = made
    pts = _cloud(40, 3)
    rows = [" ".join(f"{v:.6f}" for v in p) for p in pts] if case == "ascii" else None
    path = tmp_path / "short.ply"
    path.write_bytes(_ply_bytes(pts, announced=20, ascii_rows=rows))
    rc, _, err = _eval(capsys, run, "--points", path, "--json", tmp_path / "e.json")
    assert_one_line_error(rc, err, path, "20 vertices")
    assert not (tmp_path / "e.json").exists()
    path.write_bytes(_ply_bytes(pts, ascii_rows=rows) + (b"\n\n" if case == "ascii" else b"\0"))  # a stray end
    rc, _, err = _eval(capsys, run, "--points", path, "--json", tmp_path / "e.json")
    assert rc == 0, err
    assert _strict_json(tmp_path / "e.json")["points"]["ground_truth_points"] == 40


def _mesh_ply(points, polygons, announced=None, ascii=False, before=b"", count="uchar") -> bytes:
    """A cloud with a ``face`` element after its vertices (as meshing tools write it), its
    polygons of any sizes; ``before``: header lines of elements ahead of the vertices."""
    n = len(points) if announced is None else announced
    fmt = "ascii" if ascii else "binary_little_endian"
    head = (f"ply\nformat {fmt} 1.0\n".encode() + before
            + f"element vertex {n}\nproperty float x\nproperty float y\nproperty float z\n"
            f"element face {len(polygons)}\nproperty list {count} int vertex_indices\nend_header\n".encode())
    if ascii:
        return head + "".join(" ".join(f"{v:.6f}" for v in p) + "\n" for p in points).encode() + \
            "".join(f"{len(f)} {' '.join(map(str, f))}\n" for f in polygons).encode()
    code = {"uchar": "<u1", "uint": "<u4", "int": "<i4"}[count]
    faces = b"".join(np.asarray(len(f), code).tobytes() + np.asarray(f, "<i4").tobytes() for f in polygons)
    return head + np.asarray(points, "<f4").tobytes() + faces


#: Triangles and quads in runs, as a mesh of both has them.
POLYGONS = [[0, 1, 2]] * 3 + [[0, 1, 2, 3]] * 2 + [[4, 5, 6]] * 4 + [[1, 2, 3, 4]] + [[2, 3, 4]]


@pytest.mark.parametrize("ascii, count", [(False, "uchar"), (False, "uint"), (False, "int"), (True, "uchar")],
                         ids=["binary", "binary-uint-counts", "binary-int-counts", "ascii"])
def test_a_ply_with_faces_after_fewer_vertices_than_it_holds_is_refused(made, tmp_path, capsys, ascii, count):
    """The vertices left over after the count the header announces would be read as faces (their
    bytes read as list lengths: up to 4e9 with 4-byte counts)."""
    pytest.importorskip("scipy.spatial")
    run, _, _ = made
    pts = _cloud(50, 8)
    path = tmp_path / "mesh.ply"
    path.write_bytes(_mesh_ply(pts, POLYGONS, ascii=ascii, count=count))
    rc, _, err = _eval(capsys, run, "--points", path, "--json", tmp_path / "e.json")
    assert rc == 0, err  # the honest file: all 50 vertices, the faces walked to the file's end
    assert _strict_json(tmp_path / "e.json")["points"]["ground_truth_points"] == 50
    (tmp_path / "e.json").unlink()
    for announced in (40, 49):
        path.write_bytes(_mesh_ply(pts, POLYGONS, announced=announced, ascii=ascii, count=count))
        rc, _, err = _eval(capsys, run, "--points", path, "--json", tmp_path / "e.json")
        assert_one_line_error(rc, err, path, "vertex count lower than the data")
        assert not (tmp_path / "e.json").exists()


def test_a_binary_ply_with_an_empty_list_element_before_the_vertices_is_read(made, tmp_path, capsys):
    """An element of no rows has no bytes: its lists do not keep the vertices' offset from being known."""
    pytest.importorskip("scipy.spatial")
    run, _, _ = made
    pts = _cloud(30, 9)
    empty = b"element face 0\nproperty list uchar int vertex_indices\n"
    path = tmp_path / "empty_first.ply"
    path.write_bytes(_mesh_ply(pts, POLYGONS[:2], before=empty.replace(b"face", b"edge")))
    assert np.array_equal(read_ply_points(path), pts.astype(np.float32).astype(np.float64))
    one = b"element edge 1\nproperty list uchar int vertex_indices\n"
    path.write_bytes(_mesh_ply(pts, POLYGONS[:2], before=one))
    rc, _, err = _eval(capsys, run, "--points", path)
    assert_one_line_error(rc, err, path, "'edge'", "before 'vertex'")


def test_float32s_largest_value_as_printed_is_read_and_a_list_named_twice_is_refused(made, tmp_path, capsys):
    pytest.importorskip("scipy.spatial")
    run, _, _ = made
    path = tmp_path / "big.ply"
    path.write_bytes(_ply_bytes(None, ascii_rows=["3.4028235e+38 1 2", "1 2 3"]))  # float32's max, 8 digits
    assert read_ply_points(path)[0, 0] == float(np.finfo(np.float32).max)
    twice = b"element face 0\nproperty list uchar int vertex_indices\nproperty list uchar int vertex_indices\n"
    path.write_bytes(_ply_bytes(_cloud(10, 4), extra_element=twice))
    rc, _, err = _eval(capsys, run, "--points", path)
    assert_one_line_error(rc, err, f"{path}:9", "'vertex_indices'", "appears twice")


def test_a_ply_declaring_an_element_twice_is_refused(made, tmp_path, capsys):
    pytest.importorskip("scipy.spatial")
    run, _, _ = made
    second = b"element vertex 0\nproperty float x\nproperty float y\nproperty float z\n"
    path = tmp_path / "twice.ply"
    path.write_bytes(_ply_bytes(_cloud(10, 4), extra_element=second))
    rc, _, err = _eval(capsys, run, "--points", path)
    assert_one_line_error(rc, err, f"{path}:7", "'vertex' appears twice")


@pytest.mark.parametrize("value, type_name", [("300", "uchar"), ("-1", "uchar"), ("6.7", "int"), ("1_0", "float"),
                                              ("1e39", "float"), ("-3.41e38", "float32"), ("1e400", "float"),
                                              ("-1e400", "double"), ("1e400", "int")])
def test_an_ascii_value_its_declared_type_cannot_hold_is_refused_naming_its_line(made, tmp_path, capsys,
                                                                                 value, type_name):
    pytest.importorskip("scipy.spatial")
    run, _, _ = made
    rows = ["1 2 3", "4 5 6", f"7 {value} 9"]
    path = tmp_path / "typed.ply"
    path.write_bytes(_ply_bytes(None, ascii_rows=rows, types=type_name))
    rc, _, err = _eval(capsys, run, "--points", path)
    assert_one_line_error(rc, err, f"{path}:10")  # header of 7 lines, the third vertex


@pytest.mark.parametrize("value", ["inf", "-Infinity", "nan"])
def test_an_ascii_infinity_or_nan_spelled_out_is_a_value_left_out_and_counted(made, tmp_path, capsys, value):
    pytest.importorskip("scipy.spatial")
    run, _, _ = made
    rows = ["1 2 3", "4 5 6", f"7 {value} 9"]
    path = tmp_path / "spelled.ply"
    path.write_bytes(_ply_bytes(None, ascii_rows=rows, types="double"))
    rc, _, err = _eval(capsys, run, "--points", path)
    assert rc == 0, err
    points = json.loads((run / "eval.json").read_text())["points"]
    assert points["ground_truth_points_not_finite"] == 1, points


def test_points_with_a_non_finite_coordinate_are_counted_where_they_are_left_out(made, tmp_path, capsys):
    pytest.importorskip("scipy.spatial")
    run, _, _ = made
    gt = _cloud(40, 5)
    gt[[1, 7, 30], [0, 2, 1]] = [np.nan, np.inf, -np.inf]
    path = tmp_path / "holes.ply"
    write_ply(path, gt, np.zeros((40, 3), np.uint8))
    rc, out, err = _eval(capsys, run, "--points", path)
    assert rc == 0, err
    p = _strict_json(run / "eval.json")["points"]
    assert (p["ground_truth_points"], p["ground_truth_points_not_finite"]) == (37, 3)
    assert (p["fused_points"], p["fused_points_not_finite"]) == (200, 0)
    assert "3 with a NaN or infinite coordinate left out" in out


def test_coordinates_far_from_the_origin_keep_their_digits(tmp_path, capsys):
    """Double coordinates near 5e6 (UTM-like) with a 0-1 m spread: the distances are those of
    a brute-force search on the float64 values (float32 keeps 0.5 m steps there)."""
    pytest.importorskip("scipy.spatial")
    rng = np.random.default_rng(8)
    offset = np.array([5.1e6, 4.3e6, 120.0])
    fused, gt = offset + rng.uniform(0, 1, (60, 3)), offset + rng.uniform(0, 1, (50, 3))
    run = tmp_path / "out" / "scan"
    run.mkdir(parents=True)

    def double_ply(path, p):
        path.write_bytes(b"ply\nformat binary_little_endian 1.0\nelement vertex %d\nproperty double x\n"
                         b"property double y\nproperty double z\nend_header\n" % len(p) + p.astype("<f8").tobytes())

    double_ply(run / "fused.ply", fused)
    double_ply(tmp_path / "gt.ply", gt)
    rc, _, err = _eval(capsys, run, "--points", tmp_path / "gt.ply")
    assert rc == 0, err
    p = _strict_json(run / "eval.json")["points"]
    d = np.sqrt(((fused[:, None] - gt[None]) ** 2).sum(-1))
    assert math.isclose(p["accuracy"]["mean"], d.min(1).mean(), rel_tol=1e-9)
    assert math.isclose(p["completeness"]["mean"], d.min(0).mean(), rel_tol=1e-9)


def test_a_downsample_voxel_too_small_for_the_clouds_extent_is_refused(made, capsys):
    pytest.importorskip("scipy.spatial")
    run, _, gt_ply = made
    rc, _, err = _eval(capsys, run, "--points", gt_ply, "--downsample", "1e-300")
    assert_one_line_error(rc, err, "--downsample", "over 2^53 voxels", "a length in the scene")
    assert not (run / "eval.json").exists()


def test_ground_truth_without_a_single_valid_pixel_is_refused(made, capsys):
    run, scan, _ = made
    write_pfm(scan / "depth_gt" / "00000000.pfm", np.full((H, W), np.nan, np.float32))
    rc, _, err = _eval(capsys, run, "--gt", scan)
    assert_one_line_error(rc, err, str(scan / "depth_gt"), "no ground truth")
    assert not (run / "eval.json").exists()


def test_ground_truth_pixels_where_the_run_has_no_depth_are_counted(made, capsys):
    run, scan, _ = made
    depth = np.full((H, W), GT_DEPTH * 1.01, np.float32)
    depth[:32] = np.nan  # a quarter of the rows
    write_pfm(run / "depth" / "00000000.pfm", depth)
    rc, out, err = _eval(capsys, run, "--gt", scan)
    assert rc == 0, err
    s3 = _strict_json(run / "eval.json")["stages"]["stage3"]
    assert (s3["pixels"], s3["pixels_without_depth"]) == (H * W * 3 // 4, H * W // 4)
    assert f"{H * W // 4} of {H * W} pixels" in out


def test_a_tiny_positive_ground_truth_gives_strict_json_not_an_internal_error(made, capsys):
    run, scan, _ = made
    write_pfm(scan / "depth_gt" / "00000000.pfm", np.full((H, W), 1e-38, np.float32))
    rc, _, err = _eval(capsys, run, "--gt", scan)
    assert rc == 0 and "internal error" not in err, err
    assert _strict_json(run / "eval.json")["stages"]["stage3"]["within_2pct"] == 0.0


def _write_cam(path: Path, E: np.ndarray) -> None:
    from ucsnet_deploy.formats.base import Camera
    from ucsnet_deploy.formats.mvsnet import write_cam

    path.parent.mkdir(parents=True, exist_ok=True)
    write_cam(path, Camera(E, np.array([[200.0, 0, W / 2], [0, 200.0, H / 2], [0, 0, 1]]), 50.0, 1.0))


def test_ground_truth_whose_cameras_place_the_views_otherwise_gets_a_note(made, capsys):
    """Relative poses are compared (the world frame may differ freely; the scale may not)."""
    run, scan, _ = make_run(made[0].parents[1] / "cams", ids=(0, 1))
    frame = np.eye(4)
    frame[:3, :3] = [[0, -1, 0], [1, 0, 0], [0, 0, 1]]
    frame[:3, 3] = [5, -2, 7]  # another world frame: the same cameras
    poses = {0: np.eye(4), 1: np.eye(4)}
    poses[1][0, 3] = -10.0
    for vid, E in poses.items():
        _write_cam(run / "cams" / f"{vid:08d}_cam.txt", E)
        _write_cam(scan / "cams" / f"{vid:08d}_cam.txt", E @ np.linalg.inv(frame))
    rc, out, err = _eval(capsys, run, "--gt", scan)
    assert rc == 0, err
    assert "ground_truth_cameras_differ" not in _strict_json(run / "eval.json") and "otherwise" not in out
    twice = poses[1].copy()
    twice[0, 3] = -20.0  # the same views at twice the scale: another ground truth
    _write_cam(scan / "cams" / "00000001_cam.txt", twice @ np.linalg.inv(frame))
    rc, out, err = _eval(capsys, run, "--gt", scan)
    assert rc == 0, err
    assert _strict_json(run / "eval.json")["ground_truth_cameras_differ"] == [1] and "00000001" in out


def test_ucs_eval_into_a_run_that_ucs_run_is_writing_is_refused_naming_it(made, tmp_path, capsys):
    """A run rewriting the folder would mix its maps into the figures (and clear eval.json)."""
    from ucsnet_deploy.runtime.outdir import OutputLock

    run, scan, _ = made
    with OutputLock(run):  # as ucs-run holds it
        rc, _, err = _eval(capsys, run, "--gt", scan)
        assert_one_line_error(rc, err, str(run), f"ucs-run pid {os.getpid()}")
        assert not (run / "eval.json").exists()
        rc, _, err = _eval(capsys, run, "--gt", scan, "--json", tmp_path / "elsewhere.json")
        assert rc == 0, err  # a copy of the figures elsewhere reads the run, writes nothing into it
    with OutputLock(run, by="ucs-eval"):  # a second ucs-eval is named as such
        rc, _, err = _eval(capsys, run, "--gt", scan)
        assert_one_line_error(rc, err, f"ucs-eval pid {os.getpid()}")
    rc, _, err = _eval(capsys, run, "--gt", scan)
    assert rc == 0 and (run / "eval.json").is_file() and not (run / ".ucs-run.lock").exists(), err
