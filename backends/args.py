"""Command-line options about backends, shared by ``ucs-run`` and ``ucs-bench`` (one definition)."""

from __future__ import annotations

from . import BACKENDS
from .base import BackendOptions

PRECISIONS = ("fp32", "bf16", "fp16")


def add_backend_arguments(parser, backend: bool = True) -> None:
    """``--backend`` (unless ``backend`` is False), ``--precision``, ``--keep-buffers`` or
    ``--release-buffers``, ``--providers``, ``--threads``."""
    g = parser.add_argument_group("backend")
    if backend:
        g.add_argument("--backend", default="auto", choices=list(BACKENDS),
                       help="inference backend (default %(default)s: the fastest installed one that meets fp32 "
                            "parity, an onnxruntime GPU provider where there is one, else OpenVINO, else onnxruntime "
                            "on the CPU; the report says which and why. portable runs the export's ucsnet.onnx end "
                            "to end, written by ucs-export --portable)")
    g.add_argument("--precision", default="fp32", choices=PRECISIONS,
                   help="precision of the convolution networks (default %(default)s; bf16 and fp16 run on OpenVINO, "
                        "which auto then picks; the warp, variance and depth regression stay fp32). Recorded in "
                        "the report")
    buffers = g.add_mutually_exclusive_group()
    buffers.add_argument("--keep-buffers", dest="keep_buffers", action="store_const", const=True, default=None,
                         help="openvino: keep each graph's intermediate buffers between calls (about 20 %% faster "
                              "per view in fp32; the process then holds every stage's working memory at once). "
                              "Default: kept with --precision bf16 or fp16, given back in fp32")
    buffers.add_argument("--release-buffers", dest="keep_buffers", action="store_const", const=False,
                         help="openvino: give each graph's intermediate buffers back after every call, also with "
                              "--precision bf16 or fp16 (less memory, slower)")
    g.add_argument("--providers", nargs="+", default=None,
                   help="onnxruntime execution providers in order, e.g. CUDAExecutionProvider CPUExecutionProvider "
                        "(default: the backend's own, CPUExecutionProvider for onnxruntime)")
    g.add_argument("--threads", type=int, default=None,
                   help="threads for the backend and the kernels (default: all cores)")


def backend_options(args) -> BackendOptions:
    return BackendOptions(providers=tuple(args.providers) if args.providers else None, threads=args.threads,
                          precision=args.precision, keep_buffers=args.keep_buffers)
