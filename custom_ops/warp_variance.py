"""``warp_variance``: the variance cost volume of one reference view over its source views.

Reference implementation (the specification); :mod:`.fast` has the kernel the runtime uses.

Convention: features are channels first, (C, h, w). For reference pixel column ``x``, row ``y``
and hypothesis ``d``, ``q = M[:3, :3] @ (x, y, 1) * d + M[:3, 3]`` and the source feature is
sampled bilinearly at ``(q0 / q2, q1 / q2)``, each of the four taps outside the map counting as
0. With ``sampling="align_corners"`` (the published weights' convention) that position is the
pixel coordinate itself; ``"half_pixel"`` maps ``u`` to ``u * w / (w - 1) - 0.5`` as the official
code does under PyTorch >= 1.3. The cost is ``mean(f^2) - mean(f)^2`` over all ``N`` views.

>>> import numpy as np
>>> f = np.random.rand(4, 8, 8).astype(np.float32)
>>> M = np.eye(4, dtype=np.float32)[None]
>>> hyp = np.ones((2, 8, 8), np.float32)
>>> float(np.abs(warp_variance(f, [f], M, hyp)).max())  # identity warp: no variance
0.0
"""

from __future__ import annotations

import numpy as np


def sample_positions(M: np.ndarray, hypotheses: np.ndarray, h_src: int, w_src: int, sampling: str):
    """Source sampling positions ``(u, v)``, each (D, h, w) float32, in source pixel units."""
    D, h, w = hypotheses.shape
    y, x = np.meshgrid(np.arange(h, dtype=np.float32), np.arange(w, dtype=np.float32), indexing="ij")
    M = M.astype(np.float32)
    r = [M[i, 0] * x + M[i, 1] * y + M[i, 2] for i in range(3)]  # rotated rays, (h, w)
    q = [r[i][None] * hypotheses + M[i, 3] for i in range(3)]
    with np.errstate(divide="ignore", invalid="ignore"):
        u, v = q[0] / q[2], q[1] / q[2]
    if sampling == "half_pixel":
        u = u * np.float32(w_src / (w_src - 1)) - np.float32(0.5)
        v = v * np.float32(h_src / (h_src - 1)) - np.float32(0.5)
    return u, v


def bilinear_zeros(src: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Sample (C, h, w) ``src`` at float positions; taps outside (or non-finite) count as 0."""
    C, hs, ws = src.shape
    # Positions beyond one pixel outside the map have no tap inside; clip them so the integer
    # conversion stays in range (NaN goes outside too).
    u = np.nan_to_num(np.clip(u, -2, ws + 1), nan=-2)
    v = np.nan_to_num(np.clip(v, -2, hs + 1), nan=-2)
    x0 = np.floor(u).astype(np.int64)
    y0 = np.floor(v).astype(np.int64)
    fx, fy = (u - x0).astype(np.float32), (v - y0).astype(np.float32)
    flat = src.reshape(C, -1)
    out = np.zeros((C,) + u.shape, np.float32)
    for dy, dx, wgt in ((0, 0, (1 - fx) * (1 - fy)), (0, 1, fx * (1 - fy)),
                        (1, 0, (1 - fx) * fy), (1, 1, fx * fy)):
        xi, yi = x0 + dx, y0 + dy
        inside = (xi >= 0) & (xi < ws) & (yi >= 0) & (yi < hs)
        idx = np.where(inside, yi * ws + xi, 0)
        out += flat[:, idx] * np.where(inside, wgt, 0).astype(np.float32)
    return out


def warp(src: np.ndarray, M: np.ndarray, hypotheses: np.ndarray, sampling: str = "align_corners") -> np.ndarray:
    """Source features (C, h_s, w_s) seen from the reference view: (C, D, h, w)."""
    u, v = sample_positions(M, hypotheses, src.shape[1], src.shape[2], sampling)
    return bilinear_zeros(src, u, v)


def warp_variance(ref, srcs, Ms, hypotheses, sampling: str = "align_corners") -> np.ndarray:
    """Cost volume (C, D, h, w): per channel, plane and pixel, the variance over all views.

    ``ref`` (C, h, w), ``srcs`` a sequence of (C, h, w), ``Ms`` (N-1, 4, 4), ``hypotheses`` (D, h, w).
    """
    ref_volume = np.broadcast_to(ref[:, None].astype(np.float32), (ref.shape[0],) + hypotheses.shape)
    total = ref_volume.copy()
    total_sq = ref_volume ** 2
    for src, M in zip(srcs, Ms):
        warped = warp(src, M, hypotheses, sampling)
        total += warped
        total_sq += warped ** 2
    n = np.float32(len(srcs) + 1)
    return (total_sq / n - (total / n) ** 2).astype(np.float32)
