"""``ucs-colmap`` on COLMAP workspaces and on bad input: a hand-written model becomes the exact
cams expected, the workspace is a scan format ``ucs-run`` can open, and every bad input is one
line naming the file, with nothing written."""

from __future__ import annotations

import json
import sys

import cv2
import numpy as np
import pytest
from exif_support import jpeg_with_orientation

from ucsnet_deploy.colmap.cli import main
from ucsnet_deploy.formats import find_scans, open_scan, scan_format
from ucsnet_deploy.formats.colmap_model import read_model
from ucsnet_deploy.formats.colmap_workspace import ColmapWorkspaceScan
from ucsnet_deploy.formats.mvsnet import MvsnetScan, read_cam, read_pair

from test_runtime import leftovers

W, H = 160, 120
PINHOLE = (150.0, 152.0, 80.5, 60.5)  # fx fy cx cy, COLMAP pixels
OPENCV = (140.0, 141.0, 79.0, 61.0, -0.2, 0.05, 0.001, -0.002)
C30, S30 = np.cos(np.radians(30)), np.sin(np.radians(30))
#: name -> (image id, camera id, qvec, tvec, rotation written out by hand)
IMAGES = {
    "b_view.png": (7, 2, (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0), np.eye(3)),
    "a_view.png": (3, 1, (np.cos(np.radians(15)), 0.0, np.sin(np.radians(15)), 0.0), (0.5, 0.0, 0.2),
                   np.array([[C30, 0, S30], [0, 1, 0], [-S30, 0, C30]])),
    "c_view.png": (5, 1, (1.0, 0.0, 0.0, 0.0), (-1.0, 0.0, 0.0), np.eye(3)),
}
POINTS = np.array([[0.0, 0.0, 5.0], [0.6, -0.3, 4.0], [-0.5, 0.4, 6.0], [0.2, 0.5, 4.5], [-0.3, -0.4, 5.5],
                   [0.9, 0.1, 5.2]])


def texture(seed, w=W, h=H):
    rng = np.random.default_rng(seed)
    small = rng.uniform(0, 255, (h // 4, w // 4, 3)).astype(np.float32)
    return np.clip(cv2.resize(small, (w, h), interpolation=cv2.INTER_CUBIC), 0, 255).astype(np.uint8)


def observed_at(qvec, tvec, camera_id, points):
    """COLMAP pixels where the camera of ``camera_id`` (1 PINHOLE, 2 OPENCV) sees ``points``:
    OpenCV's own projection, distortion included (its pixel = f x + c, whatever the convention
    of c)."""
    w, x, y, z = np.asarray(qvec, np.float64) / np.linalg.norm(qvec)
    R = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                  [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                  [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])
    fx, fy, cx, cy, *dist = PINHOLE if camera_id == 1 else OPENCV
    K = np.array([[fx, 0, cx], [0, fy, cy], [0, 0, 1.0]])
    uv, _ = cv2.projectPoints(np.asarray(points, np.float64).reshape(-1, 1, 3), cv2.Rodrigues(R)[0],
                              np.asarray(tvec, np.float64), K, np.array(dist or [0.0] * 4))
    return uv.reshape(-1, 2)


def write_workspace(root, images=IMAGES, points=POINTS, tracks=None, with_images=True):
    """``root/images`` and ``root/sparse/0`` (text): two cameras, one with OPENCV distortion;
    each 2D point where its camera sees its point."""
    model = root / "sparse" / "0"
    model.mkdir(parents=True)
    (model / "cameras.txt").write_text(
        "# CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]\n"
        f"1 PINHOLE {W} {H} {' '.join(map(str, PINHOLE))}\n"
        f"2 OPENCV {W} {H} {' '.join(map(str, OPENCV))}\n")
    tracks = tracks if tracks is not None else {name: range(len(points)) for name in images}
    lines = []
    for name, (iid, cid, q, t, _) in images.items():
        pts = list(tracks[name])
        lines.append(f"{iid} {' '.join(repr(float(v)) for v in q)} {' '.join(repr(float(v)) for v in t)} {cid} {name}")
        uv = observed_at(q, t, cid, points[pts]) if pts else np.zeros((0, 2))
        lines.append(" ".join(f"{u!r} {v!r} {p + 1}" for (u, v), p in zip(uv.tolist(), pts)))
    (model / "images.txt").write_text("\n".join(lines) + "\n")
    plines = []
    for p, X in enumerate(points):
        track = [(images[n][0], list(tracks[n]).index(p)) for n in images if p in list(tracks[n])]
        plines.append(f"{p + 1} {X[0]} {X[1]} {X[2]} 200 100 50 0.5 " + " ".join(f"{i} {j}" for i, j in track))
    (model / "points3D.txt").write_text("\n".join(plines) + "\n")
    if with_images:
        (root / "images").mkdir()
        for k, name in enumerate(images):
            cv2.imwrite(str(root / "images" / name), texture(k))
    return root


def run_cli(*argv) -> int:
    return main([str(a) for a in argv])


def expected_depths(name):
    _, _, _, t, R = IMAGES[name]
    return POINTS @ R[2] + t[2]


@pytest.fixture(scope="module")
def converted(tmp_path_factory):
    root = tmp_path_factory.mktemp("colmap-ws")
    ws = write_workspace(root / "ws")
    assert run_cli(ws, "--out", root / "scan") == 0
    return ws, root / "scan"


def test_views_are_the_images_in_name_order_with_their_names_kept(converted):
    _, scan = converted
    meta = json.loads((scan / "views.json").read_text())
    assert [v["name"] for v in meta["views"]] == sorted(IMAGES)
    assert [v["image_id"] for v in meta["views"]] == [IMAGES[n][0] for n in sorted(IMAGES)]
    assert [v["undistorted"] for v in meta["views"]] == [False, True, False]


def test_cams_are_the_models_poses_and_pinhole_intrinsics_in_the_toolkits_pixel_convention(converted):
    _, scan = converted
    for vid, name in enumerate(sorted(IMAGES)):
        cam = read_cam(scan / "cams" / f"{vid:08d}_cam.txt")
        _, cid, _, t, R = IMAGES[name]
        fx, fy, cx, cy = (PINHOLE if cid == 1 else OPENCV)[:4]
        # COLMAP puts the top-left pixel's centre at (0.5, 0.5), the toolkit at (0, 0).
        np.testing.assert_allclose(cam.intrinsic, [[fx, 0, cx - 0.5], [0, fy, cy - 0.5], [0, 0, 1]], atol=1e-12)
        np.testing.assert_allclose(cam.extrinsic[:3, :3], R, atol=1e-12)
        np.testing.assert_allclose(cam.extrinsic[:3, 3], t, atol=1e-12)


def test_depth_range_covers_every_point_the_view_sees_by_the_published_rule(converted):
    from ucsnet_deploy.common.config import UCSNetConfig

    _, scan = converted
    for vid, name in enumerate(sorted(IMAGES)):
        cam = read_cam(scan / "cams" / f"{vid:08d}_cam.txt")
        z = expected_depths(name)
        d_min, d_max = UCSNetConfig().depth_range(cam)
        assert 0.5 * z.min() < d_min < z.min() and z.max() < d_max < 1.5 * z.max(), (name, d_min, d_max, z)


def test_pair_scores_are_the_mvsnet_view_selection_score(converted):
    _, scan = converted
    pairs = dict(read_pair(scan / "pair.txt"))
    names = sorted(IMAGES)
    centres = {n: -IMAGES[n][4].T @ np.array(IMAGES[n][3]) for n in names}

    def score(a, b):  # the paper's G: theta0 5 deg, sigma 1 below it and 10 above
        ra, rb = centres[a] - POINTS, centres[b] - POINTS
        theta = np.degrees(np.arccos((ra * rb).sum(1) / np.linalg.norm(ra, axis=1) / np.linalg.norm(rb, axis=1)))
        sigma = np.where(theta <= 5, 1.0, 10.0)
        return np.exp(-((theta - 5) ** 2) / (2 * sigma ** 2)).sum()

    for ref, sources in pairs.items():
        expected = sorted(((s, score(names[ref], names[s])) for s in range(3) if s != ref), key=lambda x: -x[1])
        assert [s for s, _ in sources] == [s for s, _ in expected]
        np.testing.assert_allclose([c for _, c in sources], [c for _, c in expected], rtol=1e-5)


def test_pinhole_images_are_copied_and_distorted_ones_undistorted(converted):
    ws, scan = converted
    for vid, name in enumerate(sorted(IMAGES)):
        out = (scan / "images" / f"{vid:08d}.png").read_bytes()
        same = out == (ws / "images" / name).read_bytes()
        assert same == (IMAGES[name][1] == 1), name


@pytest.mark.parametrize("order", ["<", ">"])
def test_a_copied_photo_s_exif_orientation_is_made_upright_so_viewers_show_what_its_camera_describes(order, tmp_path):
    from ucsnet_deploy.formats.exif import orientation_of

    images = {name.replace(".png", ".jpg"): v for name, v in IMAGES.items()}
    ws = write_workspace(tmp_path / "ws", images=images)
    for name in images:
        path = ws / "images" / name
        path.write_bytes(jpeg_with_orientation(path.read_bytes(), 6, order))
    assert run_cli(ws, "--out", tmp_path / "scan") == 0
    for vid, name in enumerate(sorted(images)):
        source = (ws / "images" / name).read_bytes()
        out = (tmp_path / "scan" / "images" / f"{vid:08d}.jpg").read_bytes()
        stored = cv2.imdecode(np.frombuffer(source, np.uint8), cv2.IMREAD_COLOR | cv2.IMREAD_IGNORE_ORIENTATION)
        assert orientation_of(source) == 6, "the tag did not take: vacuous"
        if IMAGES[name.replace(".jpg", ".png")][1] == 1:  # pinhole: copied, the tag now 1, nothing else changed
            assert orientation_of(out) == 1 and sum(a != b for a, b in zip(out, source)) == 1, name
            # A reader that applies the tag (OpenCV's default, as browsers do) sees the stored grid.
            assert np.array_equal(cv2.imdecode(np.frombuffer(out, np.uint8), cv2.IMREAD_COLOR), stored), name
        else:  # undistorted: encoded anew, without EXIF
            assert orientation_of(out) is None, name
            assert cv2.imdecode(np.frombuffer(out, np.uint8), cv2.IMREAD_COLOR).shape == stored.shape, name


def pinhole_reprojection_errors(model, image):
    """Pixel distances between each of ``image``'s 2D points and its 3D point projected through
    the image's pose and its (PINHOLE) camera, written out here."""
    cam = model.cameras[image.camera_id]
    assert cam.model == "PINHOLE", cam.model
    fx, fy, cx, cy = cam.params
    X = np.array([model.points[int(p)].xyz for p in image.point3D_ids]).reshape(-1, 3)
    xc = X @ image.rotation.T + image.tvec
    uv = np.stack([fx * xc[:, 0] / xc[:, 2] + cx, fy * xc[:, 1] / xc[:, 2] + cy], 1)
    return np.hypot(*(uv - image.xys).T)


#: How near its 3D point's projection a 2D point of the scan's model lies: the workspace's
#: observations are exact projections, so only rounding separates them.
EXACT_PX = 1e-6


def check_sparse_fits_the_scan_images(scan, min_observations=2 * len(POINTS), tolerance=EXACT_PX):
    """The scan's ``sparse/`` read as COLMAP reads a workspace: every image named as a file in
    ``images/``, its camera that file's size, each 2D point within ``tolerance`` px of its 3D
    point's projection and inside the image. Returns the model."""
    model = read_model(scan / "sparse")
    files = {p.name for p in (scan / "images").iterdir()}
    assert len(model.images) == len(files)
    seen = 0
    for im in model.images.values():
        assert im.name in files, (im.name, files)
        h, w = cv2.imread(str(scan / "images" / im.name)).shape[:2]
        cam = model.cameras[im.camera_id]
        assert (cam.width, cam.height) == (w, h), (im.name, cam.width, cam.height, w, h)
        err = pinhole_reprojection_errors(model, im)
        assert err.size == 0 or err.max() < tolerance, (im.name, err)
        assert np.all((im.xys >= 0) & (im.xys <= [w, h])), im.xys
        seen += err.size
    assert seen >= min_observations, "too few observations kept: the check would be vacuous"
    return model


def test_the_scan_s_sparse_model_is_a_colmap_model_of_the_scan_s_own_images(converted):
    ws, scan = converted
    model = check_sparse_fits_the_scan_images(scan)
    src = read_model(ws / "sparse" / "0")
    meta = json.loads((scan / "views.json").read_text())
    assert {r["image_id"]: r["file"] for r in meta["views"]} == {i: im.name for i, im in model.images.items()}
    for iid, im in model.images.items():  # poses, ids and points are the source's
        np.testing.assert_array_equal(im.qvec, src.images[iid].qvec)
        np.testing.assert_array_equal(im.tvec, src.images[iid].tvec)
        assert im.camera_id == src.images[iid].camera_id
    assert sorted(model.points) == sorted(src.points)
    np.testing.assert_array_equal(model.cameras[2].params, OPENCV[:4])  # the pinhole part of the OPENCV camera
    # The distorted view's 2D points moved, far more than the check above allows: it is not vacuous.
    moved = np.abs(model.images[7].xys - src.images[7].xys[model.images[7].point3D_ids >= 0]).max()
    assert moved > 1e4 * EXACT_PX, moved


def test_pycolmap_reads_the_scan_s_sparse_model_as_a_model_of_its_images(converted):
    pycolmap = pytest.importorskip("pycolmap", reason="pycolmap (the test extra) reads the model as COLMAP does")
    _, scan = converted
    rec = pycolmap.Reconstruction(str(scan / "sparse"))
    assert rec.num_images() == len(IMAGES) and rec.num_points3D() == len(POINTS)
    checked = 0
    for image in rec.images.values():
        h, w = cv2.imread(str(scan / "images" / image.name)).shape[:2]
        cam = rec.cameras[image.camera_id]
        assert (cam.model_name, cam.width, cam.height) == ("PINHOLE", w, h)
        observed = [p for p in image.points2D if p.has_point3D()]
        checked += len(observed)
        for p in observed:
            uv = image.project_point(rec.points3D[p.point3D_id].xyz)
            assert uv is not None and np.hypot(*(np.ravel(uv) - p.xy)) < EXACT_PX, (image.name, uv, p.xy)
    assert checked >= 2 * len(POINTS), "too few observations: the check would be vacuous"


def test_an_observation_outside_the_undistorted_image_is_dropped_and_its_point_kept():
    from ucsnet_deploy.colmap.convert import scan_model
    from ucsnet_deploy.formats.colmap_model import ColmapCamera, ColmapImage, ColmapPoint, SparseModel

    cam = ColmapCamera(2, "OPENCV", W, H, np.array(OPENCV))
    # Barrel distortion: the distorted image's corner lies beyond the undistorted image's.
    im = ColmapImage(7, np.array([1.0, 0, 0, 0]), np.zeros(3), 2, "b_view.png",
                     np.array([[1.0, 1.0], OPENCV[2:4], [30.0, 20.0]]), np.array([1, 2, -1]))
    points = {1: ColmapPoint(1, np.array([-0.6, -0.5, 1.0]), np.zeros(3, np.uint8), 0.1, np.array([7]), np.array([0])),
              2: ColmapPoint(2, np.array([0.0, 0.0, 5.0]), np.zeros(3, np.uint8), 0.1, np.array([7]), np.array([1]))}
    out = scan_model(SparseModel({2: cam}, {7: im}, points), [(7, "00000000.png", cam)])
    kept = out.images[7]
    assert kept.name == "00000000.png" and list(kept.point3D_ids) == [2]  # the corner's and the unobserving one's gone
    np.testing.assert_allclose(kept.xys, [OPENCV[2:4]], atol=1e-9)  # the principal point stays
    assert sorted(out.points) == [1, 2] and len(out.points[1].image_ids) == 0
    assert list(out.points[2].image_ids) == [7] and list(out.points[2].point2D_idxs) == [0]


def test_a_scan_written_before_keeps_the_source_model_and_is_read_as_the_new_one(converted, tmp_path):
    """A version 1 scan's sparse/ is the source model as COLMAP wrote it: read_scan_model gives
    it as a scan written now has it."""
    import shutil

    from ucsnet_deploy.colmap.convert import read_scan_model
    from ucsnet_deploy.formats.colmap_model import write_model

    ws, scan = converted
    old = tmp_path / "old"
    shutil.copytree(scan, old)
    shutil.rmtree(old / "sparse")
    write_model(old / "sparse", read_model(ws / "sparse" / "0"))
    meta = json.loads((old / "views.json").read_text())
    (old / "views.json").write_text(json.dumps({**meta, "version": 1}))
    new, was = read_scan_model(scan), read_scan_model(old)
    assert read_model(old / "sparse").cameras[2].model == "OPENCV"  # not vacuous: it is the source's
    assert new.images.keys() == was.images.keys() and new.points.keys() == was.points.keys()
    for iid, im in new.images.items():
        assert was.images[iid].name == im.name
        np.testing.assert_array_equal(was.images[iid].point3D_ids, im.point3D_ids)
        np.testing.assert_allclose(was.images[iid].xys, im.xys, atol=1e-9)
    for cid, cam in new.cameras.items():
        assert (was.cameras[cid].model, was.cameras[cid].width) == (cam.model, cam.width)
        np.testing.assert_array_equal(was.cameras[cid].params, cam.params)


# --------------------------------------------------------------------------------------------
# Images resized after the reconstruction (COLMAP's images_2)


def halve_images(ws, size=(W // 2, H // 2)):
    for path in (ws / "images").iterdir():
        img = cv2.imread(str(path))
        cv2.imwrite(str(path), cv2.resize(img, size, interpolation=cv2.INTER_AREA))


@pytest.fixture(scope="module")
def halved(tmp_path_factory, converted):
    """``converted``'s workspace with every image replaced by its half-size copy, converted."""
    root = tmp_path_factory.mktemp("colmap-ws-half")
    ws = write_workspace(root / "ws")
    halve_images(ws)
    assert run_cli(ws, "--out", root / "scan") == 0
    return ws, root / "scan"


def project_points(cam, X):
    xc = X @ cam.extrinsic[:3, :3].T + cam.extrinsic[:3, 3]
    uv = xc @ cam.intrinsic.T
    return uv[:, :2] / uv[:, 2:]


def test_half_size_images_give_cams_of_half_the_focal_length_that_see_every_point_where_the_image_has_it(
        converted, halved):
    _, full = converted
    _, half = halved
    for vid in range(len(IMAGES)):
        a = read_cam(full / "cams" / f"{vid:08d}_cam.txt")
        b = read_cam(half / "cams" / f"{vid:08d}_cam.txt")
        np.testing.assert_array_equal(b.extrinsic, a.extrinsic)
        assert (b.depth_min, b.depth_interval) == (a.depth_min, a.depth_interval)
        np.testing.assert_allclose(b.intrinsic[[0, 1], [0, 1]], a.intrinsic[[0, 1], [0, 1]] / 2, rtol=1e-12)
        # Pixel (0, 0) the centre of the top-left pixel: a half-size image's pixel centre u is the full one's
        # (u + 0.5) / 2 - 0.5, not u / 2.
        np.testing.assert_allclose(project_points(b, POINTS), (project_points(a, POINTS) + 0.5) / 2 - 0.5,
                                   atol=1e-9)
    check_sparse_fits_the_scan_images(half)


def test_a_half_size_undistorted_image_is_the_full_size_one_halved(converted, halved):
    """The undistortion of a half-size image samples where the full-size one does: the two agree
    far better than the full-size image moved by one half-size pixel does."""
    _, full = converted
    _, half = halved
    vid = sorted(IMAGES).index("b_view.png")  # the OPENCV camera: undistorted
    a = cv2.imread(str(full / "images" / f"{vid:08d}.png")).astype(np.float64)
    b = cv2.imread(str(half / "images" / f"{vid:08d}.png")).astype(np.float64)
    halved_a = cv2.resize(a, (W // 2, H // 2), interpolation=cv2.INTER_AREA)
    inner = (slice(8, H // 2 - 8), slice(8, W // 2 - 8))
    err = np.abs(b - halved_a)[inner].mean()
    moved = np.abs(np.roll(halved_a, 1, axis=1) - halved_a)[inner].mean()
    assert err < 0.25 * moved, (err, moved)


def test_resized_images_are_warned_about_once_naming_the_factor(tmp_path, capsys):
    ws = write_workspace(tmp_path / "ws")
    halve_images(ws)
    assert run_cli(ws, "--out", tmp_path / "scan") == 0
    warned = [s for s in capsys.readouterr().err.splitlines() if "resized after the reconstruction" in s]
    assert len(warned) == 1 and "by 0.5" in warned[0] and f"{W // 2}x{H // 2}" in warned[0], warned
    meta = json.loads((tmp_path / "scan" / "views.json").read_text())
    assert [r["resized_from"] for r in meta["views"]] == [[W, H]] * len(IMAGES)
    assert any("resized after the reconstruction" in n for n in meta["notes"])


def test_a_single_focal_camera_resized_by_unequal_factors_becomes_its_two_focal_twin_and_says_so(tmp_path, capsys):
    """160x120 images taken to 81x61 (one resize: 0.50625 across, 0.50833 down): the SIMPLE_RADIAL
    camera, whose one focal length cannot take both factors, is written as an OPENCV camera with
    each focal length times its side's factor, every point landing where the resize moved it;
    the warning says so."""
    ws = write_workspace(tmp_path / "ws")
    cameras = ws / "sparse" / "0" / "cameras.txt"
    f, cx, cy = 151.0, 80.5, 60.5
    cameras.write_text(cameras.read_text().replace(f"1 PINHOLE {W} {H} {' '.join(map(str, PINHOLE))}",
                                                   f"1 SIMPLE_RADIAL {W} {H} {f} {cx} {cy} 0.0"))
    halve_images(ws, size=(81, 61))
    capsys.readouterr()
    assert run_cli(ws, "--out", tmp_path / "scan") == 0
    warned = [s for s in capsys.readouterr().err.splitlines() if "resized after the reconstruction" in s]
    assert len(warned) == 1 and "camera 1 (SIMPLE_RADIAL) becomes OPENCV" in warned[0], warned
    assert "camera 2" not in warned[0]  # OPENCV already has two focal lengths
    sx, sy = 81 / W, 61 / H
    meta = json.loads((tmp_path / "scan" / "views.json").read_text())
    for r in meta["views"]:
        if r["camera_id"] != 1:
            continue
        assert r["camera_model"] == "OPENCV" and r["size"] == [81, 61], r
        cam = read_cam(tmp_path / "scan" / "cams" / f"{r['id']:08d}_cam.txt")
        np.testing.assert_allclose(cam.intrinsic[[0, 1], [0, 1]], [f * sx, f * sy], rtol=1e-12)
        # The full-size camera (pixel centres at integers) and where the resize moves its pixels.
        full = np.array([[f, 0, cx - 0.5], [0, f, cy - 0.5], [0, 0, 1]])
        xc = POINTS @ cam.extrinsic[:3, :3].T + cam.extrinsic[:3, 3]
        uv = xc @ full.T
        moved = (uv[:, :2] / uv[:, 2:] + 0.5) * [sx, sy] - 0.5
        np.testing.assert_allclose(project_points(cam, POINTS), moved, atol=1e-9)


def test_images_resized_by_two_factors_are_refused(tmp_path, capsys):
    ws = write_workspace(tmp_path / "ws")
    halve_images(ws, (W // 2, H // 3))
    refused(capsys, tmp_path, ws, expect=[str(ws / "images" / "a_view.png"), f"image is {W // 2}x{H // 3}",
                                          f"its camera 1 in the model is {W}x{H}"])


def test_images_cropped_a_few_percent_are_refused_not_taken_as_resized(tmp_path, capsys):
    """A centre crop of 95 % on both sides is one factor within rounding, but its camera is not the
    rescaled one (the principal point moves by the crop's offset, the focal length stays)."""
    ws = write_workspace(tmp_path / "ws")
    w, h = round(W * 0.95), round(H * 0.95)
    for path in (ws / "images").iterdir():
        img = cv2.imread(str(path))
        x0, y0 = (W - w) // 2, (H - h) // 2
        cv2.imwrite(str(path), img[y0:y0 + h, x0:x0 + w])
    refused(capsys, tmp_path, ws, expect=[f"image is {w}x{h}", f"in the model is {W}x{H}", "a cropped image is not"])


def test_images_of_which_only_some_were_resized_are_refused(tmp_path, capsys):
    ws = write_workspace(tmp_path / "ws")
    path = ws / "images" / "c_view.png"
    cv2.imwrite(str(path), cv2.resize(cv2.imread(str(path)), (W // 2, H // 2), interpolation=cv2.INTER_AREA))
    # Both cameras are WxH: the images of one camera size at two sizes.
    refused(capsys, tmp_path, ws, expect=[str(path), f"{W // 2}x{H // 2}", "a_view.png", f"is {W}x{H}",
                                          "cameras of one size must all be of one size"])


# --------------------------------------------------------------------------------------------
# The workspace as a scan format


def test_workspace_opens_as_a_scan_and_materializes_to_the_same_cams(converted, tmp_path):
    ws, scan_dir = converted
    assert scan_format(ws) == "colmap" and scan_format(scan_dir) == "mvsnet"
    scan = open_scan(ws)
    assert isinstance(scan, ColmapWorkspaceScan) and scan.view_ids == [0, 1, 2]
    assert [s for s in find_scans(ws)][0].root == ws
    done = scan.materialize(tmp_path / "input")
    assert isinstance(done, MvsnetScan) and done.root == tmp_path / "input" and done.name == ws.name
    for vid in scan.view_ids:
        assert done.camera(vid) == read_cam(scan_dir / "cams" / f"{vid:08d}_cam.txt") == scan.camera(vid)
    stamp = (tmp_path / "input" / "views.json").stat().st_mtime_ns
    scan.materialize(tmp_path / "input")
    assert (tmp_path / "input" / "views.json").stat().st_mtime_ns == stamp  # reused, not rewritten


def test_a_distorted_view_has_no_image_before_materialize(converted):
    from ucsnet_deploy.common.errors import ScanError

    scan = open_scan(converted[0])
    assert scan.image_path(0) == converted[0] / "images" / "a_view.png"
    with pytest.raises(ScanError, match="b_view.png.*OPENCV.*materialize"):
        scan.image_path(1)


# --------------------------------------------------------------------------------------------
# Bad input: one line naming the file, nothing written


def refused(capsys, tmp_path, *argv, expect):
    out = tmp_path / "out"
    assert run_cli(*argv, "--out", out) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    errors = [s for s in lines if s.startswith("error: ")]
    # Progress lines may come first; the error is one line, the last, without a traceback.
    assert errors == lines[-1:] and not any("Traceback" in s for s in lines), lines
    for piece in expect:
        assert piece in errors[0], errors
    assert not out.exists() and not leftovers(tmp_path)
    return errors[0]


def test_one_photo_is_refused(tmp_path, capsys):
    (tmp_path / "photos").mkdir()
    cv2.imwrite(str(tmp_path / "photos" / "only.png"), texture(0))
    refused(capsys, tmp_path, tmp_path / "photos", expect=[str(tmp_path / "photos"), "only.png", "at least two"])


def test_photos_of_different_sizes_with_the_intrinsics_of_one_are_refused(tmp_path, capsys):
    """Photos of several sizes take a camera each; --camera-params, one camera's intrinsics, cannot
    be theirs (tests/test_colmap_sizes.py has photos of two sizes reconstructed)."""
    (tmp_path / "photos").mkdir()
    for k, size in enumerate([(W, H), (W, H), (W + 8, H)]):
        cv2.imwrite(str(tmp_path / "photos" / f"p{k}.png"), texture(k, *size))
    refused(capsys, tmp_path, tmp_path / "photos", "--camera-model", "PINHOLE", "--camera-params", "150,150,80,60",
            expect=["--camera-params", "p2.png", f"{W + 8}x{H}", f"{W}x{H}"])


def test_two_photos_without_intrinsics_are_refused(tmp_path, capsys):
    (tmp_path / "photos").mkdir()
    for k in range(2):
        cv2.imwrite(str(tmp_path / "photos" / f"p{k}.png"), texture(k))
    refused(capsys, tmp_path, tmp_path / "photos", expect=["--camera-model PINHOLE --camera-params"])


def test_without_pycolmap_the_extra_to_install_is_named(tmp_path, capsys, monkeypatch):
    (tmp_path / "photos").mkdir()
    for k in range(3):
        cv2.imwrite(str(tmp_path / "photos" / f"p{k}.png"), texture(k))
    monkeypatch.setitem(sys.modules, "pycolmap", None)
    refused(capsys, tmp_path, tmp_path / "photos", expect=["pycolmap", "ucsnet-deploy[colmap]"])


def test_photos_that_do_not_overlap_are_named(tmp_path, capsys):
    pytest.importorskip("pycolmap", reason="structure from motion needs pycolmap (the test extra)")
    (tmp_path / "photos").mkdir()
    names = [f"noise{k}.png" for k in range(3)]
    for k, name in enumerate(names):
        rng = np.random.default_rng(100 + k)
        cv2.imwrite(str(tmp_path / "photos" / name), rng.integers(0, 256, (H, W, 3), dtype=np.uint8))
    refused(capsys, tmp_path, tmp_path / "photos", "--threads", 2, expect=["do not overlap", *names])


def test_workspace_without_its_images_is_refused(tmp_path, capsys):
    ws = write_workspace(tmp_path / "ws", with_images=False)
    refused(capsys, tmp_path, ws, expect=[str(ws / "images"), "missing"])


def test_workspace_missing_one_image_names_it(tmp_path, capsys):
    ws = write_workspace(tmp_path / "ws")
    (ws / "images" / "c_view.png").unlink()
    refused(capsys, tmp_path, ws, expect=[str(ws / "images" / "c_view.png"), "no such file", "--keep-going"])


def test_a_missing_image_run_leniently_is_named_by_the_workspaces_file(tmp_path):
    """Under ucs-run --keep-going the view left out is said with the user's file, not the scan's
    internal copy (OUT/<scan>/input/images/...)."""
    from ucsnet_deploy.formats import open_scan

    ws = write_workspace(tmp_path / "ws")
    (ws / "images" / "c_view.png").unlink()
    scan = open_scan(ws, strict=False).materialize(tmp_path / "input")
    (exc,) = scan.missing.values()
    assert str(ws / "images" / "c_view.png") in str(exc) and str(tmp_path / "input") not in str(exc), exc


def test_corrupt_model_file_is_refused_with_its_byte_offset(tmp_path, capsys):
    from ucsnet_deploy.formats.colmap_model import write_model

    ws = write_workspace(tmp_path / "ws")
    model = read_model(ws / "sparse" / "0")
    for f in (ws / "sparse" / "0").iterdir():
        f.unlink()
    write_model(ws / "sparse" / "0", model)
    data = (ws / "sparse" / "0" / "images.bin").read_bytes()
    (ws / "sparse" / "0" / "images.bin").write_bytes(data[:-7])
    refused(capsys, tmp_path, ws, expect=[str(ws / "sparse" / "0" / "images.bin"), "(byte ", "truncated"])


def test_view_observing_no_point_takes_its_range_from_the_points_in_its_view(tmp_path, capsys):
    tracks = {"a_view.png": range(6), "b_view.png": range(6), "c_view.png": []}
    ws = write_workspace(tmp_path / "ws", tracks=tracks)
    assert run_cli(ws, "--out", tmp_path / "scan") == 0
    assert "view 2 (c_view.png) observes 0 sparse point(s)" in capsys.readouterr().err
    meta = json.loads((tmp_path / "scan" / "views.json").read_text())
    assert meta["views"][2]["note"] and meta["notes"]
    from ucsnet_deploy.common.config import UCSNetConfig

    d_min, d_max = UCSNetConfig().depth_range(read_cam(tmp_path / "scan" / "cams" / "00000002_cam.txt"))
    z = expected_depths("c_view.png")
    assert d_min < z.min() and d_max > z.max()


def test_view_with_no_point_anywhere_in_its_view_is_refused(tmp_path, capsys):
    images = dict(IMAGES)
    # Turned round: every point is behind it.
    images["c_view.png"] = (5, 1, (0.0, 0.0, 1.0, 0.0), (0.0, 0.0, 0.0), None)
    tracks = {"a_view.png": range(6), "b_view.png": range(6), "c_view.png": []}
    ws = write_workspace(tmp_path / "ws", images=images, tracks=tracks)
    refused(capsys, tmp_path, ws, expect=[str(ws / "sparse" / "0" / "images.txt"), "c_view.png",
                                          "no depth range"])


def test_camera_without_a_pinhole_equivalent_is_refused(tmp_path, capsys):
    ws = write_workspace(tmp_path / "ws")
    cams = ws / "sparse" / "0" / "cameras.txt"
    cams.write_text(cams.read_text().replace(f"2 OPENCV {W} {H} {' '.join(map(str, OPENCV))}",
                                             f"2 EQUIRECTANGULAR {W} {H} {W} {H}"))
    refused(capsys, tmp_path, ws, expect=[str(cams), "EQUIRECTANGULAR", "b_view.png"])


@pytest.mark.parametrize("params, expect", [("-500 -500 80 48", ["camera 1", "positive focal lengths"]),
                                            ("500 0 80 48", ["camera 1", "positive focal lengths"]),
                                            ("500 nan 80 48", [":2:", "fy", "finite number"])])
def test_a_camera_without_finite_parameters_and_positive_focal_lengths_is_refused(params, expect, tmp_path, capsys):
    ws = write_workspace(tmp_path / "ws")
    cams = ws / "sparse" / "0" / "cameras.txt"
    cams.write_text(cams.read_text().replace(f"1 PINHOLE {W} {H} {' '.join(map(str, PINHOLE))}",
                                             f"1 PINHOLE {W} {H} {params}"))
    refused(capsys, tmp_path, ws, expect=[str(cams), *expect])


def test_two_images_of_one_name_are_refused(tmp_path, capsys):
    ws = write_workspace(tmp_path / "ws")
    images = ws / "sparse" / "0" / "images.txt"
    images.write_text(images.read_text().replace(" c_view.png", " a_view.png"))
    refused(capsys, tmp_path, ws, expect=[str(images), "'a_view.png'", "one image per name"])


@pytest.mark.parametrize("params", ["nan,500,80,48", "-500,-500,80,48", "inf,1,2,3"])
def test_camera_params_that_are_not_finite_or_start_without_a_positive_focal_are_refused(params, tmp_path,
                                                                                         capsys):
    (tmp_path / "photos").mkdir()
    for k in range(2):
        cv2.imwrite(str(tmp_path / "photos" / f"p{k}.png"), texture(k))
    refused(capsys, tmp_path, tmp_path / "photos", "--camera-model", "PINHOLE", f"--camera-params={params}",
            expect=["--camera-params", "positive focal length"])


def test_ucs_run_takes_a_pinhole_workspace_as_its_path(tmp_path, exported):
    from ucsnet_deploy.formats.pfm import read_pfm
    from ucsnet_deploy.runtime.cli import main as run_main

    images = {n: v for n, v in IMAGES.items() if v[1] == 1}  # pinhole cameras only: no conversion needed
    ws = write_workspace(tmp_path / "ws", images=images, tracks={n: range(len(POINTS)) for n in images})
    assert run_main([str(ws), "--model", str(exported), "--out", str(tmp_path / "out"), "--views", "2",
                     "--no-progress"]) == 0
    for vid in (0, 1):
        depth = read_pfm(tmp_path / "out" / "ws" / "depth" / f"{vid:08d}.pfm")
        assert depth.shape == (96, 160) and np.all(depth > 0)
