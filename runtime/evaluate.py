"""``evaluate_run``: depth and uncertainty quality of a run's maps against ground-truth depth.

Per stage: mean and median absolute and relative error, the fraction of pixels within 1 %, 2 %
and 5 % relative error, and for the intervals (half-widths) the fraction that covers the ground
truth and their mean length (full length, 2 x half-width: the paper's Table 3 quantities).
Views without a ground-truth file are left out and listed (``views_without_ground_truth``);
only a run none of whose views has ground truth is refused.

Convention: ground truth ``depth_gt/<id>.pfm`` is a single-channel PFM at the scan's original
image size; a pixel that is 0, negative or non-finite has no ground truth. It is brought to each
stage's size by nearest sampling, as the published training does; a ground truth neither at its
scan's image size (the run's multiple-of-32 resize may change the aspect ratio) nor of the
aspect ratio of the run's (stage 3) maps is refused. Absolute errors and interval lengths
are in the cameras' depth unit, which nothing in a run records: ``units`` names it where the
caller knows it (``mm`` for DTU and ucs-synth scans).
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import cv2
import numpy as np

from ucsnet_deploy.common.errors import UcsError
from ucsnet_deploy.common.tables import format_table as format_table_text

from ucsnet_deploy.formats.pfm import read_pfm
from ucsnet_deploy.formats.ply_reader import check_regular

from .depth_scores import THRESHOLDS
from .outdir import RECORDS, RUN_ENTRIES

STAGE_SUFFIX = {"stage1": "_stage1", "stage2": "_stage2", "stage3": ""}
#: Each stage's maps are stage 3's size divided by this (the network size is a multiple of 32).
STAGE_DIVISOR = {"stage1": 4, "stage2": 2, "stage3": 1}
STAGE_WORD = {1: "the size", 2: "half the size", 4: "a quarter of the size"}
#: The largest float32: per-pixel values beyond it are kept in float64.
_F32_MAX = float(np.finfo(np.float32).max)


def _gt_dir(gt) -> Path:
    gt = Path(gt)
    return gt / "depth_gt" if (gt / "depth_gt").is_dir() else gt


#: Relative aspect-ratio difference up to which a ground truth is resampled to the run's size
#: (the network size is the image floored to a multiple of 32, which changes the aspect a little).
ASPECT_TOLERANCE = 0.03


def units_label(units: str | None) -> str:
    """``[mm]`` where the depth unit is known, else ``[depth units]``."""
    return f"[{units}]" if units else "[depth units]"


def read_map(path, what: str = "depth map") -> np.ndarray:
    """A single-channel PFM (h, w) float32: anything but a regular file (or a link to one) and a
    3-channel PFM are refused naming the file; ``what`` names the map for the message."""
    check_regular(path, f"a 1-channel {what} (PFM)")
    data = read_pfm(path)
    if data.ndim != 2:
        raise UcsError(f"{path}: a 3-channel PFM ('PF'), expected a 1-channel {what} ('Pf')")
    return data


def read_depth_gt(path) -> np.ndarray:
    """A ground-truth depth map (h, w) float32; a 3-channel PFM is refused."""
    return read_map(path, "ground-truth depth map")


def _wxh(shape) -> str:
    return f"{shape[1]}x{shape[0]}"


def check_not_in_run(run_dir, path, flag: str) -> None:
    """Refuse a ground truth ``path`` (given as ``flag``) that is the run folder itself or lies
    inside one of the entries ucs-run writes there (``depth/``, ``interval/``, ``fused.ply``...):
    the run's own output compared with itself says nothing. Links are followed."""
    run, target = Path(run_dir).resolve(), Path(path).resolve()
    if target == run:
        raise UcsError(f"{flag} {path}: is the run folder {run_dir} itself; expected ground truth from "
                       "elsewhere, not the run's own output")
    if target.is_relative_to(run):
        first = target.relative_to(run).parts[0]
        if first in RUN_ENTRIES:
            rel = "is" if target == run / first else "lies in"
            raise UcsError(f"{flag} {path}: {rel} {Path(run_dir) / first}, which ucs-run writes; expected "
                           "ground truth from elsewhere, not the run's own output")


def _is_run_output(folder: Path) -> bool:
    """Whether ``folder`` holds what ucs-run writes into one output scan (its maps, its records,
    its report or fused cloud)."""
    return any((folder / name).is_dir() for name in ("depth", RECORDS)) or \
        any(os.path.lexists(folder / name) for name in ("fused.ply", "report.json"))


def _is_input_scan(folder: Path) -> bool:
    """Whether ``folder`` is laid out as a scan ucs-run reads (pair.txt, or cams/ and images/)."""
    return (folder / "pair.txt").is_file() or ((folder / "cams").is_dir() and (folder / "images").is_dir())


#: Scan folders named in the refusal of ucs-run's output folder given as RUN.
SHOWN_SCANS = 5


def check_run_folder(run_dir) -> None:
    """Refuse a ``RUN`` that is not one scan's output of ucs-run but a folder taken for one: a
    scan ucs-run reads (its input), or ucs-run's ``--out`` folder (one folder per scan), naming
    what to give instead. Anything else is left to the readers, which name the missing file."""
    run = Path(run_dir)
    if not run.exists() and not run.is_symlink():
        raise UcsError(f"RUN {run_dir}: no such folder; expected the folder ucs-run writes for one scan "
                       "(OUT/<scan> after ucs-run SCAN --out OUT)")
    if not run.is_dir() or _is_run_output(run):
        return
    if _is_input_scan(run):
        has = ", ".join(name for name in ("pair.txt", "cams/", "images/", "depth_gt/")
                        if (run / name.rstrip("/")).exists())
        raise UcsError(f"RUN {run_dir}: is a scan that ucs-run reads ({has}; no depth/ or records/), not its "
                       f"output; expected the folder ucs-run writes for it, OUT/{run.resolve().name} after "
                       f"ucs-run {run_dir} --out OUT")
    try:
        scans = sorted(p for p in run.iterdir() if p.is_dir() and _is_run_output(p))
    except OSError:
        return
    if scans:
        shown = ", ".join(str(Path(run_dir) / p.name) for p in scans[:SHOWN_SCANS])
        more = f" and {len(scans) - SHOWN_SCANS} more" if len(scans) > SHOWN_SCANS else ""
        raise UcsError(f"RUN {run_dir}: is ucs-run's output folder (its --out, one folder per scan), not one "
                       f"scan's output; expected one scan's folder in it (OUT/<scan>): {shown}{more}")


def check_not_in_other_run(out) -> None:
    """Refuse a ``--json`` inside another scan's ucs-run output (its ``eval.json`` or any file
    there): that folder's report draws its ``eval.json`` as the figures of its own maps, and
    ucs-run keeps it beside them, so one run's metrics would be shown as another's. (Inside
    ``RUN`` itself, the refusal is :func:`ucsnet_deploy.common.fsutil.check_apart`'s.)"""
    path = Path(os.path.abspath(out))
    for folder in path.parents:  # ucs-run's own two folders, not any one of them (a 'depth' of the user's)
        if (folder / RECORDS).is_dir() and (folder / "depth").is_dir():
            raise UcsError(f"--json {out}: inside {folder}, another scan's ucs-run output, whose report would take "
                           "these metrics for its own maps'; write them into RUN (its eval.json, the default) or "
                           "apart from every run's folder")


#: Larger than any metrics file ucs-eval writes (a few kB per view).
MAX_METRICS_BYTES = 64 << 20


def check_replaces_metrics(out) -> None:
    """Refuse a ``--json`` that is a file other than a metrics file ucs-eval wrote (a JSON object
    with ``run`` and ``stages`` or ``points``) or an empty one (as ``mktemp`` makes): replacing it
    would lose someone's file, such as an export's manifest.json given by a slip of the hand. (A
    link there is replaced, not what it points at.)"""
    path = Path(out)
    if path.is_symlink() or not path.is_file() or path.stat().st_size == 0:  # an empty one: mktemp's
        return
    try:  # a metrics file is small: a large one is not read to find that out
        found = json.loads(path.read_bytes()) if path.stat().st_size <= MAX_METRICS_BYTES else None
    except (OSError, ValueError):
        found = None
    if not (isinstance(found, dict) and "run" in found and ("stages" in found or "points" in found)):
        raise UcsError(f"--json {out}: exists and is not a metrics file ucs-eval wrote (a JSON object with 'run' "
                       "and 'stages' or 'points'); ucs-eval replaces only its own: give a new path, or remove "
                       "the file first")


def check_ground_truth_dir(run_dir, gt) -> None:
    """:func:`check_not_in_run` of ``--gt`` as given and of the folder of ``<id>.pfm`` it means."""
    check_not_in_run(run_dir, gt, "--gt")
    effective = _gt_dir(gt)
    if effective != Path(gt):
        check_not_in_run(run_dir, effective, "--gt")


#: Relative poses of the run's cams and the --gt scan's agreeing to this (rotation entries;
#: translation as a fraction of its length) are the same cameras.
CAMERA_TOLERANCE = 1e-3


def has_ground_truth(depth: np.ndarray) -> np.ndarray:
    """Pixels with ground truth: finite and positive (0, negative, NaN and inf mean none)."""
    with np.errstate(invalid="ignore"):
        return np.isfinite(depth) & (depth > 0)


def _check_size(gt_shape, run_shape, gt_path, run_path, image_size=None) -> None:
    """The ground truth is at the view's image size (``image_size``, ``(width, height)`` of the
    scan's image where the ground truth comes with its scan; the run resized it to a multiple of
    32 on each side, which may change the aspect ratio: 240x192 to 224x192), or of the run's
    aspect ratio (the run's size, or a scale of it, as DTU's quarter-size depth)."""
    (gh, gw), (h, w) = gt_shape, run_shape
    if image_size is not None and (gw, gh) == tuple(image_size):
        return
    if abs((gw / gh) / (w / h) - 1) > ASPECT_TOLERANCE:
        at = f", nor at its image's size, {image_size[0]}x{image_size[1]}" if image_size is not None else ""
        raise UcsError(f"{gt_path}: ground truth is {gw}x{gh}, the run's depth map {run_path} is {w}x{h}: "
                       f"expected the same aspect ratio (ground truth at the image's or the run's size){at}")


def _scan_image_size(gt, vid: int):
    """``(width, height)`` of view ``vid``'s image in the scan ``gt`` names (a scan holding
    ``depth_gt/``), from its header; None where ``gt`` is a bare folder of depth maps or the
    image cannot be sized."""
    from ucsnet_deploy.formats.images import image_size
    from ucsnet_deploy.formats.mvsnet import image_candidates

    root = Path(gt)
    if not (root / "depth_gt").is_dir():
        return None
    image = next((p for p in image_candidates(root, vid) if p.is_file()), None)
    return image_size(image) if image is not None else None


def _to_size(gt: np.ndarray, h: int, w: int) -> np.ndarray:
    if gt.shape == (h, w):
        return gt
    return cv2.resize(gt, (w, h), interpolation=cv2.INTER_NEAREST)


def finite_or_none(value) -> float | None:
    """``value`` as a float, None where it is not finite (JSON has no NaN or infinity)."""
    value = float(value)
    return value if math.isfinite(value) else None


def _compact(values: np.ndarray) -> np.ndarray:
    """Per-pixel float64 values as float32 where they fit (half the memory), else as they are."""
    if values.size == 0 or float(np.abs(values).max()) <= _F32_MAX:
        return values.astype(np.float32)
    return values


def _mean(values: np.ndarray) -> float | None:
    return finite_or_none(np.mean(values, dtype=np.float64))  # float64 sums: no float32 overflow


def _median(values: np.ndarray) -> float | None:
    # float64: the midpoint of two float32 values near the largest float32 overflows in float32.
    return finite_or_none(np.median(values.astype(np.float64), overwrite_input=True))


def _metrics(err_abs, rel, covered, length) -> dict:
    if err_abs.size == 0:
        return {"pixels": 0}
    out = {"pixels": int(err_abs.size), "mean_abs": _mean(err_abs), "median_abs": _median(err_abs),
           "mean_rel": _mean(rel), "median_rel": _median(rel)}
    for t in THRESHOLDS:
        out[f"within_{round(t * 100)}pct"] = float((rel <= t).mean())
    out["interval_coverage"] = float(covered.mean())
    out["interval_mean_length"] = _mean(length)
    return out


def _read_view_maps(run_dir: Path, vid: int) -> dict:
    """``{stage: (depth, interval)}`` of view ``vid``, each checked: 1-channel, stage 3's size
    divided by the stage's divisor, and each interval the size of its depth map; a half-width
    that is not finite and non-negative where the depth is finite is refused."""
    depth_dir, interval_dir = run_dir / "depth", run_dir / "interval"
    paths = {stage: (depth_dir / f"{vid:08d}{suffix}.pfm", interval_dir / f"{vid:08d}{suffix}.pfm")
             for stage, suffix in STAGE_SUFFIX.items()}
    full_path = paths["stage3"][0]
    full = read_map(full_path, "depth map").shape
    maps = {}
    for stage, (depth_path, interval_path) in paths.items():
        depth = read_map(depth_path, "depth map")
        k = STAGE_DIVISOR[stage]
        want = (full[0] // k, full[1] // k)
        if depth.shape != want:
            raise UcsError(f"{depth_path}: {_wxh(depth.shape)}, expected {_wxh(want)}: {STAGE_WORD[k]} of "
                           f"{full_path} ({_wxh(full)}), as ucs-run writes {stage}")
        interval = read_map(interval_path, "interval map (half-widths)")
        if interval.shape != depth.shape:
            raise UcsError(f"{interval_path}: {_wxh(interval.shape)}, expected {_wxh(depth.shape)} like {depth_path}")
        with np.errstate(invalid="ignore"):
            bad = np.isfinite(depth) & ~(np.isfinite(interval) & (interval >= 0))
        if bad.any():
            raise UcsError(f"{interval_path}: {int(bad.sum())} pixel(s) with a half-width that is not finite "
                           f"or is negative where {depth_path} has a depth; expected finite half-widths >= 0")
        maps[stage] = (depth, interval)
    return maps


class _Parallax:
    """Stage 3's errors per parallax bin (:mod:`.depth_scores`), where ``--gt`` is a scan: its
    cams, every source's ground truth and the run's sources (``report.json``) give each
    evaluated pixel's parallax. ``reason`` says why there is no breakdown otherwise."""

    def __init__(self, run_dir: Path, gt):
        self.rel, self.par, self.reason, self.unchecked = [], [], None, set()
        self._views, self._gts, self._cams = {}, {}, {}
        self.scan = Path(gt)
        self.sources = {}
        if not (self.scan / "cams").is_dir():
            self.reason = "--gt is not a scan with cams/ (the breakdown needs the cameras)"
            return
        path = run_dir / "report.json"

        def count(v):
            if isinstance(v, bool) or not isinstance(v, int) or v < 0:
                raise ValueError(v)
            return v

        try:
            if not path.is_file():
                raise OSError
            report = json.loads(path.read_text())
            self.sources = {count(v["id"]): [count(s) for s in v["sources"]] for v in report["views"]}
        except (OSError, ValueError, KeyError, TypeError, RecursionError):
            self.reason = f"{path}: no readable per-view sources (ids and source ids as whole numbers)"

    def _view(self, vid: int):
        """``(camera, image (W, H))`` of view ``vid``, read once per scan (a view is the source
        of many references)."""
        from ucsnet_deploy.formats.images import image_size
        from ucsnet_deploy.formats.mvsnet import cam_path, find_image, read_cam

        if vid not in self._views:
            cam = self.gt_camera(vid) or read_cam(cam_path(self.scan, vid))  # the latter names what is missing
            image = find_image(self.scan, vid)
            size = image_size(image)
            if size is None:
                raise UcsError(f"{image}: its size cannot be read from its header (PNG, JPEG or BMP)")
            self._views[vid] = cam, size
        return self._views[vid]

    def gt_camera(self, vid: int):
        """View ``vid``'s camera in the ``--gt`` scan, read once (None where it has no cam file)."""
        from ucsnet_deploy.formats.mvsnet import cam_path, read_cam

        if vid not in self._cams:
            path = cam_path(self.scan, vid)
            self._cams[vid] = read_cam(path) if path.is_file() else None
        return self._cams[vid]

    def _ground_truth(self, gt_dir: Path, vid: int):
        """View ``vid``'s ground truth (0 where none), read once per scan; None without a file."""
        if vid not in self._gts:
            path = gt_dir / f"{vid:08d}.pfm"
            d = read_depth_gt(path) if path.is_file() else None
            self._gts[vid] = None if d is None else np.where(has_ground_truth(d), d, 0.0)
        return self._gts[vid]

    def _camera(self, vid: int, shape=None):
        """``(K, E)`` of view ``vid`` with K in the pixel grid of a map of ``shape`` (None: its
        image's own), and that grid's (H, W)."""
        cam, size = self._view(vid)
        shape = (size[1], size[0]) if shape is None else shape
        K = np.array(cam.intrinsic, np.float64)
        K[0] *= shape[1] / size[0]
        K[1] *= shape[0] / size[1]
        return K, cam.extrinsic, shape

    def add(self, vid: int, gt_dir: Path, gt_full: np.ndarray, rel: np.ndarray, valid: np.ndarray, shape) -> None:
        """Stage 3's ``rel`` over its ``valid`` pixels (stage 3's ``shape``) of view ``vid``."""
        from ucsnet_deploy.common.errors import ScanError

        from .depth_scores import parallax_2pct

        if self.reason is not None:
            return
        srcs = self.sources.get(vid)
        if not srcs:
            self.reason = f"view {vid:08d}: no sources in report.json"
            return
        try:
            K, E, _ = self._camera(vid, gt_full.shape)
            sources = []
            for s in srcs:
                d = self._ground_truth(gt_dir, s)
                if d is not None:
                    Ks, Es, _ = self._camera(s, d.shape)
                    sources.append((Ks, Es, d))
                else:  # seen wherever it projects into its image: occlusion unchecked
                    self.unchecked.add(s)
                    sources.append(self._camera(s))
        except (ScanError, UcsError) as exc:
            self.reason = str(exc)
            return
        # Motion in the run's pixels (those the network matched), the ground truth's grid scaled.
        scale = (shape[1] / gt_full.shape[1], shape[0] / gt_full.shape[0])
        par = parallax_2pct(K, E, np.where(has_ground_truth(gt_full), gt_full, 0.0), sources, scale)
        self.par.append(_to_size(par, *shape)[valid])
        self.rel.append(_compact(rel))  # float32 where every value fits

    def table(self) -> dict | None:
        from .depth_scores import by_parallax

        if self.reason is not None or not self.rel:
            return None
        return by_parallax(np.concatenate(self.rel), np.concatenate(self.par))


def _cameras_differ(run_dir: Path, ids: list[int], gt_camera) -> list[int]:
    """Views whose pose relative to the first evaluated view differs between the run's cams and
    those of the --gt scan (``gt_camera(vid)``: its camera, None without one): ground truth of
    another scan, or of the same views at another scale. Relative poses do not depend on the
    world frame, which may differ freely. Empty where either side has no cams to compare."""
    from ucsnet_deploy.common.errors import ScanError
    from ucsnet_deploy.formats.mvsnet import cam_path, read_cam

    poses = []
    for vid in ids:
        a = cam_path(run_dir, vid)
        try:
            gt_cam = gt_camera(vid) if a.is_file() else None
            if gt_cam is not None:
                poses.append((vid, np.asarray(read_cam(a).extrinsic, np.float64),
                              np.asarray(gt_cam.extrinsic, np.float64)))
        except (ScanError, UcsError):
            return []  # a cam file that cannot be read: the breakdown's note says so
    if len(poses) < 2:
        return []
    _, run0, gt0 = poses[0]
    differ = []
    for vid, run_e, gt_e in poses[1:]:
        r, g = run_e @ np.linalg.inv(run0), gt_e @ np.linalg.inv(gt0)
        size = max(float(np.linalg.norm(r[:3, 3])), 1e-12)
        if np.abs(r[:3, :3] - g[:3, :3]).max() > CAMERA_TOLERANCE or \
                np.linalg.norm(r[:3, 3] - g[:3, 3]) > CAMERA_TOLERANCE * size:
            differ.append(vid)
    return differ


def _alignment(run_dir: Path, gt, ids: list[int], parallax) -> dict:
    """:func:`.align.camera_similarity` of the run's cams and the ``--gt`` scan's, over ``ids``."""
    from ucsnet_deploy.formats.mvsnet import cam_path, read_cam

    from .align import camera_similarity

    if not (Path(gt) / "cams").is_dir():
        raise UcsError(f"--align: {gt} has no cams/; the run's frame is fitted to the ground truth's by the cameras of "
                       "both, so --gt must be a scan (cams/ and depth_gt/), as ucs-synth writes")
    run_cams, gt_cams, depths = {}, {}, []
    for vid in ids:
        path = cam_path(run_dir, vid)
        if path.is_file():
            run_cams[vid] = read_cam(path).extrinsic
        gt_cam = parallax.gt_camera(vid)
        if gt_cam is not None:
            gt_cams[vid] = gt_cam.extrinsic
            depths.append(float(gt_cam.depth_min))
    for where, cams in ((f"the run ({run_dir / 'cams'})", run_cams), (f"--gt {gt}", gt_cams)):
        if len(cams) < 2:
            raise UcsError(f"--align: {where} has the cameras of {len(cams)} of the run's {len(ids)} views; fitting the "
                           "run's frame to the ground truth's needs two or more views with cameras in both")
    positive = [d for d in depths if math.isfinite(d) and d > 0]
    return camera_similarity(run_cams, gt_cams, f"--gt {gt}", float(np.median(positive)) if positive else None)


def evaluate_run(run_dir, gt, units: str | None = None, align: bool = False) -> dict:
    """Metrics per stage over the views of ``run_dir`` (``OUT/<scan>``) that have ground truth.

    ``gt``: a folder of ``<id>.pfm`` or a scan holding ``depth_gt/``. ``units``: the depth unit,
    recorded for the printed table (None: unknown). ``align``: the run's frame is first fitted to
    the ``gt`` scan's by its cameras (:func:`.align.camera_similarity`) and its depths scaled into
    the ground truth's unit (``alignment`` in the result).
    """
    run_dir, gt_dir = Path(run_dir), _gt_dir(gt)
    depth_dir = run_dir / "depth"
    if not depth_dir.is_dir():
        check_run_folder(run_dir)  # a scan or ucs-run's --out folder: named for what it is
        raise UcsError(f"{depth_dir}: missing; expected the output of ucs-run for one scan")
    if not gt_dir.is_dir():
        raise UcsError(f"{gt_dir}: no such directory; expected a folder of <id>.pfm or a scan holding depth_gt/")
    ids = sorted(int(p.stem) for p in depth_dir.glob("*.pfm") if p.stem.isdigit())
    if not ids:
        raise UcsError(f"{depth_dir}: no depth maps")
    acc = {s: {"abs": [], "rel": [], "cov": [], "len": []} for s in STAGE_SUFFIX}
    no_depth = dict.fromkeys(STAGE_SUFFIX, 0)  # ground-truth pixels where the run has no depth
    per_view, without = [], []
    parallax = _Parallax(run_dir, gt)
    alignment = _alignment(run_dir, gt, ids, parallax) if align else None
    scale = alignment["scale"] if alignment else None
    for vid in ids:
        gt_path = gt_dir / f"{vid:08d}.pfm"
        if not os.path.lexists(gt_path):
            without.append(vid)
            continue
        gt_full = read_depth_gt(gt_path)  # a link to nothing, a FIFO or a device is refused
        maps = _read_view_maps(run_dir, vid)
        # The run's size is stage 3's (full network resolution); the other stages scale from it.
        _check_size(gt_full.shape, maps["stage3"][0].shape, gt_path, depth_dir / f"{vid:08d}.pfm",
                    _scan_image_size(gt, vid))
        entry = {"id": vid}
        for stage, (depth, interval) in maps.items():
            if scale is not None:  # into the ground truth's unit (float64: a float32 product may overflow)
                depth, interval = depth.astype(np.float64) * scale, interval.astype(np.float64) * scale
            g = _to_size(gt_full, *depth.shape)
            known = has_ground_truth(g)
            valid = known & np.isfinite(depth)
            no_depth[stage] += int(known.sum() - valid.sum())
            # float64: a difference or a ratio of float32 depths may not fit in float32.
            g_valid = g[valid].astype(np.float64)
            e = np.abs(depth[valid].astype(np.float64) - g_valid)
            rel = e / g_valid
            cov = e <= interval[valid]
            length = 2 * interval[valid].astype(np.float64)
            for k, v in zip(("abs", "rel", "cov", "len"), (_compact(e), _compact(rel), cov, _compact(length))):
                acc[stage][k].append(v)
            entry[stage] = {"median_rel": finite_or_none(np.median(rel)) if rel.size else None}
            if stage == "stage3":
                parallax.add(vid, gt_dir, gt_full, rel, valid, depth.shape)
        per_view.append(entry)
    if not per_view:
        raise UcsError(f"{gt_dir}: no ground truth for any of the run's {len(ids)} view(s): expected "
                       f"<id>.pfm files such as {gt_dir / f'{ids[0]:08d}.pfm'}")
    stages = {s: _metrics(*(np.concatenate(a[k]) for k in ("abs", "rel", "cov", "len"))) for s, a in acc.items()}
    if all(m["pixels"] == 0 and no_depth[s] == 0 for s, m in stages.items()):
        raise UcsError(f"{gt_dir}: its depth maps of the run's view(s) hold no ground truth (every pixel is 0, "
                       "negative, NaN or infinite); expected positive depths where the scene is known")
    for s, m in stages.items():  # left out of the metrics above: counted, never silently dropped
        m["pixels_without_depth"] = no_depth[s]
    out = {"run": str(run_dir), "ground_truth": str(gt_dir), "units": units, "views": per_view,
           "views_without_ground_truth": without, "stages": stages}
    if alignment is not None:
        out["alignment"] = alignment
    else:  # aligned, the fit's residuals stand for this check
        differ = _cameras_differ(run_dir, [e["id"] for e in per_view], parallax.gt_camera)
        if differ:
            out["ground_truth_cameras_differ"] = differ
    table = parallax.table()
    if table is not None:
        out["stage3_by_parallax"] = table
        if parallax.unchecked:
            out["stage3_by_parallax_occlusion_unchecked"] = sorted(parallax.unchecked)
    else:
        out["stage3_by_parallax_missing"] = parallax.reason
    return out


def format_table(result: dict) -> str:
    """The per-stage table: relative errors and fractions in %, the rest in the depth unit."""
    depth = units_label(result.get("units"))
    pct = lambda v: f"{100 * v:.3f}"  # noqa: E731
    frac = lambda v: f"{100 * v:.1f}"  # noqa: E731
    num = lambda v: f"{v:.3f}"  # noqa: E731
    cols = [("median_rel", "med rel", "[%]", pct), ("mean_rel", "mean rel", "[%]", pct),
            ("median_abs", "med abs", depth, num), ("mean_abs", "mean abs", depth, num),
            ("within_1pct", "<1%", "[%]", frac), ("within_2pct", "<2%", "[%]", frac),
            ("within_5pct", "<5%", "[%]", frac), ("interval_coverage", "covered", "[%]", frac),
            ("interval_mean_length", "int len", depth, num)]
    rows = []
    for stage, m in result["stages"].items():
        if not m.get("pixels"):
            rows.append((stage, "  no pixels with both ground truth and a depth"))
        else:
            rows.append((stage, ["-" if m.get(k) is None else fmt(m[k]) for k, _, _, fmt in cols]))
    lines = [format_table_text([name for _, name, _, _ in cols], rows, label_width=8,
                               units=[unit for _, _, unit, _ in cols])]
    if result.get("alignment"):
        from .align import describe

        lines.append(describe(result["alignment"]))
    if result.get("stage3_by_parallax"):
        from .depth_scores import format_parallax_line

        lines.append("stage 3 by parallax (pixels a 2 % depth change moves in the best source that sees the point; "
                     "share of pixels: within 2 %):")
        lines.append("  " + format_parallax_line(result["stage3_by_parallax"]))
        if result.get("stage3_by_parallax_occlusion_unchecked"):
            lines.append("  (occlusion not checked in source(s) without ground truth: "
                         + ", ".join(f"{v:08d}" for v in result["stage3_by_parallax_occlusion_unchecked"]) + ")")
    elif result.get("stage3_by_parallax_missing"):
        lines.append(f"note: no stage-3 breakdown by parallax: {result['stage3_by_parallax_missing']}")
    for stage, m in result["stages"].items():
        if m.get("pixels_without_depth"):
            total = m["pixels_without_depth"] + m.get("pixels", 0)
            lines.append(f"note: {stage}: {m['pixels_without_depth']} of {total} pixels with ground truth have no "
                         "depth in the run (not finite) and are left out of its figures")
    if result.get("ground_truth_cameras_differ"):
        ids = result["ground_truth_cameras_differ"]
        lines.append(f"note: the cameras of --gt place {len(ids)} view(s) otherwise than the run's cams do "
                     f"(relative to view {result['views'][0]['id']:08d}): "
                     + ", ".join(f"{v:08d}" for v in ids[:8]) + (" ..." if len(ids) > 8 else "")
                     + "; is it the ground truth of another scan, or in another frame and scale (a reconstruction "
                     "from photos: give --align to fit the run's frame to the ground truth's by the cameras)?")
    without = result.get("views_without_ground_truth") or []
    if without:
        total = len(without) + len(result["views"])
        lines.append(f"note: {len(without)} of {total} views have no ground truth and are left out: "
                     + ", ".join(f"{v:08d}" for v in without))
    return "\n".join(lines)


def write_json(path, result: dict) -> None:
    """``result`` as strict JSON (no NaN or Infinity: an undefined value is already None), atomically."""
    from ucsnet_deploy.common.fsutil import write_text_atomic

    write_text_atomic(path, json.dumps(result, indent=2, allow_nan=False) + "\n")
