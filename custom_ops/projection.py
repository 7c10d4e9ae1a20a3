"""Host-side camera math: per-stage intrinsics and relative projections.

Convention: extrinsics ``E`` (4, 4) map world to camera; intrinsics ``K`` (3, 3) belong to the
full-resolution image, with pixel (0, 0) the centre of the top-left pixel. A stage whose maps
are ``1/scale`` of the image uses ``K`` with rows 0 and 1 divided by ``scale``.

The relative projections are computed in float32 exactly as the published code's PyTorch
computes ``P_src @ inverse(P_ref)`` (see :mod:`.float32` for why the last bit matters): ``P``
a plain float32 product, the inverse by LU with partial pivoting and the triangular solves in
the order and with the fused multiply-adds of PyTorch's CPU LAPACK (MKL), the product again
plain. Measured on the bundled checkpoint at 640x480 (view 1 of the bench's scene), the
stage-3 depth then differs from the published code's by 5.9e-6 at p99 instead of 2.1e-5 with
the same matrices computed in float64 and rounded.

>>> import numpy as np
>>> K = np.array([[100., 0, 32], [0, 100, 24], [0, 0, 1]]); E = np.eye(4)
>>> relative_projections(K[None].repeat(2, 0), E[None].repeat(2, 0), 4).shape
(1, 4, 4)
"""

from __future__ import annotations

import numpy as np

from .float32 import fma

_F32 = np.float32


def stage_intrinsics(K: np.ndarray, scale: float) -> np.ndarray:
    K = np.array(K, dtype=np.float64)
    K[..., :2, :] /= scale
    return K


def projection(K: np.ndarray, E: np.ndarray) -> np.ndarray:
    """``P = [[K, 0], [0, 1]] @ E`` (float64)."""
    P = np.array(E, dtype=np.float64)
    P[..., :3, :4] = np.asarray(K, np.float64) @ np.asarray(E, np.float64)[..., :3, :4]
    return P


def _matmul32(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """``A @ B`` over the last two axes in float32, each sum from its first term on, unfused
    (PyTorch's batched product of small matrices)."""
    acc = A[..., :, 0, None] * B[..., None, 0, :]
    for k in range(1, A.shape[-1]):
        acc = acc + A[..., :, k, None] * B[..., None, k, :]
    return acc.astype(_F32)


def inverse32(P: np.ndarray) -> np.ndarray:
    """The float32 inverse of a (4, 4) projection ``[[A, b], [0, 0, 0, 1]]`` as ``torch.inverse``
    computes it on the CPU: LAPACK ``getrf`` (partial pivoting, the column scaled by the pivot's
    reciprocal, fused updates) and ``getrs`` on the identity (the lower solve plain, the upper
    solve by reciprocals with the fused sums MKL uses), bit for bit on the matrices tested."""
    a = np.array(P, _F32)
    n = 4
    perm = list(range(n))
    for k in range(n):
        p = k + int(np.argmax(np.abs(a[k:, k])))
        if p != k:
            a[[k, p]] = a[[p, k]]
            perm[k], perm[p] = perm[p], perm[k]
        r = _F32(1) / a[k, k]
        a[k + 1:, k] = a[k + 1:, k] * r
        a[k + 1:, k + 1:] = fma(-a[k + 1:, k, None], a[None, k, k + 1:], a[k + 1:, k + 1:])
    b = np.eye(n, dtype=_F32)[perm]  # (row, column) of the right-hand sides
    y = np.empty_like(b)
    y[0] = b[0]
    y[1] = b[1] - a[1, 0] * y[0]
    y[2] = b[2] - (a[2, 0] * y[0] + a[2, 1] * y[1])
    y[3] = b[3] - ((a[3, 0] * y[0] + a[3, 1] * y[1]) + a[3, 2] * y[2])
    r = _F32(1) / np.diagonal(a)
    x = np.empty_like(b)
    x[3] = y[3] * r[3]
    x[2] = (y[2] - a[2, 3] * x[3]) * r[2]
    x[1] = (y[1] - fma(a[1, 3], x[3], a[1, 2] * x[2])) * r[1]
    x[0] = (y[0] - fma(a[0, 1], x[1], fma(a[0, 3], x[3], a[0, 2] * x[2]))) * r[0]
    return x


#: Where the reference camera lies farther from the world's origin than this many times the far
#: end of its depth range (a georeferenced model: coordinates of 1e6 and more), :func:`recentred`
#: moves the world's origin to it first: float32 world coordinates that far out cost the warp
#: sub-pixel precision (0.07 px at 2000 depths away, 6.6 px at 5e5, measured), while the relative
#: projections do not depend on where the origin is. Nearer (every benchmark's frame), the
#: cameras are left as they are and the projections stay the published code's bit for bit.
RECENTRE_BEYOND = 100.0


def far_from_origin(centre, depth_max: float) -> bool:
    """Whether a camera whose centre is ``centre`` (3,) lies beyond :data:`RECENTRE_BEYOND` x
    ``depth_max`` from the world's origin: where float32 projections lose sub-pixel precision."""
    return bool(np.linalg.norm(centre) > RECENTRE_BEYOND * float(depth_max))


def origin_moved(E: np.ndarray, c) -> np.ndarray:
    """Extrinsics ``E`` (..., 4, 4) in float64 for the world's origin moved to ``c`` (3,): ``E @
    [[I, c], [0, 1]]`` (a world point ``X`` is ``X' + c``)."""
    shift = np.eye(4)
    shift[:3, 3] = c
    return np.asarray(E, np.float64) @ shift


def recentred(E: np.ndarray, depth_max: float) -> np.ndarray:
    """The extrinsics ``E`` (N, 4, 4) of one reference view (first) and its sources, in float64,
    with the world's origin moved to the reference camera's centre ``c`` where it is
    :func:`far_from_origin` (:func:`origin_moved`); else ``E`` as given."""
    E = np.asarray(E, np.float64)
    R, t = E[0, :3, :3], E[0, :3, 3]
    c = -R.T @ t
    return origin_moved(E, c) if far_from_origin(c, depth_max) else E


def relative_projections(K: np.ndarray, E: np.ndarray, scale: float) -> np.ndarray:
    """``M_i = P_i @ inverse(P_0)`` for views ``1..N-1``; ``K`` (N, 3, 3), ``E`` (N, 4, 4).

    Returns (N-1, 4, 4) float32 computed as the published code does (module docstring): the warp
    maps a reference pixel ``(x, y)`` at depth ``d`` to ``M[:3, :3] @ (x, y, 1) * d + M[:3, 3]``
    in source view ``i``.
    """
    K = np.array(K, _F32)
    K[..., :2, :] /= _F32(scale)
    K4 = np.zeros(K.shape[:-2] + (4, 4), _F32)
    K4[..., :3, :3] = K
    K4[..., 3, 3] = 1
    P = _matmul32(K4, np.asarray(E, _F32))
    return _matmul32(P[1:], inverse32(P[0])[None])
