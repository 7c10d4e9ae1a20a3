"""``ucs-eval OUT/<scan> [--gt DIR] [--points GT.ply] [--dtu DIR]``: a thin layer over
:func:`.evaluate.evaluate_run` (depth maps) and :func:`.points_eval.evaluate_points` (the fused
point cloud)."""

from __future__ import annotations

import math
import sys
from pathlib import Path

from ucsnet_deploy.common.cliargs import make_parser
from ucsnet_deploy.common.errors import UcsError, cli_entry
from ucsnet_deploy.common.fsutil import check_apart, check_file_writable
from ucsnet_deploy.formats import dtu_eval

from . import points_eval
from .evaluate import (check_ground_truth_dir, check_not_in_other_run, check_not_in_run, check_replaces_metrics,
                       check_run_folder, evaluate_run, format_table, write_json)

OVERLAP = points_eval.OVERLAP_FRACTION
EPILOG = f"""\
point clouds: --points compares RUN/fused.ply (ucs-run --fuse) with a ground-truth cloud:
accuracy (fused -> ground truth), completeness (ground truth -> fused) and overall (their
mean), each the mean distance over the distances below --max-dist, as the DTU benchmark
defines them; needs scipy (pip install 'ucsnet-deploy[eval]'). A ucs-synth scan has its
ground-truth cloud in SCAN/gt_points.ply. A warning (also eval.json's points.warning) says
where the clouds barely overlap, as clouds of two scenes, frames or units do: their bounding
boxes apart, or the median accuracy distance over {OVERLAP:.0%} of the ground-truth cloud's box
diagonal (its {points_eval.DIAGONAL_TRIM:.1%} outliers on each axis left out) and over
{points_eval.OVERLAP_SPACINGS:g} times its point spacing. Clouds of two scenes that share a
frame and extent (two ucs-synth scenes of one family) may overlap that much.

DTU: --dtu DIR applies the benchmark's evaluation files for scan N (--scan-id N, default the
number in a run folder named scanN); DIR is the benchmark's Points and SampleSet/MVS Data
archives unpacked into one folder:
  DIR/Points/stl/stlNNN_total.ply   reference cloud (the ground truth unless --points is given)
  DIR/ObsMask/ObsMaskN_10.mat       observation mask: accuracy counts only fused points in it
  DIR/ObsMask/PlaneN.mat            ground plane: completeness counts only points above it
As the official evaluation: the fused cloud is first reduced so that no two points are
within {dtu_eval.REDUCE_DST:g} mm (points visited in a random order, here seeded with {dtu_eval.REDUCE_SEED}, each kept one
removing its neighbours; the reference cloud is used as it is); --downsample V replaces that
with a voxel grid on both clouds. Points outside the benchmark's grid of {dtu_eval.BLOCK:g} mm blocks from
the bounding box's corner are left out, as the official distance {dtu_eval.BLOCK:g} drops them. --max-dist
defaults to {dtu_eval.MAX_DIST:g} and the unit to {dtu_eval.UNITS} there. eval.json's points.reduction records the
reduction applied and the point counts before and after."""


def build_parser():
    p = make_parser("ucs-eval", "Depth errors and interval coverage of a ucs-run output against ground-truth\n"
                                "depth maps, per stage; accuracy and completeness of its fused point cloud.",
                    epilog=EPILOG, raw=True)
    p.add_argument("run", help="one scan's output directory, OUT/<scan name>")
    p.add_argument("--gt", default=None,
                   help="ground-truth depth: a folder of <id>.pfm, or a scan holding depth_gt/ (views without "
                        "a file are left out and listed)")
    p.add_argument("--points", default=None, metavar="GT.ply", help="ground-truth point cloud (any PLY with x y z)")
    p.add_argument("--dtu", default=None, metavar="DIR", help="DTU evaluation folder (see below)")
    p.add_argument("--scan-id", type=int, default=None, metavar="N", help="DTU scan number for --dtu")
    p.add_argument("--max-dist", type=float, default=None, metavar="D",
                   help="distances at or beyond D are outliers, left out of the means (default: none; "
                        f"{dtu_eval.MAX_DIST:g} with --dtu)")
    p.add_argument("--downsample", type=float, default=None, metavar="V",
                   help="first keep one point per voxel of size V in both clouds (default: no reduction; "
                        f"with --dtu, the official {dtu_eval.REDUCE_DST:g} mm reduction of the fused cloud)")
    p.add_argument("--align", action="store_true",
                   help="first fit the run's world frame to the ground truth's by the cameras of both (a similarity: "
                        "rotation, translation, scale; the run's frame may be a reconstruction's from photos): "
                        "needs --gt SCAN with cams/; its depths are scaled and its fused cloud moved by it")
    p.add_argument("--units", default=None,
                   help="the scene's unit of depth, for the printed columns (e.g. mm; default unknown, "
                        f"{dtu_eval.UNITS} with --dtu)")
    p.add_argument("--json", default=None, help="where to write the metrics (default RUN/eval.json, replaced as a whole); an existing file there "
                        "must be empty or an earlier metrics file, and not inside another scan's ucs-run output")
    return p


def _positive(name: str, value):
    if value is not None and not (math.isfinite(value) and value > 0):
        raise UcsError(f"{name}: expected a positive number, got {value:g}")


def _out_of_memory(clouds: bool) -> int:
    advice = ("give --downsample V to thin both point clouds to one point per voxel of size V, or free memory"
              if clouds else "free memory, or evaluate on a machine with more")
    print(f"error: out of memory while evaluating; {advice}", file=sys.stderr)
    return 1


@cli_entry
def main(argv=None):
    args = build_parser().parse_args(argv)
    clouds = args.points is not None or args.dtu is not None
    try:
        return _locked(args, clouds)
    except MemoryError:  # cli_entry's advice names ucs-run's options
        return _out_of_memory(clouds)


def _locked(args, clouds: bool):
    """:func:`_main` holding ucs-run's lock on RUN where the metrics go into it (RUN/eval.json and
    its report.html): a run rewriting the folder meanwhile would mix its maps into the figures."""
    run = Path(args.run)
    # Before the lock (a file in RUN): a scan or ucs-run's --out folder given as RUN is not written into.
    check_run_folder(run)
    out = Path(args.json) if args.json else run / "eval.json"
    own = out.resolve() == (run / "eval.json").resolve()  # the run's own metrics file
    if not (own and run.is_dir()):
        return _main(args, clouds, out, own)
    from .outdir import OutputLock

    with OutputLock(run, by="ucs-eval"):
        return _main(args, clouds, out, own)


def _main(args, clouds: bool, out: Path, own: bool):
    if args.gt is None and not clouds:
        raise UcsError("nothing to evaluate: give --gt DIR (depth maps), --points GT.ply and/or --dtu DIR "
                       "(the fused point cloud)")
    for flag, value in (("--max-dist", args.max_dist), ("--downsample", args.downsample)):
        if value is not None and not clouds:
            raise UcsError(f"{flag}: applies to the point-cloud evaluation; give --points or --dtu too")
        _positive(flag, value)
    if args.align and args.gt is None:
        raise UcsError("--align: fits the run's frame to the ground truth's by the cameras; give --gt SCAN (a scan "
                       "with cams/ and depth_gt/, as ucs-synth writes) too")
    if args.scan_id is not None and args.dtu is None:
        raise UcsError("--scan-id: applies to --dtu")
    if args.scan_id is not None and args.scan_id < 1:
        raise UcsError(f"--scan-id {args.scan_id}: expected a DTU scan number, 1 or more (scan1 to scan128)")
    run = Path(args.run)
    # Before anything is computed: the run's own output is no ground truth, and the metrics
    # file must be writable as a whole and apart from every input.
    if args.gt is not None:
        check_ground_truth_dir(run, args.gt)
    if args.points is not None:
        check_not_in_run(run, args.points, "--points")
    inputs = {"--gt": args.gt, "--points": args.points, "--dtu": args.dtu, **({} if own else {"RUN": run})}
    check_apart(out, inputs, "--json" if args.json else None)
    if not own:
        check_not_in_other_run(out)
        check_replaces_metrics(out)
    check_file_writable(out, f"--json {out}" if args.json else str(out), "the metrics")
    if own and (run / "report.json").is_file():  # the page redrawn at the end: its report must be readable
        from ucsnet_deploy.web.html_report import read_report

        read_report(run)
    units = args.units or (dtu_eval.UNITS if args.dtu else None)
    if args.gt is not None:
        result = evaluate_run(args.run, args.gt, units=units, align=args.align)
    else:
        result = {"run": str(args.run), "units": units}
    if clouds:
        from .points_eval import evaluate_points, format_points_table

        result["points"] = evaluate_points(args.run, args.points, args.dtu, args.scan_id,
                                           args.max_dist, args.downsample, alignment=result.get("alignment"))
    if "stages" in result:
        print(format_table(result))
    if clouds:
        print(format_points_table(result))
        if result["points"].get("warning"):
            print(f"warning: {result['points']['warning']}", file=sys.stderr)
    write_json(out, result)
    print(f"wrote {out}")
    if own and (run / "report.json").is_file():
        from ucsnet_deploy.web.html_report import write_html_report

        try:
            page = write_html_report(run)
        except UcsError as exc:  # the metrics stand; the page beside them could not be redrawn
            raise UcsError(f"{out} is written, but {run / 'report.html'} was not redrawn with it: {exc}") from None
        print(f"wrote {page} (with the metrics)")
    return 0
