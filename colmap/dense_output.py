"""An ``ucs-run`` output as a COLMAP dense workspace, which COLMAP's fusion (``stereo_fusion``) reads.

From ``OUT/<scan>/`` (``depth/<id>.pfm``, ``confidence/<id>.pfm``, ``cams/<id>_cam.txt``,
``images/<id>.jpg``, as the README's "Output layout" gives them) :func:`write_colmap_workspace`
writes::

    images/<name>                              the processed image, under the view's COLMAP name
    sparse/{cameras,images,points3D}.bin       one PINHOLE camera per view, of the processed size;
                                               the poses of the run; the scan's sparse points with
                                               their tracks among these views (COLMAP's fusion
                                               pairs views by shared points), or, for a scan
                                               without a model, a grid of depth-map points seen
                                               by the views whose depth agrees
    stereo/depth_maps/<name>.geometric.bin     stage-3 depth, 0 below the confidence threshold
    stereo/normal_maps/<name>.geometric.bin    normals of that depth map, camera frame, facing
                                               the camera
    stereo/fusion.cfg, stereo/patch-match.cfg  the views, and each one's sources (pair.txt's)
    stereo/FUSION.txt                          how to fuse the workspace with COLMAP as ucs-run
                                               fuses (:func:`fusion_instructions`): the
                                               ``colmap stereo_fusion`` command line and the
                                               ``pycolmap.stereo_fusion`` call, with
                                               :func:`fusion_options`' settings (COLMAP's
                                               defaults keep a small fraction of the points)
    shift.json                                 only where the workspace is recentred (below):
                                               the translation to add to its coordinates

A view's name is its original image name where the scan came from ``ucs-colmap`` (its
``views.json``), else ``<id>.jpg``. The world frame is the run's cameras', which for a scan of
``ucs-colmap`` is the sparse model's: fused points land beside the model's own. Where the
cameras lie far from that frame's origin (a georeferenced model: coordinates of 1e6 and more;
the rule :func:`ucsnet_deploy.custom_ops.projection.recentred` applies to each view of the
run), the workspace is written recentred: every camera and point minus one shift
(:func:`workspace_shift`, in float64), which ``shift.json`` and ``stereo/FUSION.txt`` give,
as COLMAP's fusion computes in float32: of a generated scene 450 to 700 units deep (3 views,
160x128, true depth), it fused 13241 points in the scene's own frame, 12698 with the frame 1.3e7
away, 1392 at 1.3e8 and none at 1.3e9; recentred, 13241 at each.

Convention: the run's intrinsics put pixel (0, 0) at the centre of the top-left pixel, COLMAP's
at its corner: ``cx, cy`` gain half a pixel here. Depth is camera z in the scan's unit.
"""

from __future__ import annotations

import itertools
import json
import shlex
import textwrap
from pathlib import Path

import numpy as np

from ucsnet_deploy.common.config import UCSNetConfig
from ucsnet_deploy.common.errors import ScanError
from ucsnet_deploy.common.fsutil import atomic_directory
from ucsnet_deploy.formats.colmap_dense import (depth_map_path, normal_map_path, write_array, write_fusion_cfg,
                                                write_patch_match_cfg)
from ucsnet_deploy.formats.colmap_model import (ColmapCamera, ColmapImage, ColmapPoint, SparseModel,
                                                rotation_to_qvec, write_model)
from ucsnet_deploy.custom_ops.projection import far_from_origin, origin_moved
from ucsnet_deploy.formats.base import camera_centre
from ucsnet_deploy.formats.mvsnet import read_cam
from ucsnet_deploy.formats.pfm import read_pfm
from ucsnet_deploy.runtime.fusion import FusionSettings, backproject, project

from .convert import read_8bit, read_scan_model, read_views


#: COLMAP's ``max_normal_error`` that passes any two normals: the angle between them is at most 180 degrees.
NO_NORMAL_CHECK_DEG = 180.0


def fusion_options(settings: FusionSettings = FusionSettings()) -> dict:
    """pycolmap ``StereoFusionOptions`` keyword arguments that ask COLMAP's fusion for what
    :mod:`ucsnet_deploy.runtime.fusion` checks: a pixel fused with at least ``min_consistent``
    others within ``max_reprojection_px`` and ``max_relative_depth``, and no check of normals,
    which that fusion does not make (COLMAP's default, pixels whose normals differ by at most
    10 degrees, kept a third of the points of a generated 6-view 320x256 scene: 16k, against 46k
    without it)."""
    return {"min_num_pixels": settings.min_consistent + 1, "max_reproj_error": settings.max_reprojection_px,
            "max_depth_error": settings.max_relative_depth, "max_normal_error": NO_NORMAL_CHECK_DEG,
            "check_num_images": settings.sources}


#: The file beside ``stereo/fusion.cfg`` that says how to fuse the workspace (:func:`fusion_instructions`).
INSTRUCTIONS_NAME = "FUSION.txt"


def _option_value(value) -> str:
    """A number as both COLMAP's command line and Python read it back exactly."""
    return str(value) if isinstance(value, (bool, int)) else repr(float(value))


#: The file at the workspace's root that gives the shift of a recentred workspace (:func:`workspace_shift`).
SHIFT_NAME = "shift.json"


def workspace_shift(cameras) -> np.ndarray | None:
    """The translation ``s`` (3,) a workspace of ``cameras`` (the run's
    :class:`~ucsnet_deploy.formats.base.Camera` of each view) is written minus (a world point
    ``X`` is the workspace's ``X - s``), or None where it is written as the run has it.

    A shift is made where the run recentred a view (its camera centre beyond
    :data:`~ucsnet_deploy.custom_ops.projection.RECENTRE_BEYOND` times its depth range's far end
    from the origin): the mean camera centre, rounded to the power of ten at or below the largest
    far end, and to whole units at least (a round number, exact in float64 and in its decimal
    text, which leaves the mean centre within half a depth range, or half a unit, of the
    origin)."""
    config = UCSNetConfig()
    centres = np.array([camera_centre(c.extrinsic) for c in cameras], np.float64).reshape(-1, 3)
    reach = np.array([config.depth_range(c)[1] for c in cameras], np.float64)
    if not any(far_from_origin(c, r) for c, r in zip(centres, reach)):
        return None
    step = 10.0 ** max(np.floor(np.log10(reach.max())), 0.0)  # whole units at least: a shift written exactly
    return np.round(centres.mean(0) / step) * step


def shifted_extrinsic(E: np.ndarray, shift: np.ndarray | None) -> np.ndarray:
    """``E`` (4, 4) of the same camera in the workspace's frame (``X' = X - shift``:
    :func:`~ucsnet_deploy.custom_ops.projection.origin_moved`); ``E`` itself without a shift."""
    return E if shift is None else origin_moved(E, shift)


def _shift_text(shift: np.ndarray) -> str:
    """FUSION.txt's section on a recentred workspace."""
    values = [repr(float(v)) for v in shift]
    sums = ", ".join(f"{axis} {'-' if v.startswith('-') else '+'} {v.removeprefix('-')}"
                     for axis, v in zip("xyz", values))
    about = textwrap.fill(
        "This workspace is recentred: the run's cameras lie far from the scan's world origin (a georeferenced "
        "model), where COLMAP's fusion, which projects in float32, loses most of the points. Every coordinate here "
        "(the poses and points in sparse/, and the cloud COLMAP fuses from this workspace) is the scan's minus "
        f"the shift below, which {SHIFT_NAME} beside stereo/ also holds. To move the fused cloud back into "
        "the scan's frame, add the shift to each point, in float64: float32, as in COLMAP's PLY, keeps about 7 "
        "significant digits (1 unit at 1e7), so keep the cloud as it is with the shift beside it, or write the "
        "moved points in double precision.", width=96, break_on_hyphens=False,
        break_long_words=False)
    return f"""
The workspace's frame
---------------------

{about}

    shift = ({", ".join(values)})
    x_scan, y_scan, z_scan = {sums}
"""


def fusion_instructions(workspace, settings: FusionSettings | None = None, shift: np.ndarray | None = None) -> str:
    """The text of ``stereo/FUSION.txt`` for the workspace at ``workspace`` (its path as written
    into the commands): COLMAP's fusion of it with :func:`fusion_options` of ``settings`` (default:
    ucs-run's default fusion), as a ``colmap stereo_fusion`` command line (each option
    ``--StereoFusion.<name>``, as COLMAP's option manager names pycolmap's ``StereoFusionOptions``
    attributes) and as a ``pycolmap.stereo_fusion`` call. The output goes beside the workspace:
    ucs-run refuses to replace a workspace that holds files it did not write. ``shift``: that of a
    recentred workspace (:func:`workspace_shift`), and how to move the fused cloud back."""
    ws = Path(workspace).absolute()
    output = ws.parent / f"{ws.name}_fused.ply"
    options = fusion_options(settings or FusionSettings())
    flags = " ".join(f"--StereoFusion.{k} {_option_value(v)}" for k, v in options.items())
    kwargs = ", ".join(f"{k}={_option_value(v)}" for k, v in options.items())
    listed = ", ".join(f"{k} {_option_value(v)}" for k, v in options.items())
    whose = (f"this run's fusion settings: {listed}." if settings is not None else
             f"ucs-run's default fusion settings: {listed}. For a run given other --fuse-* options, change them "
             "to match: min_num_pixels is --fuse-min-views + 1, max_reproj_error --fuse-reprojection, "
             "max_depth_error --fuse-relative-depth.")
    about = textwrap.fill(
        "This is a COLMAP dense workspace written by ucs-run --colmap-output: depth and normal maps in stereo/, "
        "the views in stereo/fusion.cfg, cameras and poses in sparse/. COLMAP's fusion with its default options "
        "keeps a small fraction of the points ucs-run's own fusion keeps: by default it wants at least 5 fused "
        "pixels a point (min_num_pixels 5) and normals within 10 degrees of each other (max_normal_error 10), "
        f"which ucs-run's fusion does not check. The options below ask COLMAP for {whose} Even so COLMAP's cloud "
        "has several times fewer points than ucs-run's fused.ply: COLMAP makes one point of each group of "
        "agreeing pixels, ucs-run one of each agreeing pixel of every reference view.", width=96,
        break_on_hyphens=False, break_long_words=False)
    return f"""\
Fusing this workspace with COLMAP as ucs-run fuses its depth maps
=================================================================

{about}

COLMAP's command line:

    colmap stereo_fusion --workspace_path {shlex.quote(str(ws))} --workspace_format COLMAP --input_type geometric --output_path {shlex.quote(str(output))} {flags}

pycolmap:

    import pycolmap

    options = pycolmap.StereoFusionOptions({kwargs})
    pycolmap.stereo_fusion({str(output)!r}, {str(ws)!r}, workspace_format="COLMAP", input_type="geometric", output_type="PLY", options=options)

The fused cloud is written beside the workspace, not into it: ucs-run replaces this folder as a
whole, and refuses to while it holds files it did not write (such as a fused.ply). The paths are
the workspace's as it was written; where it has moved since, give its new path.
""" + (_shift_text(shift) if shift is not None else "")


def normals_from_depth(depth: np.ndarray, K: np.ndarray) -> np.ndarray:
    """(H, W, 3) unit normals in the camera frame of a depth map (0 where depth <= 0), each
    facing the camera (``n . X < 0`` for the pixel's point ``X``).

    Tangents are central differences of the back-projected points where both neighbours have
    depth, one-sided where only one has; a pixel without a neighbour with depth along x or
    along y gets no normal.
    """
    h, w = depth.shape
    d = np.asarray(depth, np.float64)
    valid = np.isfinite(d) & (d > 0)
    d = np.where(valid, d, 0.0)
    ys, xs = np.mgrid[0:h, 0:w].astype(np.float64)
    X = np.stack([(xs - K[0, 2]) / K[0, 0] * d, (ys - K[1, 2]) / K[1, 1] * d, d], -1)

    def tangent(axis):
        pad = [(0, 0)] * 3
        pad[axis] = (1, 1)
        Xp = np.pad(X, pad)
        vp = np.pad(valid, pad[:2])
        n = X.shape[axis]
        take = lambda a, s: np.take(a, np.arange(s, s + n), axis=axis)  # noqa: E731
        fwd, back = take(vp, 2) & valid, take(vp, 0) & valid
        t = np.where((fwd & back)[..., None], (take(Xp, 2) - take(Xp, 0)) / 2,
                     np.where(fwd[..., None], take(Xp, 2) - X, X - take(Xp, 0)))
        return t, fwd | back

    tx, okx = tangent(1)
    ty, oky = tangent(0)
    n = np.cross(tx, ty)
    norm = np.linalg.norm(n, axis=-1, keepdims=True)
    ok = valid & okx & oky & (norm[..., 0] > 0)
    n = np.where(ok[..., None], n / np.where(norm > 0, norm, 1.0), 0.0)
    n = np.where((np.einsum("hwc,hwc->hw", n, X) > 0)[..., None], -n, n)
    return n.astype(np.float32)


def _view_names(scan, view_ids) -> dict[int, str]:
    meta = read_views(scan.root)
    if meta is None:
        return {v: f"{v:08d}.jpg" for v in view_ids}
    by_id = {int(r["id"]): r["name"] for r in meta["views"]}
    missing = [v for v in view_ids if v not in by_id]
    if missing:
        raise ScanError(f"{scan.root / 'views.json'}: no name for view(s) {missing}")
    return {v: by_id[v] for v in view_ids}


#: Pixel step of the grid of depth-map points that stand in for a sparse model where a scan has none.
GRID_STEP = 16
#: Relative depth difference within which a view sees a depth-map point of another view.
SEEN_RELATIVE_DEPTH = 0.01


def _model_tracks(scan, image_ids: dict[int, int], meta: dict):
    """``(xyz (P, 3), rgb (P, 3), tracks)`` of the scan's sparse model
    (:func:`~.convert.read_scan_model`: a scan's own, whichever kind it holds), each track the
    written views that observed the point; None where the scan has no model."""
    model = read_scan_model(scan.root, meta)
    return None if model is None else model_tracks(model, image_ids)


def model_tracks(model: SparseModel, image_ids: dict[int, int]):
    """``(xyz (P, 3), rgb (P, 3), tracks)`` of the points of ``model`` that views of
    ``image_ids`` (view id -> image id) observe, each track those views, ascending
    (:func:`model_tracks_reference`, as arrays)."""
    view_of = {iid: v for v, iid in image_ids.items()}
    P = len(model.points)
    pts = list(model.points.values())
    lengths = np.fromiter((len(p.image_ids) for p in pts), np.int64, P)
    iids = np.concatenate([p.image_ids for p in pts]).astype(np.int64) if lengths.sum() else np.zeros(0, np.int64)
    owner = np.repeat(np.arange(P), lengths)
    known = np.fromiter(view_of, np.int64, len(view_of))
    sorter = np.argsort(known, kind="stable")
    at = np.minimum(np.searchsorted(known, iids, sorter=sorter), max(known.size - 1, 0))
    found = known[sorter[at]] == iids if known.size else np.zeros(iids.size, bool)
    views = np.fromiter(view_of.values(), np.int64, len(view_of))[sorter[at[found]]] if known.size else iids[:0]
    owner = owner[found]
    order = np.lexsort((views, owner))
    owner, views = owner[order], views[order]
    first = np.r_[True, (owner[1:] != owner[:-1]) | (views[1:] != views[:-1])] if owner.size else owner.astype(bool)
    owner, views = owner[first], views[first]
    starts = np.flatnonzero(np.r_[True, owner[1:] != owner[:-1]]) if owner.size else owner
    ends = np.r_[starts[1:], owner.size].astype(np.int64)
    rows = owner[starts]
    flat = views.tolist()
    tracks = [flat[a:b] for a, b in zip(starts.tolist(), ends.tolist())]
    xyz = np.array([pts[r].xyz for r in rows.tolist()]).reshape(-1, 3)
    rgb = np.array([pts[r].rgb for r in rows.tolist()], np.uint8).reshape(-1, 3)
    return xyz, rgb, tracks


def model_tracks_reference(model: SparseModel, image_ids: dict[int, int]):
    """:func:`model_tracks`, point by point: the specification."""
    view_of = {iid: v for v, iid in image_ids.items()}
    xyz, rgb, tracks = [], [], []
    for p in model.points.values():
        track = sorted({view_of[int(i)] for i in p.image_ids if int(i) in view_of})
        if track:
            xyz.append(p.xyz)
            rgb.append(p.rgb)
            tracks.append(track)
    return np.array(xyz).reshape(-1, 3), np.array(rgb, np.uint8).reshape(-1, 3), tracks


def _depth_tracks(views: dict):
    """Stand-in sparse points: every ``GRID_STEP``-th pixel with depth of every view, observed by
    each view whose depth map agrees there (within ``SEEN_RELATIVE_DEPTH``)."""
    xyz, rgb, tracks = [], [], []
    for v, (depth, K, E, image) in views.items():
        ys, xs = np.mgrid[GRID_STEP // 2:depth.shape[0]:GRID_STEP, GRID_STEP // 2:depth.shape[1]:GRID_STEP]
        ok = depth[ys, xs] > 0
        X = backproject(depth.astype(np.float64), K, E).reshape(3, *depth.shape)[:, ys[ok], xs[ok]].T
        order = list(views)
        seen = np.stack([np.ones(len(X), bool) if o == v else _sees(views[o], X) for o in order])
        shared = np.flatnonzero(seen.sum(0) > 1)
        xyz.append(X[shared])
        rgb.append(image[ys[ok][shared], xs[ok][shared]])
        tracks += [[order[i] for i in np.flatnonzero(seen[:, k])] for k in shared]
    if not xyz:
        return np.zeros((0, 3)), np.zeros((0, 3), np.uint8), []
    return np.concatenate(xyz), np.concatenate(rgb).astype(np.uint8), tracks


def _uvz(K, E, X):
    """Pixel ``u``, ``v`` and depth ``z`` of world points ``X`` (N, 3) (:mod:`..runtime.fusion`'s)."""
    uv, z = project(X.T, K, E)
    return uv[0], uv[1], z


def _sees(view, X) -> np.ndarray:
    depth, K, E, _ = view
    u, v, z = _uvz(K, E, X)
    h, w = depth.shape
    inside = (z > 0) & (u > -0.5) & (u < w - 0.5) & (v > -0.5) & (v < h - 0.5)
    ui = np.clip(np.rint(np.nan_to_num(u)).astype(int), 0, w - 1)
    vi = np.clip(np.rint(np.nan_to_num(v)).astype(int), 0, h - 1)
    d = depth[vi, ui]
    with np.errstate(divide="ignore", invalid="ignore"):
        return inside & (d > 0) & (np.abs(d - z) < SEEN_RELATIVE_DEPTH * z)


def _sparse_model(cameras, images, views, image_ids, xyz, rgb, tracks) -> SparseModel:
    """The model COLMAP's fusion reads: it pairs views by the points they share, so every
    point's track is there, each observation a 2D point at the point's projection
    (:func:`_sparse_model_reference`, as arrays; tracks naming a view twice, or one not in
    ``views``, are left to it)."""
    K = len(tracks)
    lengths = np.fromiter(map(len, tracks), np.int64, K)
    flat = np.fromiter(itertools.chain.from_iterable(tracks), np.int64, int(lengths.sum()))
    owner = np.repeat(np.arange(K), lengths)
    order = np.lexsort((owner, flat))  # by view, each view's points ascending
    v_sorted, o_sorted = flat[order], owner[order]
    twice = (v_sorted[1:] == v_sorted[:-1]) & (o_sorted[1:] == o_sorted[:-1])
    view_ids = np.fromiter(views, np.int64, len(views))
    keys = np.fromiter(image_ids, np.int64, len(image_ids))
    vals = np.fromiter(image_ids.values(), np.int64, len(image_ids))
    if twice.any() or not np.isin(flat, view_ids).all() or not np.isin(view_ids, keys).all():
        return _sparse_model_reference(cameras, images, views, image_ids, xyz, rgb, tracks)
    starts = np.searchsorted(v_sorted, view_ids)
    ends = np.searchsorted(v_sorted, view_ids, side="right")
    idx = np.empty(flat.size, np.int64)
    idx[order] = np.arange(flat.size) - np.searchsorted(v_sorted, v_sorted)  # place among its view's points
    sorter = np.argsort(keys, kind="stable")
    image_of = vals[sorter[np.searchsorted(keys, flat, sorter=sorter)]]
    bounds = np.r_[0, np.cumsum(lengths)].tolist()
    points = {}
    for k in range(K):
        a, b = bounds[k], bounds[k + 1]
        points[k + 1] = ColmapPoint(k + 1, xyz[k], rgb[k], 0.0, image_of[a:b], idx[a:b])
    for v, a, b in zip(views, starts.tolist(), ends.tolist()):
        pids = o_sorted[a:b] + 1
        _, Kv, E, _ = views[v]
        u, w, _ = _uvz(Kv, E, xyz[pids - 1].reshape(-1, 3))
        im = images[image_ids[v]]
        im.xys = np.stack([u + 0.5, w + 0.5], 1).reshape(-1, 2)
        im.point3D_ids = pids.astype(np.int64)
    return SparseModel(cameras, images, points)


def _sparse_model_reference(cameras, images, views, image_ids, xyz, rgb, tracks) -> SparseModel:
    """:func:`_sparse_model`, observation by observation: the specification."""
    obs = {v: [] for v in views}
    points = {}
    for k, track in enumerate(tracks):
        pid = k + 1
        for v in track:
            obs[v].append(pid)
        points[pid] = ColmapPoint(pid, xyz[k], rgb[k], 0.0, np.array([image_ids[v] for v in track], np.int64),
                                  np.zeros(len(track), np.int64))
    for v, pids in obs.items():
        _, K, E, _ = views[v]
        u, w, _ = _uvz(K, E, xyz[np.array(pids, np.int64) - 1].reshape(-1, 3))
        im = images[image_ids[v]]
        im.xys = np.stack([u + 0.5, w + 0.5], 1).reshape(-1, 2)
        im.point3D_ids = np.array(pids, np.int64)
        for idx, pid in enumerate(pids):
            p = points[pid]
            p.point2D_idxs[list(p.image_ids).index(image_ids[v])] = idx
    return SparseModel(cameras, images, points)


def _image_bytes(run_image: Path, name: str) -> bytes:
    """The run's JPEG as it is under a JPEG name, else re-encoded to the name's format."""
    import cv2

    if Path(name).suffix.lower() in (".jpg", ".jpeg"):
        return run_image.read_bytes()
    ok, buf = cv2.imencode(Path(name).suffix.lower(), read_8bit(run_image))
    if not ok:
        raise ScanError(f"{run_image}: cannot be written as {name} (unreadable, or a format OpenCV cannot write)")
    return buf.tobytes()


def _rgb(path: Path) -> np.ndarray:
    import cv2

    return cv2.cvtColor(read_8bit(path), cv2.COLOR_BGR2RGB)


#: When a workspace may be replaced (``check_replaceable``'s and ``atomic_directory``'s terms): one
#: this module wrote (its ``stereo/fusion.cfg``), holding nothing but what it writes.
REPLACE_RULE = {"is_replaceable": lambda p: (p / "stereo" / "fusion.cfg").is_file(),
                "own_entries": {"images": None, "sparse": r"(cameras|images|points3D)\.bin", "stereo": None,
                                SHIFT_NAME: None}}


def write_colmap_workspace(run_scan_dir, scan, view_ids, out_dir=None,
                           min_confidence: float = FusionSettings().min_confidence,
                           settings: FusionSettings | None = None) -> Path:
    """Write the COLMAP dense workspace of the views ``view_ids`` of an ``ucs-run`` output.

    ``run_scan_dir``: ``OUT/<scan>``; ``scan``: the scan the run read (its pairs, names and
    sparse points); ``out_dir``: where (default ``OUT/<scan>/colmap``), replaced as a whole only
    if empty or an earlier one with nothing added (:data:`REPLACE_RULE`). Depth below
    ``min_confidence`` (the fusion's threshold) is left out. ``settings``: the run's fusion
    settings, which ``stereo/FUSION.txt`` gives COLMAP (default: ucs-run's defaults). Returns
    ``out_dir``.
    """
    run = Path(run_scan_dir)
    out = Path(out_dir) if out_dir is not None else run / "colmap"
    view_ids = [int(v) for v in view_ids]
    names = _view_names(scan, view_ids)
    meta = read_views(scan.root)
    image_ids = ({int(r["id"]): int(r["image_id"]) for r in meta["views"]} if meta is not None
                 else {v: v + 1 for v in view_ids})
    cameras, images, views = {}, {}, {}
    cams = {v: read_cam(run / "cams" / f"{v:08d}_cam.txt") for v in view_ids}
    shift = workspace_shift(list(cams.values()))
    with atomic_directory(out, **REPLACE_RULE) as tmp:
        for sub in ("images", "stereo/depth_maps", "stereo/normal_maps"):
            (tmp / sub).mkdir(parents=True)
        for v in view_ids:
            tag = f"{v:08d}"
            cam = cams[v]
            depth = read_pfm(run / "depth" / f"{tag}.pfm")
            conf = read_pfm(run / "confidence" / f"{tag}.pfm")
            if conf.shape != depth.shape:
                raise ScanError(f"{run / 'confidence' / f'{tag}.pfm'}: {conf.shape[1]}x{conf.shape[0]}, but the "
                                f"depth map is {depth.shape[1]}x{depth.shape[0]}")
            depth = np.where(np.isfinite(depth) & (conf >= min_confidence), depth, 0.0).astype(np.float32)
            h, w = depth.shape
            K, E = cam.intrinsic, shifted_extrinsic(cam.extrinsic, shift)
            iid = image_ids[v]
            cameras[iid] = ColmapCamera(iid, "PINHOLE", w, h,
                                        np.array([K[0, 0], K[1, 1], K[0, 2] + 0.5, K[1, 2] + 0.5]))
            images[iid] = ColmapImage(iid, rotation_to_qvec(E[:3, :3]), E[:3, 3].copy(), iid, names[v])
            image_file = tmp / "images" / names[v]
            image_file.parent.mkdir(parents=True, exist_ok=True)
            image_file.write_bytes(_image_bytes(run / "images" / f"{tag}.jpg", names[v]))
            for path, array in ((depth_map_path(tmp, names[v]), depth),
                                (normal_map_path(tmp, names[v]), normals_from_depth(depth, K))):
                path.parent.mkdir(parents=True, exist_ok=True)
                write_array(path, array)
            views[v] = (depth, K, E, _rgb(image_file))
        # The views written: a run under --keep-going may have done fewer than the scan has.
        written_ids = {v: image_ids[v] for v in view_ids}
        tracks = _model_tracks(scan, written_ids, meta) if meta is not None else None
        if tracks is not None and shift is not None:
            tracks = (tracks[0] - shift, *tracks[1:])
        if tracks is None:
            tracks = _depth_tracks(views)  # of the shifted cameras: shifted already
        write_model(tmp / "sparse", _sparse_model(cameras, images, views, image_ids, *tracks))
        chosen = set(view_ids)
        sources = {ref: [s for s, _ in srcs if s in chosen] for ref, srcs in scan.pairs}
        write_patch_match_cfg(tmp / "stereo" / "patch-match.cfg",
                              [(names[v], [names[s] for s in sources.get(v, [])] or "__auto__") for v in view_ids])
        write_fusion_cfg(tmp / "stereo" / "fusion.cfg", [names[v] for v in view_ids])
        (tmp / "stereo" / INSTRUCTIONS_NAME).write_text(fusion_instructions(out, settings, shift), encoding="utf-8")
        if shift is not None:
            (tmp / SHIFT_NAME).write_text(json.dumps({
                "shift": [float(v) for v in shift],
                "about": "this workspace's coordinates (sparse/, and what COLMAP fuses from it) are the scan's minus "
                         "shift: add shift, in float64, to move them back"}, indent=2) + "\n", encoding="utf-8")
    return out
