"""COLMAP's file formats: sparse models (binary and text), dense arrays and view lists, camera
models. Held to pycolmap (COLMAP's own code) wherever it can write or read the same thing."""

from __future__ import annotations

import re
import struct

import numpy as np
import pytest

from ucsnet_deploy.colmap.cameras import (intrinsic_matrix, is_uniform_resize, normalised_points, project, rescaled,
                                         undistort_image)
from ucsnet_deploy.common.errors import ScanError
from ucsnet_deploy.formats.colmap_dense import (read_array, read_fusion_cfg, read_patch_match_cfg, write_array,
                                                write_fusion_cfg, write_patch_match_cfg)
from ucsnet_deploy.formats.colmap_model import (CAMERA_MODELS, ColmapCamera, qvec_to_rotation, read_model,
                                                rotation_to_qvec, write_model)

pycolmap = pytest.importorskip("pycolmap", reason="pycolmap (the test extra) is needed to hold the formats "
                                                  "to COLMAP's own reader and writer")


@pytest.fixture(scope="module")
def colmap_models(tmp_path_factory):
    """A model pycolmap synthesised and wrote both ways (two cameras, a few images and points)."""
    opt = pycolmap.SyntheticDatasetOptions()
    opt.num_rigs, opt.num_cameras_per_rig, opt.num_frames_per_rig, opt.num_points3D = 2, 1, 3, 40
    pycolmap.set_random_seed(3)
    rec = pycolmap.synthesize_dataset(opt)
    root = tmp_path_factory.mktemp("colmap-models")
    (root / "bin").mkdir()
    (root / "txt").mkdir()
    rec.write_binary(str(root / "bin"))
    rec.write_text(str(root / "txt"))
    return rec, root


def assert_models_equal(a, b):
    assert a.cameras.keys() == b.cameras.keys() and a.images.keys() == b.images.keys()
    assert a.points.keys() == b.points.keys()
    for k, c in a.cameras.items():
        assert (c.model, c.width, c.height) == (b.cameras[k].model, b.cameras[k].width, b.cameras[k].height)
        np.testing.assert_array_equal(c.params, b.cameras[k].params)
    for k, im in a.images.items():
        o = b.images[k]
        assert (im.name, im.camera_id) == (o.name, o.camera_id)
        np.testing.assert_array_equal(im.qvec, o.qvec)
        np.testing.assert_array_equal(im.tvec, o.tvec)
        np.testing.assert_array_equal(im.xys, o.xys)
        np.testing.assert_array_equal(im.point3D_ids, o.point3D_ids)
    for k, p in a.points.items():
        o = b.points[k]
        np.testing.assert_array_equal(p.xyz, o.xyz)
        np.testing.assert_array_equal(p.rgb, o.rgb)
        np.testing.assert_array_equal(p.image_ids, o.image_ids)
        np.testing.assert_array_equal(p.point2D_idxs, o.point2D_idxs)


# --------------------------------------------------------------------------------------------
# Sparse models


def test_binary_and_text_models_of_pycolmap_read_the_same(colmap_models):
    rec, root = colmap_models
    a, b = read_model(root / "bin"), read_model(root / "txt")
    assert len(a.images) == rec.num_images() and len(a.points) == rec.num_points3D() > 0
    assert any((im.point3D_ids == -1).any() for im in a.images.values())  # unobserved 2D points too
    assert_models_equal(a, b)


def test_poses_read_are_pycolmaps_world_to_camera(colmap_models):
    rec, root = colmap_models
    model = read_model(root / "bin")
    for iid, im in model.images.items():
        expected = rec.images[iid].cam_from_world().matrix()
        np.testing.assert_allclose(im.extrinsic[:3], expected, atol=1e-12)
    for pid, p in model.points.items():
        np.testing.assert_array_equal(p.xyz, rec.points3D[pid].xyz)


def test_binary_writer_writes_pycolmaps_bytes(colmap_models, tmp_path):
    _, root = colmap_models
    write_model(tmp_path, read_model(root / "bin"))
    for name in ("cameras.bin", "images.bin", "points3D.bin"):
        assert (tmp_path / name).read_bytes() == (root / "bin" / name).read_bytes(), name


def test_text_written_is_read_back_by_pycolmap_and_by_us(colmap_models, tmp_path):
    rec, root = colmap_models
    model = read_model(root / "bin")
    write_model(tmp_path, model, binary=False)
    again = pycolmap.Reconstruction(str(tmp_path))
    assert again.num_points3D() == rec.num_points3D() and again.num_images() == rec.num_images()
    for iid in model.images:
        np.testing.assert_allclose(again.images[iid].cam_from_world().matrix(),
                                   rec.images[iid].cam_from_world().matrix(), atol=1e-12)
    assert_models_equal(read_model(tmp_path), model)


def test_every_camera_model_has_pycolmaps_id_name_and_parameter_count():
    names = {m.name: int(m.value) for m in pycolmap.CameraModelId.__members__.values() if int(m.value) >= 0}
    assert names == {m.name: m.model_id for m in CAMERA_MODELS.values()}
    for m in CAMERA_MODELS.values():
        cam = pycolmap.Camera.create_from_model_id(1, getattr(pycolmap.CameraModelId, m.name), 100.0, 64, 48)
        assert len(cam.params) == len(m.params), m.name


@pytest.mark.parametrize("model", [m for m in CAMERA_MODELS.values() if m.name != "EQUIRECTANGULAR"],
                         ids=lambda m: m.name)
def test_projection_of_every_model_matches_pycolmap(model):
    params = _camera_params(model)
    n, lead = len(model.params), 1 if model.params[0] == "f" else 2
    rng = np.random.default_rng(model.model_id + 1000)
    if n > lead + 2:
        assert np.any(params[lead + 2:] != 0)  # the distortion terms are exercised
    X = np.column_stack([rng.uniform(-0.6, 0.6, 200), rng.uniform(-0.5, 0.5, 200), np.ones(200)])
    expected = pycolmap.Camera(model=model.name, width=640, height=480, params=params).img_from_cam(X)
    u, v = project(ColmapCamera(1, model.name, 640, 480, params), X[:, 0], X[:, 1])
    np.testing.assert_allclose(np.column_stack([u, v]), expected, atol=1e-8)


def _camera_params(model, lead_values=(500.0, 520.0)):
    """Parameters of ``model`` with a distortion that is exercised."""
    rng = np.random.default_rng(model.model_id)
    n = len(model.params)
    params = np.zeros(n)
    lead = 1 if model.params[0] == "f" else 2
    params[:lead] = lead_values[:lead]
    params[lead:lead + 2] = [320.5, 240.5]
    params[lead + 2:] = rng.uniform(-0.05, 0.05, n - lead - 2)
    if model.name == "EUCM":
        params[-2:] = [0.6, 1.1]
    if model.name == "FOV":
        params[-1] = 0.9
    return params


PERSPECTIVE = [m for m in CAMERA_MODELS.values() if m.name != "EQUIRECTANGULAR"]


@pytest.mark.parametrize("model", PERSPECTIVE, ids=lambda m: m.name)
@pytest.mark.parametrize("size", [(320, 240), (321, 241), (1280, 960)])
def test_a_camera_rescaled_to_its_resized_image_is_pycolmaps_rescale(model, size):
    """As COLMAP rescales, except a single-focal camera resized by other factors across and down
    (640x480 to 321x241), which COLMAP gives their mean: that one is the next test's."""
    params = _camera_params(model)
    theirs = pycolmap.Camera(model=model.name, width=640, height=480, params=params)
    theirs.rescale(*size)
    ours = rescaled(ColmapCamera(1, model.name, 640, 480, params), *size)
    assert (ours.width, ours.height) == (theirs.width, theirs.height) == size
    if model.params[0] == "f" and size[0] / 640 != size[1] / 480:
        assert ours.model != model.name
        return
    assert ours.model == model.name
    np.testing.assert_allclose(ours.params, theirs.params, rtol=1e-15)


@pytest.mark.parametrize("model", PERSPECTIVE, ids=lambda m: m.name)
@pytest.mark.parametrize("own, size", [((640, 480), (321, 241)), ((161, 121), (80, 60)), ((4000, 2667), (2000, 1334)),
                                       ((640, 480), (320, 240))])
def test_a_rescaled_camera_puts_every_ray_where_the_resize_moved_its_pixel(model, own, size):
    """Resizing an image moves the pixel a ray hits from (u, v) to (u sx, v sy) in COLMAP's pixels
    (corner at 0): the rescaled camera must project there, for one focal length or two, checked
    with pycolmap's own projection of the camera it is (a single-focal one resized by other factors
    becomes its two-focal twin, which COLMAP's rescale, taking the mean factor, is not)."""
    params = _camera_params(model) * np.r_[np.full(3 if model.params[0] == "f" else 4, own[0] / 640),
                                          np.ones(len(model.params) - (3 if model.params[0] == "f" else 4))]
    cam = ColmapCamera(1, model.name, *own, params)
    rng = np.random.default_rng(7)
    rays = np.column_stack([rng.uniform(-0.5, 0.5, 300), rng.uniform(-0.4, 0.4, 300)])
    u, v = project(cam, rays[:, 0], rays[:, 1])
    sx, sy = size[0] / own[0], size[1] / own[1]
    ours = rescaled(cam, *size)
    theirs = pycolmap.Camera(model=ours.model, width=ours.width, height=ours.height, params=ours.params)
    moved = theirs.img_from_cam(np.column_stack([rays, np.ones(len(rays))]))
    np.testing.assert_allclose(moved, np.column_stack([u * sx, v * sy]), atol=1e-9, rtol=0)
    np.testing.assert_allclose(np.column_stack(project(ours, rays[:, 0], rays[:, 1])), moved, atol=1e-9, rtol=0)
    if model.params[0] == "f" and sx != sy:
        colmaps = pycolmap.Camera(model=model.name, width=own[0], height=own[1], params=params)
        colmaps.rescale(*size)  # the mean factor: off the moved pixels (what this toolkit does not do)
        off = colmaps.img_from_cam(np.column_stack([rays, np.ones(len(rays))])) - moved
        assert np.abs(off).max() > 1e-3


@pytest.mark.parametrize("model", PERSPECTIVE, ids=lambda m: m.name)
def test_normalised_points_invert_the_projection_of_every_model_as_pycolmap_does(model):
    rng = np.random.default_rng(model.model_id)
    params = _camera_params(model)
    cam = ColmapCamera(1, model.name, 640, 480, params)
    x, y = rng.uniform(-0.6, 0.6, 200), rng.uniform(-0.5, 0.5, 200)
    u, v = project(cam, x, y)
    xs, ys, ok = normalised_points(cam, u, v)
    assert ok.all()
    np.testing.assert_allclose(np.column_stack([xs, ys]), np.column_stack([x, y]), atol=1e-9)
    theirs = pycolmap.Camera(model=model.name, width=640, height=480, params=params).cam_from_img(
        np.column_stack([u, v]))
    np.testing.assert_allclose(np.column_stack([xs, ys]), theirs, atol=1e-6)


@pytest.mark.parametrize("camera, image, uniform", [
    ((320, 240), (160, 120), True), ((321, 241), (160, 120), True), ((320, 240), (640, 480), True),
    ((320, 240), (320, 240), False), ((320, 240), (160, 80), False), ((320, 240), (161, 119), False),
    # Near 1: a crop (4000x3000 of 4032x3024 is 0.992 on both sides), not a resize; 0.9 is one.
    ((4032, 3024), (4000, 3000), False), ((160, 120), (152, 114), False), ((160, 120), (144, 108), True),
    ((160, 120), (176, 132), True), ((160, 120), (168, 126), False)])
def test_a_resize_is_uniform_where_one_factor_gives_both_sides_within_half_a_pixel(camera, image, uniform):
    assert is_uniform_resize(camera, image) == uniform


def test_quaternion_round_trip_over_all_angles():
    rng = np.random.default_rng(0)
    for q in rng.standard_normal((200, 4)):
        q /= np.linalg.norm(q)
        q = q if q[0] >= 0 else -q
        R = qvec_to_rotation(q)
        np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
        np.testing.assert_allclose(rotation_to_qvec(R), q, atol=1e-9)
    # A half turn (w = 0) has no stable trace-based form.
    np.testing.assert_allclose(np.abs(rotation_to_qvec(np.diag([1.0, -1.0, -1.0]))), [0, 1, 0, 0], atol=1e-12)


# --------------------------------------------------------------------------------------------
# Corrupt and unknown models


def copy_model(src, dst):
    dst.mkdir()
    for f in src.iterdir():
        (dst / f.name).write_bytes(f.read_bytes())
    return dst


def error_of(path) -> str:
    with pytest.raises(ScanError) as info:
        read_model(path)
    return str(info.value)


def test_truncated_binary_names_the_file_and_byte_offset(colmap_models, tmp_path):
    m = copy_model(colmap_models[1] / "bin", tmp_path / "m")
    data = (m / "images.bin").read_bytes()
    (m / "images.bin").write_bytes(data[:len(data) - 10])
    msg = error_of(m)
    offset = int(re.search(r"images\.bin \(byte (\d+)\)", msg).group(1))
    assert "truncated" in msg and 0 < offset < len(data) - 10, msg


def test_unknown_camera_model_id_is_refused_with_its_offset(colmap_models, tmp_path):
    m = copy_model(colmap_models[1] / "bin", tmp_path / "m")
    data = bytearray((m / "cameras.bin").read_bytes())
    struct.pack_into("<i", data, 8 + 4, 99)  # the first camera's model id
    (m / "cameras.bin").write_bytes(bytes(data))
    msg = error_of(m)
    assert f"{m / 'cameras.bin'} (byte 12)" in msg and "unknown camera model id 99" in msg, msg


def test_trailing_bytes_are_refused(colmap_models, tmp_path):
    m = copy_model(colmap_models[1] / "bin", tmp_path / "m")
    size = len((m / "points3D.bin").read_bytes())
    with open(m / "points3D.bin", "ab") as f:
        f.write(b"\0" * 5)
    msg = error_of(m)
    assert f"points3D.bin (byte {size})" in msg and "trailing data" in msg, msg


def test_absurd_count_is_refused_before_reading(colmap_models, tmp_path):
    m = copy_model(colmap_models[1] / "bin", tmp_path / "m")
    data = bytearray((m / "points3D.bin").read_bytes())
    struct.pack_into("<Q", data, 0, 1 << 40)
    (m / "points3D.bin").write_bytes(bytes(data))
    assert "points3D.bin (byte 0)" in error_of(m)


TEXT_CAMERAS = "# comment\n1 PINHOLE 640 480 500 500 320 240\n"
TEXT_IMAGES = "1 1 0 0 0 0 0 0 1 a.png\n10 20 -1\n"
TEXT_POINTS = "# none\n"


def text_model(tmp_path, cameras=TEXT_CAMERAS, images=TEXT_IMAGES, points=TEXT_POINTS):
    m = tmp_path / "t"
    m.mkdir(exist_ok=True)
    (m / "cameras.txt").write_text(cameras)
    (m / "images.txt").write_text(images)
    (m / "points3D.txt").write_text(points)
    return m


@pytest.mark.parametrize("cameras, line, expected", [
    ("# c\n1 PINHOLE 640 480 500 500 320\n", 2, "takes 4 parameters"),
    ("1 NOT_A_MODEL 640 480 1 2 3\n", 1, "unknown camera model 'NOT_A_MODEL'"),
    ("\n\n1 PINHOLE 0 480 500 500 320 240\n", 3, "positive WIDTH and HEIGHT"),
    ("1 PINHOLE 640 480 500 abc 320 240\n", 1, "expected a number"),
])
def test_text_camera_errors_name_the_line(tmp_path, cameras, line, expected):
    m = text_model(tmp_path, cameras=cameras)
    msg = error_of(m)
    assert f"{m / 'cameras.txt'}:{line}:" in msg and expected in msg, msg


def test_text_image_errors_name_the_line(tmp_path):
    m = text_model(tmp_path, images="# h\n1 1 0 0 0 0 0 0 1 a.png\n10 20\n")
    assert f"{m / 'images.txt'}:3:" in error_of(m)
    m = text_model(tmp_path, images="1 1 0 0 0 0 0 0 7 a.png\n\n")
    msg = error_of(m)
    assert f"{m / 'images.txt'}:1:" in msg and "camera 7" in msg, msg


def test_text_image_without_points_may_end_the_file(tmp_path):
    model = read_model(text_model(tmp_path, images="1 1 0 0 0 0 0 0 1 a.png\n\n2 1 0 0 0 1 0 0 1 b.png"))
    assert [im.name for im in model.images.values()] == ["a.png", "b.png"]
    assert len(model.images[1].xys) == 0 and len(model.images[2].xys) == 0


ESCAPING_NAMES = ["/tmp/victim.jpg", "../../victim.jpg", "sub/../../victim.jpg", "..\\victim.jpg",
                  "C:/Users/me/victim.jpg", "\\\\server\\share\\v.jpg"]


@pytest.mark.parametrize("name", ESCAPING_NAMES)
def test_an_image_name_reaching_outside_the_images_folder_is_refused_where_it_is_read(tmp_path, name):
    # Images are read, and written back (ucs-run --colmap-output), under the model's names.
    m = text_model(tmp_path, images=f"# h\n1 1 0 0 0 0 0 0 1 {name}\n\n")
    msg = error_of(m)
    assert f"{m / 'images.txt'}:2:" in msg and repr(name) in msg and "inside the images folder" in msg, msg
    b = tmp_path / "b"
    model = read_model(text_model(tmp_path, images="1 1 0 0 0 0 0 0 1 a.png\n\n"))
    model.images[1].name = name
    write_model(b, model, binary=True)
    msg = error_of(b)
    assert f"{b / 'images.bin'} (byte " in msg and repr(name) in msg, msg


def test_image_names_in_subfolders_and_with_dots_are_read(tmp_path):
    names = ["sub/a.png", "x..y.png", "./b.png", ".hidden/c.png", "x:1.png", "ab:/c.png"]
    images = "".join(f"{k + 1} 1 0 0 0 0 0 0 1 {n}\n\n" for k, n in enumerate(names))
    assert [im.name for im in read_model(text_model(tmp_path, images=images)).images.values()] == names


def test_track_naming_an_unknown_image_is_refused(tmp_path):
    m = text_model(tmp_path, points="5 0 0 1 255 0 0 0.5 1 0 9 0\n")
    msg = error_of(m)
    assert f"{m / 'points3D.txt'}:1:" in msg and "image 9" in msg, msg


# --------------------------------------------------------------------------------------------
# Dense arrays and view lists


def test_depth_and_normal_maps_round_trip_through_pycolmap(tmp_path):
    rng = np.random.default_rng(1)
    depth = rng.uniform(1, 5, (5, 7)).astype(np.float32)
    normals = rng.standard_normal((5, 7, 3)).astype(np.float32)
    write_array(tmp_path / "d.bin", depth)
    write_array(tmp_path / "n.bin", normals)
    d, n = pycolmap.DepthMap(), pycolmap.NormalMap()
    d.read(str(tmp_path / "d.bin"))
    n.read(str(tmp_path / "n.bin"))
    np.testing.assert_array_equal(d.to_array(), depth)
    np.testing.assert_array_equal(n.to_array(), normals)
    pycolmap.NormalMap.from_array(normals[::-1].copy()).write(str(tmp_path / "n2.bin"))
    np.testing.assert_array_equal(read_array(tmp_path / "n2.bin"), normals[::-1])
    assert (tmp_path / "d.bin").read_bytes().startswith(b"7&5&1&")


@pytest.mark.parametrize("data, expected", [
    (b"7&5&1" + b"\0" * 140, "bad header"),
    (b"2&2&1&" + b"\0" * 15, "truncated"),
    (b"2&2&1&" + b"\0" * 17, "trailing data"),
])
def test_bad_dense_arrays_name_the_file(tmp_path, data, expected):
    (tmp_path / "x.bin").write_bytes(data)
    with pytest.raises(ScanError, match=re.escape(str(tmp_path / "x.bin")) + ".*" + expected):
        read_array(tmp_path / "x.bin")


def test_fusion_and_patch_match_cfg_round_trip(tmp_path):
    write_fusion_cfg(tmp_path / "fusion.cfg", ["a.jpg", "sub/b.jpg"])
    assert read_fusion_cfg(tmp_path / "fusion.cfg") == ["a.jpg", "sub/b.jpg"]
    entries = [("a.jpg", ["b.jpg", "c.jpg"]), ("b.jpg", "__auto__")]
    write_patch_match_cfg(tmp_path / "pm.cfg", entries)
    assert (tmp_path / "pm.cfg").read_text() == "a.jpg\nb.jpg, c.jpg\nb.jpg\n__auto__\n"
    assert read_patch_match_cfg(tmp_path / "pm.cfg") == entries


# --------------------------------------------------------------------------------------------
# Undistortion


def test_undistorted_opencv_image_is_the_pinhole_image_opencv_distorts():
    """An image made by distorting a pinhole image with OpenCV's own inverse model comes back."""
    import cv2

    w, h = 320, 240
    params = np.array([300.0, 310.0, 160.5, 120.5, -0.25, 0.08, 0.002, -0.001])
    cam = ColmapCamera(1, "OPENCV", w, h, params)
    K = intrinsic_matrix(cam)
    rng = np.random.default_rng(0)
    pinhole = cv2.resize(rng.uniform(0, 255, (h // 8, w // 8, 3)).astype(np.float32), (w, h),
                         interpolation=cv2.INTER_CUBIC)
    # Each distorted pixel shows the pinhole image where OpenCV undistorts it to.
    u, v = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
    und = cv2.undistortPoints(np.stack([u, v], -1).reshape(-1, 1, 2), K, params[4:], P=K).reshape(h, w, 2)
    distorted = cv2.remap(pinhole, und[..., 0].astype(np.float32), und[..., 1].astype(np.float32),
                          cv2.INTER_CUBIC)
    back = undistort_image(distorted, cam)
    inner = (slice(30, h - 30), slice(40, w - 40))
    err = np.abs(back[inner] - pinhole[inner]).mean()
    moved = np.abs(distorted[inner] - pinhole[inner]).mean()
    assert err < 0.1 * moved and err < 2.0, (err, moved)
