"""Verification of an export against the PyTorch model it came from.

Each graph is run in onnxruntime on the PyTorch model's own inputs (the feature graph on the
images, each stage graph on the PyTorch cost volume and hypotheses), and the whole chain of
graphs + reference custom operators is run end to end. Errors are recorded per output.
"""

from __future__ import annotations

import numpy as np
import torch

from ucsnet_deploy.common.config import UCSNetConfig
from ucsnet_deploy.runtime.pipeline import REFERENCE_OPS, infer_view
from ucsnet_deploy.synth.rig import ring_rig

#: An export fails when any depth differs from PyTorch's by more than this, relative.
DEPTH_RTOL = 1e-4
DEFAULT_CASES = ((64, 96, 3), (96, 128, 5))  # (height, width, views): two sizes, two view counts
STAGE_OUTPUTS = ("depth", "confidence", "interval")


def verification_inputs(height, width, views, config: UCSNetConfig, seed=0):
    """Smooth random images and a ring of cameras looking at a depth range of [2, 6]."""
    import cv2

    rng = np.random.default_rng(seed)
    imgs = []
    for _ in range(views):
        noise = rng.random((height // 4 + 1, width // 4 + 1, 3), dtype=np.float32)
        imgs.append(cv2.resize(noise, (width, height), interpolation=cv2.INTER_CUBIC).clip(0, 1))
    images = np.stack(imgs).transpose(0, 3, 1, 2).astype(np.float32)
    K, E = ring_rig(views, width, height, distance=4.0, radius=0.25, jitter=0.2, rng=rng)
    return images, K, E, 2.0, 6.0


def errors(actual, expected) -> dict:
    a, e = np.asarray(actual, np.float64), np.asarray(expected, np.float64)
    diff = np.abs(a - e)
    rel = diff / np.maximum(np.abs(e), 1e-6)
    # A non-finite value is never within tolerance (a NaN would also slip through max()).
    finite = np.isfinite(a) & np.isfinite(e)
    diff, rel = np.where(finite, diff, np.inf), np.where(finite, rel, np.inf)
    return {"max_abs": float(diff.max()), "max_rel": float(rel.max()),
            "p99_rel": float(np.percentile(rel, 99)), "median_rel": float(np.median(rel))}


def _merge(acc: dict, key: str, err: dict) -> None:
    cur = acc.get(key)
    if cur is None:
        acc[key] = dict(err)
    else:
        for k, v in err.items():
            cur[k] = max(cur[k], v)


def verify_export(model, graphs, cases=DEFAULT_CASES) -> dict:
    """Errors of ``graphs`` (an :class:`OnnxRuntimeGraphs`) against ``model``, max over ``cases``."""
    cfg = model.config
    result = {"cases": [{"height": h, "width": w, "views": n} for h, w, n in cases],
              "depth_rtol": DEPTH_RTOL, "graphs": {}, "chained": {}}
    for ci, (h, w, n) in enumerate(cases):
        images, K, E, dmin, dmax = verification_inputs(h, w, n, cfg, seed=ci)
        with torch.no_grad():
            feats_t = [f.numpy() for f in model.feature_extraction(torch.from_numpy(images))]
            ref = model(torch.from_numpy(images)[None], torch.from_numpy(K)[None], torch.from_numpy(E)[None],
                        torch.tensor([dmin]), torch.tensor([dmax]), return_cost_volume=True)
        feats_o = graphs.features(images)
        for s, (a, e) in enumerate(zip(feats_o, feats_t)):
            _merge(result["graphs"].setdefault("feature", {}), f"features_stage{s + 1}", errors(a, e))
        for s in range(3):
            r = {k: v[0].numpy() for k, v in ref[s].items()}
            outs = graphs.stage(s, r["cost_volume"][None], r["hypotheses"][None], with_probability=True)
            acc = result["graphs"].setdefault(f"stage{s + 1}", {})
            for name, a in zip(STAGE_OUTPUTS + ("probability",), outs):
                _merge(acc, name, errors(a[0], r[name]))
        chained = infer_view(graphs, REFERENCE_OPS, feats_o, range(n), K, E, dmin, dmax)
        for s in range(3):
            acc = result["chained"].setdefault(f"stage{s + 1}", {})
            for name in STAGE_OUTPUTS:
                _merge(acc, name, errors(chained[s][name], ref[s][name][0].numpy()))
    result["worst_depth_max_rel"] = max(result["graphs"][f"stage{s + 1}"]["depth"]["max_rel"] for s in range(3))
    result["worst_chained_depth_p99_rel"] = max(v["depth"]["p99_rel"] for v in result["chained"].values())
    result["passed"] = not _failures(result)
    return result


def _failures(result: dict) -> list[str]:
    """Each graph must match everywhere; the chain at 99 % of pixels.

    Chained through three stages, a pixel whose probabilities are split between distant planes
    turns a 1e-5 difference in the previous stage into a larger one (measured up to 5e-4 at single
    pixels of a peaked model, with every graph exact to 2e-5), so the end-to-end bound is on the
    99th percentile, and the per-pixel bound is on each graph fed PyTorch's own inputs.
    """
    bad = []
    for name, outs in result["graphs"].items():
        if "depth" in outs and not outs["depth"]["max_rel"] <= DEPTH_RTOL:
            bad.append(f"{name}.onnx: depth max relative error {outs['depth']['max_rel']:.3g}")
    for name, outs in result["chained"].items():
        if not outs["depth"]["p99_rel"] <= DEPTH_RTOL:
            bad.append(f"chained {name}: depth 99th-percentile relative error {outs['depth']['p99_rel']:.3g}")
    return bad


def failure_summary(result: dict) -> str:
    return "; ".join(_failures(result)) + f" (tolerance {DEPTH_RTOL:g} relative)"
