"""Depth scores shared by validation, ``ucs-eval --gt`` and ``ucs-stereo``: relative error, the
fractions within 1/2/5 %, and the same per bin of parallax.

Parallax (:func:`parallax_2pct`): how far, in pixels, a reference pixel's surface point moves in
a source image when its depth grows by 2 %, in the source where it moves most among those that
see the point (their ground-truth depth agrees to :data:`SEEN_AGREEMENT`). It is the image
evidence a 2 % error leaves: a matcher must tell positions that far apart to be within 2 %, so
scores of scenes with other rigs and depths compare bin by bin (:data:`PARALLAX_BINS`).
"""

from __future__ import annotations

import numpy as np

#: Relative depth error thresholds of the "within" fractions.
THRESHOLDS = (0.01, 0.02, 0.05)
#: A source sees a reference pixel where the point's depth in that source agrees with the
#: source's own ground-truth depth at the nearest pixel to within this fraction.
SEEN_AGREEMENT = 0.01
#: Bins of parallax, pixels (lower bound included); "unseen": no source sees the point.
PARALLAX_BINS = ((0.0, 0.25), (0.25, 0.5), (0.5, 1.0), (1.0, 2.0), (2.0, float("inf")))


def scores(rel: np.ndarray) -> dict:
    """Median relative error and the fractions within each of :data:`THRESHOLDS` (an empty
    set: pixels 0 only)."""
    rel = np.asarray(rel)
    if rel.size == 0:
        return {"pixels": 0}
    median = float(np.median(rel))
    out = {"pixels": int(rel.size), "median_rel": median if np.isfinite(median) else None}  # JSON: no infinity
    out.update({f"within_{round(t * 100)}pct": float((rel <= t).mean()) for t in THRESHOLDS})
    return out


def relative_error(depth, gt) -> np.ndarray:
    """``|depth - gt| / gt``; a depth of 0 (no value) is wrong by 100 %."""
    return np.abs(np.asarray(depth, np.float64) - gt) / gt


def parallax_bin_name(lo: float, hi: float) -> str:
    return f"{lo:g}-{hi:g} px" if np.isfinite(hi) else f">= {lo:g} px"


def by_parallax(rel: np.ndarray, parallax: np.ndarray) -> dict:
    """:func:`scores` of ``rel`` per :data:`PARALLAX_BINS` of ``parallax`` (same shape; 0:
    unseen), each with its share of the pixels."""
    out = {}
    bins = [("unseen", parallax <= 0)]
    bins += [(parallax_bin_name(lo, hi), (parallax > 0) & (parallax >= lo) & (parallax < hi)) for lo, hi in PARALLAX_BINS]
    for name, m in bins:
        out[name] = {"share": float(m.mean()) if m.size else 0.0, **scores(rel[m])}
    return out


def format_parallax_line(table: dict) -> str:
    """One line: each bin's share of the pixels, then its within-2 %."""
    return "; ".join(f"{name} {b['share']:.1%}: {b['within_2pct']:.1%}" if b["pixels"] else f"{name}: none"
                     for name, b in table.items())


#: Pixels per block of :func:`parallax_2pct` (its float64 working arrays stay near 50 MB).
PARALLAX_BLOCK = 1 << 17


def parallax_2pct(K_ref, E_ref, depth_ref, sources, out_scale=(1.0, 1.0)) -> np.ndarray:
    """(H, W) float32 parallax of the reference view (intrinsics ``K_ref`` of the depth map's
    pixel grid, world-to-camera ``E_ref``, ground-truth ``depth_ref``) over ``sources``, a list
    of ``(K, E, depth)`` alike; 0 where no source sees the point or the reference has no depth.
    A source given as ``(K, E, shape)`` (its image's (H, W), no ground truth) sees every point
    that projects into its image in front of it: occlusion is not checked there.
    Pixel (column u, row v) is the point u, v of the intrinsics, the cams' convention.
    ``out_scale`` (sx, sy): the motion is given in pixels of a grid that many times finer along
    x and y (the run's, where the ground truth is at another size)."""
    depth = np.asarray(depth_ref, np.float64)
    h, w = depth.shape
    K_inv = np.linalg.inv(np.asarray(K_ref, np.float64)[:3, :3])
    to_world = np.linalg.inv(np.asarray(E_ref, np.float64))
    views = []
    for K, E, src_depth in sources:
        own_depth = None if isinstance(src_depth, tuple) else np.asarray(src_depth, np.float64)
        views.append((np.asarray(E, np.float64) @ to_world,  # reference camera to source camera
                      np.asarray(K, np.float64)[:3, :3], own_depth,
                      src_depth if own_depth is None else own_depth.shape))
    best = np.zeros((h, w), np.float32)
    rows = max(1, PARALLAX_BLOCK // max(w, 1))  # a block of rows at a time: working arrays of a few MB
    for r0 in range(0, h, rows):
        best[r0:r0 + rows] = _parallax_rows(depth[r0:r0 + rows], r0, K_inv, views, out_scale)
    return best


def _parallax_rows(depth, r0: int, K_inv, views, out_scale) -> np.ndarray:
    """:func:`parallax_2pct` of the rows ``r0 ..`` whose ground truth is ``depth``."""
    h, w = depth.shape
    v, u = np.mgrid[r0:r0 + h, 0:w].astype(np.float64)
    rays = np.stack([u, v, np.ones_like(u)], -1).reshape(-1, 3) @ K_inv.T
    z = np.where(np.isfinite(depth), depth, 0.0).reshape(-1, 1)
    best = np.zeros(h * w)
    for M, Ks, own_depth, (hs, ws) in views:
        def project(scale):
            c = (rays * z * scale) @ M[:3, :3].T + M[:3, 3]
            p = c @ Ks.T
            with np.errstate(divide="ignore", invalid="ignore"):
                return p[:, 0] / p[:, 2], p[:, 1] / p[:, 2], c[:, 2]

        us, vs, zs = project(1.0)
        u2, v2, _ = project(1.02)
        inside = (z[:, 0] > 0) & (zs > 0) & np.isfinite(us) & np.isfinite(vs)
        inside &= (us > -0.5) & (us < ws - 0.5) & (vs > -0.5) & (vs < hs - 0.5)
        seen = inside.copy()
        if own_depth is not None:
            ui, vi = np.rint(us[inside]).astype(int), np.rint(vs[inside]).astype(int)
            own = own_depth[vi, ui]
            with np.errstate(invalid="ignore"):
                seen[inside] = np.abs(own - zs[inside]) <= SEEN_AGREEMENT * zs[inside]
        with np.errstate(invalid="ignore"):
            moved = np.hypot((u2 - us) * out_scale[0], (v2 - vs) * out_scale[1])
        best = np.where(seen, np.fmax(best, moved), best)
    return best.reshape(h, w).astype(np.float32)
