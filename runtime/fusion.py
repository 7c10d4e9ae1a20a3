"""Fusing per-view depth maps into one coloured point cloud by geometric consistency.

Convention: depth maps are camera z at the processed resolution; ``K`` (3, 3) belongs to that
resolution; extrinsics map world to camera; pixel (0, 0) is the centre of the top-left pixel.

A reference pixel is kept when its confidence reaches ``min_confidence`` and, in at least
``min_consistent`` source views, its 3D point projects to a pixel whose depth, re-projected
into the reference view, lands within ``max_reprojection_px`` of the pixel and within
``max_relative_depth`` of its depth. The point is the mean of the consistent estimates.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np



@dataclass(frozen=True)
class FusionSettings:
    max_reprojection_px: float = 1.0
    max_relative_depth: float = 0.01
    min_consistent: int = 2
    min_confidence: float = 0.5
    sources: int = 10  # at most this many of pair.txt's sources are checked per reference view


@dataclass
class ViewMaps:
    depth: np.ndarray  # (h, w) float32
    confidence: np.ndarray  # (h, w) float32
    intrinsic: np.ndarray  # (3, 3)
    extrinsic: np.ndarray  # (4, 4) world to camera
    image: np.ndarray  # (h, w, 3) uint8 RGB


def _backproject(depth, K, E):
    h, w = depth.shape
    y, x = np.mgrid[0:h, 0:w].astype(np.float64)
    pix = np.stack([x * depth, y * depth, depth], axis=0).reshape(3, -1)
    cam = np.linalg.inv(K) @ pix
    Einv = np.linalg.inv(E)
    return Einv[:3, :3] @ cam + Einv[:3, 3:4]  # (3, h*w) world


def _project(points, K, E):
    cam = E[:3, :3] @ points + E[:3, 3:4]
    z = cam[2]
    with np.errstate(divide="ignore", invalid="ignore"):
        uv = (K @ cam)[:2] / z
    return uv, z


def _sample_bilinear(img, u, v):
    """Bilinear sample with NaN outside (a depth map near an edge must not invent depth)."""
    h, w = img.shape
    ok = np.isfinite(u) & np.isfinite(v) & (u >= 0) & (u <= w - 1) & (v >= 0) & (v <= h - 1)
    uc, vc = np.where(ok, u, 0), np.where(ok, v, 0)
    x0 = np.minimum(np.floor(uc).astype(np.int64), w - 2 if w > 1 else 0)
    y0 = np.minimum(np.floor(vc).astype(np.int64), h - 2 if h > 1 else 0)
    fx, fy = uc - x0, vc - y0
    x1, y1 = np.minimum(x0 + 1, w - 1), np.minimum(y0 + 1, h - 1)
    val = (img[y0, x0] * (1 - fx) * (1 - fy) + img[y0, x1] * fx * (1 - fy)
           + img[y1, x0] * (1 - fx) * fy + img[y1, x1] * fx * fy)
    return np.where(ok, val, np.nan)


def consistency_mask(ref: ViewMaps, srcs: list[ViewMaps], settings: FusionSettings):
    """Per reference pixel: kept or not, and the fused world point (3, h*w)."""
    h, w = ref.depth.shape
    d = ref.depth.astype(np.float64)
    valid = np.isfinite(d) & (d > 0) & (ref.confidence >= settings.min_confidence)
    pts = _backproject(d, ref.intrinsic, ref.extrinsic)
    y, x = np.mgrid[0:h, 0:w].astype(np.float64)
    x, y = x.ravel(), y.ravel()
    count = np.zeros(h * w, np.int32)
    acc = pts.copy()
    for src in srcs:
        uv, _ = _project(pts, src.intrinsic, src.extrinsic)
        ds = _sample_bilinear(src.depth.astype(np.float64), uv[0], uv[1])
        # The source's own 3D point there, seen from the reference camera.
        with np.errstate(invalid="ignore"):
            back = np.linalg.inv(src.intrinsic) @ np.stack([uv[0] * ds, uv[1] * ds, ds])
        Einv = np.linalg.inv(src.extrinsic)
        world = Einv[:3, :3] @ back + Einv[:3, 3:4]
        uv_r, z_r = _project(world, ref.intrinsic, ref.extrinsic)
        with np.errstate(invalid="ignore"):
            err = np.hypot(uv_r[0] - x, uv_r[1] - y)
            rel = np.abs(z_r - d.ravel()) / d.ravel()
            ok = (err < settings.max_reprojection_px) & (rel < settings.max_relative_depth)
        ok &= np.isfinite(err)
        count += ok
        acc[:, ok] += world[:, ok]
    keep = valid.ravel() & (count >= settings.min_consistent)
    fused = acc / (count + 1)
    return keep, fused


def fuse_views(views: dict, sources: dict, settings: FusionSettings = FusionSettings()):
    """``views``: id to :class:`ViewMaps`; ``sources``: id to its source ids (pair.txt order).

    Returns points (P, 3) float32 and colours (P, 3) uint8, and per-view kept pixel counts.
    """
    points, colours, kept = [], [], {}
    for vid, ref in views.items():
        srcs = [views[s] for s in sources.get(vid, [])[: settings.sources] if s in views]
        keep, fused = consistency_mask(ref, srcs, settings)
        kept[vid] = int(keep.sum())
        points.append(fused[:, keep].T.astype(np.float32))
        colours.append(ref.image.reshape(-1, 3)[keep])
    if not points:
        return np.zeros((0, 3), np.float32), np.zeros((0, 3), np.uint8), kept
    return np.concatenate(points), np.concatenate(colours), kept
