"""ucs-eval --dtu against the official DTU MVS evaluation's rules (BaseEvalMain_web.m,
PointCompareMain.m, reducePts_haa.m, MaxDistCP.m): the fused cloud's 0.2 mm greedy reduction,
the observation mask's rounded voxel index, the grid of 60 mm blocks outside which a point is
not measured, and damaged or misplaced evaluation files."""

import json

import numpy as np
import pytest

from ucsnet_deploy.common.errors import UcsError
from ucsnet_deploy.formats import dtu_eval
from ucsnet_deploy.formats.ply import write_ply
from ucsnet_deploy.runtime import eval_cli
from ucsnet_deploy.runtime.points_eval import reduce_points

from hostile_support import assert_one_line_error

scipy_io = pytest.importorskip("scipy.io", reason="the DTU evaluation needs scipy (extra 'eval')")
cKDTree = pytest.importorskip("scipy.spatial", reason="the DTU evaluation needs scipy (extra 'eval')").cKDTree


# --------------------------------------------------------------------------------------------
# The reduction


def _greedy_all_pairs(points, dst, order):
    """The greedy rule from the full distance matrix: in ``order``, a point not yet removed is
    kept and removes every other point within ``dst`` (inclusive)."""
    diff = points[:, None, :] - points[None, :, :]
    d2 = diff[..., 0] * diff[..., 0] + diff[..., 1] * diff[..., 1] + diff[..., 2] * diff[..., 2]
    removed = np.zeros(len(points), bool)
    for i in order:
        if not removed[i]:
            removed |= d2[i] <= dst * dst
            removed[i] = False
    return np.flatnonzero(~removed)


def _clustered(seed, n, spread=1.0):
    """Points in a few tight clusters and a sparse background: most within dst of another."""
    rng = np.random.default_rng(seed)
    centres = rng.uniform(-spread, spread, (6, 3))
    p = centres[rng.integers(0, 6, n)] + rng.normal(0, 0.15, (n, 3))
    p[: n // 10] = rng.uniform(-2 * spread, 2 * spread, (n // 10, 3))
    return p


@pytest.mark.parametrize("seed,n,dst", [(0, 400, 0.2), (1, 700, 0.05), (2, 300, 0.6), (3, 80, 1.5)])
def test_reduction_keeps_what_the_all_pairs_greedy_rule_keeps_in_the_same_order(seed, n, dst):
    p = _clustered(seed, n)
    order = np.random.default_rng(100 + seed).permutation(n)
    expected = _greedy_all_pairs(p, dst, order)
    assert 1 < len(expected) < n  # the reduction removes some points and keeps several
    assert np.array_equal(reduce_points(p, dst, order=order), expected)
    # Without an order: the documented one, a permutation drawn with the given seed.
    default = _greedy_all_pairs(p, dst, np.random.default_rng(7).permutation(n))
    assert np.array_equal(reduce_points(p, dst, seed=7), default)


def test_reduction_of_a_cloud_with_a_far_outlier_matches_the_all_pairs_rule():
    # 1e18 mm away: the cell indices exceed what one integer key holds (and int64 itself).
    p = _clustered(4, 300)
    p[5] = [1e18, -1e18, 3.0]
    p[6] = p[5] + [0.0, 0.0, 0.1]  # within dst of the outlier
    order = np.random.default_rng(5).permutation(len(p))
    expected = _greedy_all_pairs(p, 0.2, order)
    assert (5 in expected) != (6 in expected)
    assert np.array_equal(reduce_points(p, 0.2, order=order), expected)


def test_reduction_removes_points_exactly_dst_away_as_rangesearch_includes_the_radius():
    p = np.array([[0.0, 0, 0], [0.5, 0, 0], [1.0, 0, 0]])  # 0.5 apart, exactly representable
    # Visiting 0 first: it removes 1 (exactly 0.5 away), not 2 (1.0 away), which is then kept.
    assert reduce_points(p, 0.5, order=np.array([0, 1, 2])).tolist() == [0, 2]
    # Visiting 1 first: it removes both others.
    assert reduce_points(p, 0.5, order=np.array([1, 0, 2])).tolist() == [1]


def test_reduced_cloud_has_no_two_points_within_dst_and_every_removed_point_near_an_earlier_kept_one():
    rng = np.random.default_rng(6)
    p = np.c_[rng.uniform(0, 20, (30000, 2)), rng.normal(0, 0.1, 30000)]  # a noisy sheet
    dst, seed = 0.2, 11
    keep = reduce_points(p, dst, seed=seed)
    order = np.random.default_rng(seed).permutation(len(p))
    position = np.empty(len(p), np.int64)
    position[order] = np.arange(len(p))
    assert 0.2 * len(p) < len(keep) < 0.9 * len(p)
    assert len(cKDTree(p[keep]).query_pairs(dst)) == 0  # pairs at distance <= dst: none
    removed = np.setdiff1d(np.arange(len(p)), keep)
    near = cKDTree(p[keep]).query_ball_point(p[removed], dst)
    for j, candidates in zip(removed, near):
        assert any(position[keep[c]] < position[j] for c in candidates), f"point {j} removed by no earlier kept point"


def test_reduction_is_reproducible_and_depends_on_the_seed():
    p = _clustered(8, 2000)
    assert np.array_equal(reduce_points(p, 0.2), reduce_points(p.copy(), 0.2))
    assert not np.array_equal(reduce_points(p, 0.2, seed=0), reduce_points(p, 0.2, seed=1))


# --------------------------------------------------------------------------------------------
# The observation mask's voxel index and the block grid


ORIGIN, RES = np.array([-10.0, 5.0, 100.0]), 4.0


def test_mask_voxel_index_is_matlab_round_of_the_offset_in_voxels():
    mask = dtu_eval.ObservationMask(np.ones((5, 5, 5), bool), ORIGIN, RES)
    # Offsets 1.6, 1.4 and exactly 0.5 voxels: voxels 2, 1 and 1 (halves round up, away from 0).
    p = ORIGIN + RES * np.array([[1.6, 1.4, 0.5]])
    assert mask.voxel_index(p).tolist() == [[2, 1, 1]]
    # -0.5 voxels rounds to voxel 0 (in the grid), -0.6 to voxel -1 (outside); at the upper
    # end 4.4 is in the last voxel, 4.5 rounds to 5, past it.
    offsets = np.array([[-0.5, 0, 0], [-0.6, 0, 0], [0, 4.4, 0], [0, 4.5, 0]])
    assert mask.voxel_index(ORIGIN + RES * offsets)[:, :2].tolist() == [[0, 0], [-1, 0], [0, 4], [0, 5]]
    assert mask.contains(ORIGIN + RES * offsets).tolist() == [True, False, True, False]


def test_mask_lookup_uses_the_rounded_voxel():
    grid = np.zeros((4, 4, 4), bool)
    grid[2, 1, 1] = True
    mask = dtu_eval.ObservationMask(grid, ORIGIN, RES)
    # 1.6 -> 2, 1.4 -> 1, 0.5 -> 1: voxel (2, 1, 1), the one observed; floor would say (1, 1, 0).
    assert mask.contains(ORIGIN + RES * np.array([[1.6, 1.4, 0.5], [1.4, 1.4, 0.5], [1.6, 1.4, 0.4]])).tolist() \
        == [True, False, False]


def test_block_grid_spans_whole_60_mm_blocks_from_the_bounding_box_corner():
    # Extents 40, 60 and 130 mm: 1, 2 and 3 blocks (floor(extent / 60) + 1).
    lo, hi = dtu_eval.block_grid(np.array([0.0, 10, -5]), np.array([40.0, 70, 125]))
    assert lo.tolist() == [0, 10, -5] and hi.tolist() == [60, 130, 175]


# --------------------------------------------------------------------------------------------
# Through ucs-eval


SHAPE = (10, 10, 5)  # BB: 40 x 40 x 20 mm from ORIGIN, one 60 mm block per axis


def _layout(tmp_path, fused, gt, scan_id=3, plane=(0.0, 0.0, 1.0, -(ORIGIN[2] - 100.0))):
    dtu = tmp_path / "dtu"
    (dtu / "ObsMask").mkdir(parents=True)
    bb = np.stack([ORIGIN, ORIGIN + RES * np.array(SHAPE)])
    scipy_io.savemat(dtu / "ObsMask" / f"ObsMask{scan_id}_10.mat",
                     {"ObsMask": np.ones(SHAPE, bool), "BB": bb, "Res": np.array([[RES]])})
    scipy_io.savemat(dtu / "ObsMask" / f"Plane{scan_id}.mat", {"P": np.asarray(plane, float).reshape(4, 1)})
    write_ply(dtu / "Points" / "stl" / f"stl{scan_id:03d}_total.ply", gt.astype(np.float32),
              np.zeros((len(gt), 3), np.uint8))
    run = tmp_path / "out" / f"scan{scan_id}"
    write_ply(run / "fused.ply", fused.astype(np.float32), np.zeros((len(fused), 3), np.uint8))
    return dtu, run


def _f32(a):
    return np.asarray(a, np.float32).astype(np.float64)


def test_reference_points_outside_the_block_grid_are_left_out_of_completeness(tmp_path):
    # Reference points 0.5 mm from a fused point each: in the bounding box; past BB's upper x
    # (40 mm) but inside the 60 mm block (measured officially); below BB's lower x and past
    # the block's end (both outside the grid: distance 60 officially, dropped).
    ref = _f32(ORIGIN + [[10, 10, 10], [50, 10, 10], [-2, 10, 10], [61, 10, 10]])
    fused = _f32(np.r_[ref + [0, 0, 0.5], [ORIGIN + [20, 20, 10]]])
    dtu, run = _layout(tmp_path, fused, ref)
    assert eval_cli.main([str(run), "--dtu", str(dtu)]) == 0
    p = json.loads((run / "eval.json").read_text())["points"]
    assert p["completeness"]["points"] == 2 and p["completeness"]["within_max_dist"] == 2
    assert p["completeness"]["mean"] == pytest.approx(0.5, abs=1e-5)
    assert p["dtu"]["reference_above_plane_outside_grid"] == 2
    # Fused: x = 50 and 61 mm are past the mask's last voxel (indices 13 and 15 of 10); x = -2 mm,
    # half a voxel below BB0, rounds into voxel 0 but is outside the grid: two measured.
    assert p["accuracy"]["points"] == 2
    assert p["dtu"]["fused_in_mask_outside_grid"] == 1


def test_dtu_reduces_the_fused_cloud_only_by_default_and_downsample_replaces_it(tmp_path):
    rng = np.random.default_rng(9)
    gt = _f32(ORIGIN + rng.uniform([0, 0, 0], [40, 40, 20], (3000, 3)))
    fused = _f32(ORIGIN + rng.uniform([1, 1, 1], [37, 37, 17], (600, 3)))  # mask: x < 38 mm (rounding)
    fused = _f32(np.r_[fused, fused[:300] + rng.normal(0, 0.03, (300, 3))])  # 300 near-duplicates
    dtu, run = _layout(tmp_path, fused, gt)
    assert eval_cli.main([str(run), "--dtu", str(dtu)]) == 0
    p = json.loads((run / "eval.json").read_text())["points"]
    expected = _greedy_all_pairs(fused, 0.2, np.random.default_rng(dtu_eval.REDUCE_SEED).permutation(len(fused)))
    assert len(expected) < 700  # most near-duplicates removed
    assert p["reduction"] == {"method": "dtu", "dst": 0.2, "seed": dtu_eval.REDUCE_SEED, "clouds": "fused",
                              "fused_points_before": 900, "fused_points_after": len(expected)}
    # Accuracy over the reduced cloud (all in mask and grid), completeness over the whole
    # reference cloud (above the plane, in the grid) to the reduced one.
    kept = fused[expected]
    acc = cKDTree(gt).query(kept)[0]
    comp = cKDTree(kept).query(gt)[0]
    assert p["accuracy"]["points"] == len(kept) and p["completeness"]["points"] == len(gt)
    assert p["accuracy"]["mean"] == pytest.approx(acc[acc < 20].mean(), rel=1e-9)
    assert p["completeness"]["mean"] == pytest.approx(comp[comp < 20].mean(), rel=1e-9)

    assert eval_cli.main([str(run), "--dtu", str(dtu), "--downsample", "5"]) == 0
    r = json.loads((run / "eval.json").read_text())["points"]["reduction"]
    assert r["method"] == "voxel" and r["voxel"] == 5.0 and r["clouds"] == "both"
    assert r["fused_points_after"] < 900 and r["ground_truth_points_after"] < 3000


# --------------------------------------------------------------------------------------------
# Damaged and misplaced files


def _eval(capsys, *argv):
    rc = eval_cli.main([str(a) for a in argv])
    return rc, capsys.readouterr().err


def _valid_mat_bytes(tmp_path, name):
    if name == "ObsMask3_10.mat":
        content = {"ObsMask": np.ones(SHAPE, bool), "BB": np.stack([ORIGIN, ORIGIN + 40]), "Res": np.array([[RES]])}
    else:
        content = {"P": np.array([[0.0], [0], [1], [-50]])}
    scipy_io.savemat(tmp_path / "valid.mat", content)
    return (tmp_path / "valid.mat").read_bytes()


@pytest.mark.parametrize("name,keys", [("ObsMask3_10.mat", "ObsMask, BB, Res"), ("Plane3.mat", "P")])
@pytest.mark.parametrize("damage", ["empty", "truncated", "text"])
def test_a_damaged_mat_file_is_a_one_line_error_naming_it_and_what_it_should_hold(tmp_path, capsys, name, keys, damage):
    pts = _f32(ORIGIN + np.random.default_rng(1).uniform(0, 20, (50, 3)))
    dtu, run = _layout(tmp_path, pts, pts)
    valid = _valid_mat_bytes(tmp_path, name)
    data = {"empty": b"", "truncated": valid[: len(valid) // 2],
            "text": b"x y z\n" + b"1.0 2.0 3.0\n" * 40}[damage]
    (dtu / "ObsMask" / name).write_bytes(data)
    rc, err = _eval(capsys, run, "--dtu", dtu)
    assert_one_line_error(rc, err, dtu / "ObsMask" / name, "MATLAB v5 .mat", keys)


@pytest.mark.parametrize("compressed", [False, True])
def test_every_prefix_of_an_observation_mask_file_is_refused_as_a_user_error(tmp_path, compressed):
    path = tmp_path / "ObsMask1_10.mat"
    scipy_io.savemat(path, {"ObsMask": np.ones((6, 5, 4), bool), "BB": np.array([[0.0, 0, 0], [24, 20, 16]]),
                            "Res": np.array([[4.0]])}, do_compression=compressed)
    whole = path.read_bytes()
    assert dtu_eval.read_obs_mask(path).mask.shape == (6, 5, 4)
    for n in range(len(whole)):
        path.write_bytes(whole[:n])
        with pytest.raises(UcsError, match="ObsMask1_10.mat"):
            dtu_eval.read_obs_mask(path)


def test_a_dtu_folder_holding_mvs_data_is_pointed_to_that_subfolder(tmp_path, capsys):
    pts = _f32(ORIGIN + np.random.default_rng(2).uniform(0, 20, (50, 3)))
    dtu, run = _layout(tmp_path, pts, pts)
    sample = tmp_path / "SampleSet"
    sample.mkdir()
    dtu.rename(sample / "MVS Data")
    rc, err = _eval(capsys, run, "--dtu", sample)
    assert_one_line_error(rc, err, str(sample / "MVS Data"), "ObsMask")


def test_a_missing_reference_cloud_names_its_path_and_the_points_archive(tmp_path, capsys):
    pts = _f32(ORIGIN + np.random.default_rng(3).uniform(0, 20, (50, 3)))
    dtu, run = _layout(tmp_path, pts, pts)
    stl = dtu / "Points" / "stl" / "stl003_total.ply"
    stl.unlink()
    rc, err = _eval(capsys, run, "--dtu", dtu)
    assert_one_line_error(rc, err, stl, "Points archive", "Points/stl/stl003_total.ply")


@pytest.mark.parametrize("case", ["inverted", "flat", "empty"])
def test_an_observation_mask_whose_box_is_inverted_or_grid_empty_is_refused(tmp_path, capsys, case):
    """BB's max row not above its min row on every axis, or a 0-voxel grid: no point could be in
    the mask, so every measure would be silently empty."""
    pts = _f32(ORIGIN + np.random.default_rng(1).uniform(0, 20, (50, 3)))
    dtu, run = _layout(tmp_path, pts, pts)
    bb = {"inverted": np.stack([ORIGIN + 40, ORIGIN]), "flat": np.stack([ORIGIN, ORIGIN + [40, 40, 0]]),
          "empty": np.stack([ORIGIN, ORIGIN + 40])}[case]
    mask = np.ones((0, 10, 5) if case == "empty" else SHAPE, bool)
    path = dtu / "ObsMask" / "ObsMask3_10.mat"
    scipy_io.savemat(path, {"ObsMask": mask, "BB": bb, "Res": np.array([[RES]])})
    rc, err = _eval(capsys, run, "--dtu", dtu)
    assert_one_line_error(rc, err, path, "ObsMask" if case == "empty" else "BB")
    assert not (run / "eval.json").exists()


def test_a_plane_saved_as_matlab_v4_is_read_as_matlab_reads_it(tmp_path, capsys):
    """A v4 file has no 128-byte header (this one is 54 bytes): read, not called truncated."""
    pts = _f32(ORIGIN + np.random.default_rng(1).uniform(0, 20, (50, 3)))
    dtu, run = _layout(tmp_path, pts, pts)
    path = dtu / "ObsMask" / "Plane3.mat"
    scipy_io.savemat(path, {"P": np.array([[0.0], [0], [1], [-(ORIGIN[2] + 10)]])}, format="4")
    assert path.stat().st_size < 128
    rc, err = _eval(capsys, run, "--dtu", dtu)
    assert rc == 0, err
    r = json.loads((run / "eval.json").read_text())["points"]
    # Above z = ORIGIN_z + 10: the reference points the v4 plane keeps, and only those.
    assert r["completeness"]["points"] == int((pts[:, 2] > ORIGIN[2] + 10).sum())
    assert 0 < r["completeness"]["points"] < len(pts)


def test_an_observation_mask_holding_nan_is_refused_naming_it(tmp_path, capsys):
    pts = _f32(ORIGIN + np.random.default_rng(1).uniform(0, 20, (50, 3)))
    dtu, run = _layout(tmp_path, pts, pts)
    mask = np.ones(SHAPE)
    mask[2, 3, 1] = np.nan
    path = dtu / "ObsMask" / "ObsMask3_10.mat"
    scipy_io.savemat(path, {"ObsMask": mask, "BB": np.stack([ORIGIN, ORIGIN + RES * np.array(SHAPE)]),
                            "Res": np.array([[RES]])})
    rc, err = _eval(capsys, run, "--dtu", dtu)
    assert_one_line_error(rc, err, path, "ObsMask", "1 voxels are NaN", "logical grid")
    assert not (run / "eval.json").exists()


@pytest.mark.parametrize("case", ["mask_all_false", "plane_all_below"])
def test_dtu_figures_over_no_point_are_warned_of_naming_the_file_that_removed_them(tmp_path, capsys, case):
    """An observation mask that observes nothing the fused cloud holds, or a plane with every
    reference point below it: the figure is over no point, said in a warning naming the file."""
    pts = _f32(ORIGIN + np.random.default_rng(1).uniform(0, 20, (50, 3)))
    plane = (0.0, 0.0, 1.0, -(ORIGIN[2] + 1000.0)) if case == "plane_all_below" else (0.0, 0.0, 1.0, -(ORIGIN[2] - 100.0))
    dtu, run = _layout(tmp_path, pts, pts, plane=plane)
    if case == "mask_all_false":
        scipy_io.savemat(dtu / "ObsMask" / "ObsMask3_10.mat",
                         {"ObsMask": np.zeros(SHAPE, bool), "BB": np.stack([ORIGIN, ORIGIN + RES * np.array(SHAPE)]),
                          "Res": np.array([[RES]])})
    rc, err = _eval(capsys, run, "--dtu", dtu)
    assert rc == 0, err
    r = json.loads((run / "eval.json").read_text())["points"]
    measure, other, file = (("accuracy", "completeness", "ObsMask3_10.mat") if case == "mask_all_false"
                            else ("completeness", "accuracy", "Plane3.mat"))
    assert r[measure]["points"] == 0 and r[other]["points"] > 0
    warned = [line for line in err.splitlines() if line.startswith("warning:")]
    assert len(warned) == 1 and str(dtu / "ObsMask" / file) in warned[0], err
    assert f"{measure} is over no point" in warned[0] and "scan 3" in warned[0], warned
    assert r["warning"] == warned[0][len("warning: "):]
