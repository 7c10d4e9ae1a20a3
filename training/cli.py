"""``ucs-train OUT``: train on generated scenes (default) or a DTU training tree (``--dtu``)."""

from __future__ import annotations

from ucsnet_deploy.common.cliargs import make_parser, size_type
from ucsnet_deploy.common.errors import cli_entry
from ucsnet_deploy.synth.seeds import TRAIN_SEED_BASE, VAL_SEED_BASE


def build_parser():
    p = make_parser("ucs-train", "Train UCS-Net as published; writes checkpoints in the official format to "
                                 "OUT/last.ckpt.")
    p.add_argument("out", help="output directory for checkpoints and train_log.json")
    p.add_argument("--dtu", default=None, help="DTU training tree (Cameras/, Rectified/, Depths/) instead of generated scenes")
    p.add_argument("--steps", type=int, default=6000, help="optimizer steps in all")
    p.add_argument("--batch", type=int, default=2, help="samples per step")
    p.add_argument("--steps-per-epoch", type=int, default=250, help="steps between validation and checkpoints")
    p.add_argument("--scenes", type=int, default=400, help="generated training scenes")
    p.add_argument("--val-scenes", type=int, default=8, help="generated validation scenes")
    p.add_argument("--size", type=size_type(32), default=(160, 128), help="training image size")
    p.add_argument("--views", type=int, default=3, help="views per sample, reference included")
    p.add_argument("--resume", default=None, help="checkpoint to resume from (model, optimizer, step)")
    p.add_argument("--seed", type=int, default=0, help="run seed: initialisation, sampling, training scenes")
    p.add_argument("--no-bf16", action="store_true", help="train in fp32 (default: bf16 autocast in the networks)")
    p.add_argument("--threads", type=int, default=None, help="torch threads (default: all cores)")
    p.add_argument("--fp32-stages", default="", help="comma-separated stages (1-3) whose 3D U-Net stays fp32 "
                   "under bf16 (a workaround: torch 2.13's bf16 backward of stage 3 crashes at 320x256 on AMX)")
    return p


@cli_entry
def main(argv=None):
    args = build_parser().parse_args(argv)
    w, h = args.size
    from .data import DtuSource, SyntheticSource
    from .train import TrainSettings, train

    settings = TrainSettings(steps=args.steps, batch=args.batch, steps_per_epoch=args.steps_per_epoch,
                             bf16=not args.no_bf16, seed=args.seed, threads=args.threads,
                             fp32_stages=tuple(int(x) - 1 for x in args.fp32_stages.split(",") if x.strip()))
    if args.dtu:
        source = DtuSource(args.dtu, views=args.views)
        val = []
    else:
        print(f"generating {args.scenes} training scenes at {w}x{h} ...")
        source = SyntheticSource(range(TRAIN_SEED_BASE + args.seed * 100_000, TRAIN_SEED_BASE + args.seed * 100_000 + args.scenes),
                                 width=w, height=h, views=args.views, log=print)
        val = SyntheticSource(range(VAL_SEED_BASE, VAL_SEED_BASE + args.val_scenes), width=w, height=h,
                              views=args.views).fixed_samples()
    last = train(source, args.out, settings, resume=args.resume, val_samples=val)
    print(f"wrote {last}")
    return 0
