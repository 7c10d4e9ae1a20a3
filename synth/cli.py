"""``ucs-synth OUT``: a thin layer over :func:`ucsnet_deploy.synth.scene.synthesize`."""

from __future__ import annotations

import argparse
import re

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
                    "millimetres) in the published layout: images/, cams/, pair.txt, depth_gt/.")
    p.add_argument("out", help="scan directory to write (replaced as a whole; only an empty "
                               "directory or a previous scan is replaced)")
    p.add_argument("--views", type=int, default=5, help="number of cameras (default %(default)s)")
    p.add_argument("--size", default="640x480", help="image size WIDTHxHEIGHT (default %(default)s)")
    p.add_argument("--seed", type=int, default=0, help="scene seed (default %(default)s)")
    from .world import FAMILIES

    p.add_argument("--family", choices=("planes", *FAMILIES), default="planes",
                   help="scene family: planes and boxes on a ring (default), or a synth.world family")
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

    info = synthesize(args.out, seed=args.seed, views=args.views, width=width, height=height,
                      image_format=args.format, family=args.family)
    print(f"wrote {args.out}: {info['views']} views {width}x{height}, depths "
          f"{info['depth_lo']:.1f}-{info['depth_hi']:.1f} mm ({info['seconds']:.1f} s)")
    return 0
