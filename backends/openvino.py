"""The split graphs compiled by OpenVINO for the CPU (a dependency of the package; ``--backend auto``
picks it on a machine without an onnxruntime GPU provider)."""

from __future__ import annotations

import functools
import os
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from types import SimpleNamespace

import numpy as np

from ucsnet_deploy.common.errors import ExportDirError
from ucsnet_deploy.common.options import Option
from ucsnet_deploy.common.manifest import GRAPH_NAMES

from .base import Backend, BackendOptions, ChannelsLastOps, ChannelsLastVolume
from .cache import cache_dir, max_bytes, prune
from .export_dir import read_export
from .onnxruntime import STAGES

PRECISIONS = ("fp32", "bf16", "fp16")
_OV_PRECISION = {"fp32": "f32", "bf16": "bf16", "fp16": "f16"}
_OV_CAPABILITY = {"fp32": "FP32", "bf16": "BF16", "fp16": "FP16"}
FEATURE_OUTPUTS = ["features_stage1", "features_stage2", "features_stage3"]



def check_precision(precision: str, capabilities=None, compiled_type: str | None = None) -> None:
    """Refuse a precision the CPU cannot run, rather than let OpenVINO fall back to another one
    silently: ``capabilities`` are the CPU plugin's OPTIMIZATION_CAPABILITIES, ``compiled_type``
    the inference precision a compiled model reports (``f32``, ``bf16``, ``f16``); each is
    checked when given."""
    if capabilities is not None and _OV_CAPABILITY[precision] not in capabilities:
        raise ExportDirError(Option("precision", precision), f": this CPU has no {_OV_CAPABILITY[precision]} "
                             f"support in OpenVINO (it offers {', '.join(capabilities)}); use ",
                             Option("precision", "fp32"))
    if compiled_type is not None and compiled_type != _OV_PRECISION[precision]:
        raise ExportDirError(Option("precision", precision), f": OpenVINO compiled the graph for {compiled_type} "
                             "instead; use ", Option("precision", "fp32"))


@functools.lru_cache(maxsize=None)
def cpu_capabilities() -> tuple[str, ...] | None:
    """What OpenVINO's CPU plugin says this CPU can run (its OPTIMIZATION_CAPABILITIES: ``FP32``,
    ``BF16`` where the CPU has AVX512-BF16 or AMX, ``FP16``, ...), or None where OpenVINO cannot be
    imported. Asked once per process."""
    try:
        import openvino as ov
    except ImportError:
        return None
    return tuple(ov.Core().get_property("CPU", "OPTIMIZATION_CAPABILITIES"))


def runs_precision(precision: str) -> bool:
    """Whether ``--backend openvino --precision PRECISION`` runs on this CPU (:func:`check_precision`
    refuses it otherwise)."""
    caps = cpu_capabilities()
    return caps is not None and _OV_CAPABILITY[precision] in caps


class OpenVinoGraphs(Backend):
    """The same four graphs compiled by OpenVINO for the CPU.

    With ``precision`` bf16 or fp16 only the convolution networks run reduced: each stage graph
    is cut at its ``logits`` output and the regression (softmax, depth, interval, confidence)
    runs in fp32 as the custom op ``depth_regression``. With the fast operators (:meth:`stage_ops`)
    the cost volume comes channels last, (1, D, h, w, C), and in bf16 for ``precision`` bf16: the
    graphs take it in that layout and type (no reorder, no conversion in OpenVINO: measured at
    640x480 on two cores, stage 1's network in 515 against 590 ms CPU time in fp32, 162 against
    208 ms in bf16), cut at ``logits`` in every precision.

    Each graph is compiled for the exact shapes it is called with (once per image size), ahead
    of its first use where it can be (:meth:`_compile_ahead`): measured at 640x480 on two cores,
    the three stage networks ran in 0.80 s static against 1.22 s compiled for dynamic shapes.
    Inputs are handed over without a copy. The compiled
    graphs go to the per-user cache (``backends/cache.py``, OpenVINO's ``CACHE_DIR``): a later
    process imports them instead of compiling (``compile_ms`` and ``graphs_from_cache`` in
    :meth:`describe` say what the first call of each shape cost and where it came from).
    ``release_memory`` (default on in fp32, off for bf16 and fp16, which are a choice of speed)
    gives each graph's intermediate buffers back after every call, so the process holds one
    stage's working memory instead of the sum of all four.
    Measured at 640x480 with 5 views on two cores, it costs about a fifth of the networks' time
    (the pages are faulted again): fp32 networks 994 against 786 ms, bf16 369 against 266 ms.
    """

    name = "openvino"
    precisions = PRECISIONS
    supports_keep_buffers = True
    #: Compiled shapes kept per graph at least (the bench alternates two); more where more image
    #: sizes were prepared (a scan's views may be of several sizes, read in id order), up to
    #: CACHE_MAX (each compiled shape holds its own memory: about 80 MB a graph set at 160x128;
    #: a long-lived process meeting many sizes keeps the latest).
    CACHE = 2
    CACHE_MAX = 4

    def _open(self, export_dir, options: BackendOptions, manifest: dict | None) -> None:
        try:
            import openvino as ov
        except ImportError:
            raise ExportDirError(Option("backend", "openvino"), ": OpenVINO cannot be imported (pip install "
                                 "openvino)") from None
        self.export = read_export(export_dir, manifest)
        precision = self.precision = options.precision
        threads = options.threads
        # By default buffers are kept for reduced precision (--precision is a choice of speed) and
        # given back in fp32 (the default's memory); an OpenVINO without
        # CompiledModel.release_memory keeps them, and says so.
        keep = options.keep_buffers if options.keep_buffers is not None else precision != "fp32"
        self.release_memory = not keep and hasattr(ov.CompiledModel, "release_memory")
        self.threads = threads or os.cpu_count()
        self.providers = [f"openvino-CPU-{precision}"]
        self._core = ov.Core()
        self.cache_dir = cache_dir("openvino")
        if self.cache_dir is not None:
            # Bounded before this process adds its own: what it compiles now is never what goes.
            prune(self.cache_dir, max_bytes())
            self._core.set_property({"CACHE_DIR": str(self.cache_dir)})
        self.compile_ms, self.compiled, self.from_cache = 0.0, 0, 0
        check_precision(precision, capabilities=cpu_capabilities())
        self._props = {"INFERENCE_PRECISION_HINT": _OV_PRECISION[precision],
                       "INFERENCE_NUM_THREADS": int(self.threads), "PERFORMANCE_HINT": "LATENCY", "NUM_STREAMS": 1}
        self._models, self._paths, self._compiled = {}, {}, {}
        # Stage networks compiled in the background for an image size first seen (see features()).
        self._lock, self._pending, self._compiler = threading.Lock(), {}, None
        self._prepared = set()  # the sizes prepare() has readied (once each)
        for name in GRAPH_NAMES:
            path = self.export.graph_path(name)
            try:
                model = self._core.read_model(str(path))
            except Exception as exc:  # OpenVINO raises its own untyped errors for bad graphs
                raise ExportDirError(f"{path}: OpenVINO cannot load this graph ({str(exc).splitlines()[0][:200]})") from None
            self._models[name], self._paths[name], self._compiled[name] = model, path, []

    def describe(self) -> dict:
        return {**super().describe(), "cache_dir": str(self.cache_dir) if self.cache_dir else None,
                "graphs_compiled": self.compiled, "graphs_from_cache": self.from_cache}

    @property
    def keep_buffers(self) -> bool:
        """Whether the graphs keep their intermediate buffers between calls (the report says so)."""
        return not self.release_memory

    def _request(self, name, inputs, outputs, channels_last=False):
        """The infer request of ``name`` cut to ``outputs`` and compiled for these inputs' shapes
        and types (on first use, or by the background compilation of :meth:`features`): outputs
        nobody reads are neither computed nor allocated. ``inputs``: arrays, or anything with
        their ``shape`` and ``dtype``. ``channels_last``: the cost volume is given (1, D, h, w, C)."""
        key = (tuple((k, tuple(v.shape), np.dtype(v.dtype).str) for k, v in inputs.items()), tuple(outputs),
               channels_last)
        with self._lock:
            cache = self._compiled[name]
            for i, (k, req) in enumerate(cache):
                if k == key:
                    cache.insert(0, cache.pop(i))
                    return req
            pending = self._pending.get((name, key))
        if pending is not None:
            return pending.result()
        return self._compile(name, key, inputs, outputs, channels_last)

    def _compile(self, name, key, inputs, outputs, channels_last):
        import openvino as ov
        from openvino.preprocess import PrePostProcessor

        base = self._models[name]
        try:
            params = [p for p in base.get_parameters() if p.get_friendly_name() in inputs]
            model = ov.Model([base.output(o).get_node() for o in outputs], params, f"{name}_cut").clone()
            shapes = {k: list(v.shape) for k, v in inputs.items()}
            if channels_last:
                n, d, h, w, c = shapes["cost_volume"]
                shapes["cost_volume"] = [n, c, d, h, w]
            model.reshape(shapes)
            if channels_last or any(np.dtype(v.dtype) == np.uint16 for v in inputs.values()):
                ppp = PrePostProcessor(model)
                for k, v in inputs.items():
                    tensor = ppp.input(k).tensor()
                    if np.dtype(v.dtype) == np.uint16:
                        tensor.set_element_type(ov.Type.bf16)
                    if channels_last and k == "cost_volume":
                        tensor.set_layout(ov.Layout("NDHWC"))
                        ppp.input(k).model().set_layout(ov.Layout("NCDHW"))
                model = ppp.build()
            t = time.perf_counter()
            compiled = self._core.compile_model(model, "CPU", self._props)
            ms = (time.perf_counter() - t) * 1e3
        except Exception as exc:  # OpenVINO raises its own untyped errors for bad graphs
            raise ExportDirError(f"{self._paths[name]}: OpenVINO cannot compile this graph for inputs "
                                 f"{ {k: tuple(v.shape) for k, v in inputs.items()} } "
                                 f"({str(exc).splitlines()[0][:200]})") from None
        check_precision(self.precision, compiled_type=compiled.get_property("INFERENCE_PRECISION_HINT").get_type_name())
        req = compiled.create_infer_request()
        with self._lock:
            self.compile_ms += ms
            self.compiled += 1
            self.from_cache += bool(compiled.get_property("LOADED_FROM_CACHE"))
            cache = self._compiled[name]
            cache.insert(0, (key, req))
            del cache[min(max(self.CACHE, len(self._prepared)), self.CACHE_MAX):]
            self._pending.pop((name, key), None)
        return req

    def _stage_volume(self, stage: int, height: int, width: int, dtype=None) -> dict:
        """The input of stage network ``stage`` for an ``height`` x ``width`` image, as the fast
        operators write it (channels last, in ``dtype``, by default the networks' precision):
        ``{"cost_volume": shape and dtype}``."""
        if dtype is None:
            dtype = self.volume_formats()[0][1]
        c, d, h, w = self.config.cost_volume_shape(stage, height, width)
        return {"cost_volume": SimpleNamespace(shape=(1, d, h, w, c), dtype=np.dtype(dtype))}

    def _compile_ahead(self, stage: int, height: int, width: int, dtype=None) -> None:
        """Stage network ``stage`` compiled in a background thread for the cost volume of an
        ``height`` x ``width`` image as the fast operators write it (channels last, in ``dtype``,
        by default the networks' precision), unless it is compiled or compiling.

        :meth:`features` starts stage 1 where :meth:`prepare` has not compiled it (the Python
        API, the bench), and each stage the next (its hypotheses and warp run meanwhile). Otherwise the
        first view waits for each import from the cache (0.1-0.2 s a stage at 640x480 on two
        cores). One stage at a time: a compiled graph holds its working memory until its first
        run (155 MB for stage 2 at 640x480), and all three at once raised the peak by 106 MB.
        """
        if stage >= len(STAGES):
            return
        name, inputs = STAGES[stage], self._stage_volume(stage, height, width, dtype)
        key = (tuple((k, tuple(v.shape), v.dtype.str) for k, v in inputs.items()), ("logits",), True)
        with self._lock:
            if (name, key) in self._pending or any(k == key for k, _ in self._compiled[name]):
                return
            if self._compiler is None:
                self._compiler = ThreadPoolExecutor(1, thread_name_prefix="ucs-openvino-compile")
            self._pending[(name, key)] = self._compiler.submit(self._compile, name, key, inputs, ["logits"], True)

    def wait_compiled(self) -> None:
        """Return once the background compilation started by :meth:`features` is done."""
        with self._lock:
            pending = list(self._pending.values())
        for future in pending:
            future.result()

    def _run(self, name, inputs, outputs, channels_last=False):
        """Run graph ``name`` on ``inputs`` (float32, or bfloat16 bits as uint16, handed over
        without a copy) and return ``outputs`` as arrays that outlive the request's buffers."""
        import openvino as ov

        inputs = {k: v if v.dtype == np.uint16 else np.ascontiguousarray(v, np.float32) for k, v in inputs.items()}
        req = self._request(name, inputs, outputs, channels_last)
        feeds = {k: ov.Tensor(np.ascontiguousarray(v), list(v.shape), ov.Type.bf16) if v.dtype == np.uint16 else v
                 for k, v in inputs.items()}
        req.infer(feeds, share_inputs=True)
        out = [np.array(req.get_output_tensor(i).data, copy=True) for i in range(len(outputs))]
        if self.release_memory:
            req.get_compiled_model().release_memory()
        return out

    def volume_formats(self) -> list:
        from ucsnet_deploy.custom_ops.fast import BFLOAT16

        return [(True, BFLOAT16 if self.precision == "bf16" else np.float32)]

    def stage_ops(self, ops):
        """With the fast operators, the cost volume is written channels last (and in bf16 for
        ``--precision bf16``): the layout and precision the compiled networks read, so that
        OpenVINO reorders and converts nothing (see the class docstring for the measured gain)."""
        if getattr(ops, "name", None) != "fast":
            return ops
        return ChannelsLastOps(ops, self.volume_formats()[0][1])

    def prepare(self, height: int, width: int) -> None:
        """The graphs readied for ``height`` x ``width`` now, in this thread, before the scan's
        features are computed, so that the first view costs what a later one does.

        Giving buffers back (fp32's default): the feature graph and stage 1's network compiled
        (or imported from the cache); stages 2 and 3 follow in the background while the stage
        before them runs (:meth:`_compile_ahead`). Not all four: a compiled graph holds its
        working memory until its first run (``release_memory`` before it gives nothing back),
        so the four at once held 395 MB more at 640x480 (stage 1 159 MB, stage 2 155, stage 3
        81), and the peak rose by 77 MB. Not in the background beside the scan's features: that
        slowed each view's features 2.5 times.

        Keeping them (bf16's and fp16's default): every graph holds its working memory from its
        first run on in any case, so all four are compiled and each stage run once on an empty
        volume. Measured at 640x480, 5 views, bf16, second process (graphs from the cache): the
        first view took 1.74-1.87x a later view's median when only stage 1 was compiled here
        (stages 2 and 3 imported during the view and allocating on their first run), 1.08-1.29x
        with this; prepare_ms 0.3 -> 1.2-1.3 s, peak RSS 981 -> 977 MB.
        """
        h, w = int(height), int(width)
        if (h, w) in self._prepared:
            return
        self._prepared.add((h, w))

        def work():
            images = SimpleNamespace(shape=(1, 3, h, w), dtype=np.dtype(np.float32))
            self._request("feature", {"images": images}, FEATURE_OUTPUTS)
            if self.release_memory:
                self._request(STAGES[0], self._stage_volume(0, h, w), ["logits"], channels_last=True)
                return
            # Buffers kept: every graph holds its working memory from its first run on anyway, so
            # all three stages are compiled now and run once on an empty volume, which allocates
            # what the first view would otherwise allocate (its first run of each network).
            for stage in range(len(STAGES)):
                spec = self._stage_volume(stage, h, w)["cost_volume"]
                self._run(STAGES[stage], {"cost_volume": np.zeros(spec.shape, spec.dtype)}, ["logits"],
                          channels_last=True)
        self._timed_prepare(work)

    def features(self, images: np.ndarray):
        self._compile_ahead(0, *images.shape[-2:])
        return self._run("feature", {"images": images}, FEATURE_OUTPUTS)

    def stage(self, stage: int, cost_volume: np.ndarray, hypotheses: np.ndarray, with_probability=False):
        name = STAGES[stage]
        channels_last = isinstance(cost_volume, ChannelsLastVolume)
        cost_volume = np.asarray(cost_volume)
        if self.precision == "fp32" and not channels_last:
            names = ["depth", "confidence", "interval"] + (["probability"] if with_probability else [])
            return self._run(name, {"cost_volume": cost_volume, "hypotheses": hypotheses}, names)
        # The network alone, the regression in fp32 by the custom op: for reduced precision (where
        # it would cost accuracy), and for a channels-last volume (measured at 640x480 on two
        # cores, stage 1 in 515 against 590 ms CPU time with the graph's own regression on the
        # graphs' layout; stages 2 and 3 2 % less).
        from ucsnet_deploy.custom_ops.fast import depth_regression

        (logits,) = self._run(name, {"cost_volume": cost_volume}, ["logits"], channels_last=channels_last)
        if channels_last:
            # The next stage for this reference's size (views of a scan may differ in size: the
            # last features computed need not be this reference's).
            k = self.config.feature_scales[stage]
            self._compile_ahead(stage + 1, cost_volume.shape[2] * k, cost_volume.shape[3] * k, dtype=cost_volume.dtype)
        out = [x[None] for x in depth_regression(logits[0], hypotheses[0], self.config.interval_scale)]
        if with_probability:
            e = np.exp(logits - logits.max(axis=1, keepdims=True))
            out.append(e / e.sum(axis=1, keepdims=True))
        return out
