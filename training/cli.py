"""``ucs-train OUT``: train on generated scenes (default: ``synth.scene`` planes and boxes;
``--generator world``: the ``synth.world`` families rendered on the fly) or a DTU training tree
(``--dtu``)."""

from __future__ import annotations

import argparse
import contextlib
import os

from ucsnet_deploy.common.cliargs import make_parser, number_type, size_type
from ucsnet_deploy.common.errors import UcsError, cli_entry

from ucsnet_deploy.synth.seeds import TRAIN_SEED_BASE, VAL_SEED_BASE


def _families(text):
    from ucsnet_deploy.synth.world import FAMILIES

    names = tuple(x.strip() for x in text.split(",") if x.strip())
    bad = [n for n in names if n not in FAMILIES]
    if bad or not names:
        raise argparse.ArgumentTypeError(f"expected comma-separated families of {', '.join(FAMILIES)}, got {text!r}")
    return names


def _stages(text: str) -> tuple:
    """``--fp32-stages 1,3`` to the 0-based stage indices (0, 2)."""
    parts = [x.strip() for x in text.split(",") if x.strip()]
    if not parts or any(x not in ("1", "2", "3") for x in parts):
        raise argparse.ArgumentTypeError(f"expected comma-separated stages of 1, 2, 3, got {text!r}")
    return tuple(sorted({int(x) - 1 for x in parts}))


#: Counts that must be at least one (steps, samples per step, scenes, threads ...), and at least zero.
POSITIVE = number_type(int, minimum=1)
COUNT = number_type(int, minimum=0)


DEFAULT_STEPS_PER_EPOCH = 250
#: The most views a sample can have with any source of scenes: DTU's 49 cameras (a generated
#: scene has 5: :func:`ucsnet_deploy.training.data.check_scene_views` holds them to that).
MAX_VIEWS = 49
#: ``--seed``: what torch's and NumPy's generators take, and more than runs ever need.
MAX_SEED = 2**32 - 1


def _views(text: str) -> int:
    try:
        return number_type(int, minimum=2, maximum=MAX_VIEWS)(text)
    except argparse.ArgumentTypeError as exc:
        raise argparse.ArgumentTypeError(f"{exc} (a reference view and at least one source; DTU has {MAX_VIEWS} "
                                         "cameras, a generated scene 5)") from None


def build_parser():
    p = make_parser("ucs-train", "Train UCS-Net as published; writes checkpoints in the official format to "
                                 "OUT/last.ckpt.")
    p.add_argument("out", nargs="?", help="output directory for the checkpoints (last.ckpt; step{N}.ckpt with --keep-checkpoints; each "
                   "holds the validation history so far) (with --validate: where to write validation.json, optional)")
    p.add_argument("--validate", nargs="+", metavar="CKPT", default=None,
                   help="train nothing: print the stage-wise tables of these checkpoints on the held-out "
                        "family (at --size, --val-scenes scenes of --views views) and the real stereo pair, "
                        "beside SGBM")
    p.add_argument("--pair", action="append", default=[], metavar="DIR",
                   help="with --validate: also score a rectified pair with ground truth in the Middlebury layout "
                        "(as ucs-stereo reads it), beside OpenCV SGBM (repeatable; default: none)")
    p.add_argument("--pair-downscale", type=number_type(int, minimum=1, maximum=16), default=1,
                   help="with --pair: average NxN pixel blocks first (4: Middlebury 2014's quarter size)")
    p.add_argument("--average", nargs="+", metavar="CKPT", default=None,
                   help="train nothing: write OUT/average.ckpt, the uniform mean of these checkpoints' weights "
                        "(late checkpoints of one run: stochastic weight averaging)")
    p.add_argument("--dtu", default=None, help="DTU training tree (Cameras/, Rectified/, Depths/) instead of generated scenes")
    p.add_argument("--steps", type=POSITIVE, default=6000, help="optimizer steps in all")
    p.add_argument("--batch", type=POSITIVE, default=2, help="samples per step")
    p.add_argument("--steps-per-epoch", type=POSITIVE, default=None,
                   help=f"steps between validation and checkpoints (default: {DEFAULT_STEPS_PER_EPOCH}; with "
                        "--resume, the checkpoint's)")
    p.add_argument("--scenes", type=POSITIVE, default=400, help="generated training scenes")
    p.add_argument("--val-scenes", type=COUNT, default=8, help="generated validation scenes")
    p.add_argument("--size", type=size_type(32), default=(160, 128), help="training image size")
    p.add_argument("--views", type=_views, default=3,
                   help="views per sample, reference included (MVS needs a reference and at least one source)")
    p.add_argument("--resume", default=None, help="checkpoint to resume from (model, optimizer, step)")
    p.add_argument("--seed", type=number_type(int, minimum=0, maximum=MAX_SEED), default=0,
                   help=f"run seed: initialisation, sampling, training scenes (0 to {MAX_SEED})")
    p.add_argument("--no-bf16", action="store_true", help="train in fp32 (default: bf16 autocast in the networks)")
    p.add_argument("--threads", type=POSITIVE, default=None, help="torch threads (default: all cores)")
    p.add_argument("--device", choices=("cpu", "cuda"), default="cpu",
                   help="where the network trains (cuda: the first GPU; scenes are still rendered on the CPU)")
    g = p.add_argument_group("--generator world")
    g.add_argument("--generator", choices=("planes", "world"), default="planes",
                   help="generated scenes: synth.scene planes and boxes (default) or the synth.world families")
    g.add_argument("--families", type=_families, default=None,
                   help="training families (default: every family but the held-out ones)")
    g.add_argument("--val-families", type=_families, default=None,
                   help="validation families (default: the held-out ones)")
    g.add_argument("--pool", type=POSITIVE, default=48, help="scenes kept rendered")
    g.add_argument("--reuse", type=number_type(float, above=0), default=4.0,
                   help="samples per rendered scene on average")
    g.add_argument("--legacy-fraction", type=number_type(float, minimum=0, maximum=1), default=0.1,
                   help="fraction of new scenes from synth.scene")
    g.add_argument("--render-workers", type=number_type(int, minimum=0, maximum=256), default=0,
                   help="processes rendering the pool's new scenes beside training (0: the training process "
                        "renders each when due; with workers, a new scene enters the pool when it is ready, "
                        "so the order of samples depends on timing)")
    p.add_argument("--warmup", type=COUNT, default=500,
                   help="steps of learning-rate warm-up from a third (500 as published)")
    p.add_argument("--keep-checkpoints", action="store_true", help="also keep OUT/step{N}.ckpt at every epoch")
    p.add_argument("--loss-in-intervals", action="store_true",
                   help="measure each sample's loss in its DEPTH_INTERVAL, not in mm (scenes of any scale weigh alike)")
    p.add_argument("--fp32-stages", type=_stages, default=(), metavar="N[,N]",
                   help="comma-separated stages (1-3) whose 3D U-Net stays fp32 under bf16 (default: those "
                        "whose bf16 gradients ucs-train finds wrong in its check before training, as stage 3's "
                        "are with torch 2.13 on the CPU)")
    return p


#: ucs-train's advice where memory runs out (its options, not ucs-run's).
MEMORY_ADVICE = ("error: out of memory; use a smaller --size or --batch, fewer --views, a smaller --pool "
                 "(--generator world), or fewer --val-scenes")


def _out_of_memory(exc) -> bool:
    """Whether ``exc`` says memory ran out: the host's (MemoryError) or a GPU's (torch's
    OutOfMemoryError)."""
    return isinstance(exc, MemoryError) or type(exc).__name__ == "OutOfMemoryError"


@cli_entry
def main(argv=None):
    try:
        return _main(argv)
    except Exception as exc:
        if not _out_of_memory(exc):
            raise
        import sys

        print(MEMORY_ADVICE, file=sys.stderr)
        return 1


#: Options that only training reads (dest -> the option as written): refused with --validate and
#: --average, which would pass over them without a word.
TRAINING_ONLY = {"steps": "--steps", "batch": "--batch", "steps_per_epoch": "--steps-per-epoch",
                 "scenes": "--scenes", "resume": "--resume", "seed": "--seed", "no_bf16": "--no-bf16",
                 "dtu": "--dtu", "generator": "--generator", "families": "--families", "pool": "--pool",
                 "reuse": "--reuse", "legacy_fraction": "--legacy-fraction", "warmup": "--warmup",
                 "keep_checkpoints": "--keep-checkpoints", "loss_in_intervals": "--loss-in-intervals",
                 "fp32_stages": "--fp32-stages"}
#: Options that --validate reads and --average does not.
VALIDATION_ONLY = {"size": "--size", "views": "--views", "val_scenes": "--val-scenes",
                   "val_families": "--val-families"}


def _check_options_apply(parser, args) -> None:
    """Refuse, with --validate or --average, an option given that the mode does not read (a value
    other than its default): a user asking --validate for --val-families tabletop --steps 5 gets
    what was asked or a refusal, never the defaults without a word."""
    mode = "--validate" if args.validate else "--average" if args.average else None
    if mode is None:
        return
    ignored = dict(TRAINING_ONLY, **(VALIDATION_ONLY if mode == "--average" else {}))
    given = [flag for dest, flag in ignored.items() if getattr(args, dest) != parser.get_default(dest)]
    if given:
        reads = ("OUT, --size, --views, --val-scenes, --val-families, --pair, --pair-downscale and --threads"
                 if mode == "--validate" else "OUT and --threads")
        raise UcsError(f"{', '.join(given)}: {mode} does not read {'it' if len(given) == 1 else 'them'} (training "
                       f"does); it reads {reads}")


#: Options that only some sources of training scenes read: dest -> (the option as written, the
#: sources that read it, what it is). Given with another source, each is refused: it would be
#: passed over without a word.
SOURCE_OPTIONS = {
    **{dest: (flag, {"world"}, "an option of --generator world") for dest, flag in (
        ("families", "--families"), ("val_families", "--val-families"), ("pool", "--pool"), ("reuse", "--reuse"),
        ("legacy_fraction", "--legacy-fraction"))},
    "scenes": ("--scenes", {"planes"}, "an option of the planes generator (the default)"),
    "val_scenes": ("--val-scenes", {"planes", "world"}, "a DTU run validates on nothing while it trains"),
    "size": ("--size", {"planes", "world"}, "DTU's images are trained at their own size"),
}


def _check_source_options(parser, args) -> None:
    """Refuse, in training, an option of another source of scenes than the one trained on
    (``--families ring`` without ``--generator world`` would train on the planes)."""
    if args.validate or args.average:
        return  # their options are _check_options_apply's
    if args.dtu and args.generator != "planes":
        raise UcsError(f"--dtu and --generator {args.generator}: give one source of training scenes")
    source = "dtu" if args.dtu else args.generator
    given = [(flag, why) for dest, (flag, readers, why) in SOURCE_OPTIONS.items()
             if source not in readers and getattr(args, dest) != parser.get_default(dest)]
    if given:
        shown = "--dtu" if args.dtu else f"--generator {args.generator}"
        raise UcsError(f"training with {shown} does not read " + "; ".join(f"{flag} ({why})" for flag, why in given))


def _main(argv=None):
    parser = build_parser()
    args = parser.parse_args(argv)
    w, h = args.size
    if args.validate and args.average:
        raise UcsError("--validate and --average: give one of them (average first, then validate OUT/average.ckpt)")
    _check_options_apply(parser, args)
    if (args.validate or args.average) and args.device != "cpu":
        raise UcsError(f"--device {args.device}: applies to training; --validate and --average run on the CPU")
    if (args.pair or args.pair_downscale != 1) and not args.validate:
        raise UcsError("--pair: applies to --validate (a real pair scored beside the held-out family)")
    if args.pair_downscale != 1 and not args.pair:
        raise UcsError(f"--pair-downscale {args.pair_downscale}: applies to the pairs of --pair DIR; give one")
    if args.validate and not args.out and len(args.validate) > 1 and not os.path.lexists(args.validate[-1]):
        # --validate takes every path after it: OUT written last is taken for a checkpoint
        *ckpts, last = args.validate
        raise UcsError(f"{last}: no such checkpoint file; --validate takes every path after it as a checkpoint "
                       f"(if {last} is where validation.json is to go, give it first: ucs-train {last} --validate "
                       f"{' '.join(ckpts)})")
    if args.render_workers and (args.generator != "world" or args.validate or args.average or args.dtu):
        raise UcsError("--render-workers: applies to training with --generator world (its rendered pool)")
    if args.average:
        from .average import average_checkpoints

        if not args.out:
            raise UcsError("OUT: the output directory is required with --average (it gets average.ckpt)")
        if args.threads:
            import torch

            torch.set_num_threads(args.threads)
        from .train import check_folder_of_ucs_train

        check_folder_of_ucs_train(args.out, "average")  # before it is locked (its lock: a file in it)
        with _folder_lock(args.out, "average"):
            check_folder_of_ucs_train(args.out, "average")
            written = average_checkpoints(args.average, args.out)
        print(f"wrote {written} (mean of {len(args.average)} checkpoints)")
        return 0
    if args.validate:
        from pathlib import Path

        from .data import check_scene_views
        from .validate import main_validate

        check_scene_views(args.views, "a held-out scene")  # before OUT is made or anything is loaded
        if args.val_families and "stereo" in args.val_families and args.views != 2:
            raise UcsError(f"--val-families {','.join(args.val_families)} with --views {args.views}: the stereo "
                           "family is always 2 views (a rectified pair); give --views 2 to score it")
        if args.val_scenes < 1:
            raise UcsError(f"--val-scenes {args.val_scenes}: --validate scores at least 1 held-out scene (of each "
                           "held-out family); give --val-scenes 1 or more")

        if args.threads:
            import torch

            torch.set_num_threads(args.threads)
        from .train import check_folder_of_ucs_train

        if args.out:
            check_folder_of_ucs_train(args.out, "validate")
        with _folder_lock(args.out, "validation") if args.out else contextlib.nullcontext():
            main_validate(args.validate, (w, h), args.val_scenes, views=args.views, pairs=args.pair,
                          pair_downscale=args.pair_downscale, families=args.val_families,
                          out_json=Path(args.out) / "validation.json" if args.out else None)
        return 0
    if not args.out:
        raise UcsError("OUT: the output directory is required unless --validate is given")
    if not args.dtu:  # a DTU tree's pair.txt says how many views it has (checked when it is opened)
        from .data import check_scene_views

        check_scene_views(args.views)  # before any scene is rendered
    _check_source_options(parser, args)
    from dataclasses import replace

    from .train import TrainSettings, check_resume, check_training_out

    check_training_out(args.out, args.resume)  # before the scenes are rendered

    settings = TrainSettings(steps=args.steps, batch=args.batch,
                             steps_per_epoch=args.steps_per_epoch or DEFAULT_STEPS_PER_EPOCH,
                             bf16=not args.no_bf16, seed=args.seed, threads=args.threads,
                             loss_in_intervals=args.loss_in_intervals, keep_checkpoints=args.keep_checkpoints,
                             warmup=args.warmup,
                             fp32_stages=args.fp32_stages, device=args.device)
    from .train import check_device

    check_device(args.device)  # before the scenes are rendered
    record = {}  # the resumed checkpoint's run keys (train.load_resume)
    if args.resume:
        record = check_resume(args.resume, settings)  # a checkpoint that cannot be continued, before the scenes
        recorded = (record.get("settings") or {}).get("steps_per_epoch") if isinstance(record.get("settings"), dict) \
            else None
        if args.steps_per_epoch is None and isinstance(recorded, int) and not isinstance(recorded, bool) \
                and recorded >= 1:
            settings = replace(settings, steps_per_epoch=recorded)  # the run's epochs go on as they were
    return _train_locked(args, settings, record)


def _folder_lock(out, mode: str):
    """OUT's lock for one ``--average`` or ``--validate`` run (``mode``), so that a second such
    run into the same folder is refused instead of racing this one's file; OUT is made if missing,
    and removed again where the run left it empty (refused, failed, interrupted)."""
    from ucsnet_deploy.runtime.outdir import OutputLock, lock_in_folder

    return lock_in_folder(out, OutputLock(out, tool=f"ucs-train-{mode}", what=f"{mode} folder"))


def _train_locked(args, settings, record: dict) -> int:
    """Train into ``args.out`` holding its lock for the run's life (scenes included), so that a
    second run into the same folder is refused instead of mixing its checkpoints with this one's;
    a folder this run made and left empty (refused, failed) is removed."""
    from ucsnet_deploy.runtime.outdir import OutputLock, lock_in_folder

    from .train import check_training_out

    with lock_in_folder(args.out, OutputLock(args.out, tool="ucs-train", what="training output folder")):
        check_training_out(args.out, args.resume)  # again, holding the lock: a run may have finished meanwhile
        return _train(args, settings, record)


def _restored_pool(args, record: dict, families, w: int, h: int):
    """On a resume with ``--generator world``: the checkpoint's pool of scenes where this run can
    render it again (so that it samples what the run that was not stopped sampled), else None,
    saying why the pool starts afresh."""
    if not args.resume:
        return None
    from .data import restorable_pool
    from .train import DATA_STATE_KEY

    state = record.get(DATA_STATE_KEY)
    keys, why = restorable_pool(state, families, w, h, args.pool, args.legacy_fraction)
    if keys is None:
        print(f"note: {args.resume}: {why}; the pool of scenes starts afresh, so the samples differ from those "
              "the run that was not stopped would have drawn")
    else:
        print(f"rendering again the pool of {len(keys)} scenes {args.resume} was trained with")
    return keys


def _say_restored(source, keys) -> None:
    """After the pool is rendered: how much of the checkpoint's came back as it was (a scene that
    no longer renders, or renders otherwise, the generator having changed since)."""
    if not keys:
        return
    gone, changed = len(keys) - source.restored, source.changed
    if gone or changed:
        said = [f"{gone} no longer render (new ones took their places)"] if gone else []
        said += [f"{changed} render otherwise than they did"] if changed else []
        print(f"note: of the {len(keys)} scenes of the checkpoint's pool, {' and '.join(said)}: the generator changed "
              "since, so the samples differ from those the run that was not stopped would have drawn")


def _train(args, settings, record: dict) -> int:
    from .data import DtuSource, SyntheticSource
    from .train import train

    w, h = args.size
    data = {"views": args.views}
    if args.dtu:
        source = DtuSource(args.dtu, views=args.views)
        val = []
        data.update(source="dtu", dtu=str(args.dtu))
    elif args.generator == "world":
        from ucsnet_deploy.synth.world import HELD_OUT_FAMILIES, TRAIN_FAMILIES

        from .data import WorldSource, world_validation_samples

        families = args.families or TRAIN_FAMILIES
        restore = _restored_pool(args, record, families, w, h)
        print(f"rendering a pool of {args.pool} scenes at {w}x{h} ...")
        source = WorldSource(families, width=w, height=h, views=args.views, pool=args.pool,
                             reuse=args.reuse, seed=args.seed, legacy_fraction=args.legacy_fraction, log=print,
                             workers=args.render_workers, restore=restore)
        _say_restored(source, restore)
        val = world_validation_samples(args.val_families or HELD_OUT_FAMILIES,
                                       range(VAL_SEED_BASE, VAL_SEED_BASE + args.val_scenes), w, h, args.views)
        data.update(source="world", size=[w, h], families=list(args.families or TRAIN_FAMILIES), pool=args.pool,
                    reuse=args.reuse, legacy_fraction=args.legacy_fraction,
                    val_families=list(args.val_families or HELD_OUT_FAMILIES), val_scenes=args.val_scenes)
    else:
        print(f"generating {args.scenes} training scenes at {w}x{h} ...")
        source = SyntheticSource(range(TRAIN_SEED_BASE + args.seed * 100_000, TRAIN_SEED_BASE + args.seed * 100_000 + args.scenes),
                                 width=w, height=h, views=args.views, log=print)
        val = SyntheticSource(range(VAL_SEED_BASE, VAL_SEED_BASE + args.val_scenes), width=w, height=h,
                              views=args.views).fixed_samples()
        data.update(source="planes", size=[w, h], scenes=args.scenes, val_scenes=args.val_scenes)
    try:
        last = train(source, args.out, settings, resume=args.resume, val_samples=val, data=data)
    finally:
        if hasattr(source, "close"):
            source.close()  # the render workers, where there are any
    print(f"wrote {last}")
    return 0
