"""Chaining the graphs and the custom operators: the three stages of one reference view."""

from __future__ import annotations

import time
from types import SimpleNamespace

import numpy as np

from ucsnet_deploy.custom_ops import adaptive_thin_volume, plane_sweep, warp_variance
from ucsnet_deploy.custom_ops.depth_regression import depth_regression
from ucsnet_deploy.custom_ops.projection import relative_projections

#: The NumPy reference operators: the specification, slow.
REFERENCE_OPS = SimpleNamespace(name="reference", plane_sweep=plane_sweep, adaptive_thin_volume=adaptive_thin_volume,
                                warp_variance=warp_variance, depth_regression=depth_regression,
                                prepare_features=lambda f: f)


def get_ops(name: str):
    if name == "reference":
        return REFERENCE_OPS
    if name == "fast":
        from ucsnet_deploy.custom_ops import fast

        return fast.FAST_OPS
    raise ValueError(f"unknown custom-op implementation {name!r}")


class Timer:
    """Accumulates wall time per named step, in milliseconds."""

    def __init__(self):
        self.ms = {}

    def __call__(self, name):
        timer = self

        class _Span:
            def __enter__(self):
                self.t = time.perf_counter()

            def __exit__(self, *exc):
                timer.ms[name] = timer.ms.get(name, 0.0) + (time.perf_counter() - self.t) * 1e3

        return _Span()


class Workspace:
    """One float32 buffer reused for every stage's cost volume, view after view.

    The three stage volumes are about the same size (the planes shrink as the maps grow), and a
    fresh 157 MB array per stage costs its page faults every time: measured at 640x480 on two
    cores, stage 1's warp took 304 ms into a new array and 190 ms into a reused one.
    """

    def __init__(self):
        self._flat = np.empty(0, np.float32)

    def volume(self, shape) -> np.ndarray:
        n = int(np.prod(shape))
        if self._flat.size < n:
            self._flat = np.empty(n, np.float32)
        return self._flat[:n].reshape(shape)


def infer_view(graphs, ops, features, views, intrinsics, extrinsics, depth_min, depth_max,
               timer: Timer | None = None, with_probability=False, workspace: Workspace | None = None):
    """Depth, confidence and interval of every stage for reference ``views[0]``.

    ``features``: per stage, the features of all views of the scan: a (V, C_s, h_s, w_s) array or a
    sequence of V (C_s, h_s, w_s) maps, each an array or what ``ops.prepare_features`` made of one
    (the form the ops read without a copy, made once per view and scan);
    ``views``: indices into them, reference first; ``intrinsics`` (V, 3, 3) and ``extrinsics``
    (V, 4, 4) of the full-resolution images. Returns a list of three dicts of (h_s, w_s) arrays.
    """
    cfg = graphs.config
    timer = timer or Timer()
    views = list(views)
    K, E = np.asarray(intrinsics)[views], np.asarray(extrinsics)[views]
    out = []
    for s in range(3):
        feats = features[s]
        h, w = feats[views[0]].shape[-2:]
        name = f"stage{s + 1}"
        with timer(f"{name}.hypotheses"):
            if s == 0:
                hyp = ops.plane_sweep(depth_min, depth_max, cfg.planes[0], h, w)
            else:
                hyp = ops.adaptive_thin_volume(out[-1]["depth"], out[-1]["interval"], cfg.planes[s], h, w)
        with timer(f"{name}.cost_volume"):
            Ms = relative_projections(K, E, cfg.feature_scales[s])
            extra = {}
            if workspace is not None and getattr(ops, "reuses_output", False):
                extra["out"] = workspace.volume((feats[views[0]].shape[0], len(hyp), h, w))
            cost = ops.warp_variance(feats[views[0]], [feats[i] for i in views[1:]], Ms, hyp, cfg.sampling, **extra)
        with timer(f"{name}.network"):
            res = graphs.stage(s, cost[None], hyp[None], with_probability)
        del cost
        r = {"depth": res[0][0], "confidence": res[1][0], "interval": res[2][0], "hypotheses": hyp}
        if with_probability:
            r["probability"] = res[3][0]
        out.append(r)
    return out
