"""``ucs-bench``: a thin layer over :func:`run_bench`."""

from __future__ import annotations

import argparse
import json

from ucsnet_deploy.common.cliargs import size_type
from ucsnet_deploy.common.errors import UcsError, cli_entry
from ucsnet_deploy.common.fsutil import write_text_atomic




def build_parser():
    p = argparse.ArgumentParser(prog="ucs-bench", description="PyTorch eager and the runtime's backends side "
                                "by side on a generated scan: per-step latency, peak memory, depth parity.")
    p.add_argument("--size", type=size_type(32), default=(640, 480))
    p.add_argument("--views", type=int, default=5)
    p.add_argument("--backends", default="onnxruntime:fp32",
                   help="comma-separated BACKEND:PRECISION[:keep], e.g. onnxruntime:fp32,openvino:fp32,openvino:bf16 "
                        "(:keep: OpenVINO keeps its buffers between calls, as ucs-run --keep-buffers)")
    p.add_argument("--reps", type=int, default=5, help="measured repetitions (default 5), after --warmup")
    p.add_argument("--warmup", type=int, default=1)
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--checkpoint", default=None, help="default: the bundled checkpoint")
    p.add_argument("--no-memory", action="store_true", help="skip the per-contender peak-memory processes")
    p.add_argument("--sweep", action="store_true",
                   help="also run a sweep over sizes and view counts (runtime backends and PyTorch, fewer reps)")
    p.add_argument("--work-dir", default=None, help="keep the generated scan and export here (reused)")
    p.add_argument("--json", default=None, help="write the results here")
    return p


@cli_entry
def main(argv=None):
    args = build_parser().parse_args(argv)
    if args.reps < 1 or args.views < 2:
        raise UcsError("--reps must be >= 1 and --views >= 2")
    from .bench import format_table, parse_contender, run_bench

    backends = [b.strip() for b in args.backends.split(",") if b.strip()]
    for b in backends:
        parse_contender(b)  # a misspelt contender fails before the scan and export are made
    result = run_bench(*args.size, views=args.views, backends=backends, reps=args.reps, warmup=args.warmup,
                       threads=args.threads, checkpoint=args.checkpoint, memory=not args.no_memory,
                       work_dir=args.work_dir)
    print(format_table(result))
    out = {"main": result}
    if args.sweep:
        out["sweep"] = []
        for (w, h) in ((320, 256), (640, 480), (960, 704)):
            for v in (3, 5, 9):
                r = run_bench(w, h, views=v, backends=backends, reps=max(1, args.reps // 2), warmup=1,
                              threads=args.threads, checkpoint=args.checkpoint, memory=False,
                              work_dir=args.work_dir)
                out["sweep"].append(r)
                print(format_table(r))
    if args.json:
        write_text_atomic(args.json, json.dumps(out, indent=2) + "\n")
        print(f"wrote {args.json}")
    return 0
