"""Command-line options about backends, shared by ``ucs-run`` and ``ucs-bench`` (one definition)."""

from __future__ import annotations

from . import BACKENDS
from .base import BackendOptions

PRECISIONS = ("fp32", "bf16", "fp16")


def add_backend_arguments(parser, backend: bool = True) -> None:
    """``--backend`` (unless ``backend`` is False), ``--precision``, ``--keep-buffers``, ``--providers``, ``--threads``."""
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
    g.add_argument("--keep-buffers", action="store_true",
                   help="openvino: keep each graph's intermediate buffers between calls (about 15 %% faster per "
                        "view; the process then holds every stage's working memory at once). Default: off")
    g.add_argument("--providers", nargs="+", default=None,
                   help="onnxruntime execution providers in order, e.g. CUDAExecutionProvider CPUExecutionProvider "
                        "(default: the backend's own, CPUExecutionProvider for onnxruntime)")
    g.add_argument("--threads", type=int, default=None,
                   help="threads for the backend and the kernels (default: all cores)")


def backend_options(args) -> BackendOptions:
    return BackendOptions(providers=tuple(args.providers) if args.providers else None, threads=args.threads,
                          precision=args.precision, keep_buffers=args.keep_buffers)
