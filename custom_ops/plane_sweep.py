"""``plane_sweep``: the first stage's hypotheses, the same planes at every pixel.

>>> plane_sweep(2.0, 6.0, 5, 1, 1)[:, 0, 0].tolist()
[2.0, 3.0, 4.0, 5.0, 6.0]
"""

from __future__ import annotations

import numpy as np


def plane_sweep(depth_min: float, depth_max: float, planes: int, h: int, w: int) -> np.ndarray:
    """``L_j = d_min + j * (d_max - d_min) / (D - 1)`` as (D, h, w) float32, evaluated in that
    order (the product before the division: each plane rounds as the spec's formula does)."""
    dmin = np.float32(depth_min)
    span = np.float32(depth_max) - dmin
    planes_ = dmin + (np.arange(planes, dtype=np.float32) * span) / np.float32(planes - 1)
    return np.ascontiguousarray(np.broadcast_to(planes_[:, None, None], (planes, h, w)))
