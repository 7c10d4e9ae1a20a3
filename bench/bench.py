"""``run_bench``: the published PyTorch path and the runtime's backends side by side, in one process.

The baseline is ``pytorch-published:fp32`` (:mod:`.published`: the published evaluation's
operations in eager PyTorch, volumes accumulated in place); every ratio and every parity figure
is against it. ``pytorch-eager:fp32`` is :meth:`UCSNet.forward`, the exporter's model (sums out
of place, so slower). Every repetition runs each contender once on the same reference view,
alternating, so drift of the machine hits all of them alike; the figures are medians over the
repetitions after warm-up. Peak memory is measured in a fresh child process per contender (one
reference view, from process start), since one process cannot give back what another contender
made resident.

What "per view" means: the PyTorch contenders are the published evaluation's way, which computes
the features of all N views for every reference view; the runtime computes each view's features
once per scan, so its per-view feature cost is one view's. ``stages_ms`` (everything after the
features) compares the same work on both sides.
"""

from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from ucsnet_deploy.backends import BackendOptions, open_backend
from ucsnet_deploy.backends.export_dir import read_export
from ucsnet_deploy.common.config import UCSNetConfig
from ucsnet_deploy.common.errors import UcsError
from ucsnet_deploy.common.options import run_flag
from ucsnet_deploy.common.tables import format_table
from ucsnet_deploy.formats import open_scan, select_sources
from ucsnet_deploy.runtime.pipeline import ScanFeatures, Timer, Workspace, get_ops, load_view_input, run_view

#: The published planes and stage scales, as the configuration states them.
DEFAULT_PLANES = tuple(UCSNetConfig().planes)
STAGE_SCALES = tuple(UCSNetConfig().feature_scales)

#: The PyTorch contenders: the published path (the baseline) and ``UCSNet.forward``.
PUBLISHED = "pytorch-published:fp32"
EAGER = "pytorch-eager:fp32"
PYTORCH_CONTENDERS = (PUBLISHED, EAGER)

STEP_NAMES = ("features", "stage1.hypotheses", "stage1.cost_volume", "stage1.network",
              "stage2.hypotheses", "stage2.cost_volume", "stage2.network",
              "stage3.hypotheses", "stage3.cost_volume", "stage3.network")


def load_view(scan_dir, views: int, config: UCSNetConfig, max_size=(1600, 1184), ref_index: int = 0):
    """The first reference view of ``scan_dir`` prepared as ``ucs-run`` prepares it (resized to
    multiples of the export's ``config.size_multiple``)."""
    scan = open_scan(scan_dir)
    ref, srcs = select_sources(scan.pairs[ref_index], views)
    ids = [ref, *srcs]
    inputs = {vid: load_view_input(scan, vid, max_size, config) for vid in ids}
    cams = {vid: v.camera for vid, v in inputs.items()}
    return {"ids": ids, "inputs": {vid: v.image for vid, v in inputs.items()}, "cameras": cams,
            "images": np.stack([inputs[v].image.transpose(2, 0, 1) for v in ids]).astype(np.float32),
            "intrinsics": np.stack([cams[v].intrinsic for v in ids]),
            "extrinsics": np.stack([cams[v].extrinsic for v in ids]),
            "depth_range": config.depth_range(cams[ref])}


def torch_view(model, view, timer: Timer, contender: str = PUBLISHED):
    """One PyTorch contender's forward pass of the view, timed step by step: the published path
    (:func:`.published.published_forward`) or ``UCSNet.forward`` (``EAGER``)."""
    import torch

    from .published import PUBLISHED_OPERATORS

    with torch.no_grad():
        outs = model(torch.from_numpy(view["images"])[None], torch.from_numpy(view["intrinsics"])[None],
                     torch.from_numpy(view["extrinsics"])[None],
                     torch.tensor([view["depth_range"][0]], dtype=torch.float32),
                     torch.tensor([view["depth_range"][1]], dtype=torch.float32), timer=timer,
                     operators=PUBLISHED_OPERATORS if contender == PUBLISHED else None)
    return [o["depth"][0].numpy() for o in outs]


def runtime_view(backend, ops, view, timer: Timer, workspace=None):
    """What ``ucs-run`` does for one reference view: :func:`~ucsnet_deploy.runtime.pipeline.run_view`
    after the scan's features, of which one view's are timed (``ucs-run`` computes each view's
    features once per scan, so a view costs one view's features)."""
    ref, *sources = view["ids"]
    with ScanFeatures(backend, ops) as features:
        timer.ms["features"] = features.add(ref, view["inputs"][ref])
        for vid in sources:  # paid once per scan in ucs-run; untimed
            features.add(vid, view["inputs"][vid])
        stages = run_view(backend, ops, features, view["ids"], view["cameras"], view["depth_range"], timer,
                          workspace=workspace)
    return [s["depth"] for s in stages]


def network_gflop(model, view) -> dict:
    """GFLOP (two per multiply-add) of the convolutions in one published forward pass of ``view``,
    counted on the modules themselves: ``features_per_view`` (the 2D U-Net on one image) and
    ``stages`` (the three 3D U-Nets). The warp, variance and regression add under 1 % and are left out."""
    import torch
    import torch.nn as nn

    from .published import published_forward

    counts = {"features": 0, "stages": 0}
    transposed = (nn.ConvTranspose2d, nn.ConvTranspose3d)

    def counter(part):
        def hook(module, inputs, output):
            # A convolution does one multiply-add per weight per output position; a transposed
            # one per weight per input position.
            positions = inputs[0].numel() // module.in_channels if isinstance(module, transposed) \
                else output.numel() // module.out_channels
            counts[part] += 2 * positions * module.weight.numel()
        return hook

    convs = (nn.Conv2d, nn.Conv3d, *transposed)
    handles = [m.register_forward_hook(counter(part)) for part, root in
               (("features", model.feature_extraction), ("stages", model.cost_regularization))
               for m in root.modules() if isinstance(m, convs)]
    try:
        with torch.no_grad():
            published_forward(model, torch.from_numpy(view["images"])[None], torch.from_numpy(view["intrinsics"])[None],
                              torch.from_numpy(view["extrinsics"])[None], torch.tensor([view["depth_range"][0]]),
                              torch.tensor([view["depth_range"][1]]))
    finally:
        for h in handles:
            h.remove()
    return {"features_per_view": counts["features"] / len(view["ids"]) / 1e9, "stages": counts["stages"] / 1e9}


def fp32_peak_gflops(threads: int) -> float | None:
    """The fp32 multiply-add peak of ``threads`` cores at the clock /proc/cpuinfo states: 64 flops
    per cycle with AVX-512 (two FMA units of 16 lanes), 32 with AVX2 FMA; None where unknown."""
    try:
        info = Path("/proc/cpuinfo").read_text()
    except OSError:
        return None
    mhz = [float(line.split(":")[1]) for line in info.splitlines() if line.startswith("cpu MHz")]
    flags = next((line.split(":")[1].split() for line in info.splitlines() if line.startswith("flags")), [])
    per_cycle = 64 if "avx512f" in flags else 32 if "fma" in flags else None
    if not mhz or per_cycle is None:
        return None
    return threads * per_cycle * max(mhz) / 1e3


def parity(actual, expected) -> dict:
    rel = np.abs(actual.astype(np.float64) - expected) / np.abs(expected.astype(np.float64))
    return {"median_rel": float(np.median(rel)), "p99_rel": float(np.percentile(rel, 99)),
            "max_rel": float(rel.max())}


def _summarize(runs: list[dict]) -> dict:
    steps = {k: float(np.median([r[k] for r in runs])) for k in runs[0]}
    stage = {f"stage{s}": sum(v for k, v in steps.items() if k.startswith(f"stage{s}.")) for s in (1, 2, 3)}
    stages_ms = sum(stage.values())
    totals = [sum(r.values()) for r in runs]
    return {"steps_ms": steps, **{f"{k}_ms": v for k, v in stage.items()}, "features_ms": steps["features"],
            "stages_ms": stages_ms, "total_ms": float(np.median(totals)),
            "total_ms_all": [float(t) for t in totals]}


def measure_peak_rss(contender: str, export_dir, scan_dir, views, threads, checkpoint,
                     max_size=(1600, 1184), planes=DEFAULT_PLANES) -> float | None:
    """Peak RSS (MB) of a fresh process running one reference view with ``contender``, the view
    prepared as :func:`load_view` does with ``max_size`` (the bench's own size)."""
    cmd = [sys.executable, "-m", "ucsnet_deploy.bench.memory", contender, str(export_dir), str(scan_dir),
           str(views), str(threads), str(checkpoint), f"{max_size[0]}x{max_size[1]}", ",".join(map(str, planes))]
    res = subprocess.run(cmd, capture_output=True, text=True, env={**os.environ, "OMP_NUM_THREADS": str(threads)})
    if res.returncode != 0:
        print(f"warning: memory measurement of {contender} failed: {res.stderr.strip()[-300:]}", file=sys.stderr)
        return None
    return float(json.loads(res.stdout.strip().splitlines()[-1])["peak_rss_mb"])


def _export_is_of(export_dir: Path, checkpoint: Path, planes=None) -> bool:
    """Whether ``export_dir`` holds an export of exactly ``checkpoint`` (with ``planes``, or the
    default planes) so it can be reused."""
    from ucsnet_deploy.common.fsutil import sha256_file
    from ucsnet_deploy.common.manifest import manifest_config

    try:
        manifest = json.loads((export_dir / "manifest.json").read_text(encoding="utf-8"))
        return (manifest["checkpoint"]["sha256"] == sha256_file(checkpoint)
                and tuple(manifest_config(manifest).planes) == tuple(planes or DEFAULT_PLANES))
    except (OSError, ValueError, KeyError, TypeError):
        return False


#: The file ucs-bench puts in a work dir it makes (``--work-dir``): the folder is the bench's own to
#: reuse, and the file records the exports the bench wrote there (by their manifest's SHA-256),
#: so that an export put there by someone else is never replaced.
WORK_MARKER = ".ucs-bench-work.json"


def export_dir_name(planes=None) -> str:
    """The folder of the work dir holding the export for ``planes`` (None: the published planes)."""
    return "export" if planes is None else "export_planes_" + "-".join(map(str, planes))


def _manifest_digest(export_dir: Path) -> str | None:
    from ucsnet_deploy.common.fsutil import sha256_file

    try:
        return sha256_file(Path(export_dir) / "manifest.json")
    except OSError:
        return None


def read_work_marker(work_dir) -> dict | None:
    """The marker of a work dir the bench made (``{"tool": "ucs-bench", "exports": {name: sha256}}``);
    None where there is none; a file of that name that is not one is refused, naming it."""
    path = Path(work_dir) / WORK_MARKER
    if not path.exists() and not path.is_symlink():
        return None
    try:
        marker = json.loads(path.read_text(encoding="utf-8")) if path.is_file() and not path.is_symlink() else None
    except (OSError, ValueError):
        marker = None
    if not (isinstance(marker, dict) and marker.get("tool") == "ucs-bench" and isinstance(marker.get("exports"), dict)):
        raise UcsError(f"--work-dir {work_dir}: {path} is not the marker ucs-bench writes; choose another --work-dir")
    return marker


def check_work_dir(work_dir, checkpoint, planes_list=(None,)) -> None:
    """Refuse, before any work, a ``--work-dir`` the bench may not use: a file; an existing folder
    holding anything without the bench's marker (:data:`WORK_MARKER`: the user's files, an export
    of theirs, which the bench would write among or replace); in a folder of the bench's, an
    export the bench would replace (not one of ``checkpoint`` with the planes of ``planes_list``)
    that it did not write, or that changed since it did. A folder that does not exist, or an
    empty one, passes."""
    from ucsnet_deploy.common.fsutil import foreign_entries

    from ucsnet_deploy.runtime.outdir import OutputLock

    work = Path(work_dir)
    if work.exists() and not work.is_dir():
        raise UcsError(f"--work-dir {work}: exists and is not a directory; give a new or empty folder, "
                       "or one an earlier ucs-bench made")
    if not work.is_dir():
        return
    lock = OutputLock(work, tool="ucs-bench").path.name
    held = foreign_entries(work, (WORK_MARKER, lock))
    marker = read_work_marker(work)
    if marker is None:
        if held:
            shown = ", ".join(n if n.isprintable() else ascii(n) for n in held[:5]) + (
                f" and {len(held) - 5} more" if len(held) > 5 else "")
            raise UcsError(f"--work-dir {work}: holds {shown}, and ucs-bench did not make this folder (it has no "
                           f"{WORK_MARKER}); the bench would write among those or replace them: give a new or "
                           "empty folder, or one an earlier ucs-bench made")
        return
    for planes in planes_list:
        export_dir = work / export_dir_name(planes)
        if not export_dir.exists() and not export_dir.is_symlink():
            continue
        if export_dir.is_symlink() or not export_dir.is_dir():
            raise UcsError(f"--work-dir {work}: {export_dir} is not a folder the bench wrote (a link or a file); "
                           "move it out or choose another --work-dir")
        if _export_is_of(export_dir, Path(checkpoint), planes):
            continue  # reused as it is, not replaced
        if marker["exports"].get(export_dir.name) != _manifest_digest(export_dir):
            raise UcsError(f"--work-dir {work}: {export_dir} is an export ucs-bench did not write (or one changed "
                           "since it did), and this benchmark would replace it; move it out or choose another "
                           "--work-dir")


def claim_work_dir(work_dir) -> None:
    """Make ``work_dir`` (where missing) and mark it as the bench's (:data:`WORK_MARKER`); call it
    after :func:`check_work_dir`, holding the work dir's lock."""
    from ucsnet_deploy.common.fsutil import write_text_atomic

    work = Path(work_dir)
    if read_work_marker(work) is None:
        write_text_atomic(work / WORK_MARKER, json.dumps({"tool": "ucs-bench", "exports": {}}, indent=2) + "\n")


def _record_export(work_dir: Path, export_dir: Path) -> None:
    """Note in a marked work dir that the bench wrote ``export_dir`` (it may replace it later)."""
    from ucsnet_deploy.common.fsutil import write_text_atomic

    marker = read_work_marker(work_dir)
    if marker is not None:
        marker["exports"][export_dir.name] = _manifest_digest(export_dir)
        write_text_atomic(Path(work_dir) / WORK_MARKER, json.dumps(marker, indent=2) + "\n")


def parse_contender(name: str):
    """``BACKEND:PRECISION[:keep|:release]`` (``ucs-run --keep-buffers`` or ``--release-buffers``;
    neither: the backend's default), BACKEND a name of the backend registry, to
    ``(backend, BackendOptions without threads)``."""
    from ucsnet_deploy.backends import BACKENDS, backend_class

    backend, _, rest = name.partition(":")
    precision, _, flag = rest.partition(":")
    if backend not in BACKENDS or flag not in ("", "keep", "release"):
        raise UcsError(f"--backends {name}: expected BACKEND:PRECISION[:keep|:release] with BACKEND one of "
                       f"{', '.join(BACKENDS)}")
    keep = {"": None, "keep": True, "release": False}[flag]
    options = BackendOptions(precision=precision or "fp32", keep_buffers=keep)
    cls = backend_class(backend)
    # Said in this option's own terms (the backend's refusals below name ucs-run's flags).
    if options.precision not in cls.precisions:
        others = [n for n, c in ((n, backend_class(n)) for n in BACKENDS)
                  if n != backend and options.precision in c.precisions and not n.startswith("onnxruntime-")]
        raise UcsError(f"--backends {name}: the {backend} backend runs {', '.join(cls.precisions)} only"
                       + (f"; {options.precision} runs in {', '.join(f'{n}:{options.precision}' for n in others)}"
                          if others else ""))
    try:  # the backend's own refusals (:keep where it means nothing), before anything is built
        cls.check_options(options)
    except UcsError as e:
        raise UcsError(f"--backends {name}: {e.phrased(contender_part)}") from None
    return backend, options


def contender_part(option) -> str:
    """An option a backend's refusal names, as a contender says it: ``keep_buffers`` as its suffix
    (``:keep``, ``:release``), any other as ``ucs-run``'s flag (ucs-bench has the same)."""
    if option.name == "keep_buffers":
        return ":keep" if option.value else ":release"
    return run_flag(option)


def default_contenders(available_providers, openvino: bool = True, bf16: bool = True) -> list[str]:
    """What ``ucs-run`` runs with no flags and with ``--precision bf16`` (``auto``; bf16 only where
    OpenVINO is installed and this CPU runs it: ``bf16``), onnxruntime on the CPU, and onnxruntime
    on CUDA and TensorRT where this onnxruntime has them."""
    from ucsnet_deploy.backends import backend_class

    out = ["auto:fp32"] + (["auto:bf16"] if openvino and bf16 else []) + ["onnxruntime:fp32"]
    for name in ("onnxruntime-cuda", "onnxruntime-tensorrt"):
        if backend_class(name).default_providers[0] in available_providers:
            out.append(f"{name}:fp32")
    return out


def make_contender(name: str, export_dir, threads):
    """A contender's name (see :func:`parse_contender`) to an opened backend."""
    backend, options = parse_contender(name)
    return open_backend(backend, export_dir, dataclasses.replace(options, threads=threads))


def run_bench(width=640, height=480, views=5, backends=("onnxruntime:fp32",), reps=5, warmup=1,
              threads=2, checkpoint=None, memory=True, work_dir=None, log=print, planes=None) -> dict:
    """One side-by-side measurement; ``work_dir`` keeps the generated scan and export (reused),
    without it they go to a scratch directory removed afterwards. ``planes``: per stage, for
    both PyTorch and the export (default: the published 64, 32, 8)."""
    if work_dir is None:
        with tempfile.TemporaryDirectory(prefix="ucs-bench-") as scratch:
            return run_bench(width, height, views, backends, reps, warmup, threads, checkpoint, memory, scratch, log,
                             planes)
    import torch

    from ucsnet_deploy.custom_ops.fast import set_threads
    from ucsnet_deploy.models.bundled import bundled_checkpoint
    from ucsnet_deploy.synth.seeds import HELD_OUT_SEED
    from ucsnet_deploy.export.exporter import export_checkpoint
    from ucsnet_deploy.models.checkpoint import inference_config, model_from, read_checkpoint
    from ucsnet_deploy.synth.scene import synthesize

    torch.set_num_threads(threads)
    set_threads(threads)
    checkpoint = Path(checkpoint) if checkpoint else bundled_checkpoint()
    tmp = Path(work_dir)
    scan_dir = tmp / f"scene_{width}x{height}_{views}"
    if not (scan_dir / "pair.txt").is_file():
        synthesize(scan_dir, seed=HELD_OUT_SEED, views=views, width=width, height=height)
    # The checkpoint's own settings (an interval scale it records), as ucs-export takes them.
    obj = read_checkpoint(checkpoint)
    config = inference_config(obj, checkpoint, planes=tuple(planes) if planes else None)
    export_dir = tmp / export_dir_name(planes)
    if not _export_is_of(export_dir, checkpoint, planes):  # a work dir reused with another checkpoint re-exports
        export_checkpoint(checkpoint, export_dir, config=config, verify=False, log=lambda m: None)
        _record_export(tmp, export_dir)
    view = load_view(scan_dir, views, read_export(export_dir).config, max_size=(width, height))
    model = model_from(obj, checkpoint, config)
    del obj
    ops = get_ops("fast")
    contenders = {name: None for name in PYTORCH_CONTENDERS}
    for b in backends:
        contenders[b] = make_contender(b, export_dir, threads)
    runs = {k: [] for k in contenders}
    workspaces = {k: Workspace() for k in contenders}  # as ucs-run keeps one per scan
    depth = {}
    log(f"bench {width}x{height}, {views} views, {threads} threads, {reps} repetitions after {warmup} warm-up")
    for rep in range(warmup + reps):
        for name, graphs in contenders.items():
            timer = Timer()
            if graphs is None:
                d = torch_view(model, view, timer, name)
            else:
                d = runtime_view(graphs, ops, view, timer, workspaces[name])
            if rep >= warmup:
                runs[name].append({k: timer.ms.get(k, 0.0) for k in STEP_NAMES})
            depth[name] = d
        if rep >= warmup:
            log(f"  repetition {rep - warmup + 1}/{reps}: " + ", ".join(
                f"{k} {sum(runs[k][-1].values()):.0f} ms" for k in contenders))
    base = PUBLISHED
    result = {"size": [width, height], "views": views, "planes": list(config.planes), "threads": threads, "reps": reps,
              "checkpoint": str(checkpoint), "contenders": {}}
    for name in contenders:
        r = _summarize(runs[name])
        r["parity_vs_pytorch"] = {f"stage{s + 1}": parity(depth[name][s], depth[base][s]) for s in range(3)}
        if contenders[name] is not None:  # what the backend reports, auto's choice and start-up included
            r["backend"] = contenders[name].describe()
        result["contenders"][name] = r
    b = result["contenders"][base]
    gflop = network_gflop(model, view)
    peak = fp32_peak_gflops(threads)
    result["gflop"], result["fp32_peak_gflops"] = gflop, peak
    for name, r in result["contenders"].items():
        r["speedup_total"] = b["total_ms"] / r["total_ms"]
        r["speedup_stages"] = b["stages_ms"] / r["stages_ms"]
        # The PyTorch contenders compute every view's features for each reference view.
        r["gflop"] = gflop["features_per_view"] * (views if name in PYTORCH_CONTENDERS else 1) + gflop["stages"]
        r["peak_fraction"] = r["gflop"] / (r["total_ms"] / 1e3) / peak if peak else None
    if memory:
        for name, r in result["contenders"].items():
            r["peak_rss_mb"] = measure_peak_rss(name, export_dir, scan_dir, views, threads, checkpoint,
                                                 max_size=(width, height), planes=config.planes)
        for name, r in result["contenders"].items():
            if r["peak_rss_mb"] and b["peak_rss_mb"]:
                r["memory_ratio"] = r["peak_rss_mb"] / b["peak_rss_mb"]
    return result


def format_result(result: dict) -> str:
    w, h = result["size"]
    title = (f"{w}x{h}, {result['views']} views, {result['threads']} threads, median of {result['reps']} "
             "(ms; PyTorch features cover all views, the runtime's one view, as each really runs; ratios and "
             f"stage-3 depth parity against {PUBLISHED}; % peak: convolution GFLOP per second over the fp32 "
             "multiply-add peak of the threads)")
    cols = ["features", "stage1", "stage2", "stage3", "stages", "total", "x total", "x stages", "peak MB",
            "x mem", "p50 rel", "p99 rel", "% peak"]
    rows = []
    for name, r in result["contenders"].items():
        p = r["parity_vs_pytorch"]["stage3"]
        mem = r.get("peak_rss_mb")
        rows.append((name, [f"{r['features_ms']:.0f}", f"{r['stage1_ms']:.0f}", f"{r['stage2_ms']:.0f}",
                            f"{r['stage3_ms']:.0f}", f"{r['stages_ms']:.0f}", f"{r['total_ms']:.0f}",
                            f"{r['speedup_total']:.2f}", f"{r['speedup_stages']:.2f}", f"{mem:.0f}" if mem else None,
                            f"{r['memory_ratio']:.2f}" if r.get("memory_ratio") else None,
                            f"{p['median_rel']:.1e}", f"{p['p99_rel']:.1e}",
                            f"{100 * r['peak_fraction']:.0f}" if r.get("peak_fraction") else None]))
    steps = "steps (ms): " + "; ".join(f"{name}: " + ", ".join(f"{k} {v:.0f}" for k, v in r["steps_ms"].items())
                                       for name, r in result["contenders"].items())
    chosen = [f"{name}: {r['backend']['chosen']} ({r['backend']['why']})" for name, r in result["contenders"].items()
              if r.get("backend", {}).get("chosen")]
    lines = [title, format_table(cols, rows, label_width=22), steps]
    return "\n".join(lines + (["auto chose " + "; ".join(chosen)] if chosen else []))


#: The sweep: sizes at five views; views, and planes per stage, at 640x480 (``ucs-bench --sweep``).
SWEEP_SIZES = ((320, 256), (640, 480), (960, 704), (1280, 960))
SWEEP_VIEWS = (3, 5, 9)
SWEEP_PLANES = ((32, 16, 8), (64, 32, 8), (128, 64, 16))


def sweep_configs(sizes=SWEEP_SIZES, views=SWEEP_VIEWS, planes=SWEEP_PLANES, at=(640, 480), at_views=5):
    """(width, height, views, planes) of the sweep: every size at ``at_views`` views and the
    published planes, every view count at ``at``, every plane set at ``at`` and ``at_views``;
    each configuration once."""
    configs = [(w, h, at_views, DEFAULT_PLANES) for (w, h) in sizes]
    configs += [(*at, v, DEFAULT_PLANES) for v in views]
    configs += [(*at, at_views, tuple(p)) for p in planes]
    return list(dict.fromkeys(configs))


def _planes(result: dict) -> tuple:
    """A result's planes per stage (results written before the sweep had planes: the published)."""
    return tuple(result.get("planes", DEFAULT_PLANES))


def plane_pixels(result: dict) -> int:
    """Sum over the stages of planes x pixels of the stage's maps (at the configuration's scales)."""
    w, h = result["size"]
    return sum(p * (w // s) * (h // s) for p, s in zip(_planes(result), STAGE_SCALES))


def _slope(x, y) -> float:
    """Least-squares slope of y over x."""
    x, y = np.asarray(x, np.float64), np.asarray(y, np.float64)
    return float(((x - x.mean()) * (y - y.mean())).sum() / ((x - x.mean()) ** 2).sum())


def _growth(rows, work_key):
    """Per row its time per unit of work and the exponent from the previous row; and overall."""
    def exponent(a, b):
        return float(np.log(b["total_ms"] / a["total_ms"]) / np.log(b[work_key] / a[work_key]))

    for prev, row in zip(rows, rows[1:]):
        row["growth_exponent"] = exponent(prev, row)
    return exponent(rows[0], rows[-1]) if len(rows) >= 2 else None


def scaling_summary(results: list[dict]) -> dict:
    """How each contender's time grows, from sweep results (each a :func:`run_bench` result).

    ``pixels``: at each size (runs with the sweep's most common view count and the published
    planes), the time per megapixel and the growth exponent from the previous size,
    ``log(t2 / t1) / log(p2 / p1)``: 1 is linear, above 1 worse than linear; ``overall`` is the
    exponent from the smallest to the largest size. ``planes``: the same against planes x pixels
    (summed over the stages) for the runs with other planes. ``views``: at the size with most
    view counts, the least-squares slope of the per-view total over the view count (what one
    more view costs) and of the warp alone (``*.cost_volume``: the warp of one more source);
    their ratio is at most 1 when a view costs no more than the warp of its source.
    """
    from collections import Counter

    names = list(results[0]["contenders"])
    published = [r for r in results if _planes(r) == DEFAULT_PLANES]
    common_views = Counter(r["views"] for r in published).most_common(1)[0][0]
    by_size = sorted((r for r in published if r["views"] == common_views), key=lambda r: r["size"][0] * r["size"][1])
    sizes = Counter(tuple(r["size"]) for r in published)
    view_size = max(sizes, key=lambda k: (sizes[k], k == (640, 480)))
    by_views = sorted((r for r in published if tuple(r["size"]) == view_size), key=lambda r: r["views"])
    by_planes = sorted((r for r in results if tuple(r["size"]) == view_size and r["views"] == common_views),
                       key=plane_pixels)
    out = {"pixels": {"views": common_views, "contenders": {}},
           "planes": {"size": list(view_size), "views": common_views, "contenders": {}},
           "views": {"size": list(view_size), "contenders": {}}}
    for name in names:
        rows = []
        for r in by_size:
            px, t = r["size"][0] * r["size"][1], r["contenders"][name]["total_ms"]
            rows.append({"size": r["size"], "pixels": px, "total_ms": t, "ms_per_megapixel": t / px * 1e6,
                         "peak_rss_mb": r["contenders"][name].get("peak_rss_mb")})
        overall = _growth(rows, "pixels")
        out["pixels"]["contenders"][name] = {"rows": rows, "overall_exponent": overall}
        if len({_planes(r) for r in by_planes}) >= 2:
            rows = [{"planes": list(_planes(r)), "plane_pixels": plane_pixels(r),
                     "total_ms": r["contenders"][name]["total_ms"],
                     "peak_rss_mb": r["contenders"][name].get("peak_rss_mb")} for r in by_planes]
            for row in rows:
                row["ms_per_million_plane_pixels"] = row["total_ms"] / row["plane_pixels"] * 1e6
            overall = _growth(rows, "plane_pixels")
            out["planes"]["contenders"][name] = {"rows": rows, "overall_exponent": overall}
        if len(by_views) >= 2:
            v = [r["views"] for r in by_views]
            total = [r["contenders"][name]["total_ms"] for r in by_views]
            warp = [sum(ms for k, ms in r["contenders"][name]["steps_ms"].items() if k.endswith(".cost_volume"))
                    for r in by_views]
            per_view, per_source = _slope(v, total), _slope(v, warp)
            out["views"]["contenders"][name] = {
                "views": v, "total_ms": total, "warp_ms": warp, "ms_per_view": per_view,
                "peak_rss_mb": [r["contenders"][name].get("peak_rss_mb") for r in by_views],
                "warp_ms_per_source": per_source,
                "view_over_source_warp": per_view / per_source if per_source > 0 else None}
    return out


def format_scaling(summary: dict) -> str:
    px, pl, vw = summary["pixels"], summary["planes"], summary["views"]

    def exponent(r):
        return f" (^{r['growth_exponent']:.2f})" if "growth_exponent" in r else ""

    def mb(r):
        m = r.get("peak_rss_mb")
        return f", {m:.0f} MB" if m else ""

    def overall(c):
        return f"; overall ^{c['overall_exponent']:.2f}" if c["overall_exponent"] is not None else ""

    lines = [f"growth with pixels ({px['views']} views): ms per megapixel, the exponent from the previous "
             "size (1 = linear), and peak memory"]
    for name, c in px["contenders"].items():
        lines.append(f"  {name:22}" + "; ".join(f"{r['size'][0]}x{r['size'][1]} {r['ms_per_megapixel']:.0f}"
                                                + exponent(r) + mb(r) for r in c["rows"]) + overall(c))
    if pl["contenders"]:
        w, h = pl["size"]
        lines.append(f"growth with planes x pixels ({w}x{h}, {pl['views']} views): ms per million plane-pixels")
        for name, c in pl["contenders"].items():
            lines.append(f"  {name:22}" + "; ".join("/".join(map(str, r["planes"]))
                                                    + f" {r['ms_per_million_plane_pixels']:.0f}" + exponent(r)
                                                    + mb(r) for r in c["rows"]) + overall(c))
    if vw["contenders"]:
        w, h = vw["size"]
        lines.append(f"one more view at {w}x{h}: slope of the per-view total against the warp's slope "
                     "(the warp of one more source)")
        for name, r in vw["contenders"].items():
            ratio = r["view_over_source_warp"]
            lines.append(f"  {name:22}views {r['views']}: {r['ms_per_view']:.0f} ms per view, warp "
                         f"{r['warp_ms_per_source']:.0f} ms per source, ratio "
                         + (f"{ratio:.2f}" if ratio is not None else "-")
                         + ("; peak MB " + ", ".join(f"{m:.0f}" for m in r["peak_rss_mb"])
                            if all(r["peak_rss_mb"]) else ""))
    return "\n".join(lines)
