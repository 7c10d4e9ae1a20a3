"""Camera rigs for synthetic scans.

Convention: OpenCV cameras (x right, y down, z forward); extrinsics map world to camera;
intrinsics of the full image with pixel (0, 0) the centre of the top-left pixel.
"""

from __future__ import annotations

import numpy as np


def intrinsics(width: int, height: int, fov_x_deg: float = 55.0) -> np.ndarray:
    f = 0.5 * width / np.tan(np.radians(fov_x_deg) / 2)
    return np.array([[f, 0, (width - 1) / 2], [0, f, (height - 1) / 2], [0, 0, 1]], np.float64)


def look_at(position, target, up=(0.0, -1.0, 0.0)) -> np.ndarray:
    """World-to-camera 4x4 of a camera at ``position`` looking at ``target``."""
    position, target = np.asarray(position, float), np.asarray(target, float)
    z = target - position
    z /= np.linalg.norm(z)
    x = np.cross(z, np.asarray(up, float))
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    E = np.eye(4)
    E[:3, :3] = np.stack([x, y, z])
    E[:3, 3] = -E[:3, :3] @ position
    return E


def ring_rig(views: int, width: int, height: int, distance: float, radius: float,
             fov_x_deg: float = 55.0, jitter: float = 0.0, rng=None):
    """``views`` cameras on a circle of ``radius`` around the reference position, all looking at a
    point ``distance`` ahead of it; view 0 sits at the centre. Returns K (V, 3, 3), E (V, 4, 4)."""
    rng = rng if rng is not None else np.random.default_rng(0)
    target = np.array([0.0, 0.0, distance])
    positions = [np.zeros(3)]
    for i in range(1, views):
        a = 2 * np.pi * (i - 1) / max(views - 1, 1) + jitter * rng.standard_normal()
        r = radius * (1 + jitter * rng.standard_normal())
        positions.append(np.array([r * np.cos(a), r * np.sin(a), 0.0]))
    K = np.repeat(intrinsics(width, height, fov_x_deg)[None], views, 0)
    E = np.stack([look_at(p, target) for p in positions])
    return K, E
