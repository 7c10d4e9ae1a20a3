"""Export time: ``ucs-export`` with its graphs traced one after the other (``--jobs 1``) against
several at once, each in a process of its own (``--jobs N``; the default is one per core).

    python -m ucsnet_deploy.bench.export_bench [--checkpoint CKPT] [--jobs 1,2] [--portable]
        [--threads 2] [--repeats 3] [--json OUT.json]

Each repetition runs ``ucs-export`` once per ``--jobs`` value, in that order, as a fresh process
(as a user runs it: the interpreter's start and PyTorch's import are in the time), into a
temporary folder; the figures are medians over ``--repeats`` of the wall time, with each value's
ratio to the first. Every export of a repetition must write the same bytes as the first one
(``--jobs`` changes how long an export takes, not what it writes); the bench refuses to report
otherwise.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from ucsnet_deploy.common.cliargs import number_type
from ucsnet_deploy.common.errors import UcsError, cli_entry
from ucsnet_deploy.common.fsutil import write_text_atomic
from ucsnet_deploy.common.versions import usable_cores

EXPORT = "import sys; from ucsnet_deploy.export.cli import main; sys.exit(main())"


def _jobs_list(text: str) -> list[int]:
    try:
        values = [int(v) for v in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated whole numbers, got {text!r}") from None
    if not values or min(values) < 1 or len(set(values)) != len(values):
        raise argparse.ArgumentTypeError(f"expected different values of 1 or more, got {text!r}")
    return values


def build_parser():
    from ucsnet_deploy.export.parallel import default_jobs

    p = argparse.ArgumentParser(prog="export_bench", description=__doc__.split("\n\n")[0])
    p.add_argument("--checkpoint", default=None, help="checkpoint to export (default: the bundled weights)")
    p.add_argument("--jobs", type=_jobs_list, default=[1, default_jobs()],
                   help="--jobs values to compare, the first the baseline (default: 1 and this machine's default)")
    p.add_argument("--portable", action="store_true", help="export the portable graph too")
    p.add_argument("--threads", type=int, default=None, help="ucs-export --threads (verification)")
    p.add_argument("--repeats", type=number_type(int, minimum=1), default=3, help="repetitions (default %(default)s)")
    p.add_argument("--json", default=None, help="also write the figures to this JSON file")
    return p


def _files(folder: Path) -> dict:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir()) if p.is_file()}


def run_export(checkpoint: Path, out: Path, jobs: int, portable: bool, threads) -> float:
    argv = [sys.executable, "-c", EXPORT, str(checkpoint), "--out", str(out), "--jobs", str(jobs)]
    argv += ["--portable"] if portable else []
    argv += ["--threads", str(threads)] if threads else []
    t = time.perf_counter()
    proc = subprocess.run(argv, capture_output=True, text=True)
    seconds = time.perf_counter() - t
    if proc.returncode != 0:
        raise UcsError(f"ucs-export --jobs {jobs} failed: {proc.stderr.strip()[-500:]}")
    return seconds


@cli_entry
def main(argv=None):
    from ucsnet_deploy.models.bundled import bundled_checkpoint

    args = build_parser().parse_args(argv)
    checkpoint = Path(args.checkpoint) if args.checkpoint else bundled_checkpoint()
    times = {j: [] for j in args.jobs}
    with tempfile.TemporaryDirectory(prefix="ucs-export-bench-") as tmp:
        for r in range(args.repeats):
            first = None
            for j in args.jobs:
                out = Path(tmp) / f"r{r}-j{j}"
                seconds = run_export(checkpoint, out, j, args.portable, args.threads)
                times[j].append(seconds)
                files = _files(out)
                if first is None:
                    first = files
                elif files != first:
                    differing = sorted(n for n in set(files) | set(first) if files.get(n) != first.get(n))
                    raise UcsError(f"--jobs {j} wrote other bytes than --jobs {args.jobs[0]}: {differing}")
                print(f"repeat {r + 1}/{args.repeats}: --jobs {j}: {seconds:.1f} s", flush=True)
    base = statistics.median(times[args.jobs[0]])
    result = {"checkpoint": str(checkpoint), "portable": args.portable, "threads": args.threads,
              "repeats": args.repeats, "cores": usable_cores(),
              "jobs": {str(j): {"median_s": statistics.median(t), "runs_s": t,
                                "ratio_to_first": statistics.median(t) / base} for j, t in times.items()}}
    for j, row in result["jobs"].items():
        print(f"--jobs {j}: median {row['median_s']:.1f} s over {args.repeats} ({row['ratio_to_first']:.2f} x --jobs {args.jobs[0]})")
    if args.json:
        write_text_atomic(Path(args.json), json.dumps(result, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
