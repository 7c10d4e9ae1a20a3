"""Camera rigs of real captures: DTU's arc, object-centric rings, forward-moving sequences,
rectified two-view pairs and a hand-held cluster, with random intrinsics.

Every rig puts the reference view first (index 0) and returns ``K`` (V, 3, 3) and ``E`` (V, 4, 4).

Convention: OpenCV cameras (x right, y down, z forward); extrinsics map world to camera; the
world's "up" is -y (as :func:`ucsnet_deploy.synth.rig.look_at` assumes); intrinsics of the full
image with pixel (0, 0) the centre of the top-left pixel. Lengths in millimetres, angles in
degrees where a parameter says so.
"""

from __future__ import annotations

import numpy as np

from .rig import look_at
from .shapes import rotation

RIG_KINDS = ("arc", "ring", "forward", "stereo", "handheld")


def random_intrinsics(rng, width: int, height: int, fov_x_deg=(38.0, 72.0)) -> np.ndarray:
    """A pinhole ``K``: horizontal field of view uniform in ``fov_x_deg``, square pixels give or
    take 1 %, the principal point up to 4 % of the size off centre."""
    f = 0.5 * width / np.tan(np.radians(rng.uniform(*fov_x_deg)) / 2)
    cx = (width - 1) / 2 + rng.uniform(-0.04, 0.04) * width
    cy = (height - 1) / 2 + rng.uniform(-0.04, 0.04) * height
    return np.array([[f, 0, cx], [0, f * rng.uniform(0.99, 1.01), cy], [0, 0, 1]])


def _rolled(E, roll_deg):
    out = E.copy()
    R = rotation([0, 0, 1], np.radians(roll_deg))
    out[:3] = R @ E[:3]
    return out


def _centre_first(items):
    """Reorder a sequence so that its middle element comes first (the reference view sits in
    the middle of an arc or a trajectory, with sources on both sides)."""
    mid = len(items) // 2
    return [items[mid]] + items[:mid] + items[mid + 1:]


def _spherical(target, distance, azimuth_deg, elevation_deg):
    a, e = np.radians(azimuth_deg), np.radians(elevation_deg)
    # azimuth 0 looks down +z; elevation raises the camera (towards -y)
    d = np.array([np.sin(a) * np.cos(e), -np.sin(e), -np.cos(a) * np.cos(e)])
    return np.asarray(target, float) + distance * d


def arc(rng, K, target, distance: float, views: int, step_deg: float, elevation_deg: float):
    """DTU-like: cameras on a sphere around ``target``, in two rows (from 4 views on) of an
    arc ``step_deg`` apart in azimuth, the rows ``step_deg`` apart in elevation, all looking at
    the target; the reference is the camera nearest the middle of the arc."""
    rows = 2 if views > 3 else 1
    cols = int(np.ceil(views / rows))
    grid = [(r, c) for c in range(cols) for r in range(rows)][:views]
    mid_c, mid_r = (cols - 1) / 2, (rows - 1) / 2
    grid.sort(key=lambda rc: (abs(rc[1] - mid_c) + 0.5 * abs(rc[0] - mid_r), rc))
    E = []
    for r, c in grid:
        az = (c - mid_c) * step_deg + rng.normal(0, 0.1 * step_deg)
        el = elevation_deg + (r - mid_r) * step_deg + rng.normal(0, 0.1 * step_deg)
        p = _spherical(target, distance * rng.uniform(0.97, 1.03), az, el)
        aim = np.asarray(target, float) + rng.normal(0, 0.02 * distance, 3)
        E.append(_rolled(look_at(p, aim), rng.normal(0, 2)))
    return np.repeat(K[None], views, 0), np.stack(E)


def ring(rng, K, target, distance: float, views: int, step_deg: float, elevation_deg: float):
    """Object-centric: consecutive cameras on a horizontal circle around ``target``, each
    ``step_deg`` further round; the reference is the middle one."""
    a0 = rng.uniform(-180, 180)
    positions = [_spherical(target, distance, a0 + i * step_deg, elevation_deg + rng.normal(0, 1.0))
                 for i in range(views)]
    E = [_rolled(look_at(p, target), rng.normal(0, 1.5)) for p in _centre_first(positions)]
    return np.repeat(K[None], views, 0), np.stack(E)


def forward(rng, K, start, direction, step: float, views: int):
    """A forward-moving sequence: positions ``step`` apart along ``direction`` (with a little
    sideways wobble), each looking nearly along it; the reference is the middle frame."""
    direction = np.asarray(direction, float) / np.linalg.norm(direction)
    positions = [np.asarray(start, float) + i * step * direction + rng.normal(0, 0.08 * step, 3)
                 for i in range(views)]
    E = []
    for p in _centre_first(positions):
        look = direction + rng.normal(0, 0.03, 3)
        E.append(_rolled(look_at(p, p + 1000.0 * look), rng.normal(0, 1.0)))
    return np.repeat(K[None], views, 0), np.stack(E)


def stereo(rng, K, position, target, baseline: float, doffs: float = 0.0):
    """A rectified pair: the second camera ``baseline`` to the right (its x axis) with the same
    orientation and its principal point ``doffs`` pixels further right (Middlebury's ``doffs``)."""
    E0 = look_at(position, target)
    E1 = E0.copy()
    E1[0, 3] -= baseline
    K1 = K.copy()
    K1[0, 2] += doffs
    return np.stack([K, K1]), np.stack([E0, E1])


def handheld(rng, K, target, distance: float, views: int, spread: float):
    """A casual capture: camera centres scattered in a ball of radius ``spread`` around a point
    ``distance`` in front of ``target``, each aimed near the target with some roll."""
    base = _spherical(target, distance, rng.uniform(-30, 30), rng.uniform(10, 35))
    E = []
    for i in range(views):
        off = np.zeros(3) if i == 0 else rng.normal(0, spread / np.sqrt(3), 3)
        aim = np.asarray(target, float) + rng.normal(0, 0.04 * distance, 3)
        E.append(_rolled(look_at(base + off, aim), rng.normal(0, 6)))
    return np.repeat(K[None], views, 0), np.stack(E)
