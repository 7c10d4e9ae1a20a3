"""A COLMAP sparse model and its images as a scan in the published (MVSNet) layout.

:func:`plan_scan` decides everything from the model and its images' sizes (views, pinhole
cameras, depth ranges, source views); :func:`write_scan` writes the scan: ``images/``
(undistorted where the camera model distorts), ``cams/``, ``pair.txt``, ``sparse/`` and
``views.json`` (each view's COLMAP image id and name, its depth range's origin, notes).
``sparse/`` is the model as the scan's own images show it (:func:`scan_model`: PINHOLE cameras,
the scan's file names, the 2D points moved into the undistorted images), so that the scan is
also a COLMAP workspace whose cameras fit its images; :func:`read_scan_model` reads it, and the
source model that scans written before it kept there (:data:`SCAN_SPARSE_VERSION`).

Views may be of several sizes (cameras of two sizes, portrait and landscape photos): each view
keeps its own camera and size, in its image, its cam file and the scan's model. An image resized
after the reconstruction by one factor (COLMAP's ``images_2``, nerfstudio's downscaled copies)
takes its camera rescaled (:func:`.cameras.rescaled`: as COLMAP rescales one, exact where the
factors across and down differ), with a warning;
an image of any other size than its camera's (a crop) is refused, as are the images of one
camera size at two sizes, and a mix of resized and unresized images (of different camera
sizes: almost certainly a mistake) (:func:`_image_cameras`).

View ``i`` is the ``i``-th registered image in name order.

Source views are ranked by MVSNet's view-selection score over the sparse points two views
share, ``s(i, j) = sum_p G(theta_ij(p))``, ``theta`` the angle between the rays from the two
camera centres to the point, ``G`` a Gaussian of ``theta - 5 deg`` with sigma 1 deg below
5 deg and 10 deg above (:func:`ucsnet_deploy.synth.scene.angle_weight`); at most
``MAX_SOURCES`` views of positive score, ties broken by the nearer camera.

A view's depth range comes from the sparse points it observes: the 1st and 99th percentiles of
their camera depths (a stray point does not stretch it), widened on each side by
``DEPTH_MARGIN`` of that span (and at least 1 % of the near depth:
:func:`ucsnet_deploy.synth.scene.depth_range`), and written as ``DEPTH_MIN`` and the ``DEPTH_INTERVAL`` for which the
published rule ``d_max = d_min + 1.06 * 191.5 * interval`` reaches the far end
(:meth:`UCSNetConfig.depth_interval`). A view that observes fewer than ``MIN_DEPTH_POINTS``
takes the points of the whole model that lie in its view, with a note; where there are none
either, it is refused. A range that ``ucs-run`` would refuse (wider than
:data:`~ucsnet_deploy.formats.base.MAX_DEPTH_RATIO`: points far nearer the camera than the rest)
is refused here, naming the view, with the checks ``ucs-run`` applies
(:func:`~ucsnet_deploy.formats.base.check_depth_range`); a source it would refuse
(:func:`~ucsnet_deploy.formats.base.check_baseline`: at the reference's centre, or too far away)
is left out of ``pair.txt`` with a note.

Before any of that, each view's camera is held to its own observations: the median distance
between a 2D point and the projection of its 3D point (through the camera model, distortion
included) above ``MAX_MEDIAN_REPROJECTION_PX`` is refused, naming the view and the likely causes.
A camera whose undistorted image has a field of view outside ``FIELD_OF_VIEW_DEG`` (a focal
length far too short or too long for its image size: a calibration that failed) is warned
about, not refused (a fisheye lens can be that wide): :attr:`ScanPlan.warnings`, recorded with
the notes in ``views.json``.

Convention: as :mod:`ucsnet_deploy.formats.base` states it. Extrinsics are COLMAP's
world-to-camera poses, unchanged, so the scan's world frame (and unit) is the model's;
intrinsics are those of the undistorted images, pixel (0, 0) the centre of the top-left pixel.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ucsnet_deploy.common.config import UCSNetConfig
from ucsnet_deploy.common.errors import ScanError
from ucsnet_deploy.common.options import Option
from ucsnet_deploy.common.fsutil import atomic_directory, write_text_atomic
from ucsnet_deploy.formats.base import MAX_DEPTH_RATIO, Camera, check_baseline, check_depth_range, check_geometry
from ucsnet_deploy.formats.colmap_model import (MODEL_FILES, ColmapCamera, ColmapImage, ColmapPoint,
                                                SparseModel, check_image_name, find_model_dir, read_model,
                                                write_model)
from ucsnet_deploy.formats.exif import upright
from ucsnet_deploy.formats.mvsnet import CONVERTED_SCAN, as_read_back, write_cam, write_pair
from ucsnet_deploy.synth.scene import angle_weight, depth_range

from .cameras import (MIN_RESIZE_CHANGE, field_of_view, focal_and_centre, intrinsic_matrix, is_uniform_resize,
                      needs_undistortion,
                      normalised_points, pinhole, project, rescaled, undistort_image)

PUBLISHED = UCSNetConfig()
MAX_SOURCES = 10
DEPTH_PERCENTILES = (1.0, 99.0)
DEPTH_MARGIN = 0.10
MIN_DEPTH_POINTS = 3
#: The largest median reprojection error (pixels) of a view's observations that is taken: COLMAP's
#: mapper keeps no observation beyond 4 px (its ``filter_max_reproj_error``), so no COLMAP model's
#: median reaches it, and real models' medians are under a pixel (0.2 px in pycolmap's model of a
#: generated 320x256 scene). A camera that does not fit its model gives more, growing with the
#: image size: poses written camera-to-world 7 px at 160x128 and 15 px at 320x256, cx and cy
#: swapped 45 px at 320x256.
MAX_MEDIAN_REPROJECTION_PX = 4.0
#: The fields of view (degrees, horizontal and vertical, of the undistorted image) a camera is
#: expected in: outside, a warning says the reconstruction is probably wrong. Ordinary lenses give
#: 30 to 100 degrees; a failed self-calibration was seen giving 49 px for 640x480 photos (163
#: degrees; their true focal length is about 820 px, 43 degrees).
FIELD_OF_VIEW_DEG = (1.0, 120.0)
#: What ``views.json`` says it is; a scan directory holding it may be replaced by a new conversion.
SCAN_FORMAT = CONVERTED_SCAN[1]  # formats.mvsnet reads the sizes it states
#: Image files copied as they are (by their lower-case suffix) and the scan's name for them.
COPIED_SUFFIXES = {".jpg": ".jpg", ".jpeg": ".jpg", ".png": ".png"}


@dataclass(eq=False)
class View:
    view_id: int
    image: ColmapImage
    camera: ColmapCamera
    source: Path
    depth_min: float
    depth_max: float
    sparse_points: int
    note: str | None = None
    #: The camera's size in the model where the image file is of another (resized after the
    #: reconstruction: ``camera`` is then the model's camera :func:`.cameras.rescaled` to the image).
    resized_from: tuple[int, int] | None = None

    @property
    def undistort(self) -> bool:
        return needs_undistortion(self.camera)

    def scan_camera(self) -> Camera:
        from ucsnet_deploy.formats.mvsnet import published_camera

        return published_camera(self.image.extrinsic, intrinsic_matrix(self.camera), self.depth_min,
                                PUBLISHED.depth_interval(self.depth_min, self.depth_max))


@dataclass(eq=False)
class ScanPlan:
    model: SparseModel
    images_dir: Path
    views: list[View]
    pairs: list
    notes: list[str] = field(default_factory=list)
    #: view id -> ScanError, for views whose image is missing (only when planned leniently).
    missing: dict = field(default_factory=dict)
    #: What probably makes the scan wrong without stopping it (said as ``warning:`` lines;
    #: ``views.json`` records them after the notes).
    warnings: list[str] = field(default_factory=list)

    def view(self, view_id: int) -> View:
        return self.views[view_id]


def _model_file(model: SparseModel, stem: str) -> str:
    if model.path is None:
        return stem
    for ext in ("bin", "txt"):
        if (model.path / f"{stem}.{ext}").is_file():
            return str(model.path / f"{stem}.{ext}")
    return str(model.path / stem)


def _point_rows(model: SparseModel):
    """``(lengths, rows, image_ids)``: each point's track length (the model's order), and per track
    element (the same order) its point's row among the points in id order and the image it names."""
    P = len(model.points)
    ids = np.fromiter(model.points, np.int64, P)
    lengths = np.fromiter((len(p.image_ids) for p in model.points.values()), np.int64, P)
    rank = np.empty(P, np.int64)
    rank[np.argsort(ids, kind="stable")] = np.arange(P)
    iids = (np.concatenate([p.image_ids for p in model.points.values()]).astype(np.int64) if lengths.sum()
            else np.zeros(0, np.int64))
    return lengths, np.repeat(rank, lengths), iids


def observed_points(model: SparseModel) -> dict[int, np.ndarray]:
    """Image id -> sorted row indices (into the model's points in id order) of the points whose
    track names that image (:func:`observed_points_reference`, as arrays: 200k points with 1.3M
    observations took 0.1 s against 4.4 s)."""
    lengths, rows, iids = _point_rows(model)
    known = np.sort(np.fromiter(model.images, np.int64, len(model.images)))
    where = np.minimum(np.searchsorted(known, iids), max(known.size - 1, 0))
    unknown = np.flatnonzero((known[where] != iids) if known.size else np.ones(iids.size, bool))
    if unknown.size:  # as the reference fails: the first such point's smallest unknown image
        owner = np.repeat(np.arange(lengths.size), lengths)
        mine = unknown[owner[unknown] == owner[unknown[0]]]
        raise KeyError(int(iids[mine].min()))
    order = np.lexsort((rows, iids))
    iids, rows = iids[order], rows[order]
    first = np.ones(iids.size, bool)
    first[1:] = (iids[1:] != iids[:-1]) | (rows[1:] != rows[:-1])
    iids, rows = iids[first], rows[first]
    bounds = np.searchsorted(iids, np.fromiter(model.images, np.int64, len(model.images)))
    ends = np.searchsorted(iids, np.fromiter(model.images, np.int64, len(model.images)), side="right")
    return {iid: rows[a:b] for iid, a, b in zip(model.images, bounds.tolist(), ends.tolist())}


def observed_points_reference(model: SparseModel) -> dict[int, np.ndarray]:
    """:func:`observed_points`, point by point."""
    rows = {pid: r for r, pid in enumerate(sorted(model.points))}
    seen = {iid: [] for iid in model.images}
    for pid, pt in model.points.items():
        for iid in np.unique(pt.image_ids):
            seen[int(iid)].append(rows[pid])
    return {iid: np.array(sorted(r), np.int64) for iid, r in seen.items()}


def _range_of(depths) -> tuple[float, float]:
    lo, hi = np.percentile(depths, DEPTH_PERCENTILES)
    d_min, interval = depth_range(np.array([lo, hi]), margin=DEPTH_MARGIN)
    if d_min <= 0:  # a span far larger than the near depth: keep the near half of it
        d_min = float(lo) / 2
        interval = PUBLISHED.depth_interval(d_min, float(hi) + DEPTH_MARGIN * float(hi - lo))
    return d_min, PUBLISHED.depth_max(d_min, interval)


def _depths(image: ColmapImage, xyz: np.ndarray) -> np.ndarray:
    return xyz @ image.rotation[2] + image.tvec[2]


def _in_view(view_camera: ColmapCamera, image: ColmapImage, xyz: np.ndarray) -> np.ndarray:
    """Depths of the points of ``xyz`` in front of the camera and inside its (pinhole) image."""
    from ucsnet_deploy.runtime.fusion import project

    (u, v), z = project(xyz.T, intrinsic_matrix(view_camera), image.extrinsic)
    with np.errstate(invalid="ignore"):
        inside = (z > 0) & (u >= -0.5) & (u <= view_camera.width - 0.5) & (v >= -0.5) \
            & (v <= view_camera.height - 0.5)
    return z[inside]


def points_in_id_order(model: SparseModel) -> tuple[np.ndarray, np.ndarray]:
    """``(ids (P,) ascending, xyz (P, 3))`` of the model's points: once per model, for lookups by id."""
    ids = np.fromiter(model.points, np.int64, len(model.points))
    order = np.argsort(ids, kind="stable")
    xyz = np.array([p.xyz for p in model.points.values()], np.float64).reshape(-1, 3)
    return ids[order], xyz[order]


def reprojection_errors(model: SparseModel, image: ColmapImage, points=None) -> np.ndarray:
    """Pixel distances between each of ``image``'s 2D points that observes a 3D point and that
    point's projection through the image's pose and its camera model (distortion included:
    :func:`.cameras.project`); inf where the point is behind the camera or projects nowhere.
    ``points``: :func:`points_in_id_order` of the model, where the caller has it already."""
    obs = np.flatnonzero(image.point3D_ids >= 0)
    if obs.size == 0:
        return np.zeros(0)
    ids, xyz = points_in_id_order(model) if points is None else points
    if ids.size == 0:
        return np.full(obs.size, np.inf)
    wanted = image.point3D_ids[obs]
    rows = np.minimum(np.searchsorted(ids, wanted), ids.size - 1)
    named = ids[rows] == wanted  # the readers refuse an id no point has; a model made otherwise may hold one
    X = xyz[rows]
    xc = X @ image.rotation.T + image.tvec
    z = xc[:, 2]
    front = z > 0
    with np.errstate(all="ignore"):
        zs = np.where(front, z, 1.0)
        u, v = project(model.cameras[image.camera_id], xc[:, 0] / zs, xc[:, 1] / zs)
        err = np.hypot(u - image.xys[obs, 0], v - image.xys[obs, 1])
    return np.where(front & named & np.isfinite(err), err, np.inf)


def _check_reprojection(model: SparseModel, vid: int, image: ColmapImage, images_file: str, points) -> None:
    err = reprojection_errors(model, image, points)
    if err.size < MIN_DEPTH_POINTS:
        return  # too few for a median to say anything
    median = float(np.median(err))
    if median <= MAX_MEDIAN_REPROJECTION_PX:
        return
    behind = int(np.isinf(err).sum())
    cam = model.cameras[image.camera_id]
    found = (f"{behind} of its {err.size} observed points lie behind the camera (or project nowhere)"
             if np.isinf(median) else
             f"its {err.size} observed points reproject a median {median:.3g} px from their 2D points"
             + (f" ({behind} lie behind the camera)" if behind else "")
             + f", where a model's own cameras give at most {MAX_MEDIAN_REPROJECTION_PX:g} px")
    raise ScanError(f"{images_file}: image {image.name} (view {vid}, image id {image.image_id}): {found}: its pose or "
                    f"camera {cam.camera_id} ({cam.model} {cam.width}x{cam.height}) does not fit the model; likely "
                    "causes: poses written camera-to-world instead of COLMAP's world-to-camera, cx and cy swapped, "
                    "or a camera of another image size")


def _views_listed(views: list[View], limit: int = 5) -> str:
    shown = ", ".join(f"{v.view_id} ({v.image.name})" for v in views[:limit])
    return f"view{'s' if len(views) > 1 else ''} {shown}" + (f" and {len(views) - limit} more"
                                                            if len(views) > limit else "")


def field_of_view_warnings(model: SparseModel, views: list[View]) -> list[str]:
    """One warning per camera of ``views`` whose undistorted image's horizontal or vertical field
    of view (:func:`.cameras.field_of_view`) is outside :data:`FIELD_OF_VIEW_DEG`, naming the
    camera, its views, its focal length and the field of view."""
    lo, hi = FIELD_OF_VIEW_DEG
    # Cameras alike (COLMAP makes one per image by default) are said once, their ids listed.
    by_camera: dict[tuple, list[View]] = {}
    for v in views:
        c = v.camera
        by_camera.setdefault((c.model, c.width, c.height, tuple(np.round(c.params, 9))), []).append(v)
    where = f"{_model_file(model, 'cameras')}: " if model.path is not None else ""
    warnings = []
    for cam_views in by_camera.values():
        cam = cam_views[0].camera
        ids = sorted({v.camera.camera_id for v in cam_views})
        label = f"camera {ids[0]}" if len(ids) == 1 else f"cameras {', '.join(map(str, ids))} (alike)"
        across, down = field_of_view(cam)
        if lo <= across <= hi and lo <= down <= hi:
            continue
        fx, fy = focal_and_centre(cam)[:2]
        focal = f"focal length {fx:.6g} px" if fx == fy else f"focal lengths fx {fx:.6g} px, fy {fy:.6g} px"
        kind = "wide" if max(across, down) > hi else "narrow"
        warnings.append(
            f"{where}{label} ({cam.model} {cam.width}x{cam.height}; {_views_listed(cam_views)}): {focal}, a "
            f"field of view of {across:.3g} x {down:.3g} degrees (horizontal x vertical) after undistortion, outside "
            f"{lo:g} to {hi:g} degrees: the reconstruction is probably wrong (a calibration that failed) unless the "
            f"lens really is that {kind}; where the intrinsics are known, give them: ucs-colmap PHOTOS "
            "--camera-model PINHOLE --camera-params fx,fy,cx,cy (COLMAP's pixel convention), or in COLMAP "
            "--ImageReader.camera_model and --ImageReader.camera_params with --Mapper.ba_refine_focal_length 0")
    return warnings


#: The most (view pair, point) angles :func:`view_scores` computes at once, for one view (memory: about
#: 80 bytes each); a view with more is scored pair by pair.
SCORE_CHUNK = 1 << 21


def view_scores(centres: np.ndarray, seen: list[np.ndarray], xyz: np.ndarray) -> np.ndarray:
    """(V, V) MVSNet view-selection scores over shared points (0 on the diagonal).

    :func:`view_scores_reference` over the points' tracks instead of over pairs of views: for
    each view ``i``, each point it sees gives the angle between ``i`` and every later view that
    sees it (300 views, 200k points: 0.6 s against 6.7 s), and each pair's weights are summed in
    the reference's order (the points' rows, ascending, by ``np.sum``), so that the scores are
    the reference's to the bit. Memory is bounded by one view's pairs: a view whose points give
    more than :data:`SCORE_CHUNK` pairs (long tracks: every point seen by hundreds of views) is
    scored pair by pair, as the reference does."""
    V = len(seen)
    scores = np.zeros((V, V))
    counts = np.fromiter(map(len, seen), np.int64, V)
    if counts.sum() == 0:
        return scores
    views = np.repeat(np.arange(V), counts)
    rows = np.concatenate(seen).astype(np.int64)
    order = np.lexsort((views, rows))  # by point, each point's views ascending
    views, rows = views[order], rows[order]
    group = np.flatnonzero(np.r_[True, rows[1:] != rows[:-1]])
    size = np.diff(np.r_[group, rows.size])
    later = np.repeat(size, size) - (np.arange(rows.size) - np.repeat(group, size)) - 1  # views after each
    # The ray from each camera to each point it sees, and its length, once: the reference's
    # per-pair values, element by element.
    ray = centres[views] - xyz[rows]
    length = np.linalg.norm(ray, axis=1)
    of_view = np.argsort(views, kind="stable")  # each view's observations, its points ascending
    bounds = np.r_[0, np.cumsum(counts)].tolist()
    for i in range(V):
        firsts = of_view[bounds[i]:bounds[i + 1]]
        n = later[firsts]
        total = int(n.sum())
        if total > SCORE_CHUNK:
            _score_row(scores, i, centres, seen, xyz)
            continue
        if total == 0:
            continue
        first = np.repeat(firsts, n)
        second = first + 1 + np.arange(total) - np.repeat(np.cumsum(n) - n, n)
        cos = np.einsum("ij,ij->i", ray[first], ray[second]) / (length[first] * length[second])
        weights = angle_weight(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))))
        j = views[second]
        by_j = np.argsort(j, kind="stable")  # points ascending within each pair, as they came
        j, weights = j[by_j], weights[by_j]
        starts = np.flatnonzero(np.r_[True, j[1:] != j[:-1]])
        for other, a, b in zip(j[starts].tolist(), starts.tolist(), np.r_[starts[1:], j.size].tolist()):
            scores[i, other] = scores[other, i] = float(weights[a:b].sum())
    return scores


def _score_row(scores: np.ndarray, i: int, centres: np.ndarray, seen: list[np.ndarray], xyz: np.ndarray) -> None:
    """Fill ``scores`` for view ``i`` and each later view, pair by pair (:func:`view_scores_reference`)."""
    for j in range(i + 1, len(seen)):
        shared = np.intersect1d(seen[i], seen[j], assume_unique=True)
        if shared.size == 0:
            continue
        X = xyz[shared]
        a, b = centres[i] - X, centres[j] - X
        cos = np.einsum("ij,ij->i", a, b) / (np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1))
        theta = np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))
        scores[i, j] = scores[j, i] = float(angle_weight(theta).sum())


def view_scores_reference(centres: np.ndarray, seen: list[np.ndarray], xyz: np.ndarray) -> np.ndarray:
    """:func:`view_scores`, pair by pair of views: the specification."""
    scores = np.zeros((len(seen), len(seen)))
    for i in range(len(seen)):
        _score_row(scores, i, centres, seen, xyz)
    return scores


def rank_sources(scores: np.ndarray, centres: np.ndarray, max_sources: int = MAX_SOURCES, refuse=None):
    """``(pairs, isolated, dropped)``: ``pairs`` as :class:`~ucsnet_deploy.formats.base.Scan` holds
    them; the views that share no point with any usable other (given their nearest usable cameras
    instead); ``{(ref, source): why}`` for the sources ``refuse(ref, source)`` (a reason, or None:
    usable) left out where they would have been listed. A view may end with no source."""
    V = len(scores)
    pairs, isolated, dropped = [], [], {}

    def first_usable(i, ranked):
        kept = []
        for j in ranked:
            why = dropped.get((i, j)) or (refuse(i, j) if refuse is not None else None)
            if why:
                dropped[(i, j)] = why
                continue
            kept.append(j)
            if len(kept) == max_sources:
                break
        return kept

    for i in range(V):
        dist = np.linalg.norm(centres - centres[i], axis=1)
        others = [j for j in range(V) if j != i]
        positive = sorted((j for j in others if scores[i, j] > 0), key=lambda j: (-scores[i, j], dist[j]))
        kept = first_usable(i, positive)
        if not kept:
            isolated.append(i)
            kept = first_usable(i, sorted(others, key=lambda j: dist[j]))
        pairs.append((i, [(j, float(scores[i, j])) for j in kept]))
    return pairs, isolated, dropped


def plan_scan(model: SparseModel, images_dir, strict: bool = True) -> ScanPlan:
    """Views, cameras, depth ranges and source views of ``model`` whose images are in ``images_dir``.

    ``strict=False``: a view whose image file is missing is recorded in ``ScanPlan.missing``
    instead of stopping the plan.
    """
    images_dir = Path(images_dir)
    images_file = _model_file(model, "images")
    ordered = sorted(model.images.values(), key=lambda im: im.name)
    if len(ordered) < 2:
        raise ScanError(f"{images_file}: {len(ordered)} registered image(s); a scan needs at least 2")
    for im in ordered:
        cam = model.cameras[im.camera_id]
        try:
            project(cam, np.zeros(1), np.zeros(1))
            fx, fy = focal_and_centre(cam)[:2]
        except ScanError as exc:
            raise ScanError(f"{_model_file(model, 'cameras')}: {exc} (image {im.name})") from None
        if not (np.isfinite(cam.params).all() and fx > 0 and fy > 0):
            raise ScanError(f"{_model_file(model, 'cameras')}: camera {cam.camera_id} ({cam.model}, image {im.name}): "
                            f"expected finite parameters and positive focal lengths, got "
                            f"{', '.join(f'{v:g}' for v in cam.params)}")
    points = points_in_id_order(model)
    _check_views(model, ordered, images_file, points)
    missing = {}
    for vid, im in enumerate(ordered):
        src = images_dir / im.name
        if not src.is_file():
            err = ScanError(f"{src}: no such file (image {im.image_id} of {images_file}); the workspace's "
                            f"images are missing")
            if strict:  # the way on: restore it, or run what is there
                raise ScanError(f"{err}: restore it, or give the workspace to ucs-run with ", Option("keep_going", True),
                                ", which runs the views whose images are there")
            missing[vid] = err
    image_cameras, resized_from, resize_warnings = _image_cameras(model, ordered, images_dir, missing)

    xyz = points[1]
    if len(xyz) < MIN_DEPTH_POINTS:
        raise ScanError(f"{_model_file(model, 'points3D')}: the model has {len(xyz)} sparse point(s); depth ranges "
                        f"come from them and need at least {MIN_DEPTH_POINTS} in each view: the points are missing "
                        "(an empty points3D, or a model written without them)")
    seen_by_image = observed_points(model)
    seen = [seen_by_image[im.image_id] for im in ordered]
    centres = np.array([im.centre for im in ordered])
    views, notes = _views_with_ranges(ordered, image_cameras, resized_from, images_dir, seen, xyz, images_file)
    scores = view_scores(centres, seen, xyz)
    refuse = _baseline_rule(views, images_file)
    pairs, isolated, dropped = rank_sources(scores, centres, refuse=refuse)
    for (ref, s), why in dropped.items():
        notes.append(f"view {ref} ({ordered[ref].name}): view {s} ({ordered[s].name}) left out of its sources: {why}")
    for vid in isolated:
        shared = "any usable" if (scores[vid] > 0).any() else "any other"
        notes.append(f"view {vid} ({ordered[vid].name}) shares no sparse point with {shared} view: its "
                     "sources are the nearest cameras")
    for ref, sources in pairs:
        if not sources:
            why = next(w for (r, _), w in dropped.items() if r == ref)
            raise ScanError(f"{images_file}: image {ordered[ref].name} (view {ref}) has no usable source view "
                            f"(ucs-run would refuse each): {why}")
    return ScanPlan(model, images_dir, views, pairs, notes, missing,
                    warnings=resize_warnings + field_of_view_warnings(model, views))


def _check_views(model: SparseModel, ordered: list[ColmapImage], images_file: str, points) -> None:
    """Each view's pose and camera (:func:`check_geometry`), then its camera held to its own
    observations (:func:`_check_reprojection`); ``points``: :func:`points_in_id_order`."""
    cameras_file = _model_file(model, "cameras")
    for vid, im in enumerate(ordered):
        cam = model.cameras[im.camera_id]
        check_geometry(im.extrinsic, intrinsic_matrix(cam), f"{images_file}: image {im.name} (view {vid})'s pose",
                       f"{cameras_file}: camera {cam.camera_id} (image {im.name})")
        _check_reprojection(model, vid, im, images_file, points)


def _views_with_ranges(ordered, image_cameras, resized_from, images_dir: Path, seen, xyz, images_file: str):
    """``(views, notes)``: each view with its depth range from the sparse points it observes
    (``seen``: rows of ``xyz``), or from the model's points in its view where it observes too
    few (a note), checked as ``ucs-run`` checks it (:func:`_check_range`)."""
    notes, views = [], []
    for vid, im in enumerate(ordered):
        cam = image_cameras[vid]
        depths = _depths(im, xyz[seen[vid]])
        depths = depths[depths > 0]
        note = None
        if depths.size < MIN_DEPTH_POINTS:
            depths = _in_view(cam, im, xyz)
            if depths.size < MIN_DEPTH_POINTS:
                raise ScanError(f"{images_file}: image {im.name} (view {vid}) observes {len(seen[vid])} sparse "
                                f"point(s) and only {depths.size} of the model's {len(xyz)} lie in its view: no "
                                "depth range can be had for it; remove it from the model")
            note = (f"view {vid} ({im.name}) observes {len(seen[vid])} sparse point(s): depth range from the "
                    f"{depths.size} points of the other views that lie in its view")
            notes.append(note)
        d_min, d_max = _range_of(depths)
        view = View(vid, im, cam, images_dir / im.name, d_min, d_max, len(seen[vid]), note, resized_from[vid])
        _check_range(view, depths, images_file)
        views.append(view)
    return views, notes


def _image_file_size(path: Path) -> tuple[int, int]:
    """``(width, height)`` of an image file in its stored pixel grid: from its header where the
    format has one that says it (:func:`~ucsnet_deploy.formats.images.image_size`), else decoded."""
    import cv2

    from ucsnet_deploy.formats.images import image_size

    size = image_size(path)
    if size is None:
        img = read_8bit(path, cv2.IMREAD_UNCHANGED)
        size = (img.shape[1], img.shape[0])
    return int(size[0]), int(size[1])


def _image_cameras(model: SparseModel, ordered: list[ColmapImage], images_dir: Path, missing: dict):
    """``(cameras, resized_from, warnings)``, each view's camera as its image file has it: the
    model's where the sizes agree; for an image resized after the reconstruction by one factor
    (:func:`.cameras.is_uniform_resize`: COLMAP's ``images_2``, say), its camera
    :func:`.cameras.rescaled` to it, the model's size in ``resized_from`` and one warning per
    (camera size, image size). The rule is per camera size (the model's cameras may be of
    several): the images of one camera size are all of one size, the cameras' or one resize of
    it, and either no camera size is resized or every one is. Any other size (a crop), the
    images of one camera size at two sizes, and a mix of resized and unresized camera sizes are
    refused, naming an image; a view whose image is missing takes the resize the others of its
    camera's size have."""
    sizes = {vid: _image_file_size(images_dir / im.name) for vid, im in enumerate(ordered) if vid not in missing}
    # camera size -> (image size, the first view's image name and camera id)
    resize: dict[tuple[int, int], tuple[tuple[int, int], str, int]] = {}
    for vid, size in sizes.items():
        im = ordered[vid]
        cam = model.cameras[im.camera_id]
        own = (cam.width, cam.height)
        if size != own and not is_uniform_resize(own, size):
            raise ScanError(f"{images_dir / im.name}: image is {size[0]}x{size[1]}, but its camera "
                            f"{cam.camera_id} in the model is {cam.width}x{cam.height} (images resized by one "
                            f"factor, {1 - MIN_RESIZE_CHANGE:g} or less, or {1 + MIN_RESIZE_CHANGE:g} or more, are "
                            "taken with their cameras rescaled; a cropped image is not)")
        if own not in resize:
            resize[own] = (size, im.name, cam.camera_id)
            continue
        first_size, first_name, first_id = resize[own]
        if size != first_size:
            raise ScanError(f"{images_dir / im.name}: image is {size[0]}x{size[1]} (its camera {cam.camera_id} in "
                            f"the model is {own[0]}x{own[1]}), but {first_name}, also of a {own[0]}x{own[1]} camera "
                            f"({first_id}), is {first_size[0]}x{first_size[1]}: the images of cameras of one size "
                            "must all be of one size, the cameras' or one resize of it: give every image at its "
                            "camera's size, or every one resized by the same factor")
    kept = [(own, entry) for own, entry in resize.items() if entry[0] == own]
    moved = [(own, entry) for own, entry in resize.items() if entry[0] != own]
    if kept and moved:
        (own, (size, name, cid)), (own2, (_, name2, cid2)) = moved[0], kept[0]
        raise ScanError(f"{images_dir / name}: image is {size[0]}x{size[1]}, resized from its camera {cid}'s "
                        f"{own[0]}x{own[1]} in the model, but {name2} is at its camera {cid2}'s size, "
                        f"{own2[0]}x{own2[1]}: the images of some camera sizes are resized after the "
                        "reconstruction and those of others are not, which is almost certainly a mistake (images "
                        "of two workspaces, or a resize left half done): give every image at its camera's size, "
                        "or every one resized")
    cameras, resized_from, warnings = [], [], []
    for vid, im in enumerate(ordered):
        cam = model.cameras[im.camera_id]
        own = (cam.width, cam.height)
        size = sizes.get(vid, resize.get(own, (own,))[0])
        cameras.append(cam if size == own else rescaled(cam, *size))
        resized_from.append(None if size == own else own)
    several = len(resize) > 1
    for own, (size, _, _) in resize.items():
        if size == own:
            continue
        sx, sy = size[0] / own[0], size[1] / own[1]
        factor = f"{sx:.6g}" if sx == sy else f"{sx:.6g} across and {sy:.6g} down"
        which = f"the images of the {own[0]}x{own[1]} cameras" if several else "the images"
        # A single-focal camera resized by two factors is written as its two-focal twin: said here.
        twins = sorted({(m.camera_id, m.model, c.model) for m, c in
                        ((model.cameras[im.camera_id], c) for im, c in zip(ordered, cameras))
                        if (m.width, m.height) == own and m.model != c.model})
        became = "".join(f"; camera {cid} ({was}) becomes {now}, its distortion the same, so that each side keeps "
                         "its own factor" for cid, was, now in twins[:3])
        if len(twins) > 3:
            became += f" (and {len(twins) - 3} more cameras alike)"
        warnings.append(f"{images_dir}: {which} are {size[0]}x{size[1]}, their cameras in the model {own[0]}x"
                        f"{own[1]}: resized after the reconstruction (by {factor}); the cameras are scaled to "
                        "match (focal lengths and principal points, each times its side's factor), the poses and "
                        f"depth ranges are the model's{became}")
    return cameras, resized_from, warnings


def _as_read_back(view: View, images_file: str) -> Camera:
    """The view's camera as ``ucs-run`` reads it back from its cam file."""
    return as_read_back(view.scan_camera(), f"{images_file}: image {view.image.name} (view {view.view_id})")


def _check_range(view: View, depths: np.ndarray, images_file: str) -> None:
    """:func:`check_depth_range` on the view's range as ``ucs-run`` reads it, before anything is
    written; the message says where the range came from."""
    cam = _as_read_back(view, images_file)
    lo, hi = np.percentile(depths, DEPTH_PERCENTILES)
    try:
        check_depth_range(cam, PUBLISHED.depth_range(cam), f"from its {depths.size} sparse depths: percentiles "
                          f"{DEPTH_PERCENTILES[0]:g} to {DEPTH_PERCENTILES[1]:g}, {lo:.6g} to {hi:.6g}, widened by "
                          f"{DEPTH_MARGIN:.0%} of the span")
    except ScanError as exc:
        wide = hi > MAX_DEPTH_RATIO * lo
        raise ScanError(*exc.parts, ": ucs-run would refuse it" + (
                        "; the model's points in this view lie at very different depths (points far nearer the "
                        "camera than the rest: outliers of the model?)" if wide else "")) from None


def _baseline_rule(views: list[View], images_file: str):
    """``refuse(ref, source)`` for :func:`rank_sources`: why :func:`check_baseline` (which
    ``ucs-run`` applies to each source it uses) refuses the pair, or None."""
    cams = [_as_read_back(v, images_file) for v in views]
    d_max = [PUBLISHED.depth_range(c)[1] for c in cams]

    def refuse(ref: int, source: int):
        try:
            check_baseline(cams[ref], cams[source], d_max[ref], ref, source, images_file)
        except ScanError as exc:
            return str(exc).split(": ", 1)[-1]
        return None

    return refuse


# --------------------------------------------------------------------------------------------
# Writing


def source_fingerprint(plan: ScanPlan) -> str:
    """A digest of the model files and of each image's name, size and modification time: a
    conversion with the same one is the same conversion."""
    h = hashlib.sha256()
    if plan.model.path is not None:
        for stem in MODEL_FILES:
            p = Path(_model_file(plan.model, stem))
            if p.is_file():
                h.update(p.read_bytes())
    for v in plan.views:
        st = v.source.stat() if v.source.is_file() else None
        h.update(f"{v.image.name}\0{st.st_size if st else -1}\0{st.st_mtime_ns if st else -1}\n".encode())
    return h.hexdigest()


def is_converted_scan(path) -> bool:
    """Whether ``path`` holds a scan this module wrote (and so may be replaced by a new one)."""
    try:
        return read_views(path) is not None
    except ScanError:
        return False


#: When :func:`write_scan` may replace a folder (``check_replaceable``'s and ``atomic_directory``'s
#: terms): a previous scan of this module holding nothing but what it writes.
REPLACE_RULE = {"is_replaceable": is_converted_scan,
                "own_entries": {"images": r"\d{8}\.\w+", "cams": r"\d{8}_cam\.txt", "pair.txt": None,
                                "sparse": r"(cameras|images|points3D)\.(bin|txt)", "views.json": None}}


def read_8bit(path, flags=None) -> np.ndarray:
    """The image file decoded as OpenCV does (BGR, 8 bit; ``flags`` default ``IMREAD_COLOR``),
    in its stored pixel grid: an EXIF orientation is not applied, as COLMAP does not apply it
    (its cameras and poses are of the stored pixels). A :class:`ScanError` names a missing,
    empty, undecodable or oversized one."""
    import cv2

    try:
        raw = np.fromfile(path, np.uint8)
    except OSError:
        raise ScanError(f"{path}: no such file or not readable") from None
    flags = cv2.IMREAD_COLOR if flags is None else flags
    if flags != cv2.IMREAD_UNCHANGED:  # which ignores the orientation already
        flags |= cv2.IMREAD_IGNORE_ORIENTATION
    from ucsnet_deploy.formats.images import decode_image

    return decode_image(raw, flags, path)


def _write_view_image(view: View, out_images: Path) -> str:
    """The view's image in the scan (copied where no undistortion is needed); its file name."""
    import cv2

    suffix = view.source.suffix.lower()
    img = read_8bit(view.source)
    if img.shape[:2] != (view.camera.height, view.camera.width):  # changed since the plan read its size
        model_size = view.resized_from or (view.camera.width, view.camera.height)
        raise ScanError(f"{view.source}: image is {img.shape[1]}x{img.shape[0]}, but its camera "
                        f"{view.camera.camera_id} in the model is {model_size[0]}x{model_size[1]}"
                        + (f" (and the image was {view.camera.width}x{view.camera.height})" if view.resized_from
                           else ""))
    if not view.undistort and suffix in COPIED_SUFFIXES:
        name = f"{view.view_id:08d}{COPIED_SUFFIXES[suffix]}"
        # Upright: the pixels as stored, which the camera describes, also where viewers and
        # browsers would turn them by an EXIF orientation.
        (out_images / name).write_bytes(upright(view.source.read_bytes()))
        return name
    img = undistort_image(img, view.camera)
    # A lossy source stays lossy (quality 95), anything else becomes PNG.
    ext, params = (".jpg", [cv2.IMWRITE_JPEG_QUALITY, 95]) if suffix in (".jpg", ".jpeg") else (".png", [])
    ok, buf = cv2.imencode(ext, img, params)
    if not ok:
        raise RuntimeError(f"cv2 could not encode view {view.view_id} as {ext}")
    name = f"{view.view_id:08d}{ext}"
    (out_images / name).write_bytes(buf.tobytes())
    return name


def scan_model(model: SparseModel, written) -> SparseModel:
    """The scan's own sparse model: ``model`` as the scan's images show it, which COLMAP (or
    pycolmap, or ``ucs-run --colmap-output``) reads beside ``images/`` as a workspace.

    ``written``: ``(image_id, file, camera)`` per image in the scan, ``file`` its name in
    ``images/``, ``camera`` the camera of the image as it was read (the model's, or
    :func:`.cameras.rescaled` to a resized image: :attr:`View.camera`). Each image keeps its id,
    camera id and pose and is named ``file``; each camera becomes the ``PINHOLE`` of its
    undistorted image (:func:`.cameras.pinhole`); each 2D point that observes a 3D point moves
    to where the undistorted image has it (scaled as the image was, then through
    :func:`.cameras.normalised_points` and the pinhole), and is dropped where that lies outside
    the image (the corners an undistortion blackens) or cannot be had; 2D points that observe no
    3D point are left out. Every 3D point is kept, its track the observations kept (possibly
    none). Images of ``model`` not in ``written`` (a view whose image is missing) are left out.
    """
    written = list(written)
    cameras, images, kept_ids = {}, {}, []
    for image_id, file, camera in written:
        im, pids = _scan_image(model, cameras, image_id, file, camera)
        images[image_id] = im
        kept_ids.append(pids)
    # Each point's track: its observations in the order of ``written``, then of the 2D points.
    P = len(model.points)
    point_ids = np.fromiter(model.points, np.int64, P)
    counts = np.fromiter(map(len, kept_ids), np.int64, len(kept_ids))
    flat = np.concatenate(kept_ids) if kept_ids else np.zeros(0, np.int64)
    sorter = np.argsort(point_ids, kind="stable")
    at = np.minimum(np.searchsorted(point_ids[sorter], flat), max(P - 1, 0))  # sorted first: 5x faster
    row = sorter[at] if P else at
    missing = np.flatnonzero(point_ids[row] != flat) if P else np.arange(flat.size)
    if missing.size:
        raise KeyError(int(flat[missing[0]]))  # as the reference fails on a point the model lacks
    order = np.argsort(row, kind="stable")
    track_image = np.repeat(np.fromiter((w[0] for w in written), np.int64, len(kept_ids)), counts)[order]
    track_idx = (np.arange(flat.size) - np.repeat(np.cumsum(counts) - counts, counts))[order]
    per_point = np.bincount(row, minlength=P)
    ends = np.cumsum(per_point)
    points = {}
    for (pid, p), a, b in zip(model.points.items(), (ends - per_point).tolist(), ends.tolist()):
        points[pid] = ColmapPoint(pid, p.xyz.copy(), p.rgb.copy(), p.error, track_image[a:b], track_idx[a:b])
    return SparseModel(cameras, images, points)


def _scan_image(model: SparseModel, cameras: dict, image_id: int, file: str, camera: ColmapCamera):
    """``(image, point ids)``: the scan's image of ``image_id`` (:func:`scan_model`) and the 3D
    point ids of its 2D points; ``cameras`` gains its pinhole camera where it has none yet."""
    im = model.images[image_id]
    source = model.cameras[im.camera_id]
    obs = np.flatnonzero(im.point3D_ids >= 0)
    uv = im.xys[obs] * [camera.width / source.width, camera.height / source.height]
    x, y, ok = normalised_points(camera, uv[:, 0], uv[:, 1])
    cam = cameras.setdefault(im.camera_id, pinhole(camera))
    fx, fy, cx, cy = cam.params
    with np.errstate(invalid="ignore"):
        u, v = fx * x + cx, fy * y + cy
        ok &= (u >= 0) & (u <= cam.width) & (v >= 0) & (v <= cam.height)
    pids = im.point3D_ids[obs[ok]].astype(np.int64)
    return ColmapImage(image_id, im.qvec.copy(), im.tvec.copy(), im.camera_id, file,
                       np.stack([u[ok], v[ok]], 1).reshape(-1, 2), pids), pids


def scan_model_reference(model: SparseModel, written) -> SparseModel:
    """:func:`scan_model`, its tracks built observation by observation: the specification."""
    cameras, images, tracks = {}, {}, {pid: [] for pid in model.points}
    for image_id, file, camera in written:
        images[image_id], pids = _scan_image(model, cameras, image_id, file, camera)
        for idx, pid in enumerate(pids):
            tracks[int(pid)].append((image_id, idx))
    points = {}
    for pid, p in model.points.items():
        track = np.array(tracks[pid], np.int64).reshape(-1, 2)
        points[pid] = ColmapPoint(pid, p.xyz.copy(), p.rgb.copy(), p.error, track[:, 0], track[:, 1])
    return SparseModel(cameras, images, points)


#: ``views.json``'s ``version`` from which the scan's ``sparse/`` is its own model
#: (:func:`scan_model`); version 1 scans kept the source model there as it was read (distorted
#: cameras, the source's image names), which :func:`read_scan_model` converts on reading.
SCAN_SPARSE_VERSION = 2


def read_scan_model(scan_dir, meta: dict | None = None) -> SparseModel | None:
    """The sparse model of a scan of this module, as :func:`scan_model` gives it, whichever
    kind its ``sparse/`` holds (``views.json``'s ``version``: see :data:`SCAN_SPARSE_VERSION`);
    None where the scan has no ``views.json`` or no model. ``meta``: its :func:`read_views`,
    where the caller has it."""
    scan_dir = Path(scan_dir)
    meta = read_views(scan_dir) if meta is None else meta
    folder = find_model_dir(scan_dir / "sparse") if meta is not None else None
    if folder is None:
        return None
    model = read_model(folder)
    if meta.get("version", 1) >= SCAN_SPARSE_VERSION:
        return model
    written = []
    for r in meta["views"]:
        im = model.images.get(int(r["image_id"]))
        file = r.get("file")
        if im is None or not isinstance(file, str) or not (scan_dir / "images" / file).is_file():
            continue  # a view left out of the scan
        written.append((im.image_id, file, model.cameras[im.camera_id]))  # sizes: a version 1 scan refused others
    return scan_model(model, written)


def write_scan(plan: ScanPlan, out_dir, source=None, extra: dict | None = None, log=None,
               skip_missing: bool = False) -> Path:
    """Write ``plan`` as a scan at ``out_dir``, replacing it as a whole (only if it is empty or a
    previous conversion). ``extra``: more keys for ``views.json`` (timings, unregistered images).
    ``skip_missing``: views whose image is missing are left out (``pair.txt`` still names them,
    so a lenient reader reports them) instead of stopping the write."""
    out_dir = Path(out_dir)
    if plan.missing and not skip_missing:
        raise next(iter(plan.missing.values()))
    with atomic_directory(out_dir, **REPLACE_RULE) as tmp:
        (tmp / "images").mkdir()
        (tmp / "cams").mkdir()
        records, written = [], []
        for v in plan.views:
            if v.view_id in plan.missing:
                continue
            if log is not None:
                log(f"  view {v.view_id:3d}: {v.image.name}" + (" (undistorted)" if v.undistort else ""))
            file = _write_view_image(v, tmp / "images")
            cam = v.scan_camera()
            write_cam(tmp / "cams" / f"{v.view_id:08d}_cam.txt", cam)
            records.append({"id": v.view_id, "image_id": v.image.image_id, "name": v.image.name, "file": file,
                            "camera_id": v.camera.camera_id, "camera_model": v.camera.model,
                            "undistorted": v.undistort, "sparse_points": v.sparse_points,
                            "depth_range": [v.depth_min, v.depth_max], "note": v.note,
                            # The written image's size, which its cam file is for (ucs-run checks it).
                            "size": [int(v.camera.width), int(v.camera.height)],
                            **({"resized_from": list(v.resized_from)} if v.resized_from else {})})
            written.append((v.image.image_id, file, v.camera))
        write_pair(tmp / "pair.txt", plan.pairs)
        write_model(tmp / "sparse", scan_model(plan.model, written))
        meta = {"format": SCAN_FORMAT, "version": SCAN_SPARSE_VERSION, "source": str(source) if source else None,
                "model": str(plan.model.path) if plan.model.path else None,
                "images": str(plan.images_dir), "fingerprint": source_fingerprint(plan),
                "depth_rule": {"percentiles": list(DEPTH_PERCENTILES), "margin": DEPTH_MARGIN,
                               "depth_interval_factor": PUBLISHED.depth_interval_factor},
                "views": records, "notes": plan.notes + plan.warnings, **(extra or {})}
        write_text_atomic(tmp / "views.json", json.dumps(meta, indent=2) + "\n")
    return out_dir


def read_views(scan_dir) -> dict | None:
    """``views.json`` of a converted scan, or None for a scan that is not one."""
    path = Path(scan_dir) / "views.json"
    if not path.is_file():
        return None
    try:
        meta = json.loads(path.read_text())
    except ValueError as exc:
        raise ScanError(f"{path}: not JSON ({exc})") from None
    if not isinstance(meta, dict) or meta.get("format") != SCAN_FORMAT:
        raise ScanError(f"{path}: expected a {SCAN_FORMAT} file (written by ucs-colmap)")
    views = meta.get("views")
    if not isinstance(views, list) or not all(isinstance(r, dict) for r in views):
        raise ScanError(f"{path}: expected 'views' to be a list of objects (written by ucs-colmap)")
    for k, r in enumerate(views):
        try:
            int(r["id"]), int(r["image_id"])
        except (KeyError, TypeError, ValueError):
            raise ScanError(f"{path}: views[{k}]: expected integer 'id' and 'image_id'") from None
        if not isinstance(r.get("name"), str):
            raise ScanError(f"{path}: views[{k}]: expected a string 'name'")
        check_image_name(r["name"], f"{path}: views[{k}]")
    return meta
