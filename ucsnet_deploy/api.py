"""The Python API: open an export, run a scan or one view, get arrays. Never imports torch.

    from ucsnet_deploy import api

    model = api.open_export("export", backend="onnxruntime", threads=2)
    result = model.infer_view("scan", ref=0, views=5)        # in memory, nothing written
    result.depth, result.confidence, result.interval          # (H, W) float32, stage 3
    result.stages[0]["depth"]                                 # stage 1, (H/4, W/4)
    reports = model.run("scan", out="out", fuse=True)         # what ucs-run writes, per scan

Convention: as ``ucs-run``: images RGB float32 in [0, 1] (H, W, 3); intrinsics (3, 3) of the
image given; extrinsics (4, 4) world to camera; depth in the cameras' unit. Images are resized by
the published rule (to at most ``max_size`` and to multiples of the export's size multiple) and
the results are at the processed size, whose camera :attr:`ViewResult.camera` gives.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from ucsnet_deploy.backends import BackendOptions, open_backend
from ucsnet_deploy.formats import Camera, Scan, open_scan, select_sources
from ucsnet_deploy.formats.images import resize_for_network
from ucsnet_deploy.runtime.pipeline import (ScanFeatures, Timer, Workspace, get_ops, load_view_input,
                                            prepare_for_size, run_view)

__all__ = ["Model", "ViewResult", "open_export", "open_scan"]


@dataclasses.dataclass
class ViewResult:
    """One reference view's maps: ``stages[s]`` holds depth, confidence, interval of stage ``s``."""

    stages: list
    #: The reference camera of the processed image (the maps' resolution).
    camera: Camera
    view_ids: list
    latency_ms: dict

    @property
    def depth(self) -> np.ndarray:
        return self.stages[-1]["depth"]

    @property
    def confidence(self) -> np.ndarray:
        return self.stages[-1]["confidence"]

    @property
    def interval(self) -> np.ndarray:
        return self.stages[-1]["interval"]


class Model:
    """An export opened in one backend (see :func:`open_export`)."""

    def __init__(self, backend, ops: str = "fast"):
        self.backend = backend
        self.ops = get_ops(ops)
        self._workspace = Workspace()
        if ops == "fast":
            from ucsnet_deploy.custom_ops.fast import set_threads

            set_threads(backend.threads)

    @property
    def config(self):
        """The export's configuration (planes, lambda, scales, depth rule), from its manifest."""
        return self.backend.config

    def _infer(self, images: dict, cameras: dict, ids, depth_range) -> ViewResult:
        timer = Timer()
        prepare_for_size(self.backend, self.ops, self._workspace, images[ids[0]].shape[:2])
        with ScanFeatures(self.backend, self.ops) as features:
            for vid in ids:
                features.add(vid, images[vid])
            stages = run_view(self.backend, self.ops, features, ids, cameras, depth_range, timer,
                              workspace=self._workspace)
        return ViewResult(stages, cameras[ids[0]], list(ids), dict(timer.ms))

    def infer(self, images, intrinsics, extrinsics, depth_range, max_size=(1600, 1184)) -> ViewResult:
        """Arrays in, maps out: ``images`` (N, H, W, 3) float32 in [0, 1], reference first;
        ``intrinsics`` (N, 3, 3) of those images; ``extrinsics`` (N, 4, 4); ``depth_range`` (d_min, d_max)."""
        images = np.asarray(images, np.float32)
        if images.ndim != 4 or images.shape[-1] != 3 or len(images) < 2:
            raise ValueError(f"images: expected (N >= 2, H, W, 3), got {images.shape}")
        d_min, d_max = (float(d) for d in depth_range)
        if not (np.isfinite(d_min) and np.isfinite(d_max) and 0 < d_min < d_max):
            raise ValueError(f"depth_range: expected 0 < d_min < d_max, got {tuple(depth_range)}")
        # The cameras state the range as the published rule would read it back: d_min and the
        # DEPTH_INTERVAL that gives d_max (as a cam file written from them would).
        interval = self.config.depth_interval(d_min, d_max)
        resized, cams = {}, {}
        for i, (img, K, E) in enumerate(zip(images, intrinsics, extrinsics)):
            resized[i], K2 = resize_for_network(img, K, max_size[0], max_size[1], self.config.size_multiple)
            cams[i] = Camera(np.asarray(E, np.float64), K2, d_min, interval, depth_max=d_max)
        return self._infer(resized, cams, list(range(len(images))), (d_min, d_max))

    def infer_view(self, scan, ref: int, views: int = 5, max_size=(1600, 1184),
                   use_depth_max: bool = False) -> ViewResult:
        """Reference view ``ref`` of ``scan`` (a path or an opened :class:`Scan`) with its best
        ``views - 1`` sources, in memory."""
        scan = scan if isinstance(scan, Scan) else open_scan(scan)
        entry = next((e for e in scan.pairs if e[0] == ref), None)
        if entry is None:
            raise ValueError(f"view {ref} is not a reference view of {scan.root}")
        ref, sources = select_sources(entry, views)
        ids = [ref, *sources]
        inputs = {vid: load_view_input(scan, vid, max_size, self.config) for vid in ids}
        cams = {vid: v.camera for vid, v in inputs.items()}
        return self._infer({vid: v.image for vid, v in inputs.items()}, cams, ids,
                           self.config.depth_range(cams[ref], use_depth_max))

    def run(self, path, out, **options) -> list[dict]:
        """``ucs-run PATH --out OUT`` with this model: ``options`` are :class:`RunOptions` fields
        (views, max_width, max_height, fuse, overwrite, keep_going, ...). Returns the reports."""
        from ucsnet_deploy.runtime.run import RunOptions, run_scan
        from ucsnet_deploy.formats import find_scans

        opts = RunOptions(progress=False, **options)
        return [run_scan(scan, self.backend, Path(out), opts, command_line=["ucsnet_deploy.api"], log=lambda m: None)
                for scan in find_scans(path)]


def open_export(export_dir, backend: str = "onnxruntime", threads: int | None = None, precision: str = "fp32",
                providers=None, keep_buffers: bool | None = None, ops: str = "fast") -> Model:
    """The export at ``export_dir`` (written by ``ucs-export``) opened in ``backend`` (a name of
    :data:`ucsnet_deploy.backends.BACKENDS`)."""
    options = BackendOptions(providers=tuple(providers) if providers else None, threads=threads,
                             precision=precision, keep_buffers=keep_buffers)
    return Model(open_backend(backend, export_dir, options), ops)
