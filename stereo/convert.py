"""A rectified pair in the Middlebury layout (:mod:`.middlebury`) written as a 2-view scan.

The scan is what ``ucs-run`` takes and ``ucs-eval --gt`` scores against: ``images/`` (the left
view is 0), ``cams/`` (world = the left camera: the right camera is moved by the baseline along
x; depths in the baseline's unit), ``pair.txt`` (each view the other's source), and where the
pair has ground truth ``depth_gt/00000000.pfm`` (the left view's depth, 0 where unknown) and
``gt_points.ply`` (its cloud, for ``ucs-eval --points``). ``stereo.json`` records the source, the
calibration as used, where the depth range came from and, with ``sgbm``, OpenCV SGBM's depth
(``sgbm/00000000.pfm``) and its scores on the ground truth: the baseline a network's figures on
the same pixels are read against.

The images are cropped (centred) to sides that are multiples of 32, the network's, so that
``ucs-run`` resizes nothing and its depth maps lie on the ground truth's pixels.

``downscale`` N averages N x N pixel blocks (Middlebury 2014's full size is about 3000 x 2000):
the focal length and the principal point follow the pixel grid (``cx' = (cx + 0.5) / N - 0.5``),
and a block's ground truth is the mean of its N x N depths where all are known and agree to 1 %
(elsewhere unknown: a block across an edge has no single depth).

Depth range: from the disparity bounds ``disparity_range`` (full-resolution pixels, as the
dataset's numbers are) where given, else calib.txt's ``vmin``/``vmax`` where it states them
(not both 0), else the ground truth's (0.1 % cut at each end); the nearest and farthest depth
each widened by 5 %, then written so that the published rule (192 planes) covers it. A ground
truth that falls outside the range by more than 1 % is warned about. A disparity of 0 (or
infinite, NaN, at or beyond infinity) in the ground truth is unknown.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ucsnet_deploy.common.config import UCSNetConfig
from ucsnet_deploy.common.errors import ScanError, UcsError
from ucsnet_deploy.formats.base import FLOAT32_DEPTHS, MAX_DEPTH_RATIO, check_geometry, check_view

from . import middlebury as mb

#: Ground truth of a downscaled block: all its depths known and within this fraction of their mean.
BLOCK_AGREEMENT = 0.01
#: Disparity bounds are widened by this fraction of their span on both sides.
RANGE_MARGIN = 0.05
SUMMARY = "stereo.json"
#: Image sides are cropped to a multiple of this: the published network's.
MULTIPLE = UCSNetConfig().size_multiple
REPLACE_RULE = {"is_replaceable": lambda p: _previous_scan(Path(p)),
                "own_entries": {"images": r"0000000[01]\.png", "cams": r"0000000[01]_cam\.txt", "pair.txt": None,
                                "depth_gt": r"00000000\.pfm", "sgbm": r"00000000\.pfm", "gt_points.ply": None,
                                SUMMARY: None}}


def _block_mean(img: np.ndarray, n: int) -> np.ndarray:
    h, w = img.shape[0] // n * n, img.shape[1] // n * n
    x = img[:h, :w].astype(np.float64)
    return x.reshape(h // n, n, w // n, n, *img.shape[2:]).mean(axis=(1, 3))


def downscale_depth(depth: np.ndarray, n: int) -> np.ndarray:
    """The N x N blocks' mean depth where all are known (> 0) and agree to BLOCK_AGREEMENT; else 0."""
    if n == 1:
        return depth.astype(np.float32)
    h, w = depth.shape[0] // n * n, depth.shape[1] // n * n
    blocks = depth[:h, :w].astype(np.float64).reshape(h // n, n, w // n, n).transpose(0, 2, 1, 3).reshape(h // n, w // n, -1)
    mean = blocks.mean(-1)
    ok = (blocks > 0).all(-1) & (blocks.max(-1) - blocks.min(-1) <= BLOCK_AGREEMENT * mean)
    return np.where(ok, mean, 0.0).astype(np.float32)


def scaled_intrinsics(K: np.ndarray, n: int) -> np.ndarray:
    """``K`` of the image whose pixels are N x N blocks of the original (pixel centres at integers)."""
    K = np.array(K, np.float64)
    K[0, 0] /= n
    K[1, 1] /= n
    K[0, 2] = (K[0, 2] + 0.5) / n - 0.5
    K[1, 2] = (K[1, 2] + 0.5) / n - 0.5
    return K


def _read_image(path: Path) -> np.ndarray:
    """RGB uint8 (H, W, 3)."""
    import cv2

    from ucsnet_deploy.colmap.convert import read_8bit

    return cv2.cvtColor(read_8bit(path), cv2.COLOR_BGR2RGB)


def _ground_truth(folder: Path, calib: mb.Calib, shape) -> tuple[np.ndarray | None, Path | None]:
    """The left view's ground-truth depth (float64; 0 where unknown: an infinite, NaN or exactly 0
    disparity, or one at or behind infinity, d + doffs <= 0) and its file; (None, None) where
    the pair has none. Float64, so that a depth float32 cannot hold is not lost before
    :func:`depth_bounds` names the baseline or focal length that make it."""
    from ucsnet_deploy.formats.pfm import read_pfm

    gt_path = mb.ground_truth_file(folder)
    if gt_path is None:
        return None, None
    disp = read_pfm(gt_path)
    if disp.ndim != 2:
        raise ScanError(f"{gt_path}: expected a one-channel disparity map (Pf), got {disp.shape[2]} channels")
    if disp.shape != tuple(shape):
        raise ScanError(f"{gt_path}: {disp.shape[1]}x{disp.shape[0]} pixels, but im0.png is {shape[1]}x{shape[0]}")
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        ok = np.isfinite(disp) & (disp != 0) & (disp + calib.doffs > 0)
        depth = np.where(ok, calib.depth(np.where(ok, disp, 1.0)), 0.0)
    depth = np.where(np.isfinite(depth), depth, 0.0)
    return depth, gt_path


#: Bounds from the ground truth leave out this fraction of its pixels at each end (a few wrong
#: pixels must not stretch the range a thousandfold).
GT_TAIL = 0.001


def _disparity_bounds(calib: mb.Calib, given, gt_depth) -> tuple[float, float, str]:
    """``(lo, hi, source)``: the scene's disparity bounds at full resolution."""
    if given is not None:
        lo, hi = given
        return lo, hi, "--disparity-range"
    if (calib.vmin is None) != (calib.vmax is None):
        return _one_bound_stated(calib, gt_depth)
    stated = calib.vmin is not None and calib.vmax is not None and (calib.vmin, calib.vmax) != (0, 0)
    if stated:
        if not calib.vmax > calib.vmin:
            raise UcsError(f"{calib.at('vmax')}: vmax={calib.vmax:g} is not above vmin={calib.vmin:g} "
                           f"({calib.at('vmin')}); expected the scene's smallest and largest disparity")
        return calib.vmin, calib.vmax, f"{calib.path} vmin/vmax"
    if gt_depth is not None and (gt_depth > 0).any():
        lo, hi = _ground_truth_bounds(calib, gt_depth)
        return lo, hi, "the ground truth, 0.1 % cut at each end (calib.txt states no vmin/vmax)"
    raise UcsError(f"{calib.at('vmax') if 'vmax' in calib.lines else calib.path}: no disparity bounds (vmin/vmax "
                   "are missing or 0) and no ground truth to take them from; give --disparity-range LO,HI "
                   "(pixels at full resolution; --disparity-range=LO,HI where LO is negative)")


def _ground_truth_bounds(calib: mb.Calib, gt_depth) -> tuple[float, float]:
    """The ground truth's disparity bounds, GT_TAIL cut at each end."""
    d = calib.baseline * calib.K0[0, 0] / gt_depth[gt_depth > 0].astype(np.float64) - calib.doffs
    lo, hi = np.quantile(d, [GT_TAIL, 1 - GT_TAIL])
    return float(lo), float(hi)


def _one_bound_stated(calib: mb.Calib, gt_depth) -> tuple[float, float, str]:
    """calib.txt states one of vmin/vmax: that one, and the other from the ground truth."""
    given, other = ("vmin", "vmax") if calib.vmin is not None else ("vmax", "vmin")
    value = getattr(calib, given)
    if gt_depth is None or not (gt_depth > 0).any():
        raise UcsError(f"{calib.at(given)}: {given}={value:g} is given but {other} is not, and the pair has no "
                       f"ground truth to take {other} from; add {other} to {calib.path.name} or give "
                       "--disparity-range LO,HI (pixels at full resolution; --disparity-range=LO,HI where LO "
                       "is negative)")
    gt_lo, gt_hi = _ground_truth_bounds(calib, gt_depth)
    lo, hi = (value, gt_hi) if given == "vmin" else (gt_lo, value)
    return lo, hi, (f"{calib.at(given)} {given}={value:g}, {other} from the ground truth (0.1 % cut; "
                    f"calib.txt states no {other})")


def _float32_depths(calib: mb.Calib, near: float, far: float, lo: float, hi: float, source: str) -> None:
    """Refuse depths float32 cannot hold (the depth maps', the network's): below its smallest
    normal number or beyond the range :func:`~ucsnet_deploy.formats.base.check_depth_range` takes."""
    tiny, top = FLOAT32_DEPTHS
    d_max = UCSNetConfig().depth_max(*_published(near, far))
    if near >= tiny and d_max < top:
        return
    side = f"below float32's smallest normal number {tiny:.3g}" if near < tiny else "beyond float32's range"
    raise UcsError(f"{calib.at('baseline')}: baseline={calib.baseline:g} with the focal length "
                   f"{calib.K0[0, 0]:g} ({calib.at('cam0')}) and the disparities {lo:g}-{hi:g} ({source}) give "
                   f"depths {near:.3g}-{far:.3g}, {side}: the depth maps (float32) cannot hold them; expected the "
                   "baseline in the scene's unit (mm in Middlebury) and the focal length in pixels")


def _published(near: float, far: float) -> tuple[float, float]:
    """``(d_min, interval)`` the cams state for the depths ``near``-``far`` (published rule)."""
    from ucsnet_deploy.synth.scene import depth_range

    return depth_range(np.array([near, far]), margin=0.0)


def depth_bounds(calib: mb.Calib, lo: float, hi: float, source: str) -> tuple[float, float]:
    """Nearest and farthest depth of the disparity bounds, each widened by RANGE_MARGIN of
    itself (so the margin is the same at any distance); a range ucs-run would refuse as wider
    than any scene (:data:`~ucsnet_deploy.formats.base.MAX_DEPTH_RATIO`) is refused here."""
    if not hi > lo:
        raise UcsError(f"{source}: disparity bounds {lo:g}, {hi:g}: expected the smaller first and a non-empty span")
    if not hi + calib.doffs > 0:
        raise UcsError(f"{source}: disparity bounds {lo:g}-{hi:g} with doffs {calib.doffs:g} are all at or "
                       "beyond infinity (d + doffs <= 0)")
    with np.errstate(divide="ignore", over="ignore"):
        near = float(calib.depth(hi)) / (1 + RANGE_MARGIN)
        far = float(calib.depth(lo)) * (1 + RANGE_MARGIN) if lo + calib.doffs > 0 else float("inf")
    # The published rule puts d_max a little beyond far; keep the ratio clear of the limit.
    if not (np.isfinite(near) and near > 0 and np.isfinite(far) and far < near * MAX_DEPTH_RATIO / 1.1):
        raise UcsError(f"{source}: disparities {lo:g}-{hi:g} (doffs {calib.doffs:g}) give depths "
                       f"{near:.6g}-{far:.6g}, wider than the {MAX_DEPTH_RATIO:g} x a scene spans that ucs-run "
                       "takes (a disparity of 0 is infinitely far); give the scene's bounds with "
                       "--disparity-range LO,HI")
    _float32_depths(calib, near, far, lo, hi, source)
    return near, far


def _check_cameras(calib: mb.Calib, cams, source: str) -> None:
    """The checks the scan readers (:func:`~ucsnet_deploy.formats.base.check_geometry`) and
    ``ucs-run`` (:func:`~ucsnet_deploy.formats.base.check_view`) apply to the scan's cameras,
    applied before it is written, so that a scan written is one they take; the message names
    calib.txt's lines and where the disparity bounds came from."""
    from ucsnet_deploy.formats.mvsnet import as_read_back

    cams = [as_read_back(cam, f"{source} (view {i}'s depth range)") for i, cam in enumerate(cams)]
    for i, (cam, key) in enumerate(zip(cams, ("cam0", "cam1"))):
        check_geometry(cam.extrinsic, cam.intrinsic,
                       f"{calib.at('baseline')}: baseline={calib.baseline:g} (view {i}'s extrinsic)",
                       f"{calib.at(key)}: {key} (view {i}'s intrinsic as scaled and cropped)")
    check_view(cams[0], 0, [(1, cams[1])], UCSNetConfig().depth_range(cams[0]), "the published rule",
               f"{calib.at('baseline')}: baseline={calib.baseline:g} with the depths of {source}")


def _previous_scan(path: Path) -> bool:
    """Whether ``path`` holds a scan ucs-stereo wrote (its summary and its cams)."""
    try:
        summary = json.loads((path / SUMMARY).read_text())
    except (OSError, ValueError):
        return False
    return isinstance(summary, dict) and {"source", "calib"} <= set(summary) and (path / "cams").is_dir()


def _check_writable(out: Path) -> None:
    """Refuse, before the work, an OUT that cannot be created: its nearest existing ancestor is
    not a folder, or is not writable."""
    parent = out.absolute().parent
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    if not parent.is_dir():
        raise UcsError(f"{out}: cannot be created: {parent} is not a folder")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise UcsError(f"{out}: cannot be created: {parent} is not writable")


#: What mask0nocc.png holds (Middlebury 2014, ETH3D): non-occluded, occluded, no ground truth.
MASK_VALUES = {255: "non-occluded", 128: "occluded", 0: "unknown"}
#: A 16-bit mask is read as 8-bit where every value is a multiple of this (the exact widening of
#: an 8-bit value v to v * 257: 255 -> 65535, 128 -> 32896), divided back; refused otherwise.
WIDENING_16BIT = 257


def read_nonocc_mask(path: Path) -> np.ndarray:
    """``mask0nocc.png`` as its one 8-bit channel, refused (naming the file and what it must hold)
    where it is not such a mask: a colour image whose channels differ, a 16-bit one whose values
    are not widened 8-bit ones (multiples of 257, which are divided back), values other than
    255, 128 and 0, or no pixel of 255."""
    import cv2

    from ucsnet_deploy.colmap.convert import read_8bit

    holds = "255 where the right view also sees the pixel, 128 where it is occluded, 0 where unknown"
    if not path.is_file():
        what = "not a file" if path.exists() else "no such file"
        raise ScanError(f"{path}: {what} (--nonoccluded keeps the ground truth where this mask is 255)")
    mask = read_8bit(path, cv2.IMREAD_UNCHANGED)
    if mask.dtype not in (np.uint8, np.uint16):
        raise ScanError(f"{path}: {mask.dtype} pixels; expected an 8-bit mask ({holds})")
    if mask.ndim == 3:
        colour = mask[..., :3] if mask.shape[2] >= 3 else mask[..., :1]
        if mask.shape[2] in (2, 4) and not (mask[..., -1] == np.iinfo(mask.dtype).max).all():
            raise ScanError(f"{path}: has a transparency channel that is not opaque everywhere; expected a "
                            f"one-channel mask ({holds})")
        if not (colour == colour[..., :1]).all():
            raise ScanError(f"{path}: a colour image whose channels differ; expected a one-channel mask ({holds})")
        mask = colour[..., 0]
    if mask.dtype == np.uint16:
        if (mask % WIDENING_16BIT).any():
            raise ScanError(f"{path}: a 16-bit image whose values are not 8-bit ones widened (multiples of "
                            f"{WIDENING_16BIT}: 65535, 32896, 0); expected an 8-bit mask ({holds})")
        mask = (mask // WIDENING_16BIT).astype(np.uint8)
    values = np.unique(mask)
    other = [int(v) for v in values if int(v) not in MASK_VALUES]
    if other:
        shown = ", ".join(map(str, other[:5])) + (", ..." if len(other) > 5 else "")
        raise ScanError(f"{path}: holds the value{'s' if len(other) > 1 else ''} {shown}; expected a mask of "
                        f"{holds} (only 255, 128, 0)")
    if 255 not in values:
        raise ScanError(f"{path}: no pixel is 255 (non-occluded), so --nonoccluded would keep no ground truth; "
                        f"expected {holds}")
    return mask


def _nonoccluded(folder: Path, gt, gt_path):
    """The ground truth kept only where ``mask0nocc.png`` (Middlebury 2014, ETH3D) is 255: the
    pixels the right view also sees (128: occluded, 0: no ground truth)."""
    mask_path = folder / mb.NONOCC_MASK
    if gt is None:
        raise UcsError(f"--nonoccluded: {folder} has no ground truth ({' or '.join(mb.GT_NAMES)}) to mask")
    mask = read_nonocc_mask(mask_path)
    if mask.shape != gt.shape:
        raise ScanError(f"{mask_path}: {mask.shape[1]}x{mask.shape[0]} pixels, but {gt_path.name} is "
                        f"{gt.shape[1]}x{gt.shape[0]}")
    return np.where(mask == 255, gt, 0.0)


@dataclass
class Pair:
    """A pair folder read, downscaled and cropped as the scan holds it: RGB uint8 ``images``
    (left, right), their ``K`` and world-to-camera ``E`` (world = the left camera), the cams'
    ``d_min`` and ``interval``, the left view's ground-truth ``depth`` (0 unknown; None where the
    pair has none) and the summary ``stereo.json`` records."""

    images: list
    K: list
    E: list
    d_min: float
    interval: float
    depth: np.ndarray | None
    summary: dict


def load_pair(folder, downscale: int = 1, disparity_range=None, nonoccluded: bool = False, log=print) -> Pair:
    """Read the pair folder ``folder`` (:mod:`.middlebury`) as :func:`convert_pair` writes it;
    cameras the scan readers or ``ucs-run`` would refuse are refused here (:func:`_check_cameras`)."""
    from ucsnet_deploy.formats.mvsnet import published_camera

    folder = Path(folder)
    if not folder.is_dir():
        raise ScanError(f"{folder}: no such folder (expected a stereo pair: {', '.join(mb.IMAGES)}, {mb.CALIB})")
    missing = [n for n in (*mb.IMAGES, mb.CALIB) if not (folder / n).is_file()]
    if missing:
        raise ScanError(f"{folder}: no {', '.join(missing)} (a pair in the Middlebury layout has "
                        f"{', '.join(mb.IMAGES)} and {mb.CALIB})")
    if not isinstance(downscale, int) or not 1 <= downscale <= 16:
        raise UcsError(f"--downscale: expected a whole number from 1 to 16, got {downscale!r}")
    calib = mb.read_calib(folder / mb.CALIB)
    left, right = (_read_image(folder / n) for n in mb.IMAGES)
    if left.shape != right.shape:
        raise ScanError(f"{folder / mb.IMAGES[1]}: {right.shape[1]}x{right.shape[0]} pixels, but "
                        f"{mb.IMAGES[0]} is {left.shape[1]}x{left.shape[0]} (a rectified pair has one size)")
    for key, n in (("width", left.shape[1]), ("height", left.shape[0])):
        stated = getattr(calib, key)
        if stated is not None and stated != n:
            raise ScanError(f"{calib.at(key)}: {key}={stated}, but {mb.IMAGES[0]} has {n} pixels there")
    gt, gt_path = _ground_truth(folder, calib, left.shape[:2])
    # Why the scan ends up without ground truth, where it does: the first step that left no pixel.
    lost = None
    if gt is not None and not (gt > 0).any():
        lost = f"{gt_path}: no pixel has a known disparity"
    if nonoccluded:
        gt = _nonoccluded(folder, gt, gt_path)
        if lost is None and not (gt > 0).any():
            lost = (f"{folder / mb.NONOCC_MASK}: no pixel with a known disparity in {gt_path.name} is 255 "
                    "(non-occluded), so --nonoccluded keeps none")
    lo, hi, source = _disparity_bounds(calib, disparity_range, gt)
    near, far = depth_bounds(calib, lo, hi, source)
    d_min, interval = _published(near, far)

    n = downscale
    if min(left.shape[:2]) // n < MULTIPLE:
        size = f"{left.shape[1]}x{left.shape[0]}"
        raise UcsError(f"{folder / mb.IMAGES[0]}: {size} pixels" + (f" downscaled {n} times are" if n > 1 else " is")
                       + f" less than {MULTIPLE} on a side, the smallest the network takes")
    images = [np.clip(np.rint(_block_mean(im, n)), 0, 255).astype(np.uint8) for im in (left, right)]
    K0, K1 = scaled_intrinsics(calib.K0, n), scaled_intrinsics(calib.K1, n)
    if gt is not None:
        # float32 from here (the depth maps'); depths it cannot hold, far outside the range
        # depth_bounds took, are unknown.
        gt = np.where((gt >= FLOAT32_DEPTHS[0]) & (gt < FLOAT32_DEPTHS[1]), gt, 0.0).astype(np.float32)
        if lost is None and not (gt > 0).any():
            lost = f"{gt_path}: none of its known disparities gives a depth float32 holds"
    depth = downscale_depth(gt, n) if gt is not None else None
    if lost is None and depth is not None and not (depth > 0).any():
        lost = (f"{gt_path}: no {n}x{n} block (--downscale {n}) has all its depths known and agreeing to "
                f"{BLOCK_AGREEMENT:.0%}")
    # Cropped (centred) to the network's multiple, so that ucs-run resizes nothing and its depth
    # maps lie on the ground truth's pixels; a crop only moves the principal points.
    h, w = images[0].shape[:2]
    y0, x0 = (h % MULTIPLE) // 2, (w % MULTIPLE) // 2
    crop = (slice(y0, y0 + h // MULTIPLE * MULTIPLE), slice(x0, x0 + w // MULTIPLE * MULTIPLE))
    images = [np.ascontiguousarray(im[crop]) for im in images]
    depth = depth[crop] if depth is not None else None
    if lost is None and depth is not None and not (depth > 0).any():
        lost = (f"{gt_path}: its known pixels all lie outside the centred crop to "
                f"{images[0].shape[1]}x{images[0].shape[0]} (sides a multiple of {MULTIPLE})")
    for K in (K0, K1):
        K[0, 2] -= x0
        K[1, 2] -= y0
    E0, E1 = np.eye(4), np.eye(4)
    E1[0, 3] = -calib.baseline
    _check_cameras(calib, [published_camera(E, K, d_min, interval) for E, K in ((E0, K0), (E1, K1))], source)
    summary = {"source": str(folder.resolve()), "calib": str(calib.path.resolve()),
               # The ground-truth file read, where the scan holds its depth (depth_gt/); None where not.
               "ground_truth": str(gt_path.resolve()) if gt_path else None, "nonoccluded_only": nonoccluded,
               "downscale": n,
               "size": [int(images[0].shape[1]), int(images[0].shape[0])],
               "focal": float(K0[0, 0]), "doffs": float(K1[0, 2] - K0[0, 2]), "baseline": calib.baseline,
               "disparity_bounds": [lo, hi], "disparity_bounds_from": source,
               "depth_bounds": [near, far], "depth_min": d_min, "depth_interval": interval}
    if depth is not None:
        known = depth > 0
        summary["ground_truth_pixels"] = int(known.sum())
        if not known.any():
            log(f"warning: {lost}; the scan has no ground truth")
            summary["ground_truth"] = None
            summary["ground_truth_not_written"] = f"{lost} (read {gt_path.resolve()})"
            depth = None
        else:
            d_max = UCSNetConfig().depth_max(d_min, interval)
            inside = float(((depth[known] >= d_min) & (depth[known] <= d_max)).mean())
            summary["ground_truth_in_range"] = inside
            if inside < 0.99:
                log(f"warning: {1 - inside:.1%} of the ground truth lies outside the depths the network searches, "
                    f"{d_min:.6g}-{d_max:.6g} (the cams' DEPTH_MIN and the published rule's depth max, from "
                    f"{source}); it cannot reach those depths")
    return Pair(images, [K0, K1], [E0, E1], d_min, interval, depth, summary)


def pair_sgbm(pair: Pair, log=None) -> tuple[np.ndarray, dict]:
    """OpenCV SGBM's depth of the left view over the pair's depth range, and its record:
    the share it fills, the disparities it searched and, with ground truth, its scores (holes
    as misses, and on its pixels). The search runs over the scene's depth bounds (the
    disparities stated or found, widened: :func:`depth_bounds`; the network's range covers them),
    from the far end's disparity to the near end's (:func:`.sgbm.search_range`), so that SGBM is
    neither given disparities the scene does not have nor denied negative ones (far points and
    a large ``doffs``). A search the image is too narrow for is clamped to what it allows, said
    in the record and, with ``log``, as a warning that says what SGBM's output then is: points
    whose disparity lies beyond the search get a wrong depth from within it or a hole (with
    ground truth: the share of its pixels that do), and what a search pulled below the far end
    finds there is dropped (:func:`.sgbm.kept_from`)."""
    from ucsnet_deploy.runtime.depth_scores import relative_error, scores

    from .sgbm import kept_from, search_range, sgbm_depth

    K0 = pair.K[0]
    baseline, doffs = -pair.E[1][0, 3], pair.summary["doffs"]
    near, far = pair.summary["depth_bounds"]
    with np.errstate(over="ignore", divide="ignore"):
        wanted = float(K0[0, 0] * baseline / near - doffs)
        least = float(K0[0, 0] * baseline / far - doffs)
    width = pair.images[0].shape[1]
    first, num, clamped = search_range(least, wanted, width)
    last, keep = first + num - 1, kept_from(least, wanted, width)
    depth = sgbm_depth(pair.images[0], pair.images[1], K0[0, 0], baseline, doffs, wanted, least)
    record = {"filled": float((depth > 0).mean()), "disparities_searched": [first, last]}
    if clamped:
        def at(d, side):  # the depth of disparity d, said where there is one
            z = K0[0, 0] * baseline / (d + doffs) if d + doffs > 0 else float("inf")
            return f" ({side} than depth {z:.6g})" if np.isfinite(z) else ""

        says = [f"a {width}-pixel-wide view allows SGBM a search of at most {num} disparities from {first} px "
                f"(it leaves the columns its search spans at the image's edge unscored): searched {first}-{last} px "
                f"(clamped), but the depth range's disparities are {least:.6g}-{wanted:.6g} px"]
        if keep > last:
            says.append(f"every disparity searched is below the range's far end ({keep} px): what SGBM finds is "
                        "dropped, the whole view is holes")
        if wanted > last and keep <= last:
            says.append(f"a point whose disparity is above {last} px{at(last, 'nearer')} cannot be matched: SGBM gives "
                        "it a wrong, farther depth from within its search, or a hole")
        if least < first:
            says.append(f"a point whose disparity is below {first} px{at(first, 'farther')} cannot be matched: SGBM "
                        "gives it a wrong, nearer depth from within its search, or a hole")
        if first < keep <= last:
            says.append(f"what it finds below {keep} px (beyond the range's far end; searched only because the "
                        "search could not start there) is dropped as holes")
        if keep > first:
            record["disparities_kept"] = [keep, last] if keep <= last else []
        if pair.depth is not None:
            known = pair.depth[pair.depth > 0].astype(np.float64)
            gt_disp = K0[0, 0] * baseline / known - doffs
            outside = float(((gt_disp < keep) | (gt_disp > last)).mean())
            record["ground_truth_outside_kept"] = outside
            kept = f"the {keep}-{last} px it keeps" if keep <= last else "those it keeps (none)"
            says.append(f"{outside:.1%} of the ground-truth pixels have disparities outside {kept}")
        note = "; ".join(says)
        record["search_clamped"] = note
        if log is not None:
            log(f"warning: --sgbm: {note}")
    if pair.depth is not None:
        m = pair.depth > 0
        rel = relative_error(depth[m], pair.depth[m])
        record["all_gt_pixels"] = scores(rel)  # SGBM's holes count as misses (100 % off)
        record["sgbm_filled"] = scores(rel[depth[m] > 0])
    return depth, record


#: The pair folder's files ucs-stereo reads (the mask with --nonoccluded; one ground truth).
PAIR_FILES = (*mb.IMAGES, mb.CALIB, *mb.GT_NAMES, mb.NONOCC_MASK)


def _check_files_apart(folder: Path, out: Path) -> dict:
    """Refuse, before any work, an output folder that one of the pair's files (:data:`PAIR_FILES`)
    resolves into, through a link: the scan replaces ``out`` as a whole, so the file the link
    points to, an input, would be written over or deleted (the pair folder's own path is apart
    from ``out``: the caller checked). Returns ``{name: path}`` of the files there, which
    :func:`~ucsnet_deploy.common.fsutil.atomic_directory` is given as its inputs too."""
    from ucsnet_deploy.common.fsutil import overlapping_input

    present = {name: folder / name for name in PAIR_FILES if os.path.lexists(folder / name)}
    hit = overlapping_input(out, present)
    if hit is not None:
        name, path = hit
        target, o = path.resolve(), out.resolve()
        how = "is" if target == o else "lies inside" if target.is_relative_to(o) else "holds"
        raise UcsError(f"{path}: a link to {target}, which {how} the output folder --out {out}: writing the "
                       f"scan replaces {out} as a whole and would write over this input; copy {name} into the "
                       "pair folder or choose an --out apart from every file the pair's links point to")
    return present


def convert_pair(folder, out, downscale: int = 1, disparity_range=None, sgbm: bool = False, log=print,
                 nonoccluded: bool = False) -> dict:
    """Write the scan of the pair folder ``folder`` at ``out`` (replaced as a whole: only an
    empty folder or a previous ``ucs-stereo`` scan); returns ``stereo.json``'s summary."""
    import cv2

    from ucsnet_deploy.common.fsutil import atomic_directory, check_apart, check_replaceable, write_text_atomic
    from ucsnet_deploy.formats.mvsnet import published_camera, write_cam, write_pair
    from ucsnet_deploy.formats.pfm import write_pfm
    from ucsnet_deploy.formats.ply import write_ply
    from ucsnet_deploy.runtime.points_eval import ground_truth_cloud

    folder, out = Path(folder), Path(out)
    inputs = {"PAIR": folder}
    if folder.is_dir():
        check_apart(out, inputs, "--out")
        inputs.update(_check_files_apart(folder, out))
    check_replaceable(out, **REPLACE_RULE)
    _check_writable(out)
    pair = load_pair(folder, downscale, disparity_range, nonoccluded, log)
    images, (K0, K1), (E0, E1), depth, summary = pair.images, pair.K, pair.E, pair.depth, pair.summary
    d_min, interval = pair.d_min, pair.interval
    sgbm_map = None
    if sgbm:
        sgbm_map, summary["sgbm"] = pair_sgbm(pair, log)
    with atomic_directory(out, inputs=inputs, **REPLACE_RULE) as tmp:
        for sub in ("images", "cams"):
            (tmp / sub).mkdir()
        for i, (img, K, E) in enumerate(((images[0], K0, E0), (images[1], K1, E1))):
            ok, buf = cv2.imencode(".png", cv2.cvtColor(img, cv2.COLOR_RGB2BGR))
            if not ok:
                raise RuntimeError(f"cv2 could not encode view {i} as PNG")
            (tmp / "images" / f"{i:08d}.png").write_bytes(buf.tobytes())
            write_cam(tmp / "cams" / f"{i:08d}_cam.txt", published_camera(E, K, d_min, interval))
        write_pair(tmp / "pair.txt", [(0, [(1, 1.0)]), (1, [(0, 1.0)])])
        if depth is not None:
            (tmp / "depth_gt").mkdir()
            write_pfm(tmp / "depth_gt" / "00000000.pfm", depth)
            points, colours = ground_truth_cloud(tmp)
            write_ply(tmp / "gt_points.ply", points, colours)
        if sgbm_map is not None:
            (tmp / "sgbm").mkdir()
            write_pfm(tmp / "sgbm" / "00000000.pfm", sgbm_map)
        write_text_atomic(tmp / SUMMARY, json.dumps(summary, indent=1) + "\n")
    return summary
