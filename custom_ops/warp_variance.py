"""``warp_variance``: the variance cost volume of one reference view over its source views.

Reference implementation (the specification); :mod:`.fast` has the kernel the runtime uses.

Convention: features are channels first, (C, h, w). For reference pixel column ``x``, row ``y``
and hypothesis ``d``, ``q = M[:3, :3] @ (x, y, 1) * d + M[:3, 3]`` and the source feature is
sampled bilinearly at ``(q0 / q2, q1 / q2)``, each of the four taps outside the map counting as
0. With ``sampling="align_corners"`` (the published weights' convention) that position is the
pixel coordinate itself; ``"half_pixel"`` maps ``u`` to ``u * w / (w - 1) - 0.5`` as the official
code does under PyTorch >= 1.3. The cost is ``mean(f^2) - mean(f)^2`` over all ``N`` views,
accumulated view after view in float32.

Float32 arithmetic as the published code's PyTorch does it (see :mod:`.float32` for why): the
rotated ray ``M[:3, :3] @ (x, y, 1)`` with the fused multiply-add of PyTorch's matrix product,
the position taken to ``grid_sample``'s [-1, 1] and back (``u / ((w - 1) / 2) - 1``, then
``(g + 1) * ((w - 1) / 2)``, or ``fma(g + 1, w, -1) / 2`` for half-pixel sampling), the tap
weights as products of distances to the far neighbour, the four taps summed by fused
multiply-adds in ``grid_sample``'s order. A map one pixel wide, which that normalisation would
divide by zero for, is sampled at the position itself (half-pixel: minus 0.5).

>>> import numpy as np
>>> f = np.random.rand(4, 8, 8).astype(np.float32)
>>> M = np.eye(4, dtype=np.float32)[None]
>>> hyp = np.ones((2, 8, 8), np.float32)
>>> float(np.abs(warp_variance(f, [f], M, hyp)).max())  # identity warp: no variance
0.0
"""

from __future__ import annotations

import numpy as np

from .float32 import fma

_F32 = np.float32


def grid_position(p: np.ndarray, size: int, sampling: str) -> np.ndarray:
    """Pixel position ``p`` (float32) of a ``size``-long axis as ``grid_sample`` samples it after
    the published code normalised it to [-1, 1]."""
    one = _F32(1)
    if size == 1:
        return p if sampling == "align_corners" else (p - _F32(0.5)).astype(_F32)
    s = _F32((size - 1) / 2)
    g = (p / s - one).astype(_F32)
    if sampling == "align_corners":
        return ((g + one) * s).astype(_F32)
    return (fma(g + one, _F32(size), -one) / _F32(2)).astype(_F32)


def sample_positions(M: np.ndarray, hypotheses: np.ndarray, h_src: int, w_src: int, sampling: str):
    """Source sampling positions ``(u, v)``, each (D, h, w) float32, in source pixel units."""
    D, h, w = hypotheses.shape
    y, x = np.meshgrid(np.arange(h, dtype=_F32), np.arange(w, dtype=_F32), indexing="ij")
    M = M.astype(_F32)
    rays = [fma(M[i, 1], y, M[i, 0] * x) + M[i, 2] for i in range(3)]  # M[:3, :3] @ (x, y, 1), (h, w)
    q = [rays[i][None] * hypotheses + M[i, 3] for i in range(3)]
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        return grid_position(q[0] / q[2], w_src, sampling), grid_position(q[1] / q[2], h_src, sampling)


def bilinear_zeros(src: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Sample (C, h, w) ``src`` at float positions; taps outside (or non-finite) count as 0."""
    C, hs, ws = src.shape
    # Positions beyond one pixel outside the map have no tap inside; clip them so the integer
    # conversion stays in range (NaN goes outside too).
    u = np.nan_to_num(np.clip(u, -2, ws + 1), nan=-2).astype(_F32)
    v = np.nan_to_num(np.clip(v, -2, hs + 1), nan=-2).astype(_F32)
    x0, y0 = np.floor(u), np.floor(v)
    ex, ey = x0 + 1 - u, y0 + 1 - v  # distances to the far neighbour: the near tap's weight
    fx, fy = u - x0, v - y0
    flat = src.reshape(C, -1)
    out = None
    for dy, dx, wgt in ((0, 0, ex * ey), (0, 1, fx * ey), (1, 0, ex * fy), (1, 1, fx * fy)):
        xi, yi = x0.astype(np.int64) + dx, y0.astype(np.int64) + dy
        inside = (xi >= 0) & (xi < ws) & (yi >= 0) & (yi < hs)
        tap = np.where(inside, flat[:, np.where(inside, yi * ws + xi, 0)], _F32(0))
        out = tap * wgt if out is None else fma(tap, wgt, out)
    return out.astype(_F32)


def warp(src: np.ndarray, M: np.ndarray, hypotheses: np.ndarray, sampling: str = "align_corners") -> np.ndarray:
    """Source features (C, h_s, w_s) seen from the reference view: (C, D, h, w)."""
    u, v = sample_positions(M, hypotheses, src.shape[1], src.shape[2], sampling)
    return bilinear_zeros(src, u, v)


def warp_variance(ref, srcs, Ms, hypotheses, sampling: str = "align_corners") -> np.ndarray:
    """Cost volume (C, D, h, w): per channel, plane and pixel, the variance over all views.

    ``ref`` (C, h, w), ``srcs`` a sequence of (C, h, w), ``Ms`` (N-1, 4, 4), ``hypotheses`` (D, h, w).
    """
    ref_volume = np.broadcast_to(ref[:, None].astype(_F32), (ref.shape[0],) + hypotheses.shape)
    total = ref_volume.copy()
    total_sq = ref_volume ** 2
    for src, M in zip(srcs, Ms):
        warped = warp(np.asarray(src, _F32), M, np.asarray(hypotheses, _F32), sampling)
        total += warped
        total_sq += warped ** 2
    n = _F32(len(srcs) + 1)
    return (total_sq / n - (total / n) ** 2).astype(_F32)
