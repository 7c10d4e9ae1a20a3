"""Inference backends: one module per backend behind one interface (:class:`~.base.Backend`).

The registry below is what ``ucs-run --backend``, ``ucs-bench --backends`` and the Python API
read. A new backend is a new module with a :class:`~.base.Backend` subclass and one line here.
"""

from __future__ import annotations

import importlib

from ucsnet_deploy.common.errors import ExportDirError
from ucsnet_deploy.common.options import Option

from .base import Backend, BackendOptions

#: Backend name to ``module:class``. Modules are imported only when their backend is opened, so
#: an optional runtime (OpenVINO) is needed only by those who choose it.
BACKENDS = {
    # The default: the fastest installed backend that meets fp32 parity (backends/auto.py).
    "auto": "ucsnet_deploy.backends.auto:AutoBackend",
    "onnxruntime": "ucsnet_deploy.backends.onnxruntime:OnnxRuntimeGraphs",
    "openvino": "ucsnet_deploy.backends.openvino:OpenVinoGraphs",
    "portable": "ucsnet_deploy.backends.portable:PortableGraphs",
    "onnxruntime-cuda": "ucsnet_deploy.backends.onnxruntime:OnnxRuntimeCudaGraphs",
    "onnxruntime-tensorrt": "ucsnet_deploy.backends.onnxruntime:OnnxRuntimeTensorrtGraphs",
}


def backend_class(name: str) -> type[Backend]:
    if name not in BACKENDS:
        raise ExportDirError(Option("backend", name), f": expected one of {', '.join(BACKENDS)}")
    module, _, cls = BACKENDS[name].partition(":")
    return getattr(importlib.import_module(module), cls)


def open_backend(name: str, export_dir, options: BackendOptions | None = None, manifest: dict | None = None,
                 **kwargs) -> Backend:
    """The export at ``export_dir`` opened in backend ``name`` with ``options`` (or their fields as
    keywords: ``open_backend("openvino", "export", threads=2, precision="bf16")``)."""
    return backend_class(name)(export_dir, options, manifest, **kwargs)


__all__ = ["BACKENDS", "Backend", "BackendOptions", "backend_class", "open_backend"]
