"""``ucs-run PATH --model EXPORT_DIR --out OUT``: a thin layer over :func:`run_scans`."""

from __future__ import annotations

import argparse
import sys

from ucsnet_deploy.common.cliargs import size_type
from ucsnet_deploy.common.errors import UcsError, cli_entry

from .fusion import FusionSettings




def build_parser():
    fs = FusionSettings()
    p = argparse.ArgumentParser(
        prog="ucs-run",
        description="Depth, confidence and uncertainty maps (and a fused point cloud) for every view "
                    "of a scan, from an export of ucs-export. Never needs PyTorch.")
    p.add_argument("path", help="a scan directory (holding pair.txt, images/, cams/) or a root of scans")
    p.add_argument("--model", required=True, help="export directory written by ucs-export")
    p.add_argument("--out", required=True, help="output root; results go to OUT/<scan name>/")
    p.add_argument("--views", type=int, default=5, help="views per reference view, itself included (default 5)")
    p.add_argument("--max-size", type=size_type(), default=(1600, 1184),
                   help="largest processed image WIDTHxHEIGHT (default 1600x1184, the published DTU setting)")
    p.add_argument("--use-depth-max", action="store_true",
                   help="use the cam file's DEPTH_MAX when it has one (default: the published d_min + "
                        "1.06 * 191.5 * DEPTH_INTERVAL)")
    p.add_argument("--fuse", action="store_true", help="also write fused.ply, fused by geometric consistency")
    p.add_argument("--fuse-reprojection", type=float, default=fs.max_reprojection_px,
                   help="fusion: largest reprojection error in pixels (default %(default)s)")
    p.add_argument("--fuse-relative-depth", type=float, default=fs.max_relative_depth,
                   help="fusion: largest relative depth difference (default %(default)s)")
    p.add_argument("--fuse-min-views", type=int, default=fs.min_consistent,
                   help="fusion: source views that must agree (default %(default)s)")
    p.add_argument("--fuse-confidence", type=float, default=fs.min_confidence,
                   help="fusion: smallest stage-3 confidence kept (default %(default)s)")
    p.add_argument("--threads", type=int, default=None, help="threads for onnxruntime and the kernels (default: all cores)")
    p.add_argument("--backend", default="onnxruntime", choices=["onnxruntime", "openvino"],
                   help="inference backend (openvino: the optional extra)")
    p.add_argument("--precision", default="fp32", choices=["fp32", "bf16", "fp16"],
                   help="precision of the convolution networks (reduced: openvino only; the warp, variance "
                        "and depth regression stay fp32). Recorded in the report")
    p.add_argument("--keep-buffers", action="store_true",
                   help="openvino: keep each graph's intermediate buffers between calls (about 15 %% faster per "
                        "view; the process then holds every stage's working memory at once)")
    p.add_argument("--providers", nargs="+", default=None,
                   help="onnxruntime execution providers in order, e.g. CUDAExecutionProvider CPUExecutionProvider")
    p.add_argument("--overwrite", action="store_true", help="redo views whose outputs are complete")
    p.add_argument("--keep-going", action="store_true", help="report and skip bad views instead of stopping")
    p.add_argument("--ops", choices=["fast", "reference"], default="fast",
                   help="custom-operator implementation (reference: the slow NumPy specification)")
    p.add_argument("--portable", action="store_true",
                   help="run the export's portable graph ucsnet.onnx (ucs-export --portable) end to end per "
                        "reference view instead of the split graphs + custom operators (onnxruntime, fp32; "
                        "--ops does not apply)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    return p


@cli_entry
def main(argv=None):
    args = build_parser().parse_args(argv)
    if args.views < 2:
        raise UcsError(f"--views {args.views}: at least 2 (the reference and one source)")
    if args.threads is not None and args.threads < 1:
        raise UcsError(f"--threads {args.threads}: at least 1")
    from .run import RunOptions, run_scans

    options = RunOptions(
        views=args.views, max_width=args.max_size[0], max_height=args.max_size[1],
        use_depth_max=args.use_depth_max, overwrite=args.overwrite, keep_going=args.keep_going,
        fuse=args.fuse, ops=args.ops, progress=not args.no_progress,
        fusion=FusionSettings(max_reprojection_px=args.fuse_reprojection,
                              max_relative_depth=args.fuse_relative_depth,
                              min_consistent=args.fuse_min_views, min_confidence=args.fuse_confidence))
    reports = run_scans(args.path, args.model, args.out, options, threads=args.threads,
                        providers=args.providers, backend=args.backend, precision=args.precision,
                        portable=args.portable, keep_buffers=args.keep_buffers,
                        command_line=["ucs-run", *(argv if argv is not None else sys.argv[1:])])
    return 1 if any(r["failed"] for r in reports) else 0
