"""``--backend auto`` (the default): the fastest installed backend that meets fp32 parity.

The order, fastest first, as measured at 640x480 with 5 views on two cores (per view, fp32,
``ucs-bench``): an onnxruntime GPU provider where one is installed; OpenVINO on the CPU (1.24 s,
its depth equal to onnxruntime's within the parity tests' tolerance); onnxruntime on the CPU
(2.53 s).
Reduced precision (``--precision bf16``/``fp16``) runs on OpenVINO only, so it picks that, and
is refused, not quietly run in fp32, where OpenVINO cannot be imported. ``--keep-buffers``
belongs to OpenVINO and ``--providers`` to onnxruntime: each picks its backend.

The backend opened is the chosen one itself (``name`` says which, so a run recorded with
``--backend auto`` matches one with that backend named); its :meth:`~.base.Backend.describe`
adds ``requested: "auto"``, ``chosen`` and ``why``.
"""

from __future__ import annotations

import importlib

from ucsnet_deploy.common.errors import ExportDirError
from ucsnet_deploy.common.options import Option, run_flag

from .base import Backend, BackendOptions

#: GPU backends in the order auto prefers them (the first one whose provider onnxruntime has).
GPU_BACKENDS = ("onnxruntime-cuda", "onnxruntime-tensorrt")


def openvino_import_error() -> str | None:
    """Why OpenVINO cannot be used here (the import's error), or None where it can."""
    try:
        importlib.import_module("openvino")
    except ImportError as exc:
        return str(exc).splitlines()[0] if str(exc) else type(exc).__name__
    return None


def choose_backend(options: BackendOptions, available_providers=None) -> tuple[str, str]:
    """``(backend name, why)`` for ``options``; ``available_providers``: onnxruntime's (asked
    where not given). Refuses, naming the option, what no installed backend can honour."""
    from . import backend_class
    from .onnxruntime import available_providers as ort_providers

    if options.providers:
        return "onnxruntime", "--providers names onnxruntime execution providers"
    missing = openvino_import_error()
    if options.precision != "fp32" or options.keep_buffers is not None:
        option = (Option("precision", options.precision) if options.precision != "fp32"
                  else Option("keep_buffers", options.keep_buffers))
        if missing:
            raise ExportDirError(option, ": only the openvino backend offers it, and OpenVINO cannot be imported "
                                 f"here ({missing}); pip install openvino, or leave out ", option)
        return "openvino", f"{run_flag(option)} runs on OpenVINO only"
    providers = ort_providers() if available_providers is None else list(available_providers)
    for name in GPU_BACKENDS:
        provider = backend_class(name).default_providers[0]
        if provider in providers:
            return name, f"onnxruntime has {provider}: the graphs run on the GPU"
    if not missing:
        return "openvino", ("fastest installed CPU backend: OpenVINO compiles each graph for the scan's shapes "
                            "(fp32, the same depth as onnxruntime within the parity tolerance)")
    return "onnxruntime", f"OpenVINO cannot be imported ({missing}): onnxruntime on the CPU"


class AutoBackend(Backend):
    """Opening it opens the backend :func:`choose_backend` picks and returns that (see the module)."""

    name = "auto"
    precisions = ("fp32", "bf16", "fp16")

    @classmethod
    def check_options(cls, options: BackendOptions) -> None:
        """What auto cannot know before choosing; the chosen backend checks the rest."""
        if options.precision not in cls.precisions:
            raise ExportDirError(Option("precision", options.precision),
                                 f": expected one of {', '.join(cls.precisions)}")

    def __new__(cls, export_dir, options: BackendOptions | None = None, manifest: dict | None = None, **kwargs):
        from . import backend_class

        options = BackendOptions.of(options, kwargs)
        cls.check_options(options)
        name, why = choose_backend(options)
        backend = backend_class(name)(export_dir, options, manifest)
        backend.choice = {"requested": "auto", "chosen": name, "why": why}
        return backend
