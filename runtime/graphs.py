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
    # One arena per session keeps each stage's peak after its run, so three stages held the sum
    # of their peaks (2.1 GB at 640x480); without it the process peak is the largest stage's.
    so.enable_cpu_mem_arena = False
    if threads:
        so.intra_op_num_threads = int(threads)
        so.inter_op_num_threads = 1
    so.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
    return so


def available_providers():
    import onnxruntime as ort

    return ort.get_available_providers()


def _read_export(graphs, export_dir, manifest):
    """Set ``export_dir``, ``manifest``, ``manifest_sha256`` and ``config`` on a graphs object;
    ``manifest`` given: the exporter's own, before it is written (then no manifest sha256)."""
    graphs.export_dir = Path(export_dir)
    if manifest is None:
        graphs.manifest = read_manifest(graphs.export_dir)
        graphs.manifest_sha256 = sha256_file(graphs.export_dir / MANIFEST_NAME)
    else:
        graphs.manifest, graphs.manifest_sha256 = manifest, None
    graphs.config = manifest_config(graphs.manifest)


class OnnxRuntimeGraphs:
    """The four graphs of an export in onnxruntime sessions, created once and reused."""

    backend = "onnxruntime"
    precision = "fp32"

    def __init__(self, export_dir, providers=None, threads: int | None = None, manifest: dict | None = None):
        """``manifest``: the exporter's own, before it is written (then no manifest sha256)."""
        import onnxruntime as ort

        _read_export(self, export_dir, manifest)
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


PRECISIONS = ("fp32", "bf16", "fp16")
_OV_PRECISION = {"fp32": "f32", "bf16": "bf16", "fp16": "f16"}


class OpenVinoGraphs:
    """The same four graphs compiled by OpenVINO for the CPU (``pip install ucsnet-deploy[openvino]``).

    With ``precision`` bf16 or fp16 only the convolution networks run reduced: each stage graph
    is cut at its ``logits`` output and the regression (softmax, depth, interval, confidence)
    runs in fp32 as the custom op ``depth_regression``.
    """

    backend = "openvino"

    def __init__(self, export_dir, threads: int | None = None, precision: str = "fp32", manifest=None):
        try:
            import openvino as ov
        except ImportError:
            raise ExportDirError("--backend openvino: OpenVINO is not installed "
                                 "(pip install 'ucsnet-deploy[openvino]')") from None
        if precision not in PRECISIONS:
            raise ExportDirError(f"--precision {precision}: expected one of {', '.join(PRECISIONS)}")
        _read_export(self, export_dir, manifest)
        self.precision = precision
        self.threads = threads or os.cpu_count()
        self.providers = [f"openvino-CPU-{precision}"]
        core = ov.Core()
        props = {"INFERENCE_PRECISION_HINT": _OV_PRECISION[precision], "INFERENCE_NUM_THREADS": int(self.threads),
                 "PERFORMANCE_HINT": "LATENCY", "NUM_STREAMS": 1}
        self.requests = {}
        for name in GRAPH_NAMES:
            path = self.export_dir / self.manifest["graphs"][name]["file"]
            try:
                model = core.read_model(str(path))
                if name != "feature" and precision != "fp32":
                    logits = model.output("logits").get_node()
                    cost = [p for p in model.get_parameters() if p.get_friendly_name() == "cost_volume"]
                    model = ov.Model([logits], cost, f"{name}_network")
                compiled = core.compile_model(model, "CPU", props)
            except Exception as exc:  # OpenVINO raises its own untyped errors for bad graphs
                raise ExportDirError(f"{path}: OpenVINO cannot load this graph ({str(exc).splitlines()[0][:200]})") from None
            self.requests[name] = compiled.create_infer_request()

    def _run(self, name, inputs, outputs):
        req = self.requests[name]
        req.infer(inputs)
        return [np.array(req.get_tensor(o).data, copy=True) for o in outputs]

    def features(self, images: np.ndarray):
        return self._run("feature", {"images": np.ascontiguousarray(images, np.float32)},
                         ["features_stage1", "features_stage2", "features_stage3"])

    def stage(self, stage: int, cost_volume: np.ndarray, hypotheses: np.ndarray, with_probability=False):
        name = STAGES[stage]
        if self.precision == "fp32":
            names = ["depth", "confidence", "interval"] + (["probability"] if with_probability else [])
            return self._run(name, {"cost_volume": cost_volume, "hypotheses": hypotheses}, names)
        from ucsnet_deploy.custom_ops.fast import depth_regression

        (logits,) = self._run(name, {"cost_volume": cost_volume}, ["logits"])
        out = [x[None] for x in depth_regression(logits[0], hypotheses[0], self.config.interval_scale)]
        if with_probability:
            e = np.exp(logits - logits.max(axis=1, keepdims=True))
            out.append(e / e.sum(axis=1, keepdims=True))
        return out


def open_graphs(export_dir, backend="onnxruntime", providers=None, threads=None, precision="fp32"):
    """The export's graphs in the named backend."""
    if backend == "onnxruntime":
        if precision != "fp32":
            raise ExportDirError(f"--precision {precision}: the onnxruntime backend runs fp32 only on the CPU; "
                                 "use --backend openvino for bf16 or fp16")
        return OnnxRuntimeGraphs(export_dir, providers=providers, threads=threads)
    if backend == "openvino":
        if providers:
            raise ExportDirError("--providers: applies to the onnxruntime backend only")
        return OpenVinoGraphs(export_dir, threads=threads, precision=precision)
    raise ExportDirError(f"--backend {backend}: expected onnxruntime or openvino")
