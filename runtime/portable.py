"""The portable export (``ucsnet.onnx`` of ``ucs-export --portable``) in onnxruntime.

The portable graph runs the whole network for one reference view: features, warp + variance,
3D U-Nets, regression and adaptive thin volumes, in standard ONNX operators. The host supplies
what ONNX cannot compute, the relative projections (a matrix inverse), and this module is that
host side for Python: :func:`portable_inputs` is the reference for other languages (the Node.js
example in ``examples/node`` repeats it in JavaScript).

Convention: images (N, 3, H, W) RGB float32 in [0, 1], reference first, H and W multiples of 32
(resized by the published rule first); intrinsics (N, 3, 3) of those resized images, pixel
(0, 0) the centre of the top-left pixel; extrinsics (N, 4, 4) world to camera.

Unlike the split graphs, which the runtime feeds each view's features computed once per scan,
the portable graph recomputes the features of all N views for every reference view: simpler
for a consumer, more work per view (see ``bench/portable_bench.py`` for the measured cost).
"""

from __future__ import annotations

import os

import numpy as np

from ucsnet_deploy.common.errors import ExportDirError
from ucsnet_deploy.common.fsutil import sha256_file
from ucsnet_deploy.common.manifest import MANIFEST_NAME
from ucsnet_deploy.custom_ops.projection import relative_projections

from .graphs import _read_export, _session_options

#: Output names of ``ucsnet.onnx`` per stage (stage 3's are the final maps).
STAGE_SUFFIXES = ("_stage1", "_stage2", "")
MAPS = ("depth", "confidence", "interval")


def portable_inputs(images, intrinsics, extrinsics, depth_min: float, depth_max: float, config) -> dict:
    """The feeds of ``ucsnet.onnx``: ``images``, ``projections`` (3, N-1, 4, 4), ``depth_range`` (2,).

    ``projections[s, i] = P_{i+1} @ inverse(P_0)`` with ``P = [[K_s, 0], [0, 1]] @ E`` and ``K_s``
    the intrinsics with rows 0 and 1 divided by ``config.feature_scales[s]``; float64, then float32.

    >>> import numpy as np
    >>> from ucsnet_deploy.common.config import UCSNetConfig
    >>> K = np.array([[100., 0, 32], [0, 100, 24], [0, 0, 1]])[None].repeat(3, 0)
    >>> E = np.eye(4)[None].repeat(3, 0)
    >>> feeds = portable_inputs(np.zeros((3, 3, 64, 64), np.float32), K, E, 2, 6, UCSNetConfig())
    >>> feeds["projections"].shape, feeds["depth_range"].tolist()
    ((3, 2, 4, 4), [2.0, 6.0])
    """
    images = np.ascontiguousarray(images, np.float32)
    K, E = np.asarray(intrinsics, np.float64), np.asarray(extrinsics, np.float64)
    if images.ndim != 4 or images.shape[1] != 3 or images.shape[0] < 2:
        raise ValueError(f"images: expected (N >= 2, 3, H, W), got {images.shape}")
    if K.shape != (images.shape[0], 3, 3) or E.shape != (images.shape[0], 4, 4):
        raise ValueError(f"intrinsics {K.shape} / extrinsics {E.shape}: expected one (3, 3) / (4, 4) per view")
    proj = np.stack([relative_projections(K, E, scale) for scale in config.feature_scales])
    return {"images": images, "projections": np.ascontiguousarray(proj, np.float32),
            "depth_range": np.array([depth_min, depth_max], np.float32)}


class PortableGraphs:
    """``ucsnet.onnx`` of an export in one onnxruntime session (providers, threads as
    :class:`~ucsnet_deploy.runtime.graphs.OnnxRuntimeGraphs`)."""

    backend = "onnxruntime-portable"
    precision = "fp32"
    #: ``run_scan`` feeds each reference view's images to :meth:`infer_view` (no per-scan features).
    end_to_end = True

    def __init__(self, export_dir, providers=None, threads: int | None = None, manifest: dict | None = None):
        """``manifest``: the exporter's own, before it is written (then no manifest sha256)."""
        import onnxruntime as ort

        _read_export(self, export_dir, manifest)
        section = self.manifest.get("portable")
        mpath = self.export_dir / MANIFEST_NAME
        if not isinstance(section, dict) or not isinstance(section.get("file"), str):
            raise ExportDirError(f"{mpath}: key 'portable': missing; this export has no portable graph "
                                 "(export again with ucs-export --portable)")
        path = self.export_dir / section["file"]
        if not path.is_file():
            raise ExportDirError(f"{path}: missing; the manifest names the portable graph in this file")
        if manifest is None and sha256_file(path) != section.get("sha256"):
            raise ExportDirError(f"{path}: does not match the manifest's key 'portable.sha256': "
                                 "truncated, modified or from another export")
        avail = ort.get_available_providers()
        providers = list(providers) if providers else ["CPUExecutionProvider"]
        unknown = [p for p in providers if p not in avail]
        if unknown:
            raise ExportDirError(f"--providers: {', '.join(unknown)} not available in this onnxruntime "
                                 f"(available: {', '.join(avail)})")
        self.providers = providers
        self.threads = threads or os.cpu_count()
        try:
            self.session = ort.InferenceSession(str(path), sess_options=_session_options(self.threads),
                                                providers=providers)
        except Exception as exc:  # onnxruntime raises its own untyped errors for bad graphs
            raise ExportDirError(f"{path}: onnxruntime cannot load this graph ({str(exc).splitlines()[0][:200]})") from None
        declared = [i["name"] for i in section.get("inputs", [])]
        actual = [i.name for i in self.session.get_inputs()]
        if declared and declared != actual:
            raise ExportDirError(f"{path}: inputs {actual} do not match the manifest's {declared}")
        self.output_names = [o.name for o in self.session.get_outputs()]

    def infer(self, feeds: dict) -> list[dict]:
        """Run the graph on :func:`portable_inputs`' feeds: per stage a dict of (h_s, w_s) maps."""
        res = dict(zip(self.output_names, self.session.run(None, feeds)))
        return [{k: res[f"{k}{suffix}"] for k in MAPS} for suffix in STAGE_SUFFIXES]

    def infer_arrays(self, images, intrinsics, extrinsics, depth_min, depth_max) -> list[dict]:
        """All three stages for reference ``images[0]`` (see :func:`portable_inputs`)."""
        return self.infer(portable_inputs(images, intrinsics, extrinsics, depth_min, depth_max, self.config))

    # The two methods ``run_scan`` calls.

    def features(self, images: np.ndarray):
        """The graph computes the features itself: a view's "features" are its image (1, 3, H, W)."""
        return [np.ascontiguousarray(images, np.float32)]

    def infer_view(self, images, intrinsics, extrinsics, depth_min, depth_max, timer=None) -> list[dict]:
        """Like :func:`~ucsnet_deploy.runtime.pipeline.infer_view` for the views' ``images``
        (a sequence of (3, H, W), reference first); the time goes to ``timer("end_to_end")``."""
        feeds = portable_inputs(np.stack(images), intrinsics, extrinsics, depth_min, depth_max, self.config)
        if timer is None:
            return self.infer(feeds)
        with timer("end_to_end"):
            return self.infer(feeds)


def open_portable(export_dir, backend="onnxruntime", providers=None, threads=None, precision="fp32"):
    """``ucs-run --portable``: the export's portable graph; onnxruntime and fp32 only."""
    if backend != "onnxruntime":
        raise ExportDirError(f"--portable: runs in onnxruntime only, not --backend {backend} "
                             "(the split graphs run in OpenVINO)")
    if precision != "fp32":
        raise ExportDirError(f"--portable: runs fp32 only, not --precision {precision}")
    return PortableGraphs(export_dir, providers=providers, threads=threads)
