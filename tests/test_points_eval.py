"""Point-cloud evaluation: accuracy and completeness against an all-pairs computation, DTU's
observation mask and ground plane on hand-made files, the PLY reader, and the ground-truth cloud
of a synthetic scan."""

import json
import struct
import sys

import numpy as np
import pytest

from ucsnet_deploy.common.errors import UcsError
from ucsnet_deploy.formats.ply import read_ply, write_ply
from ucsnet_deploy.formats.ply_reader import read_ply_points, read_ply_vertices
from ucsnet_deploy.runtime import eval_cli
from ucsnet_deploy.runtime.points_eval import compare_clouds, ground_truth_cloud, voxel_downsample

from test_fusion import surface_error

scipy_io = pytest.importorskip("scipy.io", reason="the point-cloud evaluation needs scipy (extra 'eval')")


def _all_pairs_nearest(query, reference):
    """The nearest-neighbour distance of each query point, from the full distance matrix."""
    diff = query[:, None, :].astype(np.float64) - reference[None, :, :].astype(np.float64)
    return np.sqrt((diff ** 2).sum(-1)).min(axis=1)


def _summary(d, max_dist):
    below = d[d < max_dist] if max_dist is not None else d
    return below.mean(), np.median(below), below.size / d.size, below.size


def _assert_summary(s, d, max_dist):
    mean, median, frac, count = _summary(d, max_dist)
    assert s["points"] == d.size and s["within_max_dist"] == count
    assert s["mean"] == pytest.approx(mean, rel=1e-6, abs=1e-9)
    assert s["median"] == pytest.approx(median, rel=1e-6, abs=1e-9)
    assert s["fraction_within_max_dist"] == pytest.approx(frac, abs=1e-12)


def _clouds(seed=0, n=300, m=400):
    rng = np.random.default_rng(seed)
    fused = rng.normal(0, 10, (n, 3))
    gt = rng.normal(0, 10, (m, 3))
    fused[:20] += 60  # outliers, far from everything
    return fused, gt


@pytest.mark.parametrize("max_dist", [None, 2.5])
def test_accuracy_and_completeness_agree_with_all_pairs_distances(max_dist):
    fused, gt = _clouds()
    r = compare_clouds(fused, gt, max_dist=max_dist)
    d_acc, d_comp = _all_pairs_nearest(fused, gt), _all_pairs_nearest(gt, fused)
    if max_dist is not None:
        assert 0 < (d_acc >= max_dist).sum() < d_acc.size  # the threshold matters: not vacuous
    _assert_summary(r["accuracy"], d_acc, max_dist)
    _assert_summary(r["completeness"], d_comp, max_dist)
    expected_overall = (_summary(d_acc, max_dist)[0] + _summary(d_comp, max_dist)[0]) / 2
    assert r["overall"] == pytest.approx(expected_overall, rel=1e-6)


def test_voxel_downsampling_keeps_the_first_point_of_every_occupied_voxel():
    rng = np.random.default_rng(1)
    pts = rng.uniform(-3, 3, (2000, 3))
    keep = voxel_downsample(pts, 0.7)
    cells = [tuple(c) for c in np.floor(pts / 0.7).astype(int)]
    first = {}
    for i, c in enumerate(cells):
        first.setdefault(c, i)
    assert sorted(first.values()) == keep.tolist()
    assert len(keep) < len(pts)  # some voxels hold several points: not vacuous


def test_downsampled_comparison_measures_the_reduced_clouds():
    fused, gt = _clouds(seed=2)
    voxel = 4.0
    r = compare_clouds(fused, gt, max_dist=6.0, downsample=voxel)
    f, g = fused[voxel_downsample(fused, voxel)], gt[voxel_downsample(gt, voxel)]
    assert r["fused_points_downsampled"] == len(f) < len(fused)
    _assert_summary(r["accuracy"], _all_pairs_nearest(f, g), 6.0)
    _assert_summary(r["completeness"], _all_pairs_nearest(g, f), 6.0)


# --------------------------------------------------------------------------------------------
# DTU evaluation files


ORIGIN, RES = np.array([-10.0, 5.0, 100.0]), 10.0


def _dtu_layout(tmp_path, scan_id, fused, gt, mask, plane):
    dtu = tmp_path / "dtu"
    (dtu / "ObsMask").mkdir(parents=True)
    scipy_io.savemat(dtu / "ObsMask" / f"ObsMask{scan_id}_10.mat",
                     {"ObsMask": mask, "BB": np.stack([ORIGIN, ORIGIN + RES * np.array(mask.shape)]),
                      "Res": np.array([[RES]])})
    scipy_io.savemat(dtu / "ObsMask" / f"Plane{scan_id}.mat", {"P": np.asarray(plane, float).reshape(4, 1)})
    colours = np.zeros((len(gt), 3), np.uint8)
    write_ply(dtu / "Points" / "stl" / f"stl{scan_id:03d}_total.ply", gt.astype(np.float32), colours)
    run = tmp_path / "out" / f"scan{scan_id}"
    write_ply(run / "fused.ply", fused.astype(np.float32), np.zeros((len(fused), 3), np.uint8))
    return dtu, run


def test_dtu_mask_and_plane_select_the_points_as_the_official_evaluation(tmp_path, capsys):
    mask = np.zeros((4, 3, 2), bool)
    mask[0, 0, 0] = mask[1, 2, 1] = mask[3, 1, 0] = True
    fused, inside = [], []
    rng = np.random.default_rng(3)
    for idx in np.ndindex(mask.shape):
        # The official index is round((p - BB0) / Res): an offset of 0.1 voxel stays in voxel
        # idx, 0.9 is in voxel idx + 1 on every axis (outside the grid past its last voxel).
        for frac, step in ((0.1, 0), (0.9, 1)):
            fused.append(ORIGIN + RES * (np.array(idx) + frac))
            j = np.array(idx) + step
            inside.append(bool(np.all(j < mask.shape) and mask[tuple(j)]))
    # Just below the grid's corner: rounds to voxel 0 (observed), but lies outside the grid of
    # 60 mm blocks from BB0, where the official distance is 60: left out.
    fused.append(ORIGIN - 0.1 * RES)
    inside.append(False)
    fused = np.array(fused, np.float32).astype(np.float64)
    inside = np.array(inside)
    gt = (ORIGIN + rng.uniform(0, 1, (300, 3)) * RES * np.array([4, 3, 2])).astype(np.float32).astype(np.float64)
    gt[:40] += [0, 0, 35]  # far above (still in the block grid): completeness outliers beyond 20 mm
    plane = [0.0, 0.0, 1.0, -(ORIGIN[2] + 5.0)]  # above: z > origin_z + 5
    above = gt[:, 2] > ORIGIN[2] + 5.0
    assert 0 < inside.sum() < len(inside) and 0 < above.sum() < len(above)
    dtu, run = _dtu_layout(tmp_path, 7, fused, gt, mask, plane)

    assert eval_cli.main([str(run), "--dtu", str(dtu)]) == 0  # scan 7 from the folder name
    out = capsys.readouterr().out
    assert "[mm]" in out and "accuracy" in out and "completeness" in out
    assert "max dist 20 [mm] (DTU's default)" in out and "< max dist" in out  # no --max-dist given
    p = json.loads((run / "eval.json").read_text())["points"]
    assert p["max_dist"] == 20.0 and p["max_dist_default"] is True and p["dtu"]["scan_id"] == 7
    assert p["dtu"]["fused_in_mask_outside_grid"] == 1
    # The fused points are 2 mm apart or more: the 0.2 mm reduction keeps them all.
    assert p["reduction"]["method"] == "dtu" and p["reduction"]["fused_points_after"] == len(fused)
    # Accuracy: observed fused points to the whole reference cloud; completeness: reference
    # points above the plane to all fused points.
    d_comp = _all_pairs_nearest(gt[above], fused)
    assert (d_comp >= 20).any()
    _assert_summary(p["accuracy"], _all_pairs_nearest(fused[inside], gt), 20.0)
    _assert_summary(p["completeness"], d_comp, 20.0)


def test_dtu_files_with_a_missing_variable_are_refused_naming_file_and_key(tmp_path, capsys):
    mask = np.ones((2, 2, 2), bool)
    dtu, run = _dtu_layout(tmp_path, 3, np.zeros((5, 3)), np.ones((5, 3)), mask, [0, 0, 1, 0])
    scipy_io.savemat(dtu / "ObsMask" / "Plane3.mat", {"Q": np.zeros((4, 1))})
    assert eval_cli.main([str(run), "--dtu", str(dtu), "--scan-id", "3"]) != 0
    err = capsys.readouterr().err
    assert "Plane3.mat" in err and "P" in err and "Traceback" not in err


# --------------------------------------------------------------------------------------------
# The command line


def _run_with_clouds(tmp_path):
    fused, gt = _clouds(seed=4)
    run = tmp_path / "out" / "scan"
    write_ply(run / "fused.ply", fused.astype(np.float32), np.zeros((len(fused), 3), np.uint8))
    write_ply(tmp_path / "gt.ply", gt.astype(np.float32), np.zeros((len(gt), 3), np.uint8))
    return run, tmp_path / "gt.ply"


def test_points_alone_need_no_depth_ground_truth_and_fill_eval_json(tmp_path, capsys):
    run, gt = _run_with_clouds(tmp_path)
    assert eval_cli.main([str(run), "--points", str(gt), "--max-dist", "3", "--downsample", "0.5"]) == 0
    out = capsys.readouterr().out
    assert "accuracy" in out and "overall" in out and "[depth units]" in out
    data = json.loads((run / "eval.json").read_text())
    assert "stages" not in data
    p = data["points"]
    assert p["max_dist"] == 3.0 and p["downsample"] == 0.5
    assert p["fused_points"] == 300 and p["ground_truth_points"] == 400
    assert p["overall"] == pytest.approx((p["accuracy"]["mean"] + p["completeness"]["mean"]) / 2)


def test_nothing_to_evaluate_is_refused(tmp_path, capsys):
    run, _ = _run_with_clouds(tmp_path)
    assert eval_cli.main([str(run)]) != 0
    assert "--gt" in capsys.readouterr().err


def test_a_run_without_fused_cloud_is_refused_naming_the_file(tmp_path, capsys):
    run, gt = _run_with_clouds(tmp_path)
    (run / "fused.ply").unlink()
    assert eval_cli.main([str(run), "--points", str(gt)]) != 0
    err = capsys.readouterr().err
    assert str(run / "fused.ply") in err and "--fuse" in err and "Traceback" not in err


def test_points_without_scipy_name_the_extra_to_install(tmp_path, capsys, monkeypatch):
    run, gt = _run_with_clouds(tmp_path)
    for name in [m for m in sys.modules if m == "scipy" or m.startswith("scipy.")]:
        monkeypatch.delitem(sys.modules, name)
    monkeypatch.setitem(sys.modules, "scipy", None)
    assert eval_cli.main([str(run), "--points", str(gt)]) != 0
    err = capsys.readouterr().err
    assert "ucsnet-deploy[eval]" in err and "Traceback" not in err


# --------------------------------------------------------------------------------------------
# The general PLY reader


def test_ply_reader_reads_big_endian_binary_with_extra_properties_and_elements(tmp_path):
    rng = np.random.default_rng(5)
    xyz = rng.normal(0, 100, (7, 3))
    header = ("ply\nformat binary_big_endian 1.0\ncomment a camera element first\n"
              "element camera 2\nproperty float fx\nproperty uchar id\n"
              "element vertex 7\nproperty double x\nproperty double y\nproperty double z\n"
              "property float nx\nproperty uint8 red\n"
              "element face 1\nproperty list uchar int vertex_indices\nend_header\n").encode()
    body = b"".join(struct.pack(">fB", 500.0 + i, i) for i in range(2))
    body += b"".join(struct.pack(">dddfB", *p, 0.5, 200) for p in xyz)
    body += struct.pack(">Biii", 3, 0, 1, 2)
    (tmp_path / "a.ply").write_bytes(header + body)
    v = read_ply_vertices(tmp_path / "a.ply")
    assert set(v) == {"x", "y", "z", "nx", "red"}
    assert np.array_equal(read_ply_points(tmp_path / "a.ply"), xyz)
    assert np.all(v["red"] == 200) and np.allclose(v["nx"], 0.5)


def test_ply_reader_reads_ascii_and_what_write_ply_writes(tmp_path):
    text = ("ply\r\nformat ascii 1.0\r\nelement vertex 3\r\nproperty float x\r\nproperty float y\r\n"
            "property float z\r\nproperty int quality\r\nend_header\r\n1 2 3 9\r\n-4 5.5 6e2 9\r\n7 8 9 9\r\n")
    (tmp_path / "a.ply").write_text(text, newline="")
    assert np.array_equal(read_ply_points(tmp_path / "a.ply"), [[1, 2, 3], [-4, 5.5, 600], [7, 8, 9]])
    pts = np.random.default_rng(6).normal(0, 1, (50, 3)).astype(np.float32)
    write_ply(tmp_path / "b.ply", pts, np.zeros((50, 3), np.uint8))
    assert np.array_equal(read_ply_points(tmp_path / "b.ply"), read_ply(tmp_path / "b.ply").points)


def test_ply_reader_refuses_a_truncated_file_naming_it(tmp_path):
    write_ply(tmp_path / "c.ply", np.zeros((10, 3), np.float32), np.zeros((10, 3), np.uint8))
    data = (tmp_path / "c.ply").read_bytes()
    (tmp_path / "c.ply").write_bytes(data[:-5])
    with pytest.raises(UcsError, match=r"c\.ply: truncated.*10 vertices"):
        read_ply_points(tmp_path / "c.ply")


# --------------------------------------------------------------------------------------------
# The ground-truth cloud of a synthetic scan


@pytest.fixture(scope="module")
def synth_scan(tmp_path_factory):
    from ucsnet_deploy.synth import cli as synth_cli

    out = tmp_path_factory.mktemp("synth") / "scan"
    assert synth_cli.main([str(out), "--views", "3", "--size", "160x128", "--format", "png"]) == 0
    return out


def _scene_depths(scan):
    from ucsnet_deploy.formats.mvsnet import open_scan
    from ucsnet_deploy.formats.pfm import read_pfm

    s = open_scan(scan)
    return [(s.camera(v), read_pfm(scan / "depth_gt" / f"{v:08d}.pfm")) for v in s.view_ids]


def test_ground_truth_cloud_lies_on_the_surfaces_every_view_sees(synth_scan):
    points, colours = ground_truth_cloud(synth_scan)
    views = _scene_depths(synth_scan)
    assert len(points) > 0.2 * sum(g.size for _, g in views)
    # In the view it came from, a point lands on its pixel's depth (float32 precision).
    scene = type("Depths", (), {"intrinsics": [c.intrinsic for c, _ in views],
                                "extrinsics": [c.extrinsic for c, _ in views], "depths": [g for _, g in views]})
    assert np.max(surface_error(points, scene)) < 1e-5
    # Seen from every view, points are on the visible surface or hidden behind it, never in
    # front of it (up to the nearest-pixel sampling at silhouettes).
    P = np.c_[points.astype(np.float64), np.ones(len(points))].T
    for cam, gt in views:
        c = (cam.extrinsic @ P)[:3]
        u, v = np.rint((cam.intrinsic @ c)[:2] / c[2]).astype(int)
        inside = (c[2] > 0) & (u >= 0) & (u < gt.shape[1]) & (v >= 0) & (v < gt.shape[0])
        g = gt[v[inside], u[inside]]
        z = c[2][inside][g > 0]
        rel = (z - g[g > 0]) / g[g > 0]
        assert inside.mean() > 0.5
        assert (rel < -0.01).mean() < 0.02
        assert (np.abs(rel) < 0.01).mean() > 0.85


def test_ground_truth_cloud_has_one_point_per_voxel_of_its_spacing(synth_scan):
    # The default spacing is about one pixel's footprint, 4 mm here.
    coarse, _ = ground_truth_cloud(synth_scan, spacing=20.0)
    cells = np.floor(coarse.astype(np.float64) / 20.0).astype(np.int64)
    assert len(np.unique(cells, axis=0)) == len(coarse)
    assert len(coarse) < len(ground_truth_cloud(synth_scan)[0])


def test_ucs_synth_writes_the_ground_truth_cloud(synth_scan):
    points, colours = read_ply(synth_scan / "gt_points.ply")
    expected_points, expected_colours = ground_truth_cloud(synth_scan)
    assert np.array_equal(points, expected_points) and np.array_equal(colours, expected_colours)
    assert colours.std() > 0  # textured surfaces: colours are not all one value


def test_voxel_downsampling_gives_far_outliers_voxels_of_their_own():
    """One point 1e300 away and one 3000 away from a cloud of a few units: the voxel size is a
    length in the scene, so the cloud is downsampled as without them and each outlier kept."""
    rng = np.random.default_rng(2)
    pts = np.concatenate([rng.uniform(-3, 3, (1500, 3)), [[1e300, 0.0, 0.0], [0.0, 0.0, 3000.0]],
                          [[1e300, 0.0, 0.0], [-1e300, 5.0, 1.0]]])
    keep = voxel_downsample(pts, 0.7)
    first = {}
    for i, p in enumerate(pts):  # Python floats: floor(p / V) exact at every magnitude
        first.setdefault(tuple(float(np.floor(v / 0.7)) for v in p), i)
    assert keep.tolist() == sorted(first.values())
    assert {1500, 1501, 1503} <= set(keep.tolist()) and 1502 not in keep  # the twin outlier shares a voxel


def test_voxel_downsampling_refuses_a_voxel_no_length_in_the_scene_and_keeps_overflowing_outliers(tmp_path):
    # Most points past 2^53 voxels: the voxel is no length in the scene.
    with pytest.raises(UcsError, match=r"3 of the cloud's 4 points lie over 2\^53 voxels"):
        voxel_downsample(np.array([[1.0, 0.0, 0.0], [2.0, 0.0, 0.0], [3.0, 0, 0], [0.0, 0.0, 0.0]]), 1e-300)
    # One point whose index overflows float64 (1e300 / 1e-10), two copies of another: each
    # distinct outlier its own voxel, the copies one, the rest downsampled as without them.
    rng = np.random.default_rng(4)
    pts = np.concatenate([rng.uniform(-1e-9, 1e-9, (50, 3)), [[1e300, 0, 0], [1e300, 0, 0], [-1e300, 0, 0]]])
    keep = voxel_downsample(pts, 1e-10).tolist()
    assert keep == sorted(voxel_downsample(pts[:50], 1e-10).tolist() + [50, 52])


def test_the_overlap_warning_names_the_distance_it_measured_to(tmp_path):
    """A one-point ground truth far from every fused point: the median distance is beyond
    --max-dist (20), which the warning says (not the 0-wide ground truth's limit)."""
    rng = np.random.default_rng(3)
    fused = np.concatenate([rng.uniform(0, 1, (100, 3)), rng.uniform(99, 100, (100, 3))])  # boxes meet
    r = compare_clouds(fused, np.array([[50.0, 50.0, 50.0]]), max_dist=20.0)
    assert r["warning"] is not None and "beyond 20," in r["warning"], r["warning"]


@pytest.mark.parametrize("flag", ["--points", "--gt"])
def test_a_missing_run_folder_is_named_as_the_folder(tmp_path, capsys, flag):
    _, gt = _run_with_clouds(tmp_path)
    missing = tmp_path / "out" / "no_such_scan"
    assert eval_cli.main([str(missing), flag, str(gt if flag == "--points" else tmp_path)]) == 2
    err = capsys.readouterr().err
    assert f"RUN {missing}: no such folder" in err and "Traceback" not in err and len(err.splitlines()) == 1, err


@pytest.mark.parametrize("n", ["0", "-1"])
def test_a_dtu_scan_number_below_one_is_refused(tmp_path, capsys, n):
    run, gt = _run_with_clouds(tmp_path)
    assert eval_cli.main([str(run), "--dtu", str(tmp_path), "--scan-id", n]) == 2
    err = capsys.readouterr().err
    assert f"--scan-id {n}: expected a DTU scan number, 1 or more" in err, err


def test_ply_reader_takes_comments_in_any_encoding(tmp_path):
    """A UTF-8 comment (a name, a unit) is free text; the rest of the header stays ASCII."""
    xyz = np.random.default_rng(7).normal(0, 1, (4, 3)).astype(np.float32)
    header = ("ply\nformat binary_little_endian 1.0\ncomment scanné à 0,2 mm — µm\nobj_info café\n"
              "element vertex 4\nproperty float x\nproperty float y\nproperty float z\nend_header\n").encode()
    (tmp_path / "u.ply").write_bytes(header + xyz.astype("<f4").tobytes())
    assert np.array_equal(read_ply_points(tmp_path / "u.ply"), xyz.astype(np.float64))
    # Outside a comment, a non-ASCII byte is still refused, naming the line.
    (tmp_path / "v.ply").write_bytes(header.replace(b"element vertex", "élément vertex".encode()) +
                                     xyz.astype("<f4").tobytes())
    with pytest.raises(UcsError, match=r"v\.ply.*5.*non-ASCII"):
        read_ply_points(tmp_path / "v.ply")
