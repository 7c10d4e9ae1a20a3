"""``ucs-stereo PAIR --out SCAN``: a rectified stereo pair in the Middlebury layout in, a 2-view
scan out (a thin layer over :func:`.convert.convert_pair`)."""

from __future__ import annotations

import argparse
import math
import shlex
import sys
from pathlib import Path

from ucsnet_deploy.common.cliargs import make_parser, number_type
from ucsnet_deploy.common.errors import cli_entry


def _bounds(text: str) -> tuple[float, float]:
    try:
        lo, hi = (float(x) for x in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected LO,HI such as 30,260, got {text!r}") from None
    if not (math.isfinite(lo) and math.isfinite(hi) and hi > lo):
        raise argparse.ArgumentTypeError(f"{text}: expected two finite numbers, the smaller first")
    return lo, hi


def build_parser():
    p = make_parser(
        "ucs-stereo",
        "Write a rectified stereo pair in the Middlebury layout (im0.png, im1.png, calib.txt, and the "
        "ground truth disp0.pfm or ETH3D's disp0GT.pfm where present) as a 2-view scan that ucs-run "
        "takes and ucs-eval --gt / --points scores against (depth_gt/, gt_points.ply); depths in the "
        "baseline's unit (mm in Middlebury).")
    p.add_argument("pair", help="the pair's folder")
    p.add_argument("--out", required=True, help="scan folder to write (replaced as a whole; only an empty "
                                                "folder or a previous ucs-stereo scan is replaced)")
    p.add_argument("--downscale", type=number_type(int, minimum=1, maximum=16), default=1,
                   help="average NxN pixel blocks (Middlebury 2014's full size is about 3000x2000: 4 gives "
                        "its quarter size)")
    p.add_argument("--disparity-range", type=_bounds, default=None, metavar="LO,HI",
                   help="the scene's disparities in full-resolution pixels, where calib.txt's vmin/vmax "
                        "are not given (default: vmin/vmax, else the ground truth's); write "
                        "--disparity-range=LO,HI where LO is negative")
    p.add_argument("--nonoccluded", action="store_true",
                   help="keep the ground truth only where mask0nocc.png is 255 (the pixels the right view "
                        "also sees), as stereo benchmarks score 'non-occluded'")
    p.add_argument("--sgbm", action="store_true",
                   help="also run OpenCV SGBM (sgbm/00000000.pfm) and score it on the ground truth: the "
                        "baseline for the network's figures on the same pixels")
    return p


@cli_entry
def main(argv=None):
    args = build_parser().parse_args(argv)
    from .convert import convert_pair

    s = convert_pair(args.pair, args.out, downscale=args.downscale, disparity_range=args.disparity_range,
                     sgbm=args.sgbm, log=lambda line: print(line, file=sys.stderr), nonoccluded=args.nonoccluded)
    w, h = s["size"]
    print(f"wrote {args.out}: 2 views {w}x{h}, depths {s['depth_bounds'][0]:.6g}-{s['depth_bounds'][1]:.6g} "
          f"in the baseline's unit (mm in Middlebury; from {s['disparity_bounds_from']})")
    if s.get("ground_truth_pixels"):
        print(f"ground truth: {s['ground_truth_pixels']} pixels of view 0 (depth_gt/00000000.pfm, gt_points.ply)")
    if "sgbm" in s:
        line = f"SGBM fills {s['sgbm']['filled']:.1%} of view 0"
        if "all_gt_pixels" in s["sgbm"]:
            a, f = s["sgbm"]["all_gt_pixels"], s["sgbm"]["sgbm_filled"]
            of_filled = f"{f['within_2pct']:.1%} of those it fills" if f.get("pixels") else "it fills none of them"
            line += (f"; within 2 %: {a['within_2pct']:.1%} of the ground-truth pixels (holes count as misses), "
                     f"{of_filled}; median {a['median_rel']:.2%}")
        print(line)
    from ucsnet_deploy.formats.images import DEFAULT_MAX_SIZE

    limit = DEFAULT_MAX_SIZE
    bigger = w > limit[0] or h > limit[1]
    size_hint = (f" --max-size {w}x{h} (or ucs-stereo --downscale 2: ucs-run resizes above "
                 f"{limit[0]}x{limit[1]} by default, and ucs-eval then needs the ground truth at that size)"
                 if bigger else "")
    # Quoted where a shell needs it (spaces, non-ASCII), so the hint can be pasted as it is.
    out = shlex.quote(args.out)
    points = (f" (with --points {shlex.quote(str(Path(args.out) / 'gt_points.ply'))}: run with --fuse "
              "--fuse-min-views 1, each view having one source)" if s.get("ground_truth_pixels") else "")
    print(f"next: ucs-run {out} --model EXPORT_DIR --out OUT{size_hint}, then ucs-eval OUT/<scan> --gt {out}"
          + points)
    return 0
