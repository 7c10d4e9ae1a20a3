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
_OV_CAPABILITY = {"fp32": "FP32", "bf16": "BF16", "fp16": "FP16"}


def check_precision(precision: str, capabilities=None, compiled_type: str | None = None) -> None:
    """Refuse a precision the CPU cannot run, rather than let OpenVINO fall back to another one
    silently: ``capabilities`` are the CPU plugin's OPTIMIZATION_CAPABILITIES, ``compiled_type``
    the inference precision a compiled model reports (``f32``, ``bf16``, ``f16``); each is
    checked when given."""
    if capabilities is not None and _OV_CAPABILITY[precision] not in capabilities:
        raise ExportDirError(f"--precision {precision}: this CPU has no {_OV_CAPABILITY[precision]} support in "
                             f"OpenVINO (it offers {', '.join(capabilities)}); use --precision fp32")
    if compiled_type is not None and compiled_type != _OV_PRECISION[precision]:
        raise ExportDirError(f"--precision {precision}: OpenVINO compiled the graph for {compiled_type} "
                             "instead; use --precision fp32")


class OpenVinoGraphs:
    """The same four graphs compiled by OpenVINO for the CPU (``pip install ucsnet-deploy[openvino]``).

    With ``precision`` bf16 or fp16 only the convolution networks run reduced: each stage graph
    is cut at its ``logits`` output and the regression (softmax, depth, interval, confidence)
    runs in fp32 as the custom op ``depth_regression``.

    Each graph is compiled for the exact shapes it is called with (a scan has one size), on
    first use: measured at 640x480 on two cores, the three stage networks ran in 0.80 s static
    against 1.22 s compiled for dynamic shapes. Inputs are handed over without a copy.
    ``release_memory`` (default on) gives each graph's intermediate buffers back after every
    call, so the process holds one stage's working memory instead of the sum of all four.
    Measured at 640x480 with 5 views on two cores, it costs about a fifth of the networks' time
    (the pages are faulted again): fp32 networks 994 against 786 ms, bf16 369 against 266 ms.
    """

    backend = "openvino"
    #: Compiled shapes kept per graph (a scan needs one; the bench alternates at most two).
    CACHE = 2

    def __init__(self, export_dir, threads: int | None = None, precision: str = "fp32", manifest=None,
                 release_memory: bool = True):
        try:
            import openvino as ov
        except ImportError:
            raise ExportDirError("--backend openvino: OpenVINO is not installed "
                                 "(pip install 'ucsnet-deploy[openvino]')") from None
        if precision not in PRECISIONS:
            raise ExportDirError(f"--precision {precision}: expected one of {', '.join(PRECISIONS)}")
        _read_export(self, export_dir, manifest)
        self.precision = precision
        # An OpenVINO without CompiledModel.release_memory keeps its buffers, and says so.
        self.release_memory = bool(release_memory) and hasattr(ov.CompiledModel, "release_memory")
        self.threads = threads or os.cpu_count()
        self.providers = [f"openvino-CPU-{precision}"]
        self._core = ov.Core()
        check_precision(precision, capabilities=self._core.get_property("CPU", "OPTIMIZATION_CAPABILITIES"))
        self._props = {"INFERENCE_PRECISION_HINT": _OV_PRECISION[precision],
                       "INFERENCE_NUM_THREADS": int(self.threads), "PERFORMANCE_HINT": "LATENCY", "NUM_STREAMS": 1}
        self._models, self._paths, self._compiled = {}, {}, {}
        for name in GRAPH_NAMES:
            path = self.export_dir / self.manifest["graphs"][name]["file"]
            try:
                model = self._core.read_model(str(path))
            except Exception as exc:  # OpenVINO raises its own untyped errors for bad graphs
                raise ExportDirError(f"{path}: OpenVINO cannot load this graph ({str(exc).splitlines()[0][:200]})") from None
            self._models[name], self._paths[name], self._compiled[name] = model, path, []

    @property
    def keep_buffers(self) -> bool:
        """Whether the graphs keep their intermediate buffers between calls (the report says so)."""
        return not self.release_memory

    def _request(self, name, inputs, outputs):
        """The infer request of ``name`` cut to ``outputs`` and compiled for these inputs' shapes
        (on first use): outputs nobody reads are neither computed nor allocated."""
        import openvino as ov

        key = (tuple((k, v.shape) for k, v in inputs.items()), tuple(outputs))
        cache = self._compiled[name]
        for i, (k, req) in enumerate(cache):
            if k == key:
                cache.insert(0, cache.pop(i))
                return req
        base = self._models[name]
        try:
            params = [p for p in base.get_parameters() if p.get_friendly_name() in inputs]
            model = ov.Model([base.output(o).get_node() for o in outputs], params, f"{name}_cut").clone()
            model.reshape({k: list(v.shape) for k, v in inputs.items()})
            compiled = self._core.compile_model(model, "CPU", self._props)
        except Exception as exc:  # OpenVINO raises its own untyped errors for bad graphs
            raise ExportDirError(f"{self._paths[name]}: OpenVINO cannot compile this graph for inputs "
                                 f"{dict(key[0])} ({str(exc).splitlines()[0][:200]})") from None
        check_precision(self.precision, compiled_type=compiled.get_property("INFERENCE_PRECISION_HINT").get_type_name())
        req = compiled.create_infer_request()
        cache.insert(0, (key, req))
        del cache[self.CACHE:]
        return req

    def _run(self, name, inputs, outputs):
        inputs = {k: np.ascontiguousarray(v, np.float32) for k, v in inputs.items()}
        req = self._request(name, inputs, outputs)
        req.infer(inputs, share_inputs=True)
        out = [np.array(req.get_tensor(o).data, copy=True) for o in outputs]
        if self.release_memory:
            req.get_compiled_model().release_memory()
        return out

    def features(self, images: np.ndarray):
        return self._run("feature", {"images": images}, ["features_stage1", "features_stage2", "features_stage3"])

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


def open_graphs(export_dir, backend="onnxruntime", providers=None, threads=None, precision="fp32",
                keep_buffers: bool = False):
    """The export's graphs in the named backend; ``keep_buffers``: OpenVINO keeps each graph's
    intermediate buffers between calls (faster, and holds all four graphs' working memory)."""
    if backend == "onnxruntime":
        if precision != "fp32":
            raise ExportDirError(f"--precision {precision}: the onnxruntime backend runs fp32 only on the CPU; "
                                 "use --backend openvino for bf16 or fp16")
        if keep_buffers:
            raise ExportDirError("--keep-buffers: applies to the openvino backend only")
        return OnnxRuntimeGraphs(export_dir, providers=providers, threads=threads)
    if backend == "openvino":
        if providers:
            raise ExportDirError("--providers: applies to the onnxruntime backend only")
        return OpenVinoGraphs(export_dir, threads=threads, precision=precision, release_memory=not keep_buffers)
    raise ExportDirError(f"--backend {backend}: expected onnxruntime or openvino")
