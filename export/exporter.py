"""``export_checkpoint``: a checkpoint to four verified ONNX graphs and their manifest.

An export is byte-reproducible: the same checkpoint, options and tool versions give the same
bytes in every file, so the manifest's sha256 identifies the export and a re-export does not
make ``ucs-run`` redo its views. Hence no creation time and no timings in the manifest; the
durations are logged instead.
"""

from __future__ import annotations

import contextlib
import functools
import json
import time
from pathlib import Path

import onnx

from ucsnet_deploy.common.config import UCSNetConfig
from ucsnet_deploy.common.errors import ExportDirError, UcsError
from ucsnet_deploy.common.fsutil import atomic_directory, check_apart, check_replaceable, sha256_file
from ucsnet_deploy.common.manifest import FORMAT, FORMAT_VERSION, GRAPH_NAMES, MANIFEST_NAME, load_manifest
from ucsnet_deploy.common.versions import package_versions

from .graphs import DEFAULT_OPSET, MIN_OPSET, export_feature_graph, export_stage_graph, graph_specs
from .verify import DEFAULT_CASES, failure_summary, verify_export


def tool_versions() -> dict:
    return package_versions(("ucsnet-deploy", "torch", "onnx", "onnxruntime", "onnxscript", "numpy"))


def check_opset(graph, opset: int, name: str) -> None:
    """The graph's standard-domain opset must be the one asked for: the exporter may write
    another (it converts only where it can), and the manifest must not claim what is not so."""
    written = next((o.version for o in graph.opset_import if o.domain in ("", "ai.onnx")), None)
    if written != int(opset):
        raise UcsError(f"--opset {opset}: the exporter wrote {name} with opset {written}; "
                       f"choose --opset {written} (or one the installed torch exports)")


def _is_previous_export(path: Path) -> bool:
    """An export this tool wrote: its manifest says so. It is replaced only when it also holds
    nothing but what an export writes (:func:`_is_export_file`): a folder where anything else was
    put, a run's output or the user's files (their own JSON or ONNX files included), is refused,
    naming them."""
    try:
        load_manifest(path)
    except ExportDirError:
        return False
    return True


@functools.cache
def _export_files() -> frozenset:
    """The files an export writes: the four graphs, the manifest, and the two of ``--portable``."""
    from .portable import FUNCTIONS_FILE, PORTABLE_FILE

    return frozenset({f"{name}.onnx" for name in GRAPH_NAMES} | {MANIFEST_NAME, PORTABLE_FILE, FUNCTIONS_FILE})


def _is_export_file(entry: Path) -> bool:
    return entry.name in _export_files() and entry.is_file()


@contextlib.contextmanager
def torch_threads(threads: int | None):
    """PyTorch's reference runs on ``threads`` threads while the block runs (None: as the process
    has it), so that the verification written in the manifest, whose last digits follow the order
    of PyTorch's sums, is the same in every process: a re-export is byte-identical."""
    if threads is None:
        yield
        return
    import torch

    before = torch.get_num_threads()
    torch.set_num_threads(int(threads))
    try:
        yield
    finally:
        torch.set_num_threads(before)


#: When an export may replace a folder (``check_replaceable``'s and ``atomic_directory``'s terms).
REPLACE_RULE = {"is_replaceable": _is_previous_export, "own_entries": _is_export_file}


def export_checkpoint(checkpoint, out_dir, config: UCSNetConfig | None = None, opset: int = DEFAULT_OPSET,
                      verify: bool = True, trust_checkpoint: bool = False, cases=DEFAULT_CASES,
                      threads: int | None = None, portable: bool = False, log=print, settings: dict | None = None,
                      read=None, jobs: int | None = 1) -> dict:
    """Export ``checkpoint`` to ``out_dir`` and return the manifest.

    ``read``: the checkpoint object already read from ``checkpoint``
    (:func:`~ucsnet_deploy.models.checkpoint.read_checkpoint`, trusted as ``trust_checkpoint``
    says), which is then not read again (a checkpoint takes about a second to read; ``ucs-demo``
    reads it first, to refuse a bad one before any work). ``checkpoint`` still names it in
    messages and gives the manifest its sha256.

    ``config``: the configuration to export with; where it is ``None``, each of ``settings``
    (``planes``, ``interval_scale``, ``sampling``; ``None`` values ignored), else what the
    checkpoint records (:func:`ucsnet_deploy.models.checkpoint.inference_config`), else the
    published configuration.

    ``portable``: also write ``ucsnet.onnx``, the whole network in standard ONNX operators
    (warp, variance and hypotheses included), and ``ucsnet_functions.onnx``, the custom
    operators as ONNX functions; recorded in the manifest's ``portable`` section
    (:mod:`.portable`). The split graphs and the format version are the same either way.

    ``jobs``: graphs traced at once, each in a process of its own (:mod:`.parallel`; ``None``: one
    per core, at most five); 1 traces them one after the other in this process. The files are the
    same either way.

    ``out_dir`` is replaced as a whole, and only once every graph is written and verified: a
    failed or interrupted export leaves the previous export (or nothing).
    """
    from ucsnet_deploy.backends import BackendOptions, open_backend
    from ucsnet_deploy.models.checkpoint import inference_config, model_from, read_checkpoint, recorded_settings

    if config is not None:
        config.validate()
    if jobs is not None and (isinstance(jobs, bool) or int(jobs) != jobs or jobs < 1):
        raise UcsError(f"jobs {jobs!r}: expected a whole number, 1 or more")
    if int(opset) < MIN_OPSET:
        raise UcsError(f"--opset {opset}: too old; the graphs need opset {MIN_OPSET} or newer")
    if int(opset) > onnx.defs.onnx_opset_version():
        raise UcsError(f"--opset {opset}: newer than this onnx knows ({onnx.defs.onnx_opset_version()}); "
                       f"expected {MIN_OPSET} to {onnx.defs.onnx_opset_version()}")
    checkpoint = Path(checkpoint)
    check_apart(out_dir, {"CHECKPOINT": checkpoint}, "--out")  # before the export replaces out_dir
    check_replaceable(out_dir, **REPLACE_RULE)  # before the checkpoint is loaded
    t0 = time.perf_counter()
    obj = read_checkpoint(checkpoint, trust_checkpoint) if read is None else read
    del read
    recorded = recorded_settings(obj, checkpoint)
    if config is None:
        config = inference_config(obj, checkpoint, **(settings or {}))
    model = model_from(obj, checkpoint, config)
    del obj
    for key, value in recorded.items():
        if getattr(config, key) == value:
            log(f"{key} {list(value) if isinstance(value, tuple) else value}: recorded in the checkpoint")
    specs = graph_specs(config)
    manifest = {
        "format": FORMAT, "format_version": FORMAT_VERSION,
        "model": config.to_dict(),
        "checkpoint": {"file": checkpoint.name, "sha256": sha256_file(checkpoint),
                       **({"inference": {k: list(v) if isinstance(v, tuple) else v for k, v in recorded.items()}}
                          if recorded else {})},
        "opset": int(opset),
        "dynamic_axes": {
            "views": "number of views, reference first (feature graph)",
            "height, width": f"image size, multiples of {config.size_multiple}",
            "batch": "reference views per call (stage graphs)",
            "h, w": "the stage's map size: image size / feature_scales[stage], multiples of 8",
        },
        "custom_ops": {
            "plane_sweep": "stage 1 hypotheses: L_j = d_min + j (d_max - d_min) / (D - 1)",
            "adaptive_thin_volume": "stages 2, 3: previous depth and interval upsampled bilinearly "
                                    "(half-pixel centres), planes from depth - min(depth, interval) "
                                    "to depth + interval",
            "warp_variance": "variance over all views of the source features warped by "
                             "M = P_src @ inverse(P_ref) at the stage's scale, bilinear with zero "
                             f"taps outside, sampling convention {config.sampling!r}",
        },
        "depth_range": {"depth_max": "d_min + depth_interval_factor * DEPTH_INTERVAL (published evaluation)"},
        "tools": tool_versions(),
        "graphs": {},
    }
    tasks = [("feature", None), *(("stage", s) for s in range(len(GRAPH_NAMES) - 1))]
    from .parallel import interrupts_win, raise_if_interrupted

    with interrupts_win(), atomic_directory(out_dir, **REPLACE_RULE) as tmp, \
            _tracer(model, config, opset, tasks, portable, jobs, specs, log) as tracer:
        for i, (name, task) in enumerate(zip(GRAPH_NAMES, tasks)):
            t = time.perf_counter()
            if tracer is None:
                graph = export_feature_graph(model, config, opset) if i == 0 else export_stage_graph(model, config, i - 1, opset)
                raise_if_interrupted()
                seconds = time.perf_counter() - t
            else:
                graph, seconds = tracer.get(task)
            check_opset(graph, opset, specs[name]["file"])
            path = tmp / specs[name]["file"]
            onnx.save_model(graph, path)
            manifest["graphs"][name] = {**specs[name], "sha256": sha256_file(path),
                                        "bytes": path.stat().st_size}
            log(f"exported {specs[name]['file']} in {seconds:.1f} s")
        if verify:
            t = time.perf_counter()
            graphs = open_backend("onnxruntime", tmp, BackendOptions(threads=threads), manifest=manifest)
            with torch_threads(threads):
                result = verify_export(model, graphs, cases)
            manifest["verification"] = result
            log(f"verified against PyTorch in {time.perf_counter() - t:.1f} s: depth relative error of the graphs "
                f"{result['worst_depth_max_rel']:.2e} (max), of the chain {result['worst_chained_depth_p99_rel']:.2e} "
                f"(99th percentile); tolerance {result['depth_rtol']:.0e}")
            if not result["passed"]:
                raise UcsError(f"{checkpoint}: export does not match PyTorch: {failure_summary(result)}")
        else:
            manifest["verification"] = None
        if portable:
            from .portable import write_portable

            with torch_threads(threads):
                manifest["portable"] = write_portable(model, config, opset, tmp, manifest, verify=verify,
                                                      cases=cases, threads=threads, log=log,
                                                      traced=None if tracer is None else tracer.get(("portable", None)))
        (tmp / MANIFEST_NAME).write_text(json.dumps(manifest, indent=2) + "\n", encoding="utf-8")
    log(f"exported {checkpoint} to {out_dir} in {time.perf_counter() - t0:.1f} s")
    return manifest


@contextlib.contextmanager
def _tracer(model, config, opset, tasks, portable: bool, jobs, specs, log):
    """A :class:`.parallel.ParallelTracer` of the graphs (the portable one first: it takes longest),
    or None where they are traced here, one after the other (``jobs`` 1, or one core)."""
    from .parallel import ParallelTracer, default_jobs

    jobs = default_jobs() if jobs is None else int(jobs)
    names = {task: specs[name]["file"] for name, task in zip(GRAPH_NAMES, tasks)}
    if portable:
        from .portable import PORTABLE_FILE

        tasks = [("portable", None), *tasks]
        names[("portable", None)] = PORTABLE_FILE
    if jobs == 1:
        yield None
        return
    jobs = min(jobs, len(tasks))
    try:
        tracer = ParallelTracer(model, config, opset, tasks, jobs, names).__enter__()
    except (OSError, RuntimeError) as exc:  # no process, pipe or shared memory (PyTorch sends the network's
        # tensors through shared memory, and says so with a RuntimeError) here: some sandboxes, a limit reached
        log(f"tracing the graphs in this process, one after the other: no process of its own could be "
            f"started ({exc})")
        yield None
        return
    log(f"tracing {len(tasks)} graphs, {jobs} at once (this process and {jobs - 1} more)")
    try:
        yield tracer
    finally:
        tracer.stop()

