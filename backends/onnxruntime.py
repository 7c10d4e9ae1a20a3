"""The split graphs (features, three stages) in onnxruntime sessions, created once and reused.

Also onnxruntime on a GPU: :class:`OnnxRuntimeCudaGraphs` and :class:`OnnxRuntimeTensorrtGraphs`
are the same sessions with those execution providers first.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from ucsnet_deploy.common.errors import ExportDirError
from ucsnet_deploy.common.options import Option
from ucsnet_deploy.common.manifest import GRAPH_NAMES

from .base import Backend, BackendOptions
from .export_dir import read_export

STAGES = ("stage1", "stage2", "stage3")


def session_options(threads: int | None):
    """The session options every onnxruntime session of this package uses."""
    import onnxruntime as ort

    so = ort.SessionOptions()
    so.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    so.log_severity_level = 3
    # One arena per session keeps each stage's peak after its run, so three stages held the sum
    # of their peaks (2.1 GB at 640x480); without it the process peak is the largest stage's.
    so.enable_cpu_mem_arena = False
    if threads:
        so.intra_op_num_threads = int(threads)
        so.inter_op_num_threads = 1
    so.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
    return so


def available_providers() -> list[str]:
    import onnxruntime as ort

    return ort.get_available_providers()


def check_providers(requested, option: Option | None = None) -> list[str]:
    """``requested`` if this onnxruntime has every one of them (an error naming ``option``,
    by default ``providers``, otherwise)."""
    avail = available_providers()
    unknown = [p for p in requested if p not in avail]
    if unknown:
        raise ExportDirError(option or Option("providers"), f": {', '.join(unknown)} not available in this "
                             f"onnxruntime (available: {', '.join(avail)})")
    return list(requested)


def create_session(path, threads, providers):
    """An onnxruntime session of the graph at ``path`` (an :class:`ExportDirError` naming it on failure)."""
    import onnxruntime as ort

    source = str(path)
    try:
        source.encode("utf-8")
    except UnicodeEncodeError:  # a folder named in another encoding: onnxruntime takes no such path,
        source = Path(path).read_bytes()  # but the graph's bytes (an export's graphs hold their weights)
    try:
        return ort.InferenceSession(source, sess_options=session_options(threads), providers=providers)
    except Exception as exc:  # onnxruntime raises its own untyped errors for bad graphs
        raise ExportDirError(f"{path}: onnxruntime cannot load this graph ({str(exc).splitlines()[0][:200]})") from None


def check_inputs(session, declared, path) -> None:
    actual = [i.name for i in session.get_inputs()]
    if declared and declared != actual:
        raise ExportDirError(f"{path}: inputs {actual} do not match the manifest's {declared}")


class OnnxRuntimeGraphs(Backend):
    """The four graphs of an export in onnxruntime sessions (fp32)."""

    name = "onnxruntime"
    supports_providers = True
    #: Providers used where ``--providers`` names none.
    default_providers = ("CPUExecutionProvider",)

    def _open(self, export_dir, options: BackendOptions, manifest: dict | None) -> None:
        self.export = read_export(export_dir, manifest)
        requested = (check_providers(options.providers) if options.providers
                     else check_providers(self.default_providers, Option("backend", self.name)))
        self.threads = options.threads or os.cpu_count()
        self.sessions = {}
        for name in GRAPH_NAMES:
            path = self.export.graph_path(name)
            self.sessions[name] = create_session(path, self.threads, requested)
            check_inputs(self.sessions[name], [i["name"] for i in self.export.manifest["graphs"][name].get("inputs", [])],
                         path)
        # What runs, not what was asked for: onnxruntime drops a provider it cannot use for a graph.
        self.providers = list(self.sessions["stage1"].get_providers())
        self.requested_providers = list(requested)

    def features(self, images: np.ndarray):
        return self.sessions["feature"].run(None, {"images": np.ascontiguousarray(images, np.float32)})

    def stage(self, stage: int, cost_volume: np.ndarray, hypotheses: np.ndarray, with_probability=False):
        names = ["depth", "confidence", "interval"] + (["probability"] if with_probability else [])
        return self.sessions[STAGES[stage]].run(names, {"cost_volume": cost_volume, "hypotheses": hypotheses})

    def describe(self) -> dict:
        return {**super().describe(), "requested_providers": self.requested_providers}


class OnnxRuntimeCudaGraphs(OnnxRuntimeGraphs):
    name = "onnxruntime-cuda"
    default_providers = ("CUDAExecutionProvider", "CPUExecutionProvider")


class OnnxRuntimeTensorrtGraphs(OnnxRuntimeGraphs):
    name = "onnxruntime-tensorrt"
    default_providers = ("TensorrtExecutionProvider", "CUDAExecutionProvider", "CPUExecutionProvider")
