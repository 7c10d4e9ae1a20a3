"""``ucs-bench``: a thin layer over :func:`run_bench`."""

from __future__ import annotations

import json
import sys
import tempfile
from pathlib import Path

from ucsnet_deploy.backends.base import MAX_THREADS
from ucsnet_deploy.common.cliargs import make_parser, number_type, size_type
from ucsnet_deploy.common.errors import UcsError, cli_entry
from ucsnet_deploy.common.fsutil import check_apart, check_file_writable, write_text_atomic


def build_parser():
    p = make_parser("ucs-bench", "The published inference path in eager PyTorch (the baseline), UCSNet.forward and "
                                 "the runtime's backends side by side on a generated scan: per-step latency, peak "
                                 "memory, depth parity against the published path.")
    p.add_argument("--size", type=size_type(32), default=(640, 480), help="scan size WIDTHxHEIGHT, multiples of 32")
    p.add_argument("--views", type=number_type(int, minimum=2), default=5, help="views per reference view, itself included")
    p.add_argument("--backends", default=None,
                   help="comma-separated BACKEND[:PRECISION[:keep|:release]] (PRECISION fp32 where not given), e.g. "
                        "auto:fp32,openvino:bf16,onnxruntime:fp32 (:keep and :release: OpenVINO keeps its buffers "
                        "between calls or gives them back, as ucs-run --keep-buffers and --release-buffers; "
                        "neither: as ucs-run without them, kept for bf16 and fp16; "
                        "onnxruntime-cuda:fp32 and onnxruntime-tensorrt:fp32 run on a GPU). Default: auto:fp32 and "
                        "auto:bf16 (what ucs-run runs without flags and with --precision bf16; bf16 where OpenVINO "
                        "is installed and this CPU has BF16), onnxruntime on the CPU, and on CUDA and TensorRT where this onnxruntime "
                        "has them")
    p.add_argument("--reps", type=number_type(int, minimum=1), default=5, help="measured repetitions, after --warmup")
    p.add_argument("--warmup", type=number_type(int, minimum=0), default=1, help="repetitions run first and not counted (a --sweep's other configurations: 1 each)")
    p.add_argument("--threads", type=number_type(int, minimum=1, maximum=MAX_THREADS), default=2,
                   help="threads of every contender (PyTorch, backends, kernels)")
    p.add_argument("--checkpoint", default=None, help="default: the bundled checkpoint")
    p.add_argument("--no-memory", action="store_true", help="skip the per-contender peak-memory processes")
    p.add_argument("--sweep", action="store_true",
                   help="also run a sweep: 320x256 to 1280x960 at 5 views; 3, 5 and 9 views and planes 32/16/8 to "
                        "128/64/16 at 640x480 (PyTorch and the backends); then print how time grows with "
                        "pixels, planes x pixels and views, and peak memory (unless --no-memory)")
    p.add_argument("--sweep-reps", type=number_type(int, minimum=1), default=3, help="measured repetitions per sweep configuration")
    p.add_argument("--work-dir", default=None,
                   help="keep the generated scan and export here (reused): a new or empty folder, which the bench "
                        "marks as its own, or one it made before")
    p.add_argument("--json", default=None, help="write the results to this file (apart from --work-dir and --checkpoint)")
    return p


@cli_entry
def main(argv=None):
    args = build_parser().parse_args(argv)
    from .bench import parse_contender

    if args.backends is None:
        from ucsnet_deploy.backends.onnxruntime import available_providers
        from ucsnet_deploy.backends.openvino import cpu_capabilities, runs_precision

        from .bench import default_contenders

        caps = cpu_capabilities()
        backends = default_contenders(available_providers(), openvino=caps is not None, bf16=runs_precision("bf16"))
        if caps is not None and "auto:bf16" not in backends:
            print(f"note: auto:bf16 left out: this CPU has no BF16 support in OpenVINO (it offers "
                  f"{', '.join(caps)}); --precision bf16 is refused here", file=sys.stderr)
    else:
        backends = [b.strip() for b in args.backends.split(",") if b.strip()]
        if not backends:
            raise UcsError(f"--backends {args.backends!r}: names no contender; expected BACKEND[:PRECISION], "
                           "comma-separated, e.g. auto:fp32,onnxruntime:fp32")
        twice = sorted({b for b in backends if backends.count(b) > 1})
        if twice:
            raise UcsError(f"--backends: {', '.join(twice)} given twice; each contender runs once")
    for b in backends:
        parse_contender(b)  # a misspelt contender fails before the scan and export are made
    from ucsnet_deploy.models.bundled import bundled_checkpoint

    checkpoint = args.checkpoint or bundled_checkpoint()
    if args.json:
        check_file_writable(args.json, f"--json {args.json}", "the results")
        check_apart(args.json, {"--checkpoint": checkpoint, "--work-dir": args.work_dir}, "--json")
    if args.work_dir:
        return _bench_in_work_dir(args, backends, Path(args.work_dir), checkpoint)
    # One scratch directory for every configuration (one export), removed afterwards.
    with tempfile.TemporaryDirectory(prefix="ucs-bench-") as work_dir:
        return _bench(args, backends, work_dir)


def _export_planes(args) -> list:
    """The planes of every export this run uses (None: the published ones), as run_bench names them."""
    planes = [None]
    if args.sweep:
        from .bench import DEFAULT_PLANES, sweep_configs

        planes += [p for (_, _, _, p) in sweep_configs() if p != DEFAULT_PLANES and p not in planes]
    return planes


def _bench_in_work_dir(args, backends, work: Path, checkpoint) -> int:
    """:func:`_bench` in the user's ``--work-dir``: refused before any work where it is not the
    bench's own (:func:`~.bench.check_work_dir`), then marked as the bench's and held locked for
    the run's life (a second bench there is refused, naming the process)."""
    from ucsnet_deploy.runtime.outdir import OutputLock

    from .bench import check_work_dir, claim_work_dir

    planes = _export_planes(args)
    check_work_dir(work, checkpoint, planes)  # nothing written yet
    try:
        work.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UcsError(f"--work-dir {work}: cannot be created ({exc.strerror or exc})") from None
    with OutputLock(work, tool="ucs-bench", what="work dir"):
        check_work_dir(work, checkpoint, planes)  # again, holding the lock
        claim_work_dir(work)
        return _bench(args, backends, str(work))


def _bench(args, backends, work_dir) -> int:
    from .bench import format_result, run_bench

    result = run_bench(*args.size, views=args.views, backends=backends, reps=args.reps, warmup=args.warmup,
                       threads=args.threads, checkpoint=args.checkpoint, memory=not args.no_memory,
                       work_dir=work_dir)
    print(format_result(result))
    out = {"main": result}
    if args.sweep:
        from .bench import DEFAULT_PLANES, format_scaling, scaling_summary, sweep_configs

        out["sweep"] = []
        for (w, h, v, planes) in sweep_configs():
            if (w, h, v, planes) == (*args.size, args.views, DEFAULT_PLANES):
                r = result  # the main run is one of the sweep's configurations
            else:
                r = run_bench(w, h, views=v, backends=backends, reps=args.sweep_reps, warmup=1,
                              threads=args.threads, checkpoint=args.checkpoint, memory=not args.no_memory,
                              work_dir=work_dir, planes=None if planes == DEFAULT_PLANES else planes)
                print(format_result(r))
            out["sweep"].append(r)
        out["scaling"] = scaling_summary(out["sweep"])
        print(format_scaling(out["scaling"]))
    if args.json:
        write_text_atomic(args.json, json.dumps(out, indent=2) + "\n")
        print(f"wrote {args.json}")
    return 0
