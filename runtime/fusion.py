"""Fusing per-view depth maps into one point cloud with colours, normals and confidence.

Convention: depth maps are camera z at the processed resolution; ``K`` (3, 3) belongs to that
resolution; extrinsics map world to camera; pixel (0, 0) is the centre of the top-left pixel.
Points and normals are in world coordinates; a normal is a unit vector facing the camera that
saw the point, or zero where none could be estimated.

A reference pixel is kept when its confidence reaches ``min_confidence`` and, in at least
``min_consistent`` source views, its 3D point projects to a pixel whose depth, re-projected
into the reference view, lands within ``max_reprojection_px`` of the pixel and within
``max_relative_depth`` of its depth. The point is the mean of the consistent estimates.

Its normal is the renormalised mean of the consistent views' normals (the reference's and
each consistent source's at the pixel nearest to where the point projects), not the
reference's alone: a normal from central differences of one depth map carries that map's noise,
amplified by the differencing, and the mean over the views that agree on the point cuts it as
the point's own averaging does; it also gives a normal to a point whose reference pixel has none
(at the image border, beside a hole) when a source sees it inside. Views that agree on a point
of an opaque surface see the same side of it, so their normals (each facing its own camera) are
summed as they are; a mean that ends up facing away from the reference camera (at grazing
angles) is dropped. The confidence is the reference's stage-3 confidence at the pixel.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, fields
from typing import ClassVar

import numpy as np

from ucsnet_deploy.common.errors import UcsError
from ucsnet_deploy.formats.ply import PointCloud


@dataclass(frozen=True)
class Bounds:
    """What a fusion setting takes: a ``kind`` (int: a count; float: any finite real number) from
    ``lowest`` (excluded where ``above``) to ``highest`` (None: no upper bound)."""

    kind: type
    lowest: float
    highest: float | None = None
    above: bool = False
    #: What the setting is, said after the bounds.
    meaning: str = ""

    def expected(self) -> str:
        what = "an int" if self.kind is int else "a finite number"
        if self.highest is not None:
            bounds = f"{what} from {self.lowest:g} to {self.highest:g}"
        else:
            bounds = f"{what} {'more than' if self.above else 'of at least'} {self.lowest:g}"
        return f"{bounds} ({self.meaning})" if self.meaning else bounds

    def holds(self, value) -> bool:
        return (math.isfinite(value) and (value > self.lowest if self.above else value >= self.lowest)
                and (self.highest is None or value <= self.highest))


class FusionSettingError(UcsError, ValueError):
    """A fusion setting out of its :class:`Bounds` (or not a number of its kind: ``wrong_type``):
    ``field`` names it, ``expected`` says what it takes. Each front end says the setting its own
    way (``ucs-run`` as its ``--fuse-*`` flag, the API as ``fusion.<field>``)."""

    def __init__(self, field: str, value, expected: str, wrong_type: bool = False):
        self.field, self.value, self.expected, self.wrong_type = field, value, expected, wrong_type
        super().__init__(f"{field}: expected {expected}, got {value!r}")

    def __reduce__(self):  # pickled (to and from a worker) with its fields, not its message
        return type(self), (self.field, self.value, self.expected, self.wrong_type)


def check_setting(field: str, value):
    """``value`` if fusion setting ``field`` takes it (:data:`FusionSettings.BOUNDS`), else a
    :class:`FusionSettingError`. A bool is no number here (True is no count of views)."""
    bounds = FusionSettings.BOUNDS[field]
    kind = numbers.Integral if bounds.kind is int else numbers.Real
    if not isinstance(value, kind) or isinstance(value, (bool, np.bool_)):
        raise FusionSettingError(field, value, bounds.expected(), wrong_type=True)
    if not bounds.holds(value):
        raise FusionSettingError(field, value, bounds.expected())
    return value


@dataclass(frozen=True)
class FusionSettings:
    max_reprojection_px: float = 1.0
    max_relative_depth: float = 0.01
    min_consistent: int = 2
    min_confidence: float = 0.5
    sources: int = 10  # at most this many of pair.txt's sources are checked per reference view
    #: A pixel whose depth departs from the mean of its two neighbours (along x or along y) by
    #: more than this fraction of its depth sits on a depth discontinuity and gets no normal.
    #: On a plane the departure is the square of the relative depth change per pixel (1 % at a
    #: grazing 10 % per pixel); a step between surfaces of relative height j gives j / 2.
    normal_max_departure: float = 0.02
    #: Each setting's bounds, held here once: what ``ucs-run``'s ``--fuse-*`` options and the
    #: API's ``fusion`` take (:meth:`check`, :func:`check_setting`).
    BOUNDS: ClassVar[dict] = {
        "max_reprojection_px": Bounds(float, 0, above=True, meaning="the largest reprojection error in pixels"),
        "max_relative_depth": Bounds(float, 0, above=True, meaning="the largest relative depth difference"),
        "min_consistent": Bounds(int, 0, meaning="source views that must agree on a point"),
        "min_confidence": Bounds(float, 0, 1, meaning="the smallest stage-3 confidence kept"),
        "sources": Bounds(int, 0, meaning="sources a point is checked against, at most"),
        "normal_max_departure": Bounds(float, 0, above=True, meaning="the largest departure of a depth from its "
                                                                     "neighbours' mean that gets a normal, relative"),
    }

    def check(self) -> "FusionSettings":
        """These settings, or a :class:`FusionSettingError` naming the first one out of its
        bounds (:data:`BOUNDS`: what ``ucs-run``'s ``--fuse-*`` options and the API's ``fusion``
        take alike)."""
        for f in fields(self):
            check_setting(f.name, getattr(self, f.name))
        return self


@dataclass
class ViewMaps:
    depth: np.ndarray  # (h, w) float32
    confidence: np.ndarray  # (h, w) float32
    intrinsic: np.ndarray  # (3, 3)
    extrinsic: np.ndarray  # (4, 4) world to camera
    image: np.ndarray  # (h, w, 3) uint8 RGB


@dataclass
class Fusion:
    """What :func:`fuse_views` returns: the ``cloud`` (points, colours, normals, confidence) and
    ``kept``, the number of points each reference view gave (view id to count)."""

    cloud: PointCloud
    kept: dict

    def __iter__(self):
        # Unpacks as the earlier ``points, colours, kept`` triple, so callers written for it
        # (runtime/run.py's _fuse) keep working until they write the normals too.
        return iter((self.cloud.points, self.cloud.colours, self.kept))


def _backproject_camera(depth, K):
    """(3, h*w) camera-frame points of every pixel."""
    h, w = depth.shape
    y, x = np.mgrid[0:h, 0:w].astype(np.float64)
    pix = np.stack([x * depth, y * depth, depth], axis=0).reshape(3, -1)
    return np.linalg.inv(K) @ pix


def backproject(depth, K, E):
    Einv = np.linalg.inv(E)
    return Einv[:3, :3] @ _backproject_camera(depth, K) + Einv[:3, 3:4]  # (3, h*w) world


def normal_map(depth: np.ndarray, K: np.ndarray, E: np.ndarray, max_departure: float) -> np.ndarray:
    """(h, w, 3) float32 world-frame unit normals of a depth map, zero where there is none.

    Each pixel's normal is the cross product of the central differences of its back-projected
    neighbours along x and y, turned to face the camera. None at the border, where a neighbour's
    depth is not positive and finite, and at depth discontinuities (see
    :attr:`FusionSettings.normal_max_departure`).
    """
    h, w = depth.shape
    normals = np.zeros((h, w, 3), np.float32)
    if h < 3 or w < 3:
        return normals
    d = depth.astype(np.float64)
    with np.errstate(invalid="ignore"):
        valid = np.isfinite(d) & (d > 0)
    pts = _backproject_camera(np.where(valid, d, 0.0), K).T.reshape(h, w, 3)
    c = d[1:-1, 1:-1]
    left, right, up, down = d[1:-1, :-2], d[1:-1, 2:], d[:-2, 1:-1], d[2:, 1:-1]
    ok = (valid[1:-1, 1:-1] & valid[1:-1, :-2] & valid[1:-1, 2:] & valid[:-2, 1:-1] & valid[2:, 1:-1])
    with np.errstate(invalid="ignore"):
        ok &= np.abs(0.5 * (left + right) - c) <= max_departure * c
        ok &= np.abs(0.5 * (up + down) - c) <= max_departure * c
    n = np.cross(pts[1:-1, 2:] - pts[1:-1, :-2], pts[2:, 1:-1] - pts[:-2, 1:-1])
    # Facing the camera (at the origin of its frame): the normal points against the ray.
    n *= -np.sign(np.einsum("ijk,ijk->ij", n, pts[1:-1, 1:-1]))[..., None]
    length = np.linalg.norm(n, axis=-1)
    ok &= length > 0
    n = np.where(ok[..., None], n / np.where(ok, length, 1.0)[..., None], 0.0)
    # Camera to world: the inverse rotation, R^T n, is n @ R for row vectors.
    normals[1:-1, 1:-1] = n @ E[:3, :3]
    return normals


def project(points, K, E):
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


def consistency_mask(ref: ViewMaps, srcs: list[ViewMaps], settings: FusionSettings,
                     ref_normals: np.ndarray, src_normals: list[np.ndarray]):
    """Per reference pixel: kept or not, the fused world point and the fused normal.

    ``ref_normals`` and ``src_normals``: the views' :func:`normal_map`. Returns ``keep`` (h*w,)
    bool, ``points`` (3, h*w) and ``normals`` (3, h*w) (unit, or zero where none).
    """
    h, w = ref.depth.shape
    d = ref.depth.astype(np.float64)
    valid = np.isfinite(d) & (d > 0) & (ref.confidence >= settings.min_confidence)
    pts = backproject(d, ref.intrinsic, ref.extrinsic)
    y, x = np.mgrid[0:h, 0:w].astype(np.float64)
    x, y = x.ravel(), y.ravel()
    count = np.zeros(h * w, np.int32)
    acc = pts.copy()
    normal_acc = ref_normals.reshape(-1, 3).T.astype(np.float64)
    for src, src_normal in zip(srcs, src_normals):
        uv, _ = project(pts, src.intrinsic, src.extrinsic)
        ds = _sample_bilinear(src.depth.astype(np.float64), uv[0], uv[1])
        # The source's own 3D point there, seen from the reference camera.
        with np.errstate(invalid="ignore"):
            back = np.linalg.inv(src.intrinsic) @ np.stack([uv[0] * ds, uv[1] * ds, ds])
        Einv = np.linalg.inv(src.extrinsic)
        world = Einv[:3, :3] @ back + Einv[:3, 3:4]
        uv_r, z_r = project(world, ref.intrinsic, ref.extrinsic)
        with np.errstate(invalid="ignore"):
            err = np.hypot(uv_r[0] - x, uv_r[1] - y)
            rel = np.abs(z_r - d.ravel()) / d.ravel()
            ok = (err < settings.max_reprojection_px) & (rel < settings.max_relative_depth)
        ok &= np.isfinite(err)
        count += ok
        acc[:, ok] += world[:, ok]
        # ok implies the bilinear sample was inside the source image, so the nearest pixel is too.
        ui, vi = np.rint(uv[0, ok]).astype(np.int64), np.rint(uv[1, ok]).astype(np.int64)
        normal_acc[:, ok] += src_normal[vi, ui].T
    keep = valid.ravel() & (count >= settings.min_consistent)
    fused = acc / (count + 1)
    # Each view's normal faces its own camera; at grazing angles their mean can end up facing
    # away from the reference camera, which saw the point: that contradicts the observation,
    # so such a point gets no normal rather than a flipped one.
    R, t = ref.extrinsic[:3, :3], ref.extrinsic[:3, 3]
    facing = np.einsum("ij,ij->j", normal_acc, (-R.T @ t)[:, None] - pts) > 0
    length = np.linalg.norm(normal_acc, axis=0)
    normals = np.where(facing, normal_acc / np.where(facing, length, 1.0), 0.0)
    return keep, fused, normals


def fuse_views(views: dict, sources: dict, settings: FusionSettings = FusionSettings()) -> Fusion:
    """``views``: id to :class:`ViewMaps`; ``sources``: id to its source ids (pair.txt order).

    Returns a :class:`Fusion`: its ``cloud`` has points (P, 3) float64, colours (P, 3) uint8,
    normals (P, 3) float32 and confidence (P,) float32; ``kept`` the points per reference view.
    It still unpacks as ``points, colours, kept``.
    """
    # One normal map per view, reused by every reference it is a source of. float16 halves
    # their memory (12 to 6 bytes a pixel, beside ViewMaps' 11) for a direction error of
    # about 0.03 degrees.
    normal_maps = {vid: normal_map(v.depth, v.intrinsic, v.extrinsic,
                                   settings.normal_max_departure).astype(np.float16)
                   for vid, v in views.items()}
    points, colours, normals, confidence, kept = [], [], [], [], {}
    for vid, ref in views.items():
        src_ids = [s for s in sources.get(vid, [])[: settings.sources] if s in views]
        keep, fused, fused_normals = consistency_mask(ref, [views[s] for s in src_ids], settings,
                                                      normal_maps[vid], [normal_maps[s] for s in src_ids])
        kept[vid] = int(keep.sum())
        points.append(fused[:, keep].T)  # float64: write_ply keeps it where float32 cannot hold it
        normals.append(fused_normals[:, keep].T.astype(np.float32))
        colours.append(ref.image.reshape(-1, 3)[keep])
        confidence.append(ref.confidence.reshape(-1)[keep].astype(np.float32))
    if not points:
        cloud = PointCloud(np.zeros((0, 3), np.float64), np.zeros((0, 3), np.uint8),
                           np.zeros((0, 3), np.float32), np.zeros(0, np.float32))
    else:
        cloud = PointCloud(np.concatenate(points), np.concatenate(colours),
                           np.concatenate(normals), np.concatenate(confidence))
    return Fusion(cloud, kept)
