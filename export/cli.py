"""``ucs-export CHECKPOINT --out DIR``: a thin layer over :func:`export_checkpoint`."""

from __future__ import annotations

import argparse

from ucsnet_deploy.common.config import SAMPLING_CONVENTIONS, UCSNetConfig
from ucsnet_deploy.backends.base import MAX_THREADS
from ucsnet_deploy.common.cliargs import make_parser, number_type
from ucsnet_deploy.common.errors import UcsError, cli_entry

from .graphs import DEFAULT_OPSET


def _int_list(text):
    try:
        return tuple(int(x) for x in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated integers, got {text!r}") from None


def build_parser():
    defaults = UCSNetConfig()
    p = make_parser(
        "ucs-export",
        "Export a UCS-Net checkpoint to ONNX: feature.onnx, stage1-3.onnx and manifest.json, "
                    "verified against PyTorch.")
    p.add_argument("checkpoint", help="checkpoint file: the official {'model': state_dict} format, "
                                      "a bare state_dict, or DataParallel ('module.') keys")
    p.add_argument("--out", required=True, help="export directory (replaced as a whole on success)")
    p.add_argument("--planes", type=_int_list, default=None,
                   help="planes per stage, multiples of 8 (default: what the checkpoint records, else the "
                        f"published {','.join(map(str, defaults.planes))})")
    p.add_argument("--lambda", dest="interval_scale", type=float, default=None,
                   help="interval scale lambda (default: what the checkpoint records, as the bundled weights "
                        f"do, else the published {defaults.interval_scale})")
    p.add_argument("--sampling", choices=SAMPLING_CONVENTIONS, default=None,
                   help=f"warp sampling convention (default: the published weights', {defaults.sampling})")
    p.add_argument("--opset", type=int, default=DEFAULT_OPSET, help="ONNX opset")
    p.add_argument("--no-verify", action="store_true", help="skip verification against PyTorch")
    p.add_argument("--trust-checkpoint", action="store_true",
                   help="allow a checkpoint that needs code execution to load (only for files you trust)")
    p.add_argument("--threads", type=number_type(int, minimum=1, maximum=MAX_THREADS), default=None, help="threads for verification, onnxruntime's and the PyTorch reference's (default: "
                        "their own choice)")
    p.add_argument("--jobs", type=number_type(int, minimum=1, maximum=64), default=None,
                   help="graphs traced at once, each in a process of its own (default: one per core, at most "
                        "5; 1: one after the other in this process); the files written are the same")
    p.add_argument("--portable", action="store_true",
                   help="also write ucsnet.onnx: the whole network, warp, variance and hypotheses "
                        "included, in standard ONNX operators for any runtime (inputs: images, per-stage "
                        "relative projections, depth range; see the manifest's 'portable' section), and "
                        "ucsnet_functions.onnx (the custom operators as ONNX functions)")
    return p


@cli_entry
def main(argv=None):
    args = build_parser().parse_args(argv)
    given = {"planes": tuple(args.planes) if args.planes is not None else None,
             "interval_scale": args.interval_scale, "sampling": args.sampling}
    try:
        UCSNetConfig(**{k: v for k, v in given.items() if v is not None}).validate()
    except UcsError as exc:
        raise UcsError(f"options: {exc}") from None
    from .exporter import export_checkpoint

    manifest = export_checkpoint(args.checkpoint, args.out, settings=given, opset=args.opset,
                                 verify=not args.no_verify, trust_checkpoint=args.trust_checkpoint,
                                 threads=args.threads, portable=args.portable, jobs=args.jobs)
    files = [g["file"] for g in manifest["graphs"].values()]
    if manifest.get("portable"):
        files += [manifest["portable"]["file"], manifest["portable"]["functions"]["file"]]
    print(f"wrote {args.out}: {', '.join(files)}, manifest.json")
    return 0
