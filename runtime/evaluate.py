"""``evaluate_run``: depth and uncertainty quality of a run's maps against ground-truth depth.

Per stage: mean and median absolute and relative error, the fraction of pixels within 1 %, 2 %
and 5 % relative error, and for the intervals (half-widths) the fraction that covers the ground
truth and their mean length (full length, 2 x half-width: the paper's Table 3 quantities).
Views without a ground-truth file are left out and listed (``views_without_ground_truth``);
only a run none of whose views has ground truth is refused.

Convention: ground truth ``depth_gt/<id>.pfm`` is a single-channel PFM at the scan's original
image size; a pixel that is 0, negative or non-finite has no ground truth. It is brought to each
stage's size by nearest sampling, as the published training does; a ground truth whose aspect
ratio does not match the run's (stage 3) maps is refused. Absolute errors and interval lengths
are in the cameras' depth unit, which nothing in a run records: ``units`` names it where the
caller knows it (``mm`` for DTU and ucs-synth scans).
"""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np

from ucsnet_deploy.common.errors import UcsError
from ucsnet_deploy.common.tables import format_table as format_table_text

from ucsnet_deploy.formats.pfm import read_pfm

STAGE_SUFFIX = {"stage1": "_stage1", "stage2": "_stage2", "stage3": ""}
THRESHOLDS = (0.01, 0.02, 0.05)


def _gt_dir(gt) -> Path:
    gt = Path(gt)
    return gt / "depth_gt" if (gt / "depth_gt").is_dir() else gt


#: Relative aspect-ratio difference up to which a ground truth is resampled to the run's size
#: (the network size is the image floored to a multiple of 32, which changes the aspect a little).
ASPECT_TOLERANCE = 0.03


def units_label(units: str | None) -> str:
    """``[mm]`` where the depth unit is known, else ``[depth units]``."""
    return f"[{units}]" if units else "[depth units]"


def read_depth_gt(path) -> np.ndarray:
    """A ground-truth depth map (h, w) float32; a 3-channel PFM is refused."""
    depth = read_pfm(path)
    if depth.ndim != 2:
        raise UcsError(f"{path}: a 3-channel PFM ('PF'); expected a single-channel depth map ('Pf')")
    return depth


def has_ground_truth(depth: np.ndarray) -> np.ndarray:
    """Pixels with ground truth: finite and positive (0, negative, NaN and inf mean none)."""
    with np.errstate(invalid="ignore"):
        return np.isfinite(depth) & (depth > 0)


def _check_size(gt_shape, run_shape, gt_path, run_path) -> None:
    (gh, gw), (h, w) = gt_shape, run_shape
    if abs((gw / gh) / (w / h) - 1) > ASPECT_TOLERANCE:
        raise UcsError(f"{gt_path}: ground truth is {gw}x{gh}, the run's depth map {run_path} is {w}x{h}: "
                       f"expected the same aspect ratio (ground truth at the image's or the run's size)")


def _to_size(gt: np.ndarray, h: int, w: int) -> np.ndarray:
    if gt.shape == (h, w):
        return gt
    return cv2.resize(gt, (w, h), interpolation=cv2.INTER_NEAREST)


def _metrics(err_abs, rel, covered, length) -> dict:
    if err_abs.size == 0:
        return {"pixels": 0}
    out = {"pixels": int(err_abs.size), "mean_abs": float(err_abs.mean()), "median_abs": float(np.median(err_abs)),
           "mean_rel": float(rel.mean()), "median_rel": float(np.median(rel))}
    for t in THRESHOLDS:
        out[f"within_{round(t * 100)}pct"] = float((rel <= t).mean())
    out["interval_coverage"] = float(covered.mean())
    out["interval_mean_length"] = float(length.mean())
    return out


def evaluate_run(run_dir, gt, units: str | None = None) -> dict:
    """Metrics per stage over the views of ``run_dir`` (``OUT/<scan>``) that have ground truth.

    ``gt``: a folder of ``<id>.pfm`` or a scan holding ``depth_gt/``. ``units``: the depth unit,
    recorded for the printed table (None: unknown).
    """
    run_dir, gt_dir = Path(run_dir), _gt_dir(gt)
    depth_dir = run_dir / "depth"
    if not depth_dir.is_dir():
        raise UcsError(f"{depth_dir}: missing; expected the output of ucs-run for one scan")
    if not gt_dir.is_dir():
        raise UcsError(f"{gt_dir}: no such directory; expected a folder of <id>.pfm or a scan holding depth_gt/")
    ids = sorted(int(p.stem) for p in depth_dir.glob("*.pfm") if p.stem.isdigit())
    if not ids:
        raise UcsError(f"{depth_dir}: no depth maps")
    acc = {s: {"abs": [], "rel": [], "cov": [], "len": []} for s in STAGE_SUFFIX}
    per_view, without = [], []
    for vid in ids:
        gt_path = gt_dir / f"{vid:08d}.pfm"
        if not gt_path.is_file():
            without.append(vid)
            continue
        gt_full = read_depth_gt(gt_path)
        maps = {stage: (read_pfm(depth_dir / f"{vid:08d}{suffix}.pfm"),
                        read_pfm(run_dir / "interval" / f"{vid:08d}{suffix}.pfm"))
                for stage, suffix in STAGE_SUFFIX.items()}
        # The run's size is stage 3's (full network resolution); the other stages scale from it.
        _check_size(gt_full.shape, maps["stage3"][0].shape, gt_path, depth_dir / f"{vid:08d}.pfm")
        entry = {"id": vid}
        for stage, (depth, interval) in maps.items():
            g = _to_size(gt_full, *depth.shape)
            valid = has_ground_truth(g) & np.isfinite(depth)
            e = np.abs(depth[valid] - g[valid])
            rel = e / g[valid]
            cov = e <= interval[valid]
            length = 2 * interval[valid]
            for k, v in zip(("abs", "rel", "cov", "len"), (e, rel, cov, length)):
                acc[stage][k].append(v)
            entry[stage] = {"median_rel": float(np.median(rel)) if rel.size else None}
        per_view.append(entry)
    if not per_view:
        raise UcsError(f"{gt_dir}: no ground truth for any of the run's {len(ids)} view(s): expected "
                       f"<id>.pfm files such as {gt_dir / f'{ids[0]:08d}.pfm'}")
    stages = {s: _metrics(*(np.concatenate(a[k]) for k in ("abs", "rel", "cov", "len"))) for s, a in acc.items()}
    return {"run": str(run_dir), "ground_truth": str(gt_dir), "units": units, "views": per_view,
            "views_without_ground_truth": without, "stages": stages}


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
            rows.append((stage, "  no pixels with ground truth"))
        else:
            rows.append((stage, [fmt(m[k]) for k, _, _, fmt in cols]))
    lines = [format_table_text([name for _, name, _, _ in cols], rows, label_width=8,
                               units=[unit for _, _, unit, _ in cols])]
    without = result.get("views_without_ground_truth") or []
    if without:
        total = len(without) + len(result["views"])
        lines.append(f"note: {len(without)} of {total} views have no ground truth and are left out: "
                     + ", ".join(f"{v:08d}" for v in without))
    return "\n".join(lines)


def write_json(path, result: dict) -> None:
    from ucsnet_deploy.common.fsutil import write_text_atomic

    write_text_atomic(path, json.dumps(result, indent=2) + "\n")
