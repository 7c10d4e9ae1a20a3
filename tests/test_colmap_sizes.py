"""``ucs-colmap`` on views of several sizes: photos of two sizes of one scene through structure
from motion (one camera per size, each view's cam file fitting pycolmap's own model), a COLMAP
model with cameras of two sizes (each view its own size), the rule for images resized after the
reconstruction per camera size, and intrinsics of one size refused for photos of two."""

from __future__ import annotations

import json
import shutil
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from shared_support import bundled_export
from ucsnet_deploy.colmap import cli as colmap_cli
from ucsnet_deploy.colmap.sfm import SfmOptions, registration_warning
from ucsnet_deploy.formats.colmap_model import (ColmapCamera, ColmapImage, ColmapPoint, SparseModel, read_model,
                                                rotation_to_qvec, write_model)
from ucsnet_deploy.formats.mvsnet import read_cam
from ucsnet_deploy.synth.scene import synthesize

from test_colmap_hostile2 import base  # noqa: F401 (the fixture: a generated 160x128 scene and its points)
from test_colmap_hostile2 import H, NAMES, W, converted, refused

# --------------------------------------------------------------------------------------------
# Structure from motion on photos of two sizes

SFM_VIEWS, SFM_SIZE, SFM_SEED = 8, (320, 240), 3
#: The views whose photo is a portrait centre crop (its camera: the principal point at its
#: centre, as the landscape one's, which SfM keeps in place).
PORTRAIT, CROP = (1, 4, 6), (70, 250)


def photo_size(path: Path) -> tuple[int, int]:
    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    return img.shape[1], img.shape[0]


@pytest.fixture(scope="module")
def sfm(tmp_path_factory):
    """A generated scene's views, three of them portrait crops, through ``ucs-colmap``'s SfM;
    the model pycolmap made kept aside (a copy of what ``run_sfm`` wrote), and what was said."""
    pycolmap = pytest.importorskip("pycolmap", reason="structure from motion needs pycolmap (the test extra)")
    root = tmp_path_factory.mktemp("colmap-sizes-sfm")
    synthesize(root / "truth", seed=SFM_SEED, views=SFM_VIEWS, width=SFM_SIZE[0], height=SFM_SIZE[1],
               image_format="png")
    (root / "photos").mkdir()
    for i in range(SFM_VIEWS):
        img = cv2.imread(str(root / "truth" / "images" / f"{i:08d}.png"))
        cv2.imwrite(str(root / "photos" / f"p{i}.png"), img[:, CROP[0]:CROP[1]] if i in PORTRAIT else img)
    real = colmap_cli.run_sfm

    def keeping(*args, **kwargs):
        model_dir, registered = real(*args, **kwargs)
        shutil.copytree(model_dir, root / "sfm_model")
        return model_dir, registered

    said = []
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(colmap_cli, "run_sfm", keeping)
        info = colmap_cli.convert_source(root / "photos", root / "scan", options=SfmOptions(threads=2),
                                         log=said.append)
    return root, pycolmap.Reconstruction(str(root / "sfm_model")), info, said


def test_photos_of_two_sizes_all_register_with_one_camera_per_size(sfm):
    root, rec, info, said = sfm
    assert info["registered"] == SFM_VIEWS and info["views"] == SFM_VIEWS, info
    landscape = (SFM_SIZE[0], SFM_SIZE[1])
    portrait = (CROP[1] - CROP[0], SFM_SIZE[1])
    assert f"{SFM_VIEWS} photos ({SFM_VIEWS - len(PORTRAIT)} at {landscape[0]}x{landscape[1]}, {len(PORTRAIT)} at " \
           f"{portrait[0]}x{portrait[1]}) in {root / 'photos'}" in said, said
    assert sorted((c.width, c.height) for c in rec.cameras.values()) == sorted([landscape, portrait])
    for im in rec.images.values():
        cam = rec.cameras[im.camera_id]
        assert (cam.width, cam.height) == photo_size(root / "photos" / im.name), im.name
    by_camera = {}
    for im in rec.images.values():
        by_camera.setdefault(im.camera_id, set()).add(int(im.name[1:-4]) in PORTRAIT)
    assert sorted(map(sorted, by_camera.values())) == [[False], [True]]  # each camera: one kind of photo
    # The focal length calibrated per camera is near the rig's (50 degrees across the landscape
    # photo; the portrait crop keeps its pixels' scale).
    true_f = SFM_SIZE[0] / 2 / np.tan(np.radians(25))
    for cam in rec.cameras.values():
        assert abs(cam.params[0] / true_f - 1) < 0.05, cam


def test_each_view_s_cam_file_reprojects_the_sfm_model_s_points_into_its_written_image(sfm):
    """Against pycolmap's model: each observation, undistorted by pycolmap (``cam_from_img``) onto
    the pinhole of its camera's focal length and principal point, is where the scan's cam file puts
    its 3D point; and the written image shows there what the photo shows at the observation."""
    root, rec, _, _ = sfm
    by_name = {im.name: im for im in rec.images.values()}
    meta = json.loads((root / "scan" / "views.json").read_text())
    errors, diffs, control = [], [], []
    for r in meta["views"]:
        im = by_name[r["name"]]
        cam = rec.cameras[im.camera_id]
        written = cv2.imread(str(root / "scan" / "images" / r["file"]), cv2.IMREAD_GRAYSCALE)
        assert (written.shape[1], written.shape[0]) == (cam.width, cam.height), r
        photo = cv2.imread(str(root / "photos" / im.name), cv2.IMREAD_GRAYSCALE)
        scan_cam = read_cam(root / "scan" / "cams" / f"{r['id']:08d}_cam.txt")
        obs = [p for p in im.points2D if p.has_point3D()]
        assert len(obs) > 50, r
        xy = np.array([p.xy for p in obs])
        X = np.array([rec.points3D[p.point3D_id].xyz for p in obs])
        xc = X @ scan_cam.extrinsic[:3, :3].T + scan_cam.extrinsic[:3, 3]
        uv = xc @ scan_cam.intrinsic.T
        uv = uv[:, :2] / uv[:, 2:]
        f, cx, cy = cam.params[:3]  # SIMPLE_RADIAL: f, cx, cy, k (COLMAP pixels)
        normal = cam.cam_from_img(xy)
        expected = np.column_stack([f * normal[:, 0] + cx, f * normal[:, 1] + cy]) - 0.5  # pixel centres at 0
        errors.append(np.hypot(*(uv - expected).T))
        for (u, v), (a, b) in zip(uv, xy - 0.5):
            if 6 <= u < cam.width - 7 and 6 <= v < cam.height - 7:
                here = cv2.getRectSubPix(written, (9, 9), (float(u), float(v))).astype(np.float64)
                there = cv2.getRectSubPix(photo, (9, 9), (float(a), float(b))).astype(np.float64)
                beside = cv2.getRectSubPix(written, (9, 9), (float(u) + 2, float(v))).astype(np.float64)
                diffs.append(np.abs(here - there).mean())
                control.append(np.abs(beside - there).mean())
    errors = np.concatenate(errors)
    print(f"{errors.size} observations: median {np.median(errors):.3f} px, 95th percentile "
          f"{np.percentile(errors, 95):.3f} px; patch difference {np.median(diffs):.2f}, 2 px aside "
          f"{np.median(control):.2f}")
    assert np.median(errors) < 0.5 and np.percentile(errors, 95) < 1.5
    assert np.median(diffs) < 0.5 * np.median(control)


def test_the_scan_s_sparse_model_gives_each_view_a_camera_of_its_image_s_size(sfm):
    pycolmap = pytest.importorskip("pycolmap")
    root, _, _, _ = sfm
    scan_rec = pycolmap.Reconstruction(str(root / "scan" / "sparse"))
    assert len(scan_rec.cameras) == 2
    for im in scan_rec.images.values():
        cam = scan_rec.cameras[im.camera_id]
        assert (cam.width, cam.height) == photo_size(root / "scan" / "images" / im.name), im.name


def test_ucs_run_takes_the_scan_of_two_sizes_and_colmap_fuses_its_workspace_onto_its_cloud(sfm, tmp_path_factory):
    """The scan of photos of two sizes through ``ucs-run --fuse --colmap-output`` (the bundled
    weights): every view is run at its own size, each has fused points, and COLMAP's own fusion
    of the written workspace (its cameras of two sizes) lies on ``ucs-run``'s cloud."""
    from ucsnet_deploy.formats.pfm import read_pfm
    from ucsnet_deploy.formats.ply import read_ply
    from ucsnet_deploy.runtime import cli as run_cli

    from test_colmap_sfm import fused_points, nearest_distances

    root, rec, _, _ = sfm
    (root / "export").symlink_to(bundled_export(tmp_path_factory))
    assert run_cli.main([str(root / "scan"), "--model", str(root / "export"), "--out", str(root / "runs"),
                         "--views", "3", "--fuse", "--colmap-output", "--no-progress", "--threads", "2"]) == 0
    out = root / "runs" / "scan"
    report = json.loads((out / "report.json").read_text())
    views = json.loads((root / "scan" / "views.json").read_text())["views"]
    portrait = {v["id"] for v in views if int(Path(v["name"]).stem[1:]) in PORTRAIT}
    sizes = {v["id"]: tuple(v["size"]) for v in report["views"]}
    assert len(portrait) == len(PORTRAIT) and len(sizes) == SFM_VIEWS, (portrait, sizes)
    assert all(w < h for v, (w, h) in sizes.items() if v in portrait), sizes
    assert all(w > h for v, (w, h) in sizes.items() if v not in portrait), sizes
    kept = report["fusion"]["kept_per_view"]
    assert all(kept[f"{v:08d}"] > 500 for v in sizes), kept
    ws = out / "colmap"
    cams = pycolmap_cameras(ws / "sparse")
    assert sorted({c for c in cams.values()}) == sorted({sizes[v] for v in sizes}), cams
    theirs = fused_points(ws)
    ours, _ = read_ply(out / "fused.ply")
    depth = np.median([np.median(read_pfm(out / "depth" / f"{v:08d}.pfm")) for v in sizes])
    d = nearest_distances(theirs, ours) / depth
    assert len(theirs) > 1000 and np.median(d) < 0.005 and np.percentile(d, 90) < 0.02, \
        (len(theirs), np.median(d), np.percentile(d, 90))


def pycolmap_cameras(model_dir: Path) -> dict:
    """Image name -> its camera's (width, height), as pycolmap reads the model."""
    import pycolmap

    rec = pycolmap.Reconstruction(str(model_dir))
    return {im.name: (rec.cameras[im.camera_id].width, rec.cameras[im.camera_id].height)
            for im in rec.images.values()}


# --------------------------------------------------------------------------------------------
# A COLMAP model with cameras of two sizes

#: The portrait views: the middle columns of the generated 160x128 views, camera 2, distorted.
TALL = (1, 3)
LEFT = 32
TALL_W = 96
DISTORTION = (-0.05, 0.01, 0.001, -0.001)  # OPENCV k1 k2 p1 p2


def two_size_model(base, binary=True):
    """``(model, images)``: a model of ``base``'s scene where views 0 and 2 are camera 1 (PINHOLE
    160x128) and views 1 and 3 camera 2 (OPENCV 96x128, the middle columns), every 2D point where
    pycolmap's camera projects its point; ``images``: name -> BGR image (the crops for camera 2)."""
    pycolmap = pytest.importorskip("pycolmap")
    root, m, cams = base
    fx, fy, cx, cy = m.camera
    cameras = {1: ColmapCamera(1, "PINHOLE", W, H, np.array([fx, fy, cx, cy])),
               2: ColmapCamera(2, "OPENCV", TALL_W, H, np.array([fx, fy, cx - LEFT, cy, *DISTORTION]))}
    theirs = {cid: pycolmap.Camera(model=c.model, width=c.width, height=c.height, params=c.params)
              for cid, c in cameras.items()}
    xyz = np.array([X for X, _ in m.points])
    images, tracks, pictures = {}, {j + 1: [] for j in range(len(xyz))}, {}
    for i, cam in enumerate(cams):
        cid = 2 if i in TALL else 1
        xc = xyz @ cam.extrinsic[:3, :3].T + cam.extrinsic[:3, 3]
        uv = theirs[cid].img_from_cam(xc)
        inside = (xc[:, 2] > 0) & (uv[:, 0] >= 0) & (uv[:, 0] <= cameras[cid].width) & (uv[:, 1] >= 0) \
            & (uv[:, 1] <= H)
        pids = np.flatnonzero(inside) + 1
        for k, pid in enumerate(pids):
            tracks[int(pid)].append((i + 1, k))
        images[i + 1] = ColmapImage(i + 1, rotation_to_qvec(cam.extrinsic[:3, :3]), cam.extrinsic[:3, 3].copy(),
                                    cid, NAMES[i].replace(".jpg", ".png"), uv[inside], pids.astype(np.int64))
        img = cv2.imread(str(root / "syn" / "images" / f"{i:08d}.jpg"))
        pictures[images[i + 1].name] = img[:, LEFT:LEFT + TALL_W].copy() if cid == 2 else img
    points = {pid: ColmapPoint(pid, xyz[pid - 1], np.array([128, 128, 128], np.uint8), 0.5,
                               np.array([t[0] for t in track], np.int64), np.array([t[1] for t in track], np.int64))
              for pid, track in tracks.items() if track}  # a point no view sees is left out
    return SparseModel(cameras, images, points), pictures


def two_size_workspace(tmp_path, base, binary=True, sizes=None) -> Path:
    """The model and its images as a workspace; ``sizes``: camera id -> the size its images are
    written at (resized), where not the camera's."""
    model, pictures = two_size_model(base)
    ws = tmp_path / "ws"
    write_model(ws / "sparse" / "0", model, binary=binary)
    (ws / "images").mkdir()
    cid_of = {im.name: im.camera_id for im in model.images.values()}
    for name, img in pictures.items():
        size = (sizes or {}).get(cid_of[name])
        cv2.imwrite(str(ws / "images" / name), img if size is None else cv2.resize(img, size,
                                                                                   interpolation=cv2.INTER_AREA))
    return ws


@pytest.mark.parametrize("binary", [True, False])
def test_a_model_with_cameras_of_two_sizes_converts_each_view_at_its_own_size(binary, tmp_path, capsys, base):
    pycolmap = pytest.importorskip("pycolmap")
    model, pictures = two_size_model(base)
    ws = two_size_workspace(tmp_path, base, binary=binary)
    out, _ = converted(capsys, tmp_path, ws)
    meta = json.loads((out / "views.json").read_text())
    assert [r["name"] for r in meta["views"]] == sorted(pictures)
    by_name = {im.name: im for im in model.images.values()}
    for r in meta["views"]:
        im = by_name[r["name"]]
        cam = model.cameras[im.camera_id]
        assert r["camera_id"] == im.camera_id and r["undistorted"] == (cam.model == "OPENCV"), r
        written = cv2.imread(str(out / "images" / r["file"]))
        assert written.shape[:2] == pictures[r["name"]].shape[:2] == (cam.height, cam.width), r
        if cam.model == "PINHOLE":  # copied as it was
            np.testing.assert_array_equal(written, pictures[r["name"]])
        # The cam file against the model: each observation undistorted by pycolmap onto the camera's
        # pinhole (its focal lengths and principal point) is where the cam file puts its point.
        scan_cam = read_cam(out / "cams" / f"{r['id']:08d}_cam.txt")
        X = np.array([model.points[int(p)].xyz for p in im.point3D_ids])
        xc = X @ scan_cam.extrinsic[:3, :3].T + scan_cam.extrinsic[:3, 3]
        uv = xc @ scan_cam.intrinsic.T
        normal = pycolmap.Camera(model=cam.model, width=cam.width, height=cam.height,
                                 params=cam.params).cam_from_img(im.xys)
        fx, fy, cx, cy = cam.params[:4]
        expected = np.column_stack([fx * normal[:, 0] + cx, fy * normal[:, 1] + cy]) - 0.5
        np.testing.assert_allclose(uv[:, :2] / uv[:, 2:], expected, atol=1e-6)
    scan_model = read_model(out / "sparse")
    assert {c.camera_id: (c.width, c.height) for c in scan_model.cameras.values()} == {1: (W, H), 2: (TALL_W, H)}


# --------------------------------------------------------------------------------------------
# Images resized after the reconstruction: the rule per camera size

HALF = {1: (W // 2, H // 2), 2: (TALL_W // 2, H // 2)}


def test_images_of_both_camera_sizes_resized_by_one_factor_take_their_cameras_rescaled_as_pycolmap_does(
        tmp_path, capsys, base):
    pycolmap = pytest.importorskip("pycolmap")
    model, _ = two_size_model(base)
    ws = two_size_workspace(tmp_path, base, sizes=HALF)
    out, err = converted(capsys, tmp_path, ws)
    warned = [s for s in err.splitlines() if s.startswith("warning:") and "resized after the reconstruction" in s]
    assert len(warned) == 2, warned  # one per (camera size, image size)
    for cid, size in HALF.items():
        cam = model.cameras[cid]
        assert sum(f"{size[0]}x{size[1]}" in s and f"{cam.width}x{cam.height}" in s for s in warned) == 1, warned
    meta = json.loads((out / "views.json").read_text())
    by_name = {im.name: im for im in model.images.values()}
    for r in meta["views"]:
        cam = model.cameras[by_name[r["name"]].camera_id]
        assert r["resized_from"] == [cam.width, cam.height], r
        theirs = pycolmap.Camera(model=cam.model, width=cam.width, height=cam.height, params=cam.params)
        theirs.rescale(*HALF[cam.camera_id])
        fx, fy, cx, cy = theirs.params[:4]
        K = read_cam(out / "cams" / f"{r['id']:08d}_cam.txt").intrinsic
        np.testing.assert_allclose(K, [[fx, 0, cx - 0.5], [0, fy, cy - 0.5], [0, 0, 1]], rtol=1e-12, atol=1e-12)
        written = cv2.imread(str(out / "images" / r["file"]))
        assert (written.shape[1], written.shape[0]) == HALF[cam.camera_id], r


@pytest.mark.parametrize("resized", [1, 2])
def test_images_of_one_camera_size_resized_and_of_the_other_not_are_refused_naming_an_image(resized, tmp_path,
                                                                                           capsys, base):
    ws = two_size_workspace(tmp_path, base, sizes={resized: HALF[resized]})
    own = {1: (W, H), 2: (TALL_W, H)}
    kept = 3 - resized
    first_resized = min(n for n, cid in zip(NAMES, [1, 2, 1, 2]) if cid == resized).replace(".jpg", ".png")
    first_kept = min(n for n, cid in zip(NAMES, [1, 2, 1, 2]) if cid == kept).replace(".jpg", ".png")
    size, big, other = HALF[resized], own[resized], own[kept]
    refused(capsys, tmp_path, ws, expect=[str(ws / "images" / first_resized), f"{size[0]}x{size[1]}",
                                          f"{big[0]}x{big[1]}", first_kept, f"{other[0]}x{other[1]}", "resized",
                                          "mistake"])


def test_a_cropped_image_of_a_camera_of_the_second_size_is_refused(tmp_path, capsys, base):
    ws = two_size_workspace(tmp_path, base)
    path = ws / "images" / NAMES[TALL[0]].replace(".jpg", ".png")
    img = cv2.imread(str(path))
    w, h = round(TALL_W * 0.95), round(H * 0.95)
    cv2.imwrite(str(path), img[(H - h) // 2:(H - h) // 2 + h, (TALL_W - w) // 2:(TALL_W - w) // 2 + w])
    refused(capsys, tmp_path, ws, expect=[str(path), f"image is {w}x{h}", f"camera 2 in the model is {TALL_W}x{H}",
                                          "a cropped image is not"])


def test_images_of_one_camera_size_at_two_sizes_are_refused(tmp_path, capsys, base):
    """Both images of camera 2 resized, but by two factors: refused although the rule across camera
    sizes (all resized) holds."""
    ws = two_size_workspace(tmp_path, base, sizes=HALF)
    path = ws / "images" / NAMES[TALL[1]].replace(".jpg", ".png")
    full = two_size_model(base)[1][path.name]
    cv2.imwrite(str(path), cv2.resize(full, (TALL_W // 4, H // 4), interpolation=cv2.INTER_AREA))
    refused(capsys, tmp_path, ws, expect=[str(path), f"{TALL_W // 4}x{H // 4}", NAMES[TALL[0]].replace(".jpg", ".png"),
                                          f"{TALL_W // 2}x{H // 2}", "of one size"])


# --------------------------------------------------------------------------------------------
# Intrinsics of one size, photos of two


def two_size_photos(tmp_path, base, n) -> Path:
    """``n`` of ``base``'s photos, the second a portrait (turned)."""
    folder = tmp_path / "photos"
    folder.mkdir()
    for i in range(n):
        img = cv2.imread(str(base[0] / "syn" / "images" / f"{i % len(NAMES):08d}.jpg"))
        cv2.imwrite(str(folder / f"p{i}.jpg"), cv2.rotate(img, cv2.ROTATE_90_CLOCKWISE) if i == 1 else img)
    return folder


@pytest.mark.parametrize("n", [2, 5])
def test_camera_params_with_photos_of_two_sizes_are_refused_naming_the_option_and_both_sizes(n, tmp_path, capsys,
                                                                                            base, monkeypatch):
    monkeypatch.setitem(sys.modules, "pycolmap", None)  # refused before any work
    folder = two_size_photos(tmp_path, base, n)
    msg, lines = refused(capsys, tmp_path, folder, "--camera-model", "PINHOLE", "--camera-params",
                         ",".join(map(str, base[1].camera)),
                         expect=["--camera-params", str(folder), f"{W}x{H}", f"{H}x{W}", "p1.jpg",
                                 "one camera per size"])
    assert f"{n - 1} at {W}x{H}" in msg and f"1 at {H}x{W}" in msg, msg


def test_camera_params_with_photos_of_two_sizes_exit_non_zero_without_a_traceback(tmp_path, base):
    import subprocess

    folder = two_size_photos(tmp_path, base, 4)
    script = Path(sys.executable).parent / "ucs-colmap"
    cmd = [str(script)] if script.is_file() else [sys.executable, "-c",
                                                  "import sys; from ucsnet_deploy.colmap.cli import main; "
                                                  "sys.exit(main())"]
    done = subprocess.run(cmd + [str(folder), "--out", str(tmp_path / "out"), "--camera-model", "PINHOLE",
                                 "--camera-params", "150,150,80,64"], capture_output=True, text=True, timeout=120)
    assert done.returncode != 0
    assert "Traceback" not in done.stderr and done.stderr.strip().splitlines()[-1].startswith("error: --camera-params")
    assert f"{W}x{H}" in done.stderr and f"{H}x{W}" in done.stderr, done.stderr
    assert not (tmp_path / "out").exists()


def test_two_photos_of_two_sizes_without_intrinsics_are_refused_naming_both(tmp_path, capsys, base):
    folder = two_size_photos(tmp_path, base, 2)
    refused(capsys, tmp_path, folder, expect=[str(folder), f"p0.jpg {W}x{H}", f"p1.jpg {H}x{W}",
                                              "cannot calibrate themselves"])


# --------------------------------------------------------------------------------------------
# Messages of photos of several sizes


def test_the_registration_warning_names_the_sizes_sift_scaled_down_and_those_it_did_not():
    options = SfmOptions(max_image_size=1000)
    warning = registration_warning(2, 9, [(4000, 3000), (640, 480), (3000, 4000)], options)
    assert "only 2 of 9 photos registered" in warning, warning
    assert "SIFT ran on the 4000x3000 and 3000x4000 photos scaled down to 1000 px" in warning, warning
    warning = registration_warning(2, 9, [(640, 480), (480, 640)], options)
    assert "these 640x480 and 480x640 photos were not" in warning, warning
    assert registration_warning(5, 9, [(640, 480), (480, 640)], options) is None


# --------------------------------------------------------------------------------------------
# ucs-run on a converted scan: the sizes views.json states, not the principal point, say whether
# a camera is its image's


def test_a_converted_scan_states_each_view_s_image_size_and_ucs_run_takes_an_off_centre_camera(
        tmp_path, capsys, base, exported, monkeypatch):
    """Camera 2's images are the left 96 columns of the scene's (its principal point 33 % of the
    width off centre, consistent with its points): ucs-colmap converts it and ucs-run runs it,
    since views.json states the size each cam file is for (the principal-point rule, which would
    take it for the camera of another image size, is for scans that state none)."""
    import test_colmap_sizes as this
    from ucsnet_deploy.runtime import cli as run_cli

    monkeypatch.setattr(this, "LEFT", 0)
    out, _ = converted(capsys, tmp_path, two_size_workspace(tmp_path, base))
    meta = json.loads((out / "views.json").read_text())
    for r in meta["views"]:
        assert r["size"] == list(photo_size(out / "images" / r["file"])), r
    off = [read_cam(out / "cams" / f"{r['id']:08d}_cam.txt").intrinsic[0, 2] / r["size"][0] for r in meta["views"]]
    assert max(off) > 0.8, off  # some camera's principal point far right of its centre
    assert run_cli.main([str(out), "--model", str(exported), "--out", str(tmp_path / "runs"), "--views", "3",
                         "--no-progress", "--threads", "2"]) == 0, capsys.readouterr().err


def test_ucs_run_refuses_a_converted_scan_s_image_replaced_by_one_of_another_size_naming_views_json(
        tmp_path, capsys, base, exported):
    from ucsnet_deploy.runtime import cli as run_cli

    out, _ = converted(capsys, tmp_path, two_size_workspace(tmp_path, base))
    meta = json.loads((out / "views.json").read_text())
    r = meta["views"][0]
    path = out / "images" / r["file"]
    img = cv2.imread(str(path))
    cv2.imwrite(str(path), cv2.resize(img, (img.shape[1] * 3 // 4, img.shape[0] * 3 // 4)))
    capsys.readouterr()
    assert run_cli.main([str(out), "--model", str(exported), "--out", str(tmp_path / "runs"), "--views", "3",
                         "--no-progress", "--threads", "2"]) != 0
    err = capsys.readouterr().err
    assert str(path) in err and str(out / "views.json") in err and f"{r['size'][0]}x{r['size'][1]}" in err, err
    assert "Traceback" not in err
