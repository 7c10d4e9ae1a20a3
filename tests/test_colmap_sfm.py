"""Photos in through ``ucs-colmap``, depth maps back to COLMAP: a generated scene's images alone
give the rig back (after one similarity), ``ucs-run`` on that scan is as accurate as with the
true cameras (after one scale), COLMAP's own fusion of our depth maps lies on our fused cloud,
and a real rectified pair takes the two-view path."""

from __future__ import annotations

import json

import numpy as np
import pytest

from shared_support import bundled_export
from ucsnet_deploy.colmap.align import centres, pose_errors
from ucsnet_deploy.colmap.cli import main as colmap_main
from ucsnet_deploy.formats import open_scan
from ucsnet_deploy.formats.mvsnet import read_cam
from ucsnet_deploy.formats.pfm import read_pfm
from ucsnet_deploy.formats.ply import read_ply
from ucsnet_deploy.runtime import cli as run_cli
from ucsnet_deploy.synth.scene import synthesize

pycolmap = pytest.importorskip("pycolmap", reason="structure from motion and COLMAP's fusion need pycolmap "
                                                  "(the test extra)")

VIEWS, SIZE, SEED = 6, (320, 240), 3
NOISE = "zz_noise.png"
RUN = ["--views", "3", "--no-progress", "--fuse"]


@pytest.fixture(scope="module")
def sfm(tmp_path_factory):
    """The generated scene, its images through ``ucs-colmap``, and ``ucs-run`` on both scans with
    the bundled trained checkpoint (the shared ``exported`` fixture's random weights would make
    depth a function of the depth range alone)."""

    import shutil

    import cv2

    root = tmp_path_factory.mktemp("colmap-sfm")
    synthesize(root / "truth", seed=SEED, views=VIEWS, width=SIZE[0], height=SIZE[1], image_format="png")
    shutil.copytree(root / "truth" / "images", root / "photos")
    # A photo of nothing in the scene: it cannot register, and the others go on without it.
    noise = np.random.default_rng(0).integers(0, 256, (SIZE[1], SIZE[0], 3), dtype=np.uint8)
    cv2.imwrite(str(root / "photos" / NOISE), noise)
    assert colmap_main([str(root / "photos"), "--out", str(root / "scan"), "--threads", "2"]) == 0
    (root / "export").symlink_to(bundled_export(tmp_path_factory))
    for name in ("truth", "scan"):
        assert run_cli.main([str(root / name), "--model", str(root / "export"), "--out", str(root / "runs"),
                             *RUN]) == 0
    return root


def extrinsics(scan_dir, n=VIEWS):
    return np.stack([read_cam(scan_dir / "cams" / f"{i:08d}_cam.txt").extrinsic for i in range(n)])


def test_every_photo_of_the_scene_is_registered_in_name_order_and_the_stray_one_named(sfm):
    meta = json.loads((sfm / "scan" / "views.json").read_text())
    assert meta["photos"] == VIEWS + 1 and meta["registered"] == VIEWS and meta["unregistered"] == [NOISE]
    assert [v["name"] for v in meta["views"]] == [f"{i:08d}.png" for i in range(VIEWS)]
    assert {"features", "matching", "mapping", "plan"} <= set(meta["seconds"])


def test_camera_centres_and_rotations_match_the_rig_after_one_similarity(sfm):
    truth = extrinsics(sfm / "truth")
    scale, centre_err, rot_err = pose_errors(extrinsics(sfm / "scan"), truth)
    c = centres(truth)
    extent = max(np.linalg.norm(a - b) for a in c for b in c)
    print(f"centre error {centre_err.max() / extent:.3%} of the rig's extent, rotation error {rot_err.max():.3f} deg")
    assert centre_err.max() < 0.01 * extent, centre_err / extent
    assert rot_err.max() < 0.5, rot_err


def within_2pct(depth, truth):
    valid = truth > 0
    return float(np.mean(np.abs(depth[valid] - truth[valid]) < 0.02 * truth[valid]))


def test_depth_with_recovered_cameras_is_as_accurate_as_with_true_ones(sfm):
    import cv2

    scale, _, _ = pose_errors(extrinsics(sfm / "scan"), extrinsics(sfm / "truth"))
    true_frac, colmap_frac, agree = [], [], []
    for i in range(VIEWS):
        d_true = read_pfm(sfm / "runs" / "truth" / "depth" / f"{i:08d}.pfm")
        d_colmap = scale * read_pfm(sfm / "runs" / "scan" / "depth" / f"{i:08d}.pfm")
        gt = read_pfm(sfm / "truth" / "depth_gt" / f"{i:08d}.pfm")
        gt = cv2.resize(gt, d_true.shape[::-1], interpolation=cv2.INTER_NEAREST)
        true_frac.append(within_2pct(d_true, gt))
        colmap_frac.append(within_2pct(d_colmap, gt))
        agree.append(within_2pct(d_colmap, np.where(gt > 0, d_true, 0)))
    t, c = np.mean(true_frac), np.mean(colmap_frac)
    print(f"within 2 % of the truth: true cameras {t:.3f}, ucs-colmap's {c:.3f} (ratio {c / t:.3f}); "
          f"the two runs agree within 2 % on {np.mean(agree):.3f}")
    assert t > 0.5, "the true-camera run is inaccurate: the comparison is vacuous"
    assert c >= 0.95 * t


def fused_points(workspace):
    from ucsnet_deploy.colmap.dense_output import fusion_options

    # Asked for what our fusion checks (FusionSettings' defaults), so the two clouds compare.
    opts = pycolmap.StereoFusionOptions(**fusion_options())
    opts.num_threads = 2
    rec = pycolmap.stereo_fusion(str(workspace / "fused.ply"), str(workspace), options=opts, output_type="PLY")
    return np.array([p.xyz for p in rec.points3D.values()]).reshape(-1, 3)


def nearest_distances(a, b, n=3000, seed=0):
    """Distances from up to ``n`` points of ``a`` to their nearest neighbour in ``b``."""
    rng = np.random.default_rng(seed)
    a = a[rng.choice(len(a), min(n, len(a)), replace=False)]
    out = np.empty(len(a))
    for k in range(0, len(a), 200):
        d2 = ((a[k:k + 200, None, :] - b[None, ::7, :]) ** 2).sum(-1)  # every 7th: enough for the median
        out[k:k + 200] = np.sqrt(d2.min(1))
    return out


@pytest.mark.parametrize("name, image_names", [
    ("scan", [f"{i:08d}.png" for i in range(VIEWS)]),  # ucs-colmap's: the photos' names, its sparse points
    ("truth", [f"{i:08d}.jpg" for i in range(VIEWS)]),  # a plain MVSNet scan: ids, depth-map points
])
def test_colmap_fuses_our_depth_maps_onto_our_fused_cloud(sfm, name, image_names):
    from ucsnet_deploy.colmap.dense_output import write_colmap_workspace
    from ucsnet_deploy.formats.colmap_dense import read_fusion_cfg

    scan = open_scan(sfm / name)
    ws = write_colmap_workspace(sfm / "runs" / name, scan, scan.view_ids)
    assert read_fusion_cfg(ws / "stereo" / "fusion.cfg") == image_names
    rec = pycolmap.Reconstruction(str(ws / "sparse"))
    assert rec.num_images() == VIEWS and rec.num_points3D() > 0
    theirs = fused_points(ws)
    ours, _ = read_ply(sfm / "runs" / name / "fused.ply")
    depth = np.median([np.median(read_pfm(sfm / "runs" / name / "depth" / f"{i:08d}.pfm")) for i in range(VIEWS)])
    d = nearest_distances(theirs, ours) / depth
    print(f"{name}: COLMAP fused {len(theirs)} points, ours {len(ours)}; COLMAP's to ours: median "
          f"{np.median(d):.3%}, 90th percentile {np.percentile(d, 90):.3%} of the median depth")
    assert len(theirs) > 2000
    assert np.median(d) < 0.005 and np.percentile(d, 90) < 0.02


def test_normals_face_the_camera_and_are_perpendicular_to_a_plane():
    from ucsnet_deploy.colmap.dense_output import normals_from_depth

    K = np.array([[200.0, 0, 31.5], [0, 200.0, 23.5], [0, 0, 1]])
    n_true = np.array([0.3, -0.2, -1.0]) / np.linalg.norm([0.3, -0.2, -1.0])
    ys, xs = np.mgrid[0:48, 0:64].astype(np.float64)
    rays = np.stack([(xs - K[0, 2]) / K[0, 0], (ys - K[1, 2]) / K[1, 1], np.ones_like(xs)], -1)
    depth = (-5.0 / (rays @ n_true)).astype(np.float32)  # the plane n . X = -5
    depth[10, 10] = 0  # a hole: its neighbours still get a normal, it gets none
    n = normals_from_depth(depth, K)
    assert np.all(n[10, 10] == 0)
    ok = depth > 0
    np.testing.assert_allclose(n[ok], np.broadcast_to(n_true, n[ok].shape), atol=1e-4)


# --------------------------------------------------------------------------------------------
# Two views


def test_rectified_pair_takes_the_two_view_path_to_the_true_pose_and_depth(tmp_path, capsys):
    import cv2

    skdata = pytest.importorskip("skimage.data", reason="the real rectified pair comes with scikit-image "
                                                        "(the test extra)")
    left, right, disp = skdata.stereo_motorcycle()
    # Middlebury's calibration at this size: f 994.978, principal point (311.193, 254.877), the right
    # one 31.086 px further right, baseline 193.001 mm. Cropping 31 columns gives both cameras one
    # principal point (0.086 px apart), as one camera for both photos needs.
    f, cx, cy, doffs, baseline, crop = 994.978, 311.193, 254.877, 31.086, 193.001, 31
    (tmp_path / "pair").mkdir()
    cv2.imwrite(str(tmp_path / "pair" / "left.png"), cv2.cvtColor(left[:, :-crop], cv2.COLOR_RGB2BGR))
    cv2.imwrite(str(tmp_path / "pair" / "right.png"), cv2.cvtColor(right[:, crop:], cv2.COLOR_RGB2BGR))
    params = f"{f},{f},{cx + 0.5},{cy + 0.5}"  # COLMAP's pixel convention
    assert colmap_main([str(tmp_path / "pair"), "--out", str(tmp_path / "scan"), "--camera-model", "PINHOLE",
                        "--camera-params", params, "--threads", "2"]) == 0
    err = capsys.readouterr().err
    assert "two views" in err
    # The two-view path runs no pycolmap: a thread count for it is said to be unused.
    assert any(s.startswith("warning: --threads") and "not used for two photos" in s for s in err.splitlines()), err
    E = extrinsics(tmp_path / "scan", 2)
    np.testing.assert_allclose(E[0], np.eye(4), atol=1e-12)
    rot = np.degrees(np.arccos(np.clip((np.trace(E[1][:3, :3]) - 1) / 2, -1, 1)))
    direction = np.degrees(np.arccos(-E[1][0, 3] / np.linalg.norm(E[1][:3, 3])))
    assert rot < 0.2 and direction < 0.5, (rot, direction)  # rectified: no rotation, right along +x
    np.testing.assert_allclose(read_cam(tmp_path / "scan" / "cams" / "00000001_cam.txt").intrinsic,
                               [[f, 0, cx], [0, f, cy], [0, 0, 1]], atol=1e-9)
    # The sparse points in the left view, in mm (the model's unit is the baseline), against the
    # ground truth disparity's depth.
    from ucsnet_deploy.formats.colmap_model import read_model

    model = read_model(tmp_path / "scan" / "sparse")
    im = model.images[1]
    X = np.array([model.points[p].xyz for p in im.point3D_ids])
    u, v = np.rint(im.xys - 0.5).astype(int).T
    d = disp[v, u]
    ok = np.isfinite(d)
    rel = np.abs(X[ok, 2] * baseline / (f * baseline / (d[ok] + doffs)) - 1)
    print(f"two views: {len(X)} points, depth error median {np.median(rel):.2%}, 90th percentile "
          f"{np.percentile(rel, 90):.2%}")
    assert ok.sum() > 300 and np.median(rel) < 0.03 and np.percentile(rel, 90) < 0.06
