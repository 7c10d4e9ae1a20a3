"""``ucs-synth OUT``: a thin layer over :func:`ucsnet_deploy.synth.scene.synthesize`, which also
writes the scene's ground-truth cloud ``OUT/gt_points.ply`` (for ``ucs-eval --points``)."""

from __future__ import annotations

from pathlib import Path

from ucsnet_deploy.common.cliargs import make_parser, number_type, size_type
from ucsnet_deploy.common.errors import UcsError, cli_entry


#: Sides of a rendered image: the smallest a scan's stage 1 can be built from, and the largest that
#: renders in bounded memory (a 8192x8192 scene of 5 views holds about 5 GB of float32 buffers).
MIN_SIDE, MAX_SIDE = 16, 8192
#: The longer side at most this many times the shorter: the generated cameras' field of view is
#: set across the width, so a taller image sees ever more down (16x2048 would see 178 degrees).
MAX_ASPECT = 8


def check_size(width: int, height: int, low: int = MIN_SIDE) -> None:
    """Refuse a scene size the generator cannot render as a camera could see it."""
    if not low <= min(width, height) <= max(width, height) <= MAX_SIDE:
        raise UcsError(f"--size: each side must be {low} to {MAX_SIDE} pixels, got {width}x{height}")
    if max(width, height) > MAX_ASPECT * min(width, height):
        raise UcsError(f"--size {width}x{height}: one side over {MAX_ASPECT} times the other; the generated cameras' "
                       "field of view is set across the width, so such an image would see nearly 180 degrees the "
                       f"other way: expected sides within {MAX_ASPECT}:1")


def build_parser():
    p = make_parser(
        "ucs-synth",
        "Render a synthetic scan with known depth (millimetres; --family picks the scene kind) in the "
        "published layout: images/, cams/, pair.txt, depth_gt/, and gt_points.ply, the ground-truth "
        "cloud that ucs-eval --points compares with.")
    p.add_argument("out", help="scan directory to write (replaced as a whole; only an empty "
                               "directory or a previous ucs-synth scan with nothing added is replaced)")
    p.add_argument("--views", type=int, default=5, help="number of cameras")
    p.add_argument("--size", type=size_type(), default=(640, 480), help="image size WIDTHxHEIGHT")
    p.add_argument("--seed", type=number_type(int, minimum=0), default=0, help="scene seed (0 or more)")
    from .world import FAMILIES

    p.add_argument("--family", choices=("planes", *FAMILIES), default="planes",
                   help="scene family: planes and boxes on a ring, or a synth.world family")
    p.add_argument("--format", choices=("jpg", "png"), default="jpg",
                   help="image format (jpg at quality 95)")
    return p


@cli_entry
def main(argv=None):
    args = build_parser().parse_args(argv)
    width, height = args.size
    check_size(width, height)
    if args.views < 2:
        raise UcsError(f"--views: a scan needs at least 2 views, got {args.views}")
    from .scene import synthesize

    info = synthesize(args.out, seed=args.seed, views=args.views, width=width, height=height,
                      image_format=args.format, family=args.family, cloud=True)
    print(f"wrote {args.out}: {info['views']} views {width}x{height}, depths "
          f"{info['depth_lo']:.1f}-{info['depth_hi']:.1f} mm ({info['seconds']:.1f} s)")
    print(f"wrote {Path(args.out) / 'gt_points.ply'}: {info['cloud_points']} ground-truth points")
    return 0
