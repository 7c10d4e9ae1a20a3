"""Fusion by geometric consistency: ground-truth depth fuses onto the true surfaces, inconsistent
depth is filtered out, and a real run's fused.ply lies near the generated planes."""

import numpy as np
import pytest

from ucsnet_deploy.formats.ply import read_ply, write_ply
from ucsnet_deploy.runtime.fusion import FusionSettings, ViewMaps, fuse_views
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


def test_ply_round_trip_and_header(tmp_path):
    pts = np.random.default_rng(1).normal(size=(50, 3)).astype(np.float32)
    col = np.random.default_rng(2).integers(0, 255, (50, 3)).astype(np.uint8)
    write_ply(tmp_path / "c.ply", pts, col)
    raw = (tmp_path / "c.ply").read_bytes()
    assert raw.startswith(b"ply\nformat binary_little_endian 1.0\n") and b"element vertex 50\n" in raw
    p2, c2 = read_ply(tmp_path / "c.ply")
    assert np.array_equal(p2, pts) and np.array_equal(c2, col)
