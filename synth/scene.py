"""Synthetic scans with known depth: textured planes and boxes, ray cast in NumPy.

A scene is a list of :class:`Surface` rectangles (a box is six of them). Each surface carries
its own procedural texture, an atlas defined in the surface's 2D coordinates (millimetres), so a
surface point has the same colour in every view; shading is one Lambertian factor per surface
(a fixed light, no view dependence). Units are millimetres, as in DTU.

Convention: OpenCV cameras (x right, y down, z forward); extrinsics map world to camera;
intrinsics of the full image, pixel (0, 0) the centre of the top-left pixel; depth is the
camera z-coordinate of the surface point (not the ray length), 0 where a ray hits nothing.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ucsnet_deploy.common.config import UCSNetConfig
from ucsnet_deploy.common.errors import ScanError
from ucsnet_deploy.common.fsutil import atomic_directory, check_replaceable
from ucsnet_deploy.formats.base import MAX_DEPTH_RATIO, Camera, check_view
from ucsnet_deploy.formats.mvsnet import as_read_back, published_camera, write_cam, write_pair
from ucsnet_deploy.formats.pfm import write_pfm

from .rig import ring_rig

#: The published depth-range rule the written cams are made for.
PUBLISHED = UCSNetConfig()
FOV_X_DEG = 50.0
#: Rig: a ring of cameras this far from the reference camera, converging at this depth.
RING_RADIUS = 70.0
TARGET_DEPTH = 680.0
#: Octave cell sizes of the textures, mm: the fine ones for full resolution, the coarse ones
#: for matching at 1/4 resolution (about 4 mm per pixel at 650 mm for a 640-wide image).
OCTAVE_CELLS = (1.2, 2.4, 4.8, 9.6, 19.2, 38.4, 76.8)
MAX_ATLAS_TEXELS = 4_000_000
LIGHT = np.array([-0.35, -0.75, -0.55]) / np.linalg.norm([-0.35, -0.75, -0.55])  # towards the light
SUPERSAMPLE = 2
#: The widest depth range (d_max / d_min) a rendered view is given: a little inside the widest
#: ucs-run takes (:data:`~ucsnet_deploy.formats.base.MAX_DEPTH_RATIO`), so that a tall image
#: that sees the ground at its feet and a wall far off still gets a range ucs-run runs.
SCAN_MAX_DEPTH_RATIO = 0.99 * MAX_DEPTH_RATIO


@dataclass
class Surface:
    """A textured rectangle: points ``centre + s * axes[0] + t * axes[1]``, ``|s| <= half[0]``,
    ``|t| <= half[1]``. One-sided surfaces (box faces) are seen only from the ``normal`` side."""

    centre: np.ndarray
    axes: np.ndarray  # (2, 3), orthonormal
    half: tuple[float, float]
    texture_seed: int
    two_sided: bool = True

    @property
    def normal(self) -> np.ndarray:
        return np.cross(self.axes[0], self.axes[1])

    @property
    def shade(self) -> float:
        c = float(self.normal @ LIGHT)
        return 0.5 + 0.5 * (abs(c) if self.two_sided else max(c, 0.0))

    def corners(self) -> np.ndarray:
        a, b = self.axes[0] * self.half[0], self.axes[1] * self.half[1]
        return self.centre + np.array([-a - b, a - b, a + b, -a + b])


@dataclass
class Scene:
    """Rendered views with their ground truth.

    ``images`` (V, H, W, 3) uint8 RGB; ``depths`` (V, H, W) float32 (0 = nothing hit);
    ``intrinsics`` (V, 3, 3), ``extrinsics`` (V, 4, 4) world to camera; ``depth_min`` and
    ``depth_interval`` (V,) such that the published ``d_max`` covers every visible depth.
    """

    images: np.ndarray
    depths: np.ndarray
    intrinsics: np.ndarray
    extrinsics: np.ndarray
    depth_min: np.ndarray
    depth_interval: np.ndarray
    surfaces: list = field(default_factory=list, repr=False)

    @property
    def depth_max(self) -> np.ndarray:
        return PUBLISHED.depth_max(self.depth_min, self.depth_interval)

    def camera(self, i: int) -> Camera:
        """View ``i``'s camera as its cam file states it: the two-value depth line ``DEPTH_MIN
        DEPTH_INTERVAL``, or where that would be ambiguous (a range over about 200 x wide has
        ``DEPTH_INTERVAL >= DEPTH_MIN``, which ucs-run refuses) the four-value one with 192 planes and
        the published ``d_max``, which gives the same range read either way
        (:func:`~ucsnet_deploy.formats.mvsnet.published_camera`)."""
        return published_camera(self.extrinsics[i].copy(), self.intrinsics[i].copy(),
                                float(self.depth_min[i]), float(self.depth_interval[i]))


# --------------------------------------------------------------------------------------------
# Scene content


def _rotation(axis, angle) -> np.ndarray:
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * k @ k


def _rect(centre, rot, half, rng, two_sided=True) -> Surface:
    """Rectangle in the plane of ``rot``'s first two columns (its normal the third)."""
    return Surface(np.asarray(centre, float), np.stack([rot[:, 0], rot[:, 1]]),
                   (float(half[0]), float(half[1])), int(rng.integers(2**31)), two_sided)


def box_faces(centre, rot, half, rng) -> list[Surface]:
    """The six outward-facing rectangles of a box with axes ``rot``'s columns."""
    faces = []
    for i in range(3):
        j, k = (i + 1) % 3, (i + 2) % 3
        for sign in (1.0, -1.0):
            # axes (b_j, b_k) have normal b_i; flip one axis for the -b_i face
            axes = np.stack([rot[:, j] * sign, rot[:, k]], 1)
            faces.append(_rect(np.asarray(centre) + sign * half[i] * rot[:, i],
                               np.column_stack([axes, sign * rot[:, i]]), (half[j], half[k]), rng,
                               two_sided=False))
    return faces


def random_surfaces(rng, fov_x_deg=FOV_X_DEG, aspect=0.75) -> list[Surface]:
    """A back wall, a ground, 3-5 slanted planes and 2-4 boxes in front of the reference camera
    (at the origin looking down +z), depths roughly 460-900 mm."""
    tx = np.tan(np.radians(fov_x_deg) / 2)
    ty = tx * aspect
    out = []
    # Back wall, slightly tilted, wide enough for every camera of the ring.
    zw = rng.uniform(820, 860)
    rot = _rotation([0, 1, 0], np.radians(rng.uniform(-8, 8))) @ _rotation(
        [1, 0, 0], np.radians(rng.uniform(-6, 6)))
    out.append(_rect([0, 0, zw], rot, (1.25 * zw * tx + 2 * RING_RADIUS,
                                      1.25 * zw * ty + 2 * RING_RADIUS), rng))
    # Ground (y down: below the camera is +y), from just in front of the objects to the wall.
    yg = rng.uniform(150, 185)
    g_near, g_far = 460.0, zw + 100
    rot = _rotation([1, 0, 0], np.radians(90 + rng.uniform(-3, 3)))
    out.append(_rect([0, yg, (g_near + g_far) / 2], rot,
                     (1.25 * zw * tx + 2 * RING_RADIUS, (g_far - g_near) / 2), rng))
    # Slanted planes.
    for _ in range(int(rng.integers(3, 6))):
        z = rng.uniform(560, 800)
        c = [rng.uniform(-0.65, 0.65) * z * tx, rng.uniform(-0.65, 0.45) * z * ty, z]
        a = rng.uniform(0, 2 * np.pi)
        rot = _rotation([np.cos(a), np.sin(a), 0], np.radians(rng.uniform(15, 55))) @ _rotation(
            [0, 0, 1], rng.uniform(0, np.pi))
        out.append(_rect(c, rot, rng.uniform(45, 120, 2), rng))
    # Boxes, their nearest corner no nearer than 460 mm.
    for _ in range(int(rng.integers(2, 5))):
        half = rng.uniform(28, 70, 3)
        z = max(rng.uniform(540, 760), 460 + np.linalg.norm(half))
        c = [rng.uniform(-0.6, 0.6) * z * tx, rng.uniform(-0.6, 0.4) * z * ty, z]
        rot = _rotation(rng.standard_normal(3), rng.uniform(0, np.pi))
        out.extend(box_faces(c, rot, half, rng))
    return out


def fronto_parallel_plane(depth: float, half_size: float = 1e4) -> list[Surface]:
    """One plane ``z = depth`` facing the reference camera: an analytic scene for tests."""
    return [Surface(np.array([0.0, 0.0, float(depth)]), np.array([[1.0, 0, 0], [0, 1.0, 0]]),
                    (half_size, half_size), texture_seed=1)]


# --------------------------------------------------------------------------------------------
# Textures


def texture_atlas(surface: Surface, finest_texel: float = OCTAVE_CELLS[0] / 2.4):
    """``(atlas, texel)``: float32 (h, w, 3) RGB in [0, 1] over the surface, texel in mm.

    Multi-octave value noise (random lattices, bicubically interpolated) in the surface's own
    coordinates: a luminance field over all octaves, two colours mixed by a sharpened
    mid-scale field, and a little colour noise; times the surface's shade. Texels are no
    smaller than ``finest_texel`` (octaves finer than two texels are left out) and no more
    than ``MAX_ATLAS_TEXELS`` per surface.
    """
    import cv2

    area = 4 * surface.half[0] * surface.half[1]
    texel = max(finest_texel, float(np.sqrt(area / MAX_ATLAS_TEXELS)))
    w = int(np.ceil(2 * surface.half[0] / texel)) + 1
    h = int(np.ceil(2 * surface.half[1] / texel)) + 1

    def octave(key, cell, channels=1):
        # one generator per octave: the coarse octaves do not depend on the texel size
        rng = np.random.default_rng([surface.texture_seed, key])
        cell = max(cell, 2 * texel)
        nx = max(int(np.ceil(w * texel / cell)) + 3, 4)
        ny = max(int(np.ceil(h * texel / cell)) + 3, 4)
        lattice = rng.uniform(-1, 1, (ny, nx, channels)).astype(np.float32)
        # upsampling a lattice with (nx - 1) cells over w texels: cell size ~ w * texel / nx
        up = cv2.resize(lattice, (w, h), interpolation=cv2.INTER_CUBIC)
        return up.reshape(h, w, channels)

    cells = [c for c in OCTAVE_CELLS if c >= 2 * texel] or [OCTAVE_CELLS[-1]]
    lum = np.zeros((h, w, 1), np.float32)
    for i, c in enumerate(OCTAVE_CELLS):
        if c in cells:
            lum += np.float32(c ** 0.3) * octave(i, c)
    lum = np.tanh(1.6 * lum / (lum.std() + 1e-6))
    rng = np.random.default_rng([surface.texture_seed, 100])
    mix_cell = float(rng.choice([9.6, 19.2, 38.4]))
    c1 = rng.uniform(0.25, 0.95, 3).astype(np.float32)
    c2 = (c1 * rng.uniform(0.2, 0.6) + rng.uniform(0.0, 0.4, 3)).astype(np.float32)
    mix = 1 / (1 + np.exp(-6 * octave(101, mix_cell)))
    base = c1 * (1 - mix) + c2 * mix
    colour = base * (0.62 + 0.38 * lum) + 0.06 * octave(102, 4.8, 3)
    colour *= np.float32(surface.shade)
    return np.clip(colour, 0, 1).astype(np.float32), texel


#: Rows of one cv2.remap call in :func:`_sample` (OpenCV takes fewer than 32767).
REMAP_ROWS = 16384


def _sample(atlas, texel, surface, s, t):
    """Bilinear samples (n, 3) of ``atlas`` at surface coordinates ``s, t`` (n,)."""
    import cv2

    n = s.size
    cols = 1024
    rows = -(-n // cols)
    u = np.zeros(rows * cols, np.float32)
    v = np.zeros(rows * cols, np.float32)
    u[:n] = (s + surface.half[0]) / texel
    v[:n] = (t + surface.half[1]) / texel
    u, v = u.reshape(rows, cols), v.reshape(rows, cols)
    # OpenCV remaps at most SHRT_MAX - 1 rows at once: larger renders go in blocks of rows.
    out = np.concatenate([cv2.remap(atlas, u[r:r + REMAP_ROWS], v[r:r + REMAP_ROWS], cv2.INTER_LINEAR,
                                    borderMode=cv2.BORDER_REPLICATE) for r in range(0, rows, REMAP_ROWS)])
    return out.reshape(-1, 3)[:n]


# --------------------------------------------------------------------------------------------
# Ray casting


def _window(surface, K, E, width, height):
    """Pixel rows/columns that can see ``surface`` (its projected bounding box), or None."""
    Xc = surface.corners() @ E[:3, :3].T + E[:3, 3]
    if np.all(Xc[:, 2] <= 0):
        return None
    if np.any(Xc[:, 2] <= 1e-6):
        return slice(0, height), slice(0, width)
    uv = Xc @ K.T
    uv = uv[:, :2] / uv[:, 2:]
    c0, r0 = np.floor(uv.min(0)).astype(int) - 1
    c1, r1 = np.ceil(uv.max(0)).astype(int) + 2
    c0, r0, c1, r1 = max(c0, 0), max(r0, 0), min(c1, width), min(r1, height)
    if c0 >= c1 or r0 >= r1:
        return None
    return slice(r0, r1), slice(c0, c1)


def cast_rays(surfaces, K, E, width, height, dtype=np.float64):
    """Nearest surface along every pixel's ray.

    Returns ``depth`` (H, W) camera z (inf where nothing is hit), ``index`` (H, W) int32 into
    ``surfaces`` (-1: nothing), and the hit's surface coordinates ``s``, ``t`` (H, W).
    """
    K = np.asarray(K, np.float64)
    R, tr = E[:3, :3], E[:3, 3]
    centre = -R.T @ tr
    xs, ys = np.meshgrid(np.arange(width, dtype=np.float64), np.arange(height, dtype=np.float64))
    # K's last row is (0, 0, 1), so these rays have camera z == 1: the ray parameter is the depth.
    rays_cam = np.stack([xs, ys, np.ones_like(xs)], -1) @ np.linalg.inv(K).T
    rays = (rays_cam @ R).astype(dtype)  # world directions, R^T d
    depth = np.full((height, width), np.inf, dtype)
    index = np.full((height, width), -1, np.int32)
    s_map = np.zeros((height, width), dtype)
    t_map = np.zeros((height, width), dtype)
    for k, srf in enumerate(surfaces):
        n = srf.normal
        offset = centre - srf.centre
        if not srf.two_sided and offset @ n <= 0:
            continue  # back face of a closed box: hidden by its front faces
        win = _window(srf, K, E, width, height)
        if win is None:
            continue
        basis = np.stack([n, srf.axes[0], srf.axes[1]], 1).astype(dtype)
        proj = rays[win] @ basis
        with np.errstate(divide="ignore", invalid="ignore"):
            lam = dtype(-(offset @ n)) / proj[..., 0]
            s = dtype(offset @ srf.axes[0]) + lam * proj[..., 1]
            t = dtype(offset @ srf.axes[1]) + lam * proj[..., 2]
            hit = (lam > 1e-6) & (np.abs(s) <= srf.half[0]) & (np.abs(t) <= srf.half[1]) \
                & (lam < depth[win])
        depth[win] = np.where(hit, lam, depth[win])
        index[win] = np.where(hit, k, index[win])
        s_map[win] = np.where(hit, s, s_map[win])
        t_map[win] = np.where(hit, t, t_map[win])
    return depth, index, s_map, t_map


def _supersampled_intrinsics(K, factor):
    """K of an image ``factor`` times larger whose pixel blocks average to the original's."""
    Ks = np.array(K, np.float64)
    Ks[:2] *= factor
    Ks[:2, 2] += (factor - 1) / 2
    return Ks


def render_view(surfaces, K, E, width, height, atlases):
    """``(image uint8 (H, W, 3), depth float32 (H, W))`` of one camera.

    The image is rendered at ``SUPERSAMPLE`` times the size and area-averaged; the depth is
    that of the ray through each final pixel's centre.
    """
    f = SUPERSAMPLE
    # texels about half a subsample at the typical depth: finer would be averaged away
    finest_texel = max(OCTAVE_CELLS[0] / 2.4, 0.5 * TARGET_DEPTH / (K[0, 0] * f))
    _, index, s, t = cast_rays(surfaces, _supersampled_intrinsics(K, f), E, width * f, height * f,
                               dtype=np.float32)
    img = np.zeros((height * f, width * f, 3), np.float32)
    flat = index.ravel()
    order = np.argsort(flat, kind="stable")
    bounds = np.searchsorted(flat[order], np.arange(len(surfaces) + 1))
    img_flat, s_flat, t_flat = img.reshape(-1, 3), s.ravel(), t.ravel()
    for k in range(len(surfaces)):
        sel = order[bounds[k]:bounds[k + 1]]
        if sel.size == 0:
            continue
        if k not in atlases:
            atlases[k] = texture_atlas(surfaces[k], finest_texel)
        atlas, texel = atlases[k]
        img_flat[sel] = _sample(atlas, texel, surfaces[k], s_flat[sel], t_flat[sel])
    img = img.reshape(height, f, width, f, 3).mean((1, 3))
    depth = cast_rays(surfaces, K, E, width, height)[0]
    depth = np.where(np.isfinite(depth), depth, 0.0).astype(np.float32)
    return np.round(img * 255).astype(np.uint8), depth


def depth_range(depth, margin=0.03, max_ratio=None):
    """``(d_min, interval)`` of a depth map: d_min a little below its nearest valid depth, and the
    published ``d_max = d_min + 1.06 * 191.5 * interval`` a little beyond its farthest.

    ``max_ratio``: where the range would span more (``d_max / d_min``), d_min is raised to
    ``d_max / max_ratio`` as long as that stays 1 % below the nearest depth (a span too wide for
    that keeps its range, which ucs-run refuses as no scene's)."""
    valid = depth[depth > 0]
    if valid.size == 0:
        raise ValueError("the view sees nothing: no depth range")
    lo, hi = float(valid.min()), float(valid.max())
    pad = max(margin * (hi - lo), 0.01 * lo)
    # Positive however wide the span (over about 34 x the pad would pass the camera): at least a
    # tenth of the nearest depth, which leaves every narrower span's range as it was.
    d_min = max(lo - pad, 0.1 * lo)
    d_max = hi + pad
    if max_ratio is not None and d_max > max_ratio * d_min and d_max / max_ratio <= 0.99 * lo:
        d_min = d_max / max_ratio
    return d_min, PUBLISHED.depth_interval(d_min, d_max)


def view_depth_range(depth):
    """:func:`depth_range` of a rendered view: within :data:`SCAN_MAX_DEPTH_RATIO`, so that
    ucs-run takes it."""
    return depth_range(depth, max_ratio=SCAN_MAX_DEPTH_RATIO)


def render_scene(seed: int, views: int = 5, width: int = 640, height: int = 480,
                 surfaces: list | None = None) -> Scene:
    """Render ``views`` cameras of a ring (view 0 at the origin looking down +z) of the random
    scene of ``seed``, or of ``surfaces`` where given."""
    rng = np.random.default_rng(seed)
    if surfaces is None:
        surfaces = random_surfaces(rng, FOV_X_DEG, height / width)
    K, E = ring_rig(views, width, height, distance=TARGET_DEPTH, radius=RING_RADIUS,
                    fov_x_deg=FOV_X_DEG, jitter=0.05, rng=rng)
    atlases = {}
    images, depths = zip(*(render_view(surfaces, K[i], E[i], width, height, atlases)
                           for i in range(views)))
    ranges = np.array([view_depth_range(d) for d in depths])
    return Scene(np.stack(images), np.stack(depths), K, E, ranges[:, 0], ranges[:, 1], surfaces)


# --------------------------------------------------------------------------------------------
# View selection and writing


def angle_weight(theta_deg, theta0=5.0, sigma1=1.0, sigma2=10.0):
    """MVSNet's view-selection weight of a triangulation angle: peaks at ``theta0`` degrees."""
    sigma = np.where(theta_deg <= theta0, sigma1, sigma2)
    return np.exp(-((theta_deg - theta0) ** 2) / (2 * sigma**2))


def view_score(scene: Scene, ref: int, src: int, step: int = 8) -> float:
    """Sum over a grid of reference pixels seen by ``src`` of the triangulation-angle weight."""
    d = scene.depths[ref][::step, ::step].astype(np.float64)
    ys, xs = np.mgrid[0:scene.depths.shape[1]:step, 0:scene.depths.shape[2]:step]
    valid = d > 0
    pix = np.stack([xs[valid], ys[valid], np.ones(valid.sum())], 0)
    Er, Es = scene.extrinsics[ref], scene.extrinsics[src]
    Xc = np.linalg.inv(scene.intrinsics[ref]) @ pix * d[valid]
    X = Er[:3, :3].T @ (Xc - Er[:3, 3:4])
    Xs = Es[:3, :3] @ X + Es[:3, 3:4]
    q = scene.intrinsics[src] @ Xs
    z = q[2]
    h, w = scene.depths.shape[1:]
    with np.errstate(divide="ignore", invalid="ignore"):
        u, v = np.round(q[0] / z), np.round(q[1] / z)
        inside = (z > 0) & (u >= 0) & (u < w) & (v >= 0) & (v < h)
    ui, vi = u[inside].astype(int), v[inside].astype(int)
    seen = np.zeros_like(inside)
    seen[inside] = np.abs(scene.depths[src][vi, ui] - z[inside]) < 0.01 * z[inside]
    c_ref, c_src = -Er[:3, :3].T @ Er[:3, 3], -Es[:3, :3].T @ Es[:3, 3]
    a, b = X[:, seen] - c_ref[:, None], X[:, seen] - c_src[:, None]
    cos = (a * b).sum(0) / (np.linalg.norm(a, axis=0) * np.linalg.norm(b, axis=0))
    return float(angle_weight(np.degrees(np.arccos(np.clip(cos, -1, 1)))).sum())


def view_pairs(scene: Scene) -> list:
    """Every view as reference, all others as sources, best :func:`view_score` first."""
    V = len(scene.images)
    pairs = []
    for r in range(V):
        scored = [(s, view_score(scene, r, s)) for s in range(V) if s != r]
        pairs.append((r, sorted(scored, key=lambda x: -x[1])))
    return pairs


#: Everything a scan of ucs-synth holds (gt_points.ply also where ucs-demo writes it).
GENERATED_ENTRIES = {"images": r"\d{8}\.(jpg|png)", "cams": r"\d{8}_cam\.txt", "depth_gt": r"\d{8}\.pfm",
                     "pair.txt": None, "gt_points.ply": None}


def is_generated_scan(path: Path) -> bool:
    """Whether ``path`` looks like a scan ucs-synth wrote: it has pair.txt and depth_gt/. A scan
    from a camera (no depth_gt/) is not one. :func:`write_scan` replaces such a scan only when it
    also holds nothing else but what ucs-synth writes (:data:`GENERATED_ENTRIES`): one where other
    files were put (notes, raw photos) is refused, naming them."""
    return {"pair.txt", "depth_gt"} <= {p.name for p in Path(path).iterdir()}


#: When ``write_scan`` may replace a folder (``check_replaceable``'s and ``atomic_directory``'s terms).
REPLACE_RULE = {"is_replaceable": is_generated_scan, "own_entries": GENERATED_ENTRIES}


def check_cameras(out_dir, scene: Scene, pairs) -> None:
    """Refuse, before anything is written, a scene with a view whose camera ``ucs-run`` would
    refuse as its cam file states it (:func:`~ucsnet_deploy.formats.base.check_view`: its depth
    range by the published rule, its sources' baselines); ``pairs`` as :func:`view_pairs` gives
    them, ``out_dir`` named in the message."""
    cams = [scene.camera(i) for i in range(len(scene.images))]
    for ref, sources in pairs:
        where = f"{Path(out_dir)}: view {ref}'s camera (cams/{ref:08d}_cam.txt)"
        cam = as_read_back(cams[ref], where)
        try:
            check_view(cam, ref, [(s, cams[s]) for s, _ in sources], PUBLISHED.depth_range(cam),
                       PUBLISHED.depth_rule(cam), where)
        except ScanError as exc:
            raise ScanError(f"{exc} (nothing written: ucs-run would refuse this view of the scene; try another "
                            "--seed, or a --size less tall or wide)") from None


def write_scan(out_dir, scene: Scene, image_format: str = "jpg", cloud: bool = False,
               info: dict | None = None) -> Path:
    """Write ``scene`` in the published layout, replacing ``out_dir`` as a whole (only if it is
    empty or a previous scan): ``images/``, ``cams/``, ``pair.txt`` and ``depth_gt/*.pfm``; with
    ``cloud`` also ``gt_points.ply``, the ground-truth cloud, made in the same staged folder (so
    the scan and its cloud are published together or not at all), its size in ``info``
    (``cloud_points``) where given. Every camera is first checked as ``ucs-run`` checks it
    (:func:`check_cameras`), so that nothing is written that it would refuse."""
    import cv2

    if image_format not in ("jpg", "png"):
        raise ValueError(f"image_format: expected 'jpg' or 'png', got {image_format!r}")
    params = [cv2.IMWRITE_JPEG_QUALITY, 95] if image_format == "jpg" else []
    out_dir = Path(out_dir)
    pairs = view_pairs(scene)
    check_cameras(out_dir, scene, pairs)
    with atomic_directory(out_dir, **REPLACE_RULE) as tmp:
        for sub in ("images", "cams", "depth_gt"):
            (tmp / sub).mkdir()
        for i in range(len(scene.images)):
            ok, buf = cv2.imencode(f".{image_format}", cv2.cvtColor(scene.images[i], cv2.COLOR_RGB2BGR),
                                   params)
            if not ok:
                raise RuntimeError(f"cv2 could not encode view {i} as {image_format}")
            (tmp / "images" / f"{i:08d}.{image_format}").write_bytes(buf.tobytes())
            write_cam(tmp / "cams" / f"{i:08d}_cam.txt", scene.camera(i))
            write_pfm(tmp / "depth_gt" / f"{i:08d}.pfm", scene.depths[i])
        write_pair(tmp / "pair.txt", pairs)
        if cloud:
            from ucsnet_deploy.formats.ply import write_ply
            from ucsnet_deploy.runtime.points_eval import ground_truth_cloud

            points, colours = ground_truth_cloud(tmp)
            write_ply(tmp / "gt_points.ply", points, colours)
            if info is not None:
                info["cloud_points"] = len(points)
    return out_dir


def synthesize(out_dir, seed: int = 0, views: int = 5, width: int = 640, height: int = 480,
               image_format: str = "jpg", family: str = "planes", cloud: bool = False) -> dict:
    """Render and write one scan; returns a short summary. ``family`` ``planes`` is this
    module's ring of planes and boxes, any other a :mod:`ucsnet_deploy.synth.world` family;
    ``cloud``: with its ground-truth cloud ``gt_points.ply`` (:func:`write_scan`)."""
    t0 = time.perf_counter()
    check_replaceable(out_dir, **REPLACE_RULE)  # before rendering, not after it
    if family == "planes":
        scene = render_scene(seed, views, width, height)
    else:
        from .world import render_world

        scene = render_world(family, seed, views, width, height)
    written = {"cloud_points": None}
    write_scan(out_dir, scene, image_format, cloud, written)
    valid = scene.depths[scene.depths > 0]
    views = len(scene.images)
    return {"views": views, "width": width, "height": height, "cloud_points": written["cloud_points"],
            "depth_lo": float(valid.min()),
            "depth_hi": float(valid.max()), "seconds": time.perf_counter() - t0}
