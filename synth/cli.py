"""``ucs-synth OUT``: a thin layer over :func:`ucsnet_deploy.synth.scene.synthesize`, which also
writes the scene's ground-truth cloud ``OUT/gt_points.ply`` (for ``ucs-eval --points``)."""

from __future__ import annotations

import argparse
import re
from pathlib import Path

from ucsnet_deploy.common.errors import UcsError, cli_entry


def parse_size(text: str) -> tuple[int, int]:
    """``'640x480'`` -> ``(640, 480)``."""
    m = re.fullmatch(r"\s*(\d+)\s*[xX]\s*(\d+)\s*", text)
    if m is None:
        raise UcsError(f"--size: expected WIDTHxHEIGHT such as 640x480, got {text!r}")
    w, h = int(m.group(1)), int(m.group(2))
    if w < 16 or h < 16:
        raise UcsError(f"--size: each side must be at least 16 pixels, got {w}x{h}")
    return w, h


def build_parser():
    p = argparse.ArgumentParser(
        prog="ucs-synth",
        description="Render a synthetic scan with known depth (textured planes and boxes, "
                    "millimetres) in the published layout: images/, cams/, pair.txt, depth_gt/, and "
                    "gt_points.ply, the ground-truth cloud that ucs-eval --points compares with.")
    p.add_argument("out", help="scan directory to write (replaced as a whole; only an empty "
                               "directory or a previous scan is replaced)")
    p.add_argument("--views", type=int, default=5, help="number of cameras (default %(default)s)")
    p.add_argument("--size", default="640x480", help="image size WIDTHxHEIGHT (default %(default)s)")
    p.add_argument("--seed", type=int, default=0, help="scene seed (default %(default)s)")
    p.add_argument("--format", choices=("jpg", "png"), default="jpg",
                   help="image format (default %(default)s; jpg at quality 95)")
    return p


@cli_entry
def main(argv=None):
    args = build_parser().parse_args(argv)
    width, height = parse_size(args.size)
    if args.views < 2:
        raise UcsError(f"--views: a scan needs at least 2 views, got {args.views}")
    from .scene import synthesize

    from ucsnet_deploy.formats.ply import write_ply
    from ucsnet_deploy.runtime.points_eval import ground_truth_cloud

    info = synthesize(args.out, seed=args.seed, views=args.views, width=width, height=height,
                      image_format=args.format)
    print(f"wrote {args.out}: {info['views']} views {width}x{height}, depths "
          f"{info['depth_lo']:.1f}-{info['depth_hi']:.1f} mm ({info['seconds']:.1f} s)")
    points, colours = ground_truth_cloud(args.out)
    write_ply(Path(args.out) / "gt_points.ply", points, colours)
    print(f"wrote {Path(args.out) / 'gt_points.ply'}: {len(points)} ground-truth points")
    return 0
