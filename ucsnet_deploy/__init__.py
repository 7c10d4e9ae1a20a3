"""ucsnet-deploy: UCS-Net out of research PyTorch and into production.

The repository's top-level folders are the subpackages: ``models`` (PyTorch network and
checkpoint loading), ``export`` (PyTorch to ONNX and its verification), ``custom_ops`` (the
operators between graphs), ``runtime`` (scan reading, stage chaining, fusion, reports),
``synth`` (synthetic scans with known depth) and ``common`` (errors, configuration, atomic
writes).
"""

__version__ = "0.1.0"
