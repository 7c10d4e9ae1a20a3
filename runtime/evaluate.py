"""``evaluate_run``: depth and uncertainty quality of a run's maps against ground-truth depth.

Per stage: mean and median absolute and relative error, the fraction of pixels within 1 %, 2 %
and 5 % relative error, and for the intervals (half-widths) the fraction that covers the ground
truth and their mean length (full length, 2 x half-width: the paper's Table 3 quantities).

Convention: ground truth ``depth_gt/<id>.pfm`` is at the scan's original image size (0 or
non-finite = no ground truth). It is brought to each stage's size by nearest sampling, as the
published training does; a ground truth whose aspect ratio does not match the run's is refused.
"""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np

from ucsnet_deploy.common.errors import UcsError

from ucsnet_deploy.formats.pfm import read_pfm

STAGE_SUFFIX = {"stage1": "_stage1", "stage2": "_stage2", "stage3": ""}
THRESHOLDS = (0.01, 0.02, 0.05)


def _gt_dir(gt) -> Path:
    gt = Path(gt)
    return gt / "depth_gt" if (gt / "depth_gt").is_dir() else gt


def _to_size(gt: np.ndarray, h: int, w: int, vid: int, path) -> np.ndarray:
    gh, gw = gt.shape
    if (gh, gw) == (h, w):
        return gt
    if abs((gw / gh) / (w / h) - 1) > 0.03:
        raise UcsError(f"{path}: view {vid:08d}: ground truth is {gw}x{gh}, which does not match the "
                       f"run's {w}x{h} maps (different aspect ratio)")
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


def evaluate_run(run_dir, gt) -> dict:
    """Metrics per stage over all views of ``run_dir`` (``OUT/<scan>``) that have ground truth."""
    run_dir, gt_dir = Path(run_dir), _gt_dir(gt)
    depth_dir = run_dir / "depth"
    if not depth_dir.is_dir():
        raise UcsError(f"{depth_dir}: missing; expected the output of ucs-run for one scan")
    ids = sorted(int(p.stem) for p in depth_dir.glob("*.pfm") if p.stem.isdigit())
    if not ids:
        raise UcsError(f"{depth_dir}: no depth maps")
    acc = {s: {"abs": [], "rel": [], "cov": [], "len": []} for s in STAGE_SUFFIX}
    per_view = []
    for vid in ids:
        gt_path = gt_dir / f"{vid:08d}.pfm"
        if not gt_path.is_file():
            raise UcsError(f"{gt_path}: missing ground truth for view {vid:08d}")
        gt_full = read_pfm(gt_path)
        entry = {"id": vid}
        for stage, suffix in STAGE_SUFFIX.items():
            depth = read_pfm(depth_dir / f"{vid:08d}{suffix}.pfm")
            interval = read_pfm(run_dir / "interval" / f"{vid:08d}{suffix}.pfm")
            g = _to_size(gt_full, *depth.shape, vid, gt_path)
            valid = np.isfinite(g) & (g > 0) & np.isfinite(depth)
            e = np.abs(depth[valid] - g[valid])
            rel = e / g[valid]
            cov = e <= interval[valid]
            length = 2 * interval[valid]
            for k, v in zip(("abs", "rel", "cov", "len"), (e, rel, cov, length)):
                acc[stage][k].append(v)
            entry[stage] = {"median_rel": float(np.median(rel)) if rel.size else None}
        per_view.append(entry)
    stages = {s: _metrics(*(np.concatenate(a[k]) for k in ("abs", "rel", "cov", "len"))) for s, a in acc.items()}
    return {"run": str(run_dir), "ground_truth": str(gt_dir), "views": per_view, "stages": stages}


def format_table(result: dict) -> str:
    cols = [("median_rel", "med rel", "{:.3%}"), ("mean_rel", "mean rel", "{:.3%}"),
            ("median_abs", "med abs", "{:.3f}"), ("mean_abs", "mean abs", "{:.3f}"),
            ("within_1pct", "<1%", "{:.1%}"), ("within_2pct", "<2%", "{:.1%}"), ("within_5pct", "<5%", "{:.1%}"),
            ("interval_coverage", "covered", "{:.1%}"), ("interval_mean_length", "int len", "{:.2f}")]
    lines = [f"{'':8}" + "".join(f"{c[1]:>10}" for c in cols)]
    for stage, m in result["stages"].items():
        if not m.get("pixels"):
            lines.append(f"{stage:8}  no pixels with ground truth")
            continue
        lines.append(f"{stage:8}" + "".join(f"{fmt.format(m[k]):>10}" for k, _, fmt in cols))
    return "\n".join(lines)


def write_json(path, result: dict) -> None:
    from ucsnet_deploy.common.fsutil import write_text_atomic

    write_text_atomic(path, json.dumps(result, indent=2) + "\n")
