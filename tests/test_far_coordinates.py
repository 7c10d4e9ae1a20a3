"""A scan whose world frame is far from its cameras (a georeferenced COLMAP model: coordinates
of 1e6 and more) gives the depth it gives near the origin: float32 projections in such a frame
lost the warp's sub-pixel precision (48-92 % of the pixels within 1 % at 1e8, 2-4 % at 2.5e9)."""

from __future__ import annotations

import numpy as np
import pytest

from ucsnet_deploy.custom_ops.projection import RECENTRE_BEYOND, recentred, relative_projections
from ucsnet_deploy.formats import open_scan
from ucsnet_deploy.formats.images import load_image
from ucsnet_deploy.synth.scene import synthesize


def shifted(E: np.ndarray, offset) -> np.ndarray:
    """``E`` of the same cameras in a world whose origin lies ``-offset`` away (X' = X + offset)."""
    T = np.eye(4)
    T[:3, 3] = -np.asarray(offset, np.float64)
    return np.asarray(E, np.float64) @ T


def ring(n=3):
    from ucsnet_deploy.synth.rig import ring_rig

    K, E = ring_rig(n, 32, 24, distance=600.0, radius=150.0, jitter=0.1, rng=np.random.default_rng(0))
    return np.asarray(K), np.asarray(E)


def test_near_the_origin_the_cameras_are_left_as_they_are():
    """Every benchmark's frame: the projections stay the published code's bit for bit."""
    _, E = ring()
    assert np.array_equal(recentred(E, 750.0), E)


def test_far_away_the_reference_camera_becomes_the_origin_and_relative_poses_stay():
    K, E = ring()
    far = shifted(E, (3e8, -2e8, 1e7))
    moved = recentred(far, 750.0)
    assert np.linalg.norm(far[0, :3, 3]) > RECENTRE_BEYOND * 750.0
    np.testing.assert_allclose(moved[0, :3, 3], 0.0, atol=1e-6)
    for i in range(1, len(E)):  # the pose of each source relative to the reference, unchanged
        np.testing.assert_allclose(moved[i] @ np.linalg.inv(moved[0]), E[i] @ np.linalg.inv(E[0]), atol=1e-6)
    np.testing.assert_allclose(relative_projections(K, moved, 1), relative_projections(K, E, 1), rtol=1e-5,
                               atol=1e-4)


@pytest.mark.parametrize("offset", [(1e8, 1e8, 0.0), (2.5e9, -1e9, 3e8)])
def test_the_depth_of_a_scan_far_from_its_origin_is_its_depth_near_it(offset, exported, tmp_path):
    from ucsnet_deploy import api

    synthesize(tmp_path / "scan", seed=11, views=3, width=160, height=128)
    scan = open_scan(tmp_path / "scan")
    images = np.stack([load_image(scan.image_path(v)) for v in range(3)])
    cams = [scan.camera(v) for v in range(3)]
    K = np.stack([c.intrinsic for c in cams])
    E = np.stack([c.extrinsic for c in cams])
    d_min = cams[0].depth_min
    d_max = d_min + 1.06 * 191.5 * cams[0].depth_interval
    model = api.open_export(exported, backend="onnxruntime", threads=1)
    near = model.infer(images, K, E, (d_min, d_max)).depth
    far = model.infer(images, K, shifted(E, offset), (d_min, d_max)).depth
    rel = np.abs(far - near) / near
    assert np.percentile(rel, 99) < 1e-4 and (rel < 0.01).mean() > 0.999, (np.percentile(rel, 99), rel.max())
