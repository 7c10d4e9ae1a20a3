"""``ucs-run PATH --model EXPORT_DIR --out OUT``: a thin layer over :func:`run_scans`."""

from __future__ import annotations

import argparse
import sys

from ucsnet_deploy.backends.args import add_backend_arguments, backend_options
from ucsnet_deploy.common.cliargs import make_parser, number_type, size_type
from ucsnet_deploy.common.config import UCSNetConfig
from ucsnet_deploy.common.errors import UcsError, cli_entry
from ucsnet_deploy.distributed.args import add_ray_arguments, ray_options

from ucsnet_deploy.formats.images import DEFAULT_MAX_PIXELS, DEFAULT_MAX_SIZE

from .fusion import FusionSettingError, FusionSettings, check_setting
from .pipeline import OPS
from .turns import TURN_SOURCES


def fusion_setting(field: str):
    """An argparse type for fusion setting ``field``: a number of its kind within its bounds, as
    :func:`~.fusion.check_setting` holds them (a value out of them is a usage error naming the flag)."""
    kind = FusionSettings.BOUNDS[field].kind

    def parse(text: str):
        try:
            value = kind(text)
        except ValueError:
            value = text
        try:
            return check_setting(field, value)
        except FusionSettingError as e:
            raise argparse.ArgumentTypeError(f"expected {e.expected}, got {text}") from None

    return parse


def build_parser():
    fs, cfg = FusionSettings(), UCSNetConfig()
    p = make_parser("ucs-run", "Depth, confidence and uncertainty maps (and a fused point cloud) for every view "
                               "of a scan, from an export of ucs-export. Never needs PyTorch.")
    p.add_argument("path", help="a scan directory (holding pair.txt, images/, cams/), a root of scans, or a COLMAP "
                                "workspace (a sparse model in sparse/N/ or sparse/ with its images; of several, the one with the most "
                                "images)")
    p.add_argument("--model", required=True, help="export directory written by ucs-export")
    p.add_argument("--out", required=True, help="output root; results go to OUT/<scan name>/")
    p.add_argument("--views", type=int, default=5, help="views per reference view, itself included")
    p.add_argument("--max-size", type=size_type(), default=DEFAULT_MAX_SIZE,
                   help="largest processed image WIDTHxHEIGHT (the published DTU setting)")
    p.add_argument("--use-depth-max", action="store_true",
                   help="use the cam file's DEPTH_MAX when it has one (default: the published d_min + "
                        f"{cfg.depth_interval_factor:g} * DEPTH_INTERVAL, the factor read from the export's manifest)")
    p.add_argument("--turn-sources", choices=TURN_SOURCES, default="auto",
                   help="auto: run a source rolled a quarter or half turn against its reference (a photo "
                        "stored sideways, a top-down orbit) turned back, with its camera turned to match, "
                        "which the network matches far better (the portable backend: half turns only); "
                        "off: every source as stored, as the published evaluation runs it")
    p.add_argument("--fuse", action="store_true", help="also write fused.ply, fused by geometric consistency")
    p.add_argument("--max-pixels", type=number_type(int, minimum=1), default=DEFAULT_MAX_PIXELS,
                   help="refuse images with more pixels than this, from their header, before decoding")
    p.add_argument("--fuse-reprojection", type=fusion_setting("max_reprojection_px"), default=fs.max_reprojection_px,
                   help="fusion: largest reprojection error in pixels")
    p.add_argument("--fuse-relative-depth", type=fusion_setting("max_relative_depth"), default=fs.max_relative_depth,
                   help="fusion: largest relative depth difference")
    p.add_argument("--fuse-min-views", type=fusion_setting("min_consistent"), default=fs.min_consistent,
                   help="fusion: source views that must agree")
    p.add_argument("--fuse-confidence", type=fusion_setting("min_confidence"), default=fs.min_confidence,
                   help="fusion: smallest stage-3 confidence kept")
    p.add_argument("--colmap-output", action="store_true",
                   help="also write OUT/<scan>/colmap/: the depth and normal maps as a COLMAP dense workspace "
                        "(stereo/depth_maps/*.geometric.bin, normal_maps, fusion.cfg, sparse/ in the scan's world "
                        "frame, recentred far from the origin: shift.json) for colmap stereo_fusion or pycolmap.stereo_fusion; an earlier one is replaced "
                        "only with nothing added (write stereo_fusion's output elsewhere)")
    add_backend_arguments(p)
    p.add_argument("--portable", action="store_true", help="the same as --backend portable")
    p.add_argument("--overwrite", action="store_true", help="redo views whose outputs are complete")
    p.add_argument("--keep-going", action="store_true", help="report and skip bad views instead of stopping")
    p.add_argument("--ops", choices=OPS, default="fast",
                   help="custom-operator implementation (reference: the slow NumPy specification; "
                        "does not apply to --backend portable)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_ray_arguments(p)
    return p


@cli_entry
def main(argv=None):
    args = build_parser().parse_args(argv)
    if args.views < 2:
        raise UcsError(f"--views {args.views}: at least 2 (the reference and one source)")
    if args.portable:
        if args.backend not in ("auto", "onnxruntime", "portable"):
            raise UcsError(f"--portable: runs in onnxruntime (--backend portable), not --backend {args.backend}")
        args.backend = "portable"
    spread = ray_options(args)
    from .run import RunOptions, run_scans

    options = RunOptions(
        views=args.views, max_width=args.max_size[0], max_height=args.max_size[1],
        use_depth_max=args.use_depth_max, overwrite=args.overwrite, keep_going=args.keep_going,
        fuse=args.fuse, ops=args.ops, progress=not args.no_progress, max_pixels=args.max_pixels,
        colmap_output=args.colmap_output, turn_sources=args.turn_sources,
        fusion=FusionSettings(max_reprojection_px=args.fuse_reprojection,
                              max_relative_depth=args.fuse_relative_depth,
                              min_consistent=args.fuse_min_views, min_confidence=args.fuse_confidence))
    command_line = ["ucs-run", *(argv if argv is not None else sys.argv[1:])]
    if spread is not None:
        from ucsnet_deploy.distributed.driver import run_scans_ray

        reports = run_scans_ray(args.path, args.model, args.out, options, backend=args.backend,
                                backend_options=backend_options(args), ray_options=spread, command_line=command_line)
    else:
        reports = run_scans(args.path, args.model, args.out, options, backend=args.backend,
                            backend_options=backend_options(args), command_line=command_line)
    return 1 if any(r["failed"] for r in reports) else 0
