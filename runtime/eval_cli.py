"""``ucs-eval OUT/<scan> --gt DIR``: a thin layer over :func:`evaluate_run`."""

from __future__ import annotations

from pathlib import Path

from ucsnet_deploy.common.cliargs import make_parser
from ucsnet_deploy.common.errors import cli_entry

from .evaluate import evaluate_run, format_table, write_json


def build_parser():
    p = make_parser("ucs-eval", "Depth errors and interval coverage of a "
                                "ucs-run output against ground-truth depth maps, per stage.")
    p.add_argument("run", help="one scan's output directory, OUT/<scan name>")
    p.add_argument("--gt", required=True, help="ground truth: a folder of <id>.pfm, or a scan holding depth_gt/")
    p.add_argument("--json", default=None, help="where to write the metrics (default RUN/eval.json)")
    return p


@cli_entry
def main(argv=None):
    args = build_parser().parse_args(argv)
    result = evaluate_run(args.run, args.gt)
    print(format_table(result))
    out = Path(args.json) if args.json else Path(args.run) / "eval.json"
    write_json(out, result)
    print(f"wrote {out}")
    return 0
