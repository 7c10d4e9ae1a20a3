"""Fast kernels of the custom operators (numba, multi-threaded, no torch).

Each kernel computes exactly what its reference in this folder specifies, in the same order of
float32 operations, so the two agree to rounding; ``tests/test_fast_ops.py`` holds them together.

``warp_variance`` is fused: for every (plane, row) of the reference view it projects the row's
pixels once, samples every source view from a channels-last copy (the four taps of a pixel are
then contiguous over channels) and accumulates the sum and the sum of squares in a row buffer,
so no temporary the size of a volume is ever made.
"""

from __future__ import annotations

from types import SimpleNamespace

import numba
import numpy as np

from .plane_sweep import plane_sweep

_F32 = np.float32


@numba.njit(parallel=True, cache=True, nogil=True)
def _warp_variance_kernel(ref, srcs, Ms, hyp, half_pixel, out):
    # ref (C, h, w); srcs (S, hs, ws, C) channels last; Ms (S, 4, 4); hyp (D, h, w); out (C, D, h, w)
    C, h, w = ref.shape
    S, hs, ws, _ = srcs.shape
    D = hyp.shape[0]
    n = _F32(S + 1)
    one = _F32(1.0)
    zero = _F32(0.0)
    sx = _F32(ws / (ws - 1)) if ws > 1 else _F32(1.0)
    sy = _F32(hs / (hs - 1)) if hs > 1 else _F32(1.0)
    half = _F32(0.5)
    lo_u, hi_u, lo_v, hi_v = _F32(-1.0), _F32(ws), _F32(-1.0), _F32(hs)
    for row in numba.prange(D * h):
        d = row // h
        y = row % h
        yf = _F32(y)
        # Row buffers channels last, so the per-pixel channel loop is contiguous and vectorises.
        acc = np.empty((w, C), np.float32)
        acc_sq = np.empty((w, C), np.float32)
        for x in range(w):
            for c in range(C):
                r = ref[c, y, x]
                acc[x, c] = r
                acc_sq[x, c] = r * r
        for s in range(S):
            m = Ms[s]
            for x in range(w):
                xf = _F32(x)
                depth = hyp[d, y, x]
                q0 = (m[0, 0] * xf + m[0, 1] * yf + m[0, 2]) * depth + m[0, 3]
                q1 = (m[1, 0] * xf + m[1, 1] * yf + m[1, 2]) * depth + m[1, 3]
                q2 = (m[2, 0] * xf + m[2, 1] * yf + m[2, 2]) * depth + m[2, 3]
                u = q0 / q2
                v = q1 / q2
                if half_pixel:
                    u = u * sx - half
                    v = v * sy - half
                # Beyond one pixel outside the map no tap is inside (NaN fails the test too).
                if not (u > lo_u and u < hi_u and v > lo_v and v < hi_v):
                    continue
                x0 = int(np.floor(u))
                y0 = int(np.floor(v))
                fx = u - _F32(x0)
                fy = v - _F32(y0)
                # A tap outside gets weight 0 on a clamped (valid) address: no branch per channel,
                # and the sum is the reference's, where such a tap also adds 0.
                ok_x0, ok_x1 = x0 >= 0, x0 + 1 < ws
                ok_y0, ok_y1 = y0 >= 0, y0 + 1 < hs
                w00 = (one - fx) * (one - fy) if ok_y0 and ok_x0 else zero
                w01 = fx * (one - fy) if ok_y0 and ok_x1 else zero
                w10 = (one - fx) * fy if ok_y1 and ok_x0 else zero
                w11 = fx * fy if ok_y1 and ok_x1 else zero
                xa = x0 if ok_x0 else 0
                xb = x0 + 1 if ok_x1 else 0
                ya = y0 if ok_y0 else 0
                yb = y0 + 1 if ok_y1 else 0
                for c in range(C):
                    val = zero + srcs[s, ya, xa, c] * w00
                    val += srcs[s, ya, xb, c] * w01
                    val += srcs[s, yb, xa, c] * w10
                    val += srcs[s, yb, xb, c] * w11
                    acc[x, c] += val
                    acc_sq[x, c] += val * val
        for c in range(C):
            for x in range(w):
                mean = acc[x, c] / n
                out[c, d, y, x] = acc_sq[x, c] / n - mean * mean


def warp_variance(ref, srcs, Ms, hypotheses, sampling: str = "align_corners", out=None) -> np.ndarray:
    """Same contract as :func:`ucsnet_deploy.custom_ops.warp_variance.warp_variance`.

    ``out``, when given, is a float32 (C, D, h, w) array reused for the result.
    """
    ref = np.ascontiguousarray(ref, np.float32)
    C = ref.shape[0]
    D, h, w = hypotheses.shape
    srcs_cl = np.ascontiguousarray(np.stack([np.asarray(s, np.float32) for s in srcs]).transpose(0, 2, 3, 1))
    if out is None:
        out = np.empty((C, D, h, w), np.float32)
    _warp_variance_kernel(ref, srcs_cl, np.ascontiguousarray(Ms, np.float32),
                          np.ascontiguousarray(hypotheses, np.float32), sampling == "half_pixel", out)
    return out


@numba.njit(cache=True, inline="always")
def _source_index(dst, in_size, scale):
    src = (_F32(dst) + _F32(0.5)) * scale - _F32(0.5)
    if src < _F32(0.0):
        src = _F32(0.0)
    i0 = int(src)
    i1 = min(i0 + 1, in_size - 1)
    return i0, i1, src - _F32(i0)


@numba.njit(parallel=True, cache=True, nogil=True)
def _atv_kernel(depth, interval, planes, out):
    hi, wi = depth.shape
    _, h, w = out.shape
    one = _F32(1.0)
    sy = _F32(hi / h)
    sx = _F32(wi / w)
    eps = _F32(1e-12)
    denom = _F32(planes - 1)
    for y in numba.prange(h):
        y0, y1, ly = _source_index(y, hi, sy)
        for x in range(w):
            x0, x1, lx = _source_index(x, wi, sx)
            dt = depth[y0, x0] * (one - lx) + depth[y0, x1] * lx
            db = depth[y1, x0] * (one - lx) + depth[y1, x1] * lx
            d = dt * (one - ly) + db * ly
            it = interval[y0, x0] * (one - lx) + interval[y0, x1] * lx
            ib = interval[y1, x0] * (one - lx) + interval[y1, x1] * lx
            iv = it * (one - ly) + ib * ly
            low = -min(d, iv)
            step = (iv - low) / denom
            base = d + low
            for j in range(planes):
                out[j, y, x] = base + _F32(j) * step + eps


def adaptive_thin_volume(depth, interval, planes: int, h: int, w: int) -> np.ndarray:
    """Same contract as :func:`ucsnet_deploy.custom_ops.adaptive_thin_volume.adaptive_thin_volume`."""
    out = np.empty((planes, h, w), np.float32)
    _atv_kernel(np.ascontiguousarray(depth, np.float32), np.ascontiguousarray(interval, np.float32),
                int(planes), out)
    return out


@numba.njit(parallel=True, cache=True, nogil=True, fastmath=False)
def _regression_kernel(logits, hyp, scale, depth, conf, interval):
    D, h, w = logits.shape
    for y in numba.prange(h):
        prob = np.empty(D, np.float32)
        for x in range(w):
            m = logits[0, y, x]
            for j in range(1, D):
                m = max(m, logits[j, y, x])
            total = _F32(0.0)
            for j in range(D):
                prob[j] = np.exp(logits[j, y, x] - m)
                total += prob[j]
            d = _F32(0.0)
            idx = _F32(0.0)
            for j in range(D):
                prob[j] /= total
                d += prob[j] * hyp[j, y, x]
                idx += prob[j] * _F32(j)
            var = _F32(0.0)
            for j in range(D):
                diff = hyp[j, y, x] - d
                var += prob[j] * diff * diff
            k = min(max(int(np.floor(idx)), 0), D - 1)
            c = _F32(0.0)
            for j in range(k - 1, k + 3):
                if 0 <= j < D:
                    c += prob[j]
            depth[y, x] = d
            conf[y, x] = c
            interval[y, x] = scale * np.sqrt(var)


def depth_regression(logits, hypotheses, interval_scale: float):
    """Same contract as :func:`ucsnet_deploy.custom_ops.depth_regression.depth_regression`."""
    D, h, w = logits.shape
    depth, conf, interval = (np.empty((h, w), np.float32) for _ in range(3))
    _regression_kernel(np.ascontiguousarray(logits, np.float32), np.ascontiguousarray(hypotheses, np.float32),
                       _F32(interval_scale), depth, conf, interval)
    return depth, conf, interval


def set_threads(n: int | None) -> None:
    if n:
        numba.set_num_threads(max(1, min(int(n), numba.config.NUMBA_NUM_THREADS)))


FAST_OPS = SimpleNamespace(name="fast", plane_sweep=plane_sweep, adaptive_thin_volume=adaptive_thin_volume,
                           warp_variance=warp_variance, depth_regression=depth_regression, reuses_output=True)
