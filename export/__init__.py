"""PyTorch to ONNX and its verification (needs the ``export`` extra: torch, onnxscript)."""


def export_checkpoint(*args, **kwargs):
    from .exporter import export_checkpoint as _export

    return _export(*args, **kwargs)


__all__ = ["export_checkpoint"]
