"""Fusion by geometric consistency: ground-truth depth fuses onto the true surfaces, inconsistent
depth is filtered out, normals follow the true surface and face the camera, and fused.ply holds
them in COLMAP's order as other readers (plyfile) see it."""

import numpy as np
import plyfile
import pytest

from ucsnet_deploy.common.errors import UcsError
from ucsnet_deploy.formats.ply import read_ply, write_ply
from ucsnet_deploy.runtime.fusion import FusionSettings, ViewMaps, fuse_views, normal_map
from ucsnet_deploy.synth.rig import ring_rig
from ucsnet_deploy.synth.scene import render_scene


@pytest.fixture(scope="module")
def scene():
    return render_scene(11, views=4, width=160, height=128)


def _maps(scene, depths=None):
    depths = scene.depths if depths is None else depths
    return {i: ViewMaps(depths[i].astype(np.float32), np.ones_like(depths[i], np.float32),
                        scene.intrinsics[i], scene.extrinsics[i], scene.images[i]) for i in range(len(depths))}


def surface_error(points, scene):
    """Per point: the smallest relative difference between its depth in a view and that view's
    ground-truth depth at its projection (inf where it projects into no view)."""
    best = np.full(len(points), np.inf)
    P = np.c_[points.astype(np.float64), np.ones(len(points))].T
    for K, E, gt in zip(scene.intrinsics, scene.extrinsics, scene.depths):
        cam = (E @ P)[:3]
        uv = (K @ cam)[:2] / cam[2]
        u, v = np.rint(uv).astype(int)
        h, w = gt.shape
        inside = (cam[2] > 0) & (u >= 0) & (u < w) & (v >= 0) & (v < h)
        g = np.zeros(len(points))
        g[inside] = gt[v[inside], u[inside]]
        ok = inside & (g > 0)
        rel = np.full(len(points), np.inf)
        rel[ok] = np.abs(cam[2][ok] - g[ok]) / g[ok]
        best = np.minimum(best, rel)
    return best


def _sources(n):
    return {i: [j for j in range(n) if j != i] for i in range(n)}


def test_ground_truth_depth_fuses_onto_the_surfaces(scene):
    # Unpacked as runtime/run.py's _fuse does: the result still reads as (points, colours, kept).
    points, colours, kept = fuse_views(_maps(scene), _sources(4), FusionSettings(min_consistent=1))
    assert len(points) > 0.3 * scene.depths[0].size * 4
    err = surface_error(points, scene)
    assert np.median(err) < 1e-3 and np.percentile(err, 95) < 5e-3
    assert colours.dtype == np.uint8 and colours.shape == points.shape


def test_inconsistent_depth_is_filtered(scene):
    rng = np.random.default_rng(0)
    noisy = scene.depths.copy()
    noisy[0] *= rng.uniform(0.8, 1.2, noisy[0].shape).astype(np.float32)  # view 0 agrees with nobody
    _, _, kept_clean = fuse_views(_maps(scene), _sources(4), FusionSettings(min_consistent=1))
    _, _, kept = fuse_views(_maps(scene, noisy), _sources(4), FusionSettings(min_consistent=1))
    assert kept[0] < 0.1 * kept_clean[0]
    assert kept[1] > 0.8 * kept_clean[1]  # the other views still fuse among themselves


def test_low_confidence_pixels_are_dropped(scene):
    maps = _maps(scene)
    maps[2].confidence[:, : maps[2].confidence.shape[1] // 2] = 0.1
    _, _, kept = fuse_views(maps, _sources(4), FusionSettings(min_consistent=1, min_confidence=0.5))
    _, _, kept_all = fuse_views(_maps(scene), _sources(4), FusionSettings(min_consistent=1))
    assert kept[2] < 0.6 * kept_all[2]


# A sphere in front of a wall, ray cast here by hand: its true normal is known at every point.
SPHERE_CENTRE, SPHERE_RADIUS, WALL_Z = np.array([0.0, 0.0, 600.0]), 120.0, 800.0
W, H = 160, 128


def _cast_sphere_and_wall(K, E):
    """Depth (camera z) of the nearest of the sphere and the wall z = WALL_Z, per pixel."""
    R, t = E[:3, :3], E[:3, 3]
    C = -R.T @ t
    u, v = np.meshgrid(np.arange(W, dtype=float), np.arange(H, dtype=float))
    rays = (np.stack([u, v, np.ones_like(u)], -1) @ np.linalg.inv(K).T) @ R  # world, camera z = 1
    a, b = (rays * rays).sum(-1), rays @ (C - SPHERE_CENTRE)
    disc = b * b - a * (np.sum((C - SPHERE_CENTRE) ** 2) - SPHERE_RADIUS ** 2)
    with np.errstate(invalid="ignore"):
        sphere = np.where(disc >= 0, (-b - np.sqrt(disc)) / a, np.inf)
    return np.minimum(sphere, (WALL_Z - C[2]) / rays[..., 2]).astype(np.float32)


def _true_normals(points):
    """Outward sphere normal for points on the sphere, the wall's (towards the cameras) otherwise."""
    radial = points - SPHERE_CENTRE
    dist = np.linalg.norm(radial, axis=-1, keepdims=True)
    on_sphere = np.abs(dist - SPHERE_RADIUS) < 1.0
    return np.where(on_sphere, radial / dist, [0.0, 0.0, -1.0]), on_sphere[..., 0]


def _angles_deg(a, b):
    return np.degrees(np.arccos(np.clip(np.sum(a * b, -1), -1, 1)))


@pytest.fixture(scope="module")
def sphere_views():
    K, E = ring_rig(5, W, H, distance=600.0, radius=80.0, fov_x_deg=50.0)
    conf = [np.full((H, W), 0.6 + 0.08 * i, np.float32) for i in range(5)]  # tells the views apart
    return {i: ViewMaps(_cast_sphere_and_wall(K[i], E[i]), conf[i], K[i], E[i],
                        np.full((H, W, 3), 10 * i, np.uint8)) for i in range(5)}


def _camera_centre(E):
    return -E[:3, :3].T @ E[:3, 3]


def test_fused_normals_follow_the_true_surface(sphere_views):
    cloud = fuse_views(sphere_views, _sources(5), FusionSettings(min_consistent=1)).cloud
    true, on_sphere = _true_normals(cloud.points.astype(np.float64))
    has = np.linalg.norm(cloud.normals, axis=1) > 0
    assert on_sphere.mean() > 0.1 and (~on_sphere).mean() > 0.1  # both surfaces are in the test
    assert has.mean() > 0.99
    assert np.allclose(np.linalg.norm(cloud.normals[has], axis=1), 1, atol=1e-5)
    ang = _angles_deg(cloud.normals[has].astype(np.float64), true[has])
    assert np.median(ang[on_sphere[has]]) < 2 and np.median(ang[~on_sphere[has]]) < 2
    assert np.percentile(ang, 99) < 5


def test_fused_normals_face_the_reference_camera(sphere_views):
    for ref in (0, 3):
        cloud = fuse_views(sphere_views, {ref: _sources(5)[ref]}, FusionSettings(min_consistent=1)).cloud
        assert len(cloud) > 0.5 * W * H
        towards = _camera_centre(sphere_views[ref].extrinsic) - cloud.points
        facing = np.sum(cloud.normals * towards, axis=1)
        has = np.linalg.norm(cloud.normals, axis=1) > 0
        assert has.mean() > 0.99 and np.all(facing[has] > 0)


def test_normal_map_has_no_normal_across_discontinuities_holes_or_the_border(sphere_views):
    view = sphere_views[0]
    depth = view.depth.copy()
    depth[60, 20] = np.nan  # a hole on the wall
    normals = normal_map(depth, view.intrinsic, view.extrinsic, FusionSettings().normal_max_departure)
    has = np.linalg.norm(normals, axis=-1) > 0
    assert not has[0].any() and not has[-1].any() and not has[:, 0].any() and not has[:, -1].any()
    assert not has[60, 19:22].any() and not has[59:62, 20].any()
    # Pixels whose neighbours lie on the other surface: the sphere's silhouette against the wall.
    h, w = depth.shape
    y, x = np.mgrid[0:h, 0:w]
    rays = np.stack([x * depth, y * depth, depth], -1) @ np.linalg.inv(view.intrinsic).T
    Einv = np.linalg.inv(view.extrinsic)
    points = rays @ Einv[:3, :3].T + Einv[:3, 3]
    true, on_sphere = _true_normals(points)
    edge = np.zeros_like(on_sphere)
    edge[1:-1, 1:-1] = ((on_sphere[1:-1, 1:-1] != on_sphere[1:-1, :-2]) | (on_sphere[1:-1, 1:-1] != on_sphere[1:-1, 2:])
                        | (on_sphere[1:-1, 1:-1] != on_sphere[:-2, 1:-1]) | (on_sphere[1:-1, 1:-1] != on_sphere[2:, 1:-1]))
    assert edge.sum() > 100 and not has[edge].any()
    assert has.mean() > 0.9
    assert np.percentile(_angles_deg(normals[has].astype(np.float64), true[has]), 99.9) < 6


def test_averaging_gives_a_normal_to_points_whose_reference_pixel_has_none(sphere_views):
    view = sphere_views[0]
    fusion = fuse_views(sphere_views, {0: [1, 2, 3, 4]}, FusionSettings(min_consistent=1))
    ref_has = np.linalg.norm(normal_map(view.depth, view.intrinsic, view.extrinsic,
                                        FusionSettings().normal_max_departure), axis=-1) > 0
    border_points = 2 * (W + H) - 4  # all consistent on this scene, none with a reference normal
    assert fusion.kept[0] > 0.9 * W * H and (~ref_has).sum() > border_points
    assert (np.linalg.norm(fusion.cloud.normals, axis=1) == 0).sum() < 0.25 * (~ref_has).sum()


def test_point_confidence_is_the_reference_views_confidence(sphere_views):
    fusion = fuse_views(sphere_views, _sources(5), FusionSettings(min_consistent=1))
    for vid, view in sphere_views.items():
        assert np.sum(fusion.cloud.confidence == view.confidence[0, 0]) == fusion.kept[vid] > 0
    assert len(fusion.cloud.confidence) == len(fusion.cloud.points) == sum(fusion.kept.values())


def test_fused_ply_has_colmap_properties_then_confidence_as_plyfile_reads_it(sphere_views, tmp_path):
    cloud = fuse_views(sphere_views, _sources(5), FusionSettings(min_consistent=1)).cloud
    write_ply(tmp_path / "fused.ply", cloud.points, cloud.colours, cloud.normals, cloud.confidence)
    vertex = plyfile.PlyData.read(str(tmp_path / "fused.ply"))["vertex"]
    assert [p.name for p in vertex.properties] == ["x", "y", "z", "nx", "ny", "nz",
                                                    "red", "green", "blue", "confidence"]
    assert [p.val_dtype for p in vertex.properties] == ["f4"] * 6 + ["u1"] * 3 + ["f4"]
    data = vertex.data
    assert len(data) == len(cloud)
    assert np.array_equal(np.stack([data["nx"], data["ny"], data["nz"]], 1), cloud.normals)
    assert np.array_equal(np.stack([data["red"], data["green"], data["blue"]], 1), cloud.colours)
    assert np.array_equal(data["confidence"], cloud.confidence)
    back = read_ply(tmp_path / "fused.ply")
    for name in ("colours", "normals", "confidence"):
        assert np.array_equal(getattr(back, name), getattr(cloud, name)), name
    # The fusion's float64 points, written as float where float32 holds them (near the origin).
    assert np.array_equal(back.points, cloud.points.astype(np.float32))


def test_a_cloud_far_from_its_frames_origin_is_written_in_double(sphere_views, tmp_path):
    """Georeferenced coordinates (1e8 here, as UTM in millimetres) keep their digits: float32 would
    put the points on a grid of 8 units, a scene of a few hundred across."""
    cloud = fuse_views(sphere_views, _sources(5), FusionSettings(min_consistent=1)).cloud
    far = cloud.points + np.array([1e8, -3e8, 2e7])
    write_ply(tmp_path / "far.ply", far, cloud.colours, cloud.normals, cloud.confidence)
    vertex = plyfile.PlyData.read(str(tmp_path / "far.ply"))["vertex"]
    assert [p.val_dtype for p in vertex.properties][:3] == ["f8"] * 3
    back = read_ply(tmp_path / "far.ply")
    assert back.points.dtype == np.float64 and np.array_equal(back.points, far)
    assert np.array_equal(back.normals, cloud.normals)


def test_ply_round_trip_and_header(tmp_path):
    pts = np.random.default_rng(1).normal(size=(50, 3)).astype(np.float32)
    col = np.random.default_rng(2).integers(0, 255, (50, 3)).astype(np.uint8)
    write_ply(tmp_path / "c.ply", pts, col)
    raw = (tmp_path / "c.ply").read_bytes()
    assert raw.startswith(b"ply\nformat binary_little_endian 1.0\n") and b"element vertex 50\n" in raw
    assert b"nx" not in raw and b"confidence" not in raw
    cloud = read_ply(tmp_path / "c.ply")
    assert np.array_equal(cloud.points, pts) and np.array_equal(cloud.colours, col)
    assert cloud.normals is None and cloud.confidence is None
    p2, c2 = cloud  # as the callers written for the earlier (points, colours) pair unpack it
    assert np.array_equal(p2, pts) and np.array_equal(c2, col)


@pytest.mark.parametrize("text", [False, True], ids=["big-endian", "ascii"])
def test_read_ply_reads_other_writers_files_by_property_name(tmp_path, text):
    rng = np.random.default_rng(3)
    rec = np.empty(20, dtype=[("red", "u1"), ("green", "u1"), ("blue", "u1"), ("x", "f8"), ("y", "f8"),
                              ("z", "f8"), ("nz", "f4"), ("ny", "f4"), ("nx", "f4"), ("intensity", "i4")])
    for name in rec.dtype.names:
        rec[name] = rng.integers(0, 200, 20) if rec.dtype[name].kind in "ui" else rng.normal(size=20)
    path = tmp_path / "other.ply"
    plyfile.PlyData([plyfile.PlyElement.describe(rec, "vertex")], text=text, byte_order=">").write(str(path))
    cloud = read_ply(path)
    assert np.allclose(cloud.points, np.stack([rec["x"], rec["y"], rec["z"]], 1), rtol=1e-6)
    assert np.allclose(cloud.normals, np.stack([rec["nx"], rec["ny"], rec["nz"]], 1), rtol=1e-6)
    assert np.array_equal(cloud.colours, np.stack([rec["red"], rec["green"], rec["blue"]], 1))
    assert cloud.confidence is None


@pytest.mark.parametrize("damage, what", [
    (lambda raw: raw[:-7], "truncated"),
    (lambda raw: raw.replace(b"property float x\n", b"property float q\n"), "'x'"),
    (lambda raw: raw.replace(b"binary_little_endian", b"binary_middle_endian"), "format"),
    (lambda raw: raw.replace(b"end_header\n", b"end_headr\n"), "end_header"),
])
def test_read_ply_bad_file_names_the_file_and_the_problem(tmp_path, damage, what):
    good = tmp_path / "good.ply"
    write_ply(good, np.zeros((4, 3), np.float32), np.zeros((4, 3), np.uint8))
    bad = tmp_path / "bad.ply"
    bad.write_bytes(damage(good.read_bytes()))
    with pytest.raises(UcsError) as exc:
        read_ply(bad)
    assert str(bad) in str(exc.value) and what in str(exc.value)


#: ucs-run's flag of each fusion setting it takes (the others, sources and normal_max_departure,
#: are the API's only)
FUSION_FLAGS = {"max_reprojection_px": "--fuse-reprojection", "max_relative_depth": "--fuse-relative-depth",
                "min_consistent": "--fuse-min-views", "min_confidence": "--fuse-confidence"}
#: Values around each setting's bounds, good and bad
PROBES = [-1, 0, 0.5, 1, 2, 1.5, float("nan"), float("inf")]


def _ucs_run_takes(flag: str, value, capsys) -> bool:
    from ucsnet_deploy.runtime.cli import build_parser

    try:
        build_parser().parse_args(["scan", "--model", "m", "--out", "o", flag, str(value)])
    except SystemExit as exc:
        err = capsys.readouterr().err
        assert exc.code == 2 and f"argument {flag}: expected" in err, err  # a usage error naming the flag
        return False
    return True


def _api_takes(field: str, value) -> bool:
    from ucsnet_deploy import api

    try:
        api._checked_fusion(FusionSettings(**{field: value}), FusionSettings)
    except api.ArgumentError as exc:
        assert str(exc).startswith(f"fusion.{field}: expected "), str(exc)
        return False
    return True


@pytest.mark.parametrize("field", list(FusionSettings.BOUNDS))
def test_fusion_settings_check_holds_the_bounds_that_ucs_run_and_the_api_both_apply(field, capsys):
    """The API's fusion= and ucs-run's --fuse-* options each stated the bounds; now check() holds
    them, and each front end takes exactly what it takes (an int setting: whole numbers only)."""
    from ucsnet_deploy.runtime.fusion import FusionSettingError

    kind = FusionSettings.BOUNDS[field].kind
    refused = 0
    for value in PROBES:
        value = int(value) if kind is int and float(value).is_integer() else value
        try:
            FusionSettings(**{field: value}).check()
            taken = True
        except FusionSettingError as exc:
            assert exc.field == field and not str(exc).startswith("--"), str(exc)
            taken = False
        refused += not taken
        assert _api_takes(field, value) == taken, (field, value)
        if field in FUSION_FLAGS:
            assert _ucs_run_takes(FUSION_FLAGS[field], value, capsys) == taken, (field, value)
    assert 0 < refused < len(PROBES), "the probes do not straddle the bounds: the test is vacuous"
    assert FusionSettings().check() == FusionSettings()
