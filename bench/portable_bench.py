"""The portable graph (``ucsnet.onnx``) against the split graphs + fast kernels, same process.

    python -m ucsnet_deploy.bench.portable_bench EXPORT_DIR [--size 640x480] [--views 5]
        [--threads 2] [--repeats 3] [--json OUT.json]

One synthetic scan (``ucs-synth``'s renderer) at ``--size``, its first reference view prepared as
``ucs-run`` prepares it (so 640x480 runs at 640x448). Every repetition runs each contender once,
alternating, after one warm-up run each; the figures are medians. Both use onnxruntime on the
CPU with the same intra-op threads (and the numba kernels the same count).

Contenders, per reference view:
- ``portable``: one run of ``ucsnet.onnx`` on all N images (features of every view included);
- ``split_cold``: the feature graph on all N images, then the three stages with the fast
  kernels: the same work as the portable graph;
- ``split_amortised``: what ``ucs-run`` spends per view, which computes each view's features
  once per scan: one view's features plus the three stages.
Peak RSS is the largest resident memory sampled during that contender's timed runs
(RssSampler): approximate, since memory the allocator kept from an earlier run counts as resident; ``ucs-bench``
measures peaks in fresh processes.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from ucsnet_deploy.bench.bench import load_view
from ucsnet_deploy.common.cliargs import size_type
from ucsnet_deploy.common.errors import UcsError, cli_entry
from ucsnet_deploy.common.fsutil import check_apart, check_file_writable, write_text_atomic
from ucsnet_deploy.runtime.report import RssSampler

CONTENDERS = ("portable", "split_cold", "split_amortised")


def bench_portable(export_dir, width: int = 640, height: int = 480, views: int = 5, threads: int = 2,
                   repeats: int = 3, seed: int = 0, log=print) -> dict:
    """Median latency (ms) and peak RSS (MB) of each contender; see the module docstring."""
    from ucsnet_deploy.custom_ops.fast import FAST_OPS, set_threads
    from ucsnet_deploy.backends import BackendOptions, open_backend
    from ucsnet_deploy.backends.portable import portable_inputs
    from ucsnet_deploy.runtime.pipeline import infer_view
    from ucsnet_deploy.synth.scene import synthesize

    split = open_backend("onnxruntime", export_dir, BackendOptions(threads=threads))
    portable = open_backend("portable", export_dir, BackendOptions(threads=threads))
    set_threads(threads)
    with tempfile.TemporaryDirectory(prefix="ucs-portable-bench-") as tmp:
        synthesize(Path(tmp) / "scan", seed=seed, views=views, width=width, height=height, image_format="png")
        view = load_view(Path(tmp) / "scan", views, split.config)
    cfg = split.config
    n = len(view["ids"])
    args = (view["intrinsics"], view["extrinsics"], *view["depth_range"])

    runs = {c: [] for c in CONTENDERS}
    peaks = {c: 0.0 for c in CONTENDERS}
    depth = {}

    def timed(contender):
        with RssSampler() as rss:
            ms = _timed(contender)
        peaks[contender] = max(peaks[contender], rss.peak_mb)
        return ms

    def _timed(contender):
        t = time.perf_counter()
        if contender == "portable":
            depth[contender] = portable.infer(portable_inputs(view["images"], *args, cfg))[2]["depth"]
            ms = (time.perf_counter() - t) * 1e3
        elif contender == "split_cold":
            feats = split.features(view["images"])
            depth[contender] = infer_view(split, FAST_OPS, feats, range(n), *args)[2]["depth"]
            ms = (time.perf_counter() - t) * 1e3
        else:
            feats = split.features(view["images"])  # the scan's features, computed beforehand
            t = time.perf_counter()
            split.features(view["images"][:1])  # this view's own share
            depth[contender] = infer_view(split, FAST_OPS, feats, range(n), *args)[2]["depth"]
            ms = (time.perf_counter() - t) * 1e3
        return ms

    for c in CONTENDERS:  # warm-up: sessions' first runs, numba's compilation
        timed(c)
    peaks.update({c: 0.0 for c in CONTENDERS})
    for r in range(repeats):
        for c in CONTENDERS:
            runs[c].append(timed(c))
        log(f"repeat {r + 1}/{repeats}: " + ", ".join(f"{c} {runs[c][-1]:.0f} ms" for c in CONTENDERS))
    rel = np.abs(depth["portable"].astype(np.float64) - depth["split_cold"]) / np.maximum(np.abs(depth["split_cold"]), 1e-6)
    size = [int(view["images"].shape[3]), int(view["images"].shape[2])]
    return {
        "size": size, "requested_size": [width, height], "views": n, "threads": threads, "repeats": repeats,
        "latency_ms_median": {c: statistics.median(runs[c]) for c in CONTENDERS},
        "latency_ms_runs": runs, "peak_rss_mb": peaks,
        "portable_vs_split_depth_rel": {"p99": float(np.percentile(rel, 99)), "max": float(rel.max())},
    }


@cli_entry
def main(argv=None):
    p = argparse.ArgumentParser(prog="python -m ucsnet_deploy.bench.portable_bench",
                                description="Latency of the portable graph against the split graphs + fast kernels.")
    p.add_argument("export", help="export directory written by ucs-export --portable")
    p.add_argument("--size", type=size_type(), default=(640, 480), help="scan size WIDTHxHEIGHT (default 640x480)")
    p.add_argument("--views", type=int, default=5, help="views per reference view (default 5)")
    p.add_argument("--threads", type=int, default=2, help="onnxruntime and kernel threads (default 2)")
    p.add_argument("--repeats", type=int, default=3, help="timed repetitions per contender (default 3)")
    p.add_argument("--json", default=None, help="also write the result here")
    args = p.parse_args(argv)
    if args.views < 2 or args.threads < 1 or args.repeats < 1:
        raise UcsError("--views >= 2, --threads >= 1, --repeats >= 1")
    if args.json:  # before the benchmark: a whole file, apart from the export it reads
        check_file_writable(args.json, f"--json {args.json}", "the results")
        check_apart(args.json, {"EXPORT": args.export}, "--json")
    result = bench_portable(args.export, *args.size, views=args.views, threads=args.threads, repeats=args.repeats,
                            log=lambda m: print(m, file=sys.stderr))
    w, h = result["size"]
    print(f"{w}x{h}, {result['views']} views, {result['threads']} threads, median of {result['repeats']}:")
    for c in CONTENDERS:
        print(f"  {c:16} {result['latency_ms_median'][c]:9.0f} ms   peak RSS {result['peak_rss_mb'][c]:6.0f} MB")
    e = result["portable_vs_split_depth_rel"]
    print(f"  depth, portable vs split: relative difference p99 {e['p99']:.2e}, max {e['max']:.2e}")
    if args.json:
        write_text_atomic(args.json, json.dumps(result, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
