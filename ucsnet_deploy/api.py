"""The Python API: open an export, run a scan or one view, get arrays. Never imports torch.

    from ucsnet_deploy import api

    model = api.open_export("export", threads=2)              # backend "auto", as ucs-run
    result = model.infer_view("scan", ref=0, views=5)        # in memory, nothing written
    result.depth, result.confidence, result.interval          # (H, W) float32, stage 3
    result.stages[0]["depth"]                                 # stage 1, (H/4, W/4)
    reports = model.run("scan", out="out", fuse=True)         # what ucs-run writes, per scan

Convention: as ``ucs-run``: images RGB float32 in [0, 1] (H, W, 3) (or uint8); intrinsics (3, 3)
of the image given; extrinsics (4, 4) or (3, 4) world to camera; depth in the cameras' unit.
Images are resized by the published rule (to at most ``max_size`` and to multiples of the
export's size multiple) and the results are at the processed size, whose camera
:attr:`ViewResult.camera` gives.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from ucsnet_deploy.backends import BackendOptions, open_backend
from ucsnet_deploy.common.errors import ArrayError, ScanError
from ucsnet_deploy.formats import Camera, Scan, open_scan, select_sources
from ucsnet_deploy.formats.base import check_geometry, check_view
from ucsnet_deploy.formats.images import resize_for_network
from ucsnet_deploy.runtime.pipeline import (ScanFeatures, Timer, Workspace, get_ops, load_view_input,
                                            prepare_for_size, run_view)

__all__ = ["ArrayError", "Model", "ViewResult", "open_export", "open_scan"]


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
        """Arrays in, maps out: ``images`` (N, H, W, 3) RGB, float32 in [0, 1] or uint8, reference
        first; ``intrinsics`` (N, 3, 3) of those images; ``extrinsics`` (N, 4, 4) or (N, 3, 4),
        world to camera; ``depth_range`` (d_min, d_max). Arrays that break this convention, or
        cameras that ``ucs-run`` would refuse in a file, raise :class:`ArrayError` naming the
        argument and the view."""
        images = _checked_images(images)
        n = len(images)
        intrinsics = _checked_matrices(intrinsics, "intrinsics", n, ((3, 3),))
        extrinsics = _checked_matrices(extrinsics, "extrinsics", n, ((4, 4), (3, 4)))
        d_min, d_max = _checked_range(depth_range)
        # The cameras state the range as the published rule would read it back: d_min and the
        # DEPTH_INTERVAL that gives d_max (as a cam file written from them would).
        interval = self.config.depth_interval(d_min, d_max)
        try:
            cams = [Camera(E, K, d_min, interval, depth_max=d_max, depth_source="depth_range")
                    for K, E in zip(intrinsics, extrinsics)]
            for i, cam in enumerate(cams):
                check_geometry(cam.extrinsic, cam.intrinsic, f"extrinsics[{i}]", f"intrinsics[{i}]")
            check_view(cams[0], 0, list(enumerate(cams))[1:], (d_min, d_max), "as given",
                       lambda i: f"extrinsics[{i}]")
        except ScanError as e:
            raise ArrayError(str(e)) from None
        resized = {}
        for i, (img, cam) in enumerate(zip(images, cams)):
            try:
                resized[i], cam.intrinsic = resize_for_network(img, cam.intrinsic, max_size[0], max_size[1],
                                                               self.config.size_multiple)
            except ScanError as e:
                raise ArrayError(f"images[{i}]: {e}") from None
        return self._infer(resized, dict(enumerate(cams)), list(range(n)), (d_min, d_max))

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
        (views, max_width, max_height, fuse, overwrite, keep_going, ...). Returns the reports.
        What ``ucs-run`` refuses before it starts (an output overlapping a scan or the export, a
        folder that is not a run's, a fusion no view has the sources for) raises its
        :class:`~ucsnet_deploy.common.errors.UcsError` here too."""
        from ucsnet_deploy.runtime.run import RunOptions, open_scans, run_opened

        opts = RunOptions(progress=False, **options)
        scans, unopened = open_scans(path, opts, out, self.backend.export.export_dir)
        return run_opened(scans, unopened, self.backend, out, opts, command_line=["ucsnet_deploy.api"],
                          log=lambda m: None)


#: Float images may leave [0, 1] by this much (a cubic or Lanczos resize overshoots at edges);
#: farther out they are taken for another scale (0-255) and refused.
IMAGE_RANGE_SLACK = 0.25


def _as_array(values, name: str, expected: str) -> np.ndarray:
    """``values`` as one real-valued numpy array (lists, tuples, CPU tensors, object arrays of
    numbers), or an :class:`ArrayError` that says why not."""
    try:
        a = np.asarray(values)
        if a.dtype == object:
            a = a.astype(np.float64)
    except (TypeError, ValueError, RuntimeError) as e:
        raise ArrayError(f"{name}: expected {expected}, got values that are not one numeric array "
                         f"({str(e).splitlines()[0][:120]})") from None
    if not (np.issubdtype(a.dtype, np.floating) or np.issubdtype(a.dtype, np.integer)):
        raise ArrayError(f"{name}: expected {expected}, got dtype {a.dtype}")
    return a


def _checked_images(images) -> np.ndarray:
    """``images`` as float32 RGB in [0, 1]: uint8 divided by 255; anything else refused by name."""
    expected = "(N >= 2, H, W, 3) RGB, float32 in [0, 1] or uint8, all views one size"
    images = _as_array(images, "images", expected)
    if images.ndim != 4 or images.shape[-1] != 3 or len(images) < 2 or 0 in images.shape:
        raise ArrayError(f"images: expected {expected}, got shape {images.shape}")
    if images.dtype == np.uint8:
        return images.astype(np.float32) / np.float32(255.0)
    if np.issubdtype(images.dtype, np.integer):
        lo, hi = int(images.min()), int(images.max())
        if lo < 0 or hi > 1:
            raise ArrayError(f"images: {images.dtype} values span [{lo}, {hi}]; expected float32 in [0, 1] or "
                             "uint8 (scale 16-bit images to [0, 1] first)")
        return images.astype(np.float32)  # 0s and 1s: finite and in range
    for i, img in enumerate(images):
        bad = int(np.count_nonzero(~np.isfinite(img)))
        if bad:
            raise ArrayError(f"images[{i}]: {bad} values are NaN or infinite; expected RGB in [0, 1]")
        lo, hi = float(img.min()), float(img.max())
        if lo < -IMAGE_RANGE_SLACK or hi > 1 + IMAGE_RANGE_SLACK:
            raise ArrayError(f"images[{i}]: values span [{lo:g}, {hi:g}]; expected RGB in [0, 1] (divide 0-255 "
                             "values by 255, or pass uint8)")
    return images.astype(np.float32, copy=False)


def _checked_matrices(values, name: str, n: int, shapes) -> np.ndarray:
    """``values`` as ``n`` float64 matrices of one of ``shapes``; (3, 4) extrinsics get the row
    [0, 0, 0, 1]; a (4, 4) one must end in it (to float32 rounding). Finite entries and the
    geometry are :func:`check_geometry`'s to check."""
    expected = " or ".join(str((n, *shape)) for shape in shapes) + ", one per image"
    m = _as_array(values, name, expected).astype(np.float64)
    if m.ndim != 3 or tuple(m.shape[1:]) not in shapes or len(m) != n:
        raise ArrayError(f"{name}: expected shape {expected}, got {m.shape}")
    if m.shape[1:] == (3, 4):
        return np.concatenate([m, np.broadcast_to([[[0.0, 0.0, 0.0, 1.0]]], (n, 1, 4))], axis=1)
    if m.shape[1:] == (4, 4):
        rows = m[:, 3]
        finite = np.isfinite(rows).all(axis=1)  # a row that is not is left for check_geometry to name
        off = finite & ~np.isclose(rows, [0.0, 0.0, 0.0, 1.0], rtol=0, atol=1e-6).all(axis=1)
        if off.any():
            i = int(np.flatnonzero(off)[0])
            raise ArrayError(f"{name}[{i}]: last row is {rows[i].tolist()}; expected [0, 0, 0, 1] (a world-to-camera "
                             "rigid transform, not a projection)")
        m[finite, 3] = [0.0, 0.0, 0.0, 1.0]
    return m


def _checked_range(depth_range) -> tuple[float, float]:
    """``depth_range`` as two floats; their values are :func:`check_depth_range`'s to check."""
    r = _as_array(depth_range, "depth_range", "(d_min, d_max)").astype(np.float64)
    if r.shape != (2,):
        raise ArrayError(f"depth_range: expected (d_min, d_max), got shape {r.shape}")
    return float(r[0]), float(r[1])


def open_export(export_dir, backend: str = "auto", threads: int | None = None, precision: str = "fp32",
                providers=None, keep_buffers: bool | None = None, ops: str = "fast") -> Model:
    """The export at ``export_dir`` (written by ``ucs-export``) opened in ``backend`` (a name of
    :data:`ucsnet_deploy.backends.BACKENDS`; ``auto``, as in ``ucs-run``: the fastest installed
    backend that meets fp32 parity)."""
    options = BackendOptions(providers=tuple(providers) if providers else None, threads=threads,
                             precision=precision, keep_buffers=keep_buffers)
    return Model(open_backend(backend, export_dir, options), ops)
