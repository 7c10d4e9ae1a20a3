"""``ucs-demo``: generate a held-out scene, export the bundled checkpoint, run it, evaluate it."""

from __future__ import annotations

import time
from pathlib import Path

from ucsnet_deploy.backends.base import MAX_THREADS
from ucsnet_deploy.common.cliargs import make_parser, number_type, size_type
from ucsnet_deploy.common.config import UCSNetConfig
from ucsnet_deploy.common.errors import UcsError, cli_entry
from ucsnet_deploy.common.fsutil import check_apart
from ucsnet_deploy.synth.cli import check_size
from ucsnet_deploy.synth.seeds import HELD_OUT_SEED


def build_parser():
    p = make_parser("ucs-demo", "Generate a held-out scene, export the bundled checkpoint, run it, evaluate it.")
    p.add_argument("--out", default="demo_out", help="where everything is written")
    p.add_argument("--checkpoint", default=None, help="checkpoint to demo (default: the bundled one)")
    p.add_argument("--seed", type=number_type(int, minimum=0), default=HELD_OUT_SEED,
                   help="scene seed (default: held out from training)")
    p.add_argument("--size", type=size_type(), default=(640, 480), help="scene size WIDTHxHEIGHT")
    p.add_argument("--views", type=number_type(int, minimum=2), default=5,
                   help="views of the scene, each a reference view")
    p.add_argument("--threads", type=number_type(int, minimum=1, maximum=MAX_THREADS), default=None,
                   help="threads (default: all cores)")
    return p


@cli_entry
def main(argv=None):
    args = build_parser().parse_args(argv)
    from ucsnet_deploy.export.exporter import export_checkpoint
    from ucsnet_deploy.runtime.evaluate import evaluate_run, format_table, write_json
    from ucsnet_deploy.runtime.fusion import FusionSettings
    from ucsnet_deploy.runtime.run import RunOptions, run_scans
    from ucsnet_deploy.backends import BackendOptions
    from ucsnet_deploy.models.bundled import bundled_checkpoint
    from ucsnet_deploy.runtime.points_eval import evaluate_points, format_points_table
    from ucsnet_deploy.web.html_report import write_html_report
    from ucsnet_deploy.synth.scene import synthesize

    ckpt = Path(args.checkpoint) if args.checkpoint else bundled_checkpoint()
    if not ckpt.is_file():
        raise UcsError(f"{ckpt}: checkpoint not found")
    w, h = args.size
    # What the network takes (sides a multiple of 32 after the published resize), checked before
    # any work, and what ucs-synth renders.
    check_size(w, h, UCSNetConfig().size_multiple)
    out = Path(args.out)
    for part in ("scene", "export", "run"):  # each replaced as a whole below
        check_apart(out / part, {"--checkpoint": ckpt}, "--out")
    read = _check_before_work(out, ckpt)
    t0 = time.perf_counter()
    scene_dir = out / "scene"
    print(f"[1/4] generating held-out scene (seed {args.seed}, {w}x{h}, {args.views} views) -> {scene_dir}")
    synthesize(scene_dir, seed=args.seed, views=args.views, width=w, height=h, cloud=True)
    export_dir = out / "export"
    print(f"[2/4] exporting {ckpt.name} -> {export_dir}")
    export_checkpoint(ckpt, export_dir, threads=args.threads, log=lambda m: print("      " + m), read=read,
                      jobs=None)  # the graphs traced side by side, one process per core
    del read
    run_dir = out / "run"
    print(f"[3/4] ucs-run with fusion -> {run_dir}")
    # ucs-run's default backend (auto: the fastest installed that meets fp32 parity; the report says which).
    # A point is kept where 2 sources agree (ucs-run's default), or the one there is with 2 views.
    fusion = FusionSettings(min_consistent=min(FusionSettings().min_consistent, args.views - 1))
    run_scans(scene_dir, export_dir, run_dir, RunOptions(views=args.views, fuse=True, overwrite=True, fusion=fusion),
              backend="auto", backend_options=BackendOptions(threads=args.threads),
              command_line=["ucs-demo", *(argv or [])])
    scan_out = run_dir / scene_dir.name
    print("[4/4] evaluating against the generated ground truth")
    result = evaluate_run(scan_out, scene_dir, units="mm")  # the generated scenes are in millimetres
    print(format_table(result))
    try:
        result["points"] = evaluate_points(scan_out, scene_dir / "gt_points.ply", max_dist=20.0)
        print(format_points_table(result))
    except UcsError as exc:  # scipy (the eval extra) is optional
        print(f"      point-cloud metrics skipped: {exc}")
    write_json(scan_out / "eval.json", result)
    write_html_report(scan_out)
    print(f"\ndone in {time.perf_counter() - t0:.0f} s")
    print(f"  depth maps:  {scan_out / 'depth'}")
    print(f"  previews:    {scan_out / 'preview'}")
    print(f"  point cloud: {scan_out / 'fused.ply'}")
    print(f"  report:      {scan_out / 'report.html'} (open it in a browser), {scan_out / 'report.json'}, "
          f"metrics: {scan_out / 'eval.json'}")
    return 0


def _check_before_work(out: Path, ckpt: Path):
    """What the later steps would refuse, refused before the scene is generated: a part of OUT
    that is not a previous output of its step (someone's files would be deleted), and a
    checkpoint that cannot be read or does not fit the network. Returns the checkpoint object
    read, for the export to take instead of reading the file again."""
    from ucsnet_deploy.common.fsutil import check_replaceable
    from ucsnet_deploy.export.exporter import REPLACE_RULE as EXPORT_RULE
    from ucsnet_deploy.models.checkpoint import model_from, read_checkpoint
    from ucsnet_deploy.runtime.outdir import check_output
    from ucsnet_deploy.synth.scene import REPLACE_RULE as SCENE_RULE

    check_replaceable(out / "scene", **SCENE_RULE)
    check_replaceable(out / "export", **EXPORT_RULE)
    check_output(out / "run" / "scene")
    read = read_checkpoint(ckpt)
    model_from(read, ckpt)  # fits the network (what the export builds from it)
    return read
