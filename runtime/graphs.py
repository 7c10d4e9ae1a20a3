"""An export directory opened for inference: manifest, configuration, one session per graph."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from ucsnet_deploy.common.errors import ExportDirError
from ucsnet_deploy.common.fsutil import sha256_file
from ucsnet_deploy.common.manifest import GRAPH_NAMES, MANIFEST_NAME, manifest_config, read_manifest

STAGES = ("stage1", "stage2", "stage3")


def _session_options(threads: int | None):
    import onnxruntime as ort

    so = ort.SessionOptions()
    so.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    so.log_severity_level = 3
    if threads:
        so.intra_op_num_threads = int(threads)
        so.inter_op_num_threads = 1
    so.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
    return so


def available_providers():
    import onnxruntime as ort

    return ort.get_available_providers()


class OnnxRuntimeGraphs:
    """The four graphs of an export in onnxruntime sessions, created once and reused."""

    backend = "onnxruntime"

    def __init__(self, export_dir, providers=None, threads: int | None = None, manifest: dict | None = None):
        """``manifest``: the exporter's own, before it is written (then no manifest sha256)."""
        import onnxruntime as ort

        self.export_dir = Path(export_dir)
        if manifest is None:
            self.manifest = read_manifest(self.export_dir)
            self.manifest_sha256 = sha256_file(self.export_dir / MANIFEST_NAME)
        else:
            self.manifest, self.manifest_sha256 = manifest, None
        self.config = manifest_config(self.manifest)
        avail = ort.get_available_providers()
        providers = list(providers) if providers else ["CPUExecutionProvider"]
        unknown = [p for p in providers if p not in avail]
        if unknown:
            raise ExportDirError(
                f"--providers: {', '.join(unknown)} not available in this onnxruntime "
                f"(available: {', '.join(avail)})")
        self.providers = providers
        self.threads = threads or os.cpu_count()
        so = _session_options(self.threads)
        self.sessions = {}
        for name in GRAPH_NAMES:
            path = self.export_dir / self.manifest["graphs"][name]["file"]
            try:
                self.sessions[name] = ort.InferenceSession(str(path), sess_options=so, providers=providers)
            except Exception as exc:  # onnxruntime raises its own untyped errors for bad graphs
                raise ExportDirError(f"{path}: onnxruntime cannot load this graph ({str(exc).splitlines()[0][:200]})") from None
            declared = [i["name"] for i in self.manifest["graphs"][name].get("inputs", [])]
            actual = [i.name for i in self.sessions[name].get_inputs()]
            if declared and declared != actual:
                raise ExportDirError(f"{path}: inputs {actual} do not match the manifest's {declared}")

    def features(self, images: np.ndarray):
        """(N, 3, H, W) float32 in [0, 1] to three arrays (N, C_s, H/s, W/s)."""
        return self.sessions["feature"].run(None, {"images": np.ascontiguousarray(images, np.float32)})

    def stage(self, stage: int, cost_volume: np.ndarray, hypotheses: np.ndarray, with_probability=False):
        """One stage's network on a (1, C, D, h, w) volume: depth, confidence, interval (1, h, w)."""
        names = ["depth", "confidence", "interval"] + (["probability"] if with_probability else [])
        return self.sessions[STAGES[stage]].run(names, {"cost_volume": cost_volume, "hypotheses": hypotheses})
