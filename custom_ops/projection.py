"""Host-side camera math: per-stage intrinsics and relative projections.

Convention: extrinsics ``E`` (4, 4) map world to camera; intrinsics ``K`` (3, 3) belong to the
full-resolution image, with pixel (0, 0) the centre of the top-left pixel. A stage whose maps
are ``1/scale`` of the image uses ``K`` with rows 0 and 1 divided by ``scale``.

>>> import numpy as np
>>> K = np.array([[100., 0, 32], [0, 100, 24], [0, 0, 1]]); E = np.eye(4)
>>> relative_projections(K[None].repeat(2, 0), E[None].repeat(2, 0), 4).shape
(1, 4, 4)
"""

from __future__ import annotations

import numpy as np


def stage_intrinsics(K: np.ndarray, scale: float) -> np.ndarray:
    K = np.array(K, dtype=np.float64)
    K[..., :2, :] /= scale
    return K


def projection(K: np.ndarray, E: np.ndarray) -> np.ndarray:
    """``P = [[K, 0], [0, 1]] @ E`` (float64)."""
    P = np.array(E, dtype=np.float64)
    P[..., :3, :4] = np.asarray(K, np.float64) @ np.asarray(E, np.float64)[..., :3, :4]
    return P


def relative_projections(K: np.ndarray, E: np.ndarray, scale: float) -> np.ndarray:
    """``M_i = P_i @ inverse(P_0)`` for views ``1..N-1``; ``K`` (N, 3, 3), ``E`` (N, 4, 4).

    Returns (N-1, 4, 4) float32: the warp maps a reference pixel ``(x, y)`` at depth ``d`` to
    ``M[:3, :3] @ (x, y, 1) * d + M[:3, 3]`` in source view ``i``.
    """
    P = projection(stage_intrinsics(K, scale), E)
    return (P[1:] @ np.linalg.inv(P[0])).astype(np.float32)
