"""``ucs-synth OUT``: a thin layer over :func:`ucsnet_deploy.synth.scene.synthesize`, which also
writes the scene's ground-truth cloud ``OUT/gt_points.ply`` (for ``ucs-eval --points``)."""

from __future__ import annotations

import os
from pathlib import Path

from ucsnet_deploy.common.cliargs import make_parser, number_type, size_type
from ucsnet_deploy.common.errors import UcsError, cli_entry


#: Sides of a rendered image: the smallest ucs-run can run (it resizes each side down to a
#: multiple of the network's 32, stage 1 being at 1/4 size and its 3D U-Net halving that three
#: times: a side under 32 leaves nothing), and the largest that renders in bounded memory (a
#: 8192x8192 scene of 5 views holds about 5 GB of float32 buffers).
MIN_SIDE, MAX_SIDE = 32, 8192
#: The longer side at most this many times the shorter: the generated cameras' field of view is
#: set across the width, so a taller image sees ever more down (16x2048 would see 178 degrees).
MAX_ASPECT = 8
#: Views of a scan, but for ``--family stereo``: a rectified pair, always two.
DEFAULT_VIEWS, STEREO_VIEWS = 5, 2


def check_size(width: int, height: int, low: int = MIN_SIDE) -> None:
    """Refuse a scene size the generator cannot render as a camera could see it, or that ucs-run
    cannot run (a side under ``low``, the network's size multiple)."""
    if not low <= min(width, height) <= max(width, height) <= MAX_SIDE:
        raise UcsError(f"--size: each side must be {low} to {MAX_SIDE} pixels (the network needs at least {low}: "
                       f"ucs-run resizes each side down to a multiple of {low}), got {width}x{height}")
    if max(width, height) > MAX_ASPECT * min(width, height):
        raise UcsError(f"--size {width}x{height}: one side over {MAX_ASPECT} times the other; the generated cameras' "
                       "field of view is set across the width, so such an image would see nearly 180 degrees the "
                       f"other way: expected sides within {MAX_ASPECT}:1")


def scene_views(views: int | None, family: str) -> int:
    """The number of views to render: ``views`` as ``--views`` gave it (None: not given), checked
    against ``family`` (stereo is always a pair)."""
    if family == "stereo":
        if views is not None and views != STEREO_VIEWS:
            raise UcsError(f"--views {views}: --family stereo is always {STEREO_VIEWS} views (a rectified pair); "
                           f"leave --views out or give --views {STEREO_VIEWS}")
        return STEREO_VIEWS
    views = DEFAULT_VIEWS if views is None else views
    if views < 2:
        raise UcsError(f"--views: a scan needs at least 2 views, got {views}")
    return views


def build_parser():
    p = make_parser(
        "ucs-synth",
        "Render a synthetic scan with known depth (millimetres; --family picks the scene kind) in the "
        "published layout: images/, cams/, pair.txt, depth_gt/, and gt_points.ply, the ground-truth "
        "cloud that ucs-eval --points compares with.")
    p.add_argument("out", help="scan directory to write (replaced as a whole; only an empty "
                               "directory or a previous ucs-synth scan with nothing added is replaced)")
    p.add_argument("--views", type=int, default=None,
                   help=f"number of cameras (default {DEFAULT_VIEWS}; --family stereo is always "
                        f"{STEREO_VIEWS}, a rectified pair, and takes no other)")
    p.add_argument("--size", type=size_type(), default=(640, 480),
                   help=f"image size WIDTHxHEIGHT, each side {MIN_SIDE} to {MAX_SIDE}")
    p.add_argument("--seed", type=number_type(int, minimum=0), default=0, help="scene seed (0 or more)")
    from .world import FAMILIES

    p.add_argument("--family", choices=("planes", *FAMILIES), default="planes",
                   help="scene family: planes and boxes on a ring, or a synth.world family (stereo: "
                        f"always {STEREO_VIEWS} views, a rectified pair)")
    p.add_argument("--format", choices=("jpg", "png"), default="jpg",
                   help="image format (jpg at quality 95)")
    return p


def scan_lock(out):
    """OUT's lock for one ucs-synth run (:class:`~ucsnet_deploy.runtime.outdir.OutputLock`, as
    ucs-run and ucs-train lock theirs), so that a second run into the same OUT is refused at once,
    naming the process that holds it, instead of replacing this run's scan behind its back.

    OUT itself is replaced as a whole when the scan is published, so the lock file lies beside it:
    ``.<OUT's name>.ucs-synth.lock`` in OUT's folder (made where missing, and removed again where
    the run publishes nothing), which the run removes as it ends."""
    from ucsnet_deploy.runtime.outdir import OutputLock, lock_in_folder

    out = Path(os.path.abspath(out))  # 'a/..' is a's parent, as a shell reads it
    lock_file = out.parent.resolve() / f".{out.name}.ucs-synth.lock"  # one lock however OUT is spelled
    return lock_in_folder(out.parent, OutputLock(out, tool="ucs-synth", what="scan", lock_file=lock_file))


@cli_entry
def main(argv=None):
    args = build_parser().parse_args(argv)
    width, height = args.size
    check_size(width, height)
    views = scene_views(args.views, args.family)
    from .scene import synthesize

    with scan_lock(args.out):
        info = synthesize(args.out, seed=args.seed, views=views, width=width, height=height,
                          image_format=args.format, family=args.family, cloud=True)
        print(f"wrote {args.out}: {info['views']} views {width}x{height}, depths "
              f"{info['depth_lo']:.1f}-{info['depth_hi']:.1f} mm ({info['seconds']:.1f} s)")
        print(f"wrote {Path(args.out) / 'gt_points.ply'}: {info['cloud_points']} ground-truth points")
    return 0
