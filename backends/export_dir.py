"""An export directory as the backends read it: its manifest, the manifest's sha256, the configuration."""

from __future__ import annotations

import functools
import hashlib
from dataclasses import dataclass
from pathlib import Path

from ucsnet_deploy.common.config import UCSNetConfig
from ucsnet_deploy.common.errors import ExportDirError, UcsError
from ucsnet_deploy.common.fsutil import sha256_file, write_bytes_atomic
from ucsnet_deploy.common.manifest import GRAPH_NAMES, MANIFEST_NAME, check_digest, manifest_config, read_manifest


@dataclass(frozen=True)
class ExportInfo:
    export_dir: Path
    manifest: dict
    #: None for the exporter's own manifest, before it is written.
    manifest_sha256: str | None
    config: UCSNetConfig

    def graph_path(self, name: str) -> Path:
        return self.export_dir / self.manifest["graphs"][name]["file"]


def read_export(export_dir, manifest: dict | None = None) -> ExportInfo:
    """The export at ``export_dir``, its manifest checked (graphs' sha256 included); ``manifest``
    given: the exporter's own, before it is written (then no manifest sha256 and no checks)."""
    export_dir = Path(export_dir)
    if manifest is None:
        before = sha256_file(export_dir / MANIFEST_NAME) if (export_dir / MANIFEST_NAME).is_file() else None
        manifest = read_manifest(export_dir)
        digest = sha256_file(export_dir / MANIFEST_NAME)
    else:
        before = digest = None
    info = ExportInfo(export_dir, manifest, digest, manifest_config(manifest))
    if digest is not None:
        # Recorded only where the bytes read are the bytes hashed (not replaced while being read).
        check_graph_shapes(info, record=before == digest)
    return info


def _graph(path, sha256: str | None = None):
    """The graph at ``path``; with ``sha256``, parsed from the very bytes checked to have it."""
    import onnx

    try:
        data = Path(path).read_bytes()
    except OSError as exc:
        raise ExportDirError(f"{path}: cannot read ({exc.strerror or exc})") from None
    if sha256 is not None:
        check_digest(path, hashlib.sha256(data).hexdigest(), sha256, "the manifest")
    try:
        return onnx.load_model_from_string(data)
    except Exception as exc:  # protobuf's DecodeError and whatever else bytes that are no graph raise
        raise ExportDirError(f"{path}: not an ONNX graph ({type(exc).__name__}: {str(exc)[:120]}); truncated, "
                             "corrupt or not written by ucs-export") from None


def graph_interval_scale(model) -> float | None:
    """The lambda a stage graph computes its ``interval`` output with (``interval = lambda *
    sigma``, a Mul by a one-element constant, as ucs-export writes it), or ``None`` where the
    graph is not built that way."""
    from onnx import numpy_helper

    graph = model.graph
    made_by = {out: node for node in graph.node for out in node.output}
    node = made_by.get("interval")
    while node is not None and node.op_type == "Identity":
        node = made_by.get(node.input[0])
    if node is None or node.op_type != "Mul":
        return None
    constants = {i.name: i for i in graph.initializer}
    constants.update({n.output[0]: a.t for n in graph.node if n.op_type == "Constant" for a in n.attribute
                      if a.name == "value"})
    values = [numpy_helper.to_array(constants[i]) for i in node.input if i in constants]
    if len(values) != 1 or values[0].size != 1:
        return None
    return float(values[0].reshape(()))


def _static_dims(model, input_name):
    for inp in model.graph.input:
        if inp.name == input_name:
            return [d.dim_value if d.HasField("dim_value") else None for d in inp.type.tensor_type.shape.dim]
    return None


@functools.lru_cache(maxsize=None)
def _code_digest() -> str | None:
    """A digest of what the check's verdict is computed by: this module, the configuration and
    manifest modules it reads the manifest with, and the onnx package's version (read from its
    metadata, without importing it); None where a source cannot be read (then no record)."""
    from importlib import metadata

    from ucsnet_deploy.common import config, manifest

    h = hashlib.sha256()
    try:
        for module_file in (__file__, config.__file__, manifest.__file__):
            h.update(Path(module_file).read_bytes())
        h.update(metadata.version("onnx").encode())
    except (OSError, TypeError, metadata.PackageNotFoundError):
        return None
    return h.hexdigest()[:16]


def _checked_marker(info: ExportInfo) -> Path | None:
    """The per-user cache's record (``backends/cache.py``, kind ``checked``) that this manifest,
    byte for byte, passed :func:`check_graph_shapes` under this code (:func:`_code_digest`);
    None where caching is off. The verdict depends on nothing else: the manifest names each graph
    by its sha256, and the check parses each graph from the bytes it found to have it, so the
    same manifest means the same graphs. Reading the graphs needs the onnx package, whose import
    alone takes 1.7-2.2 s of every run's start on two cores (its ml_dtypes extension); with the
    record a later process skips both."""
    from ucsnet_deploy.backends.cache import cache_dir

    code = _code_digest()
    folder = cache_dir("checked") if code is not None else None
    if folder is None or info.manifest_sha256 is None:
        return None
    return folder / f"{info.manifest_sha256}-{code}"


def check_graph_shapes(info: ExportInfo, record: bool = True) -> None:
    """The manifest's files, opset, planes and channels must be the graphs': a manifest edited by
    hand (or from another export) would otherwise fail inside the runtime, or silently mislead it.
    A manifest that passed once (recorded in the per-user cache) is not checked again;
    ``record=False``: a pass is not recorded."""
    marker = _checked_marker(info)
    if marker is not None and marker.is_file():
        return
    _check_graph_shapes(info)
    if marker is not None and record:
        try:
            write_bytes_atomic(marker, f"{info.export_dir / MANIFEST_NAME}\n".encode("utf-8", "surrogateescape"))
        except (OSError, UcsError):  # a cache that cannot be written: the check runs again next time
            pass


def _check_graph_shapes(info: ExportInfo) -> None:
    cfg, path = info.config, info.export_dir / MANIFEST_NAME
    graphs = {name: _graph(info.graph_path(name), info.manifest["graphs"][name]["sha256"]) for name in GRAPH_NAMES}
    opset = info.manifest.get("opset")
    for name, graph in graphs.items():
        written = next((o.version for o in graph.opset_import if o.domain in ("", "ai.onnx")), None)
        if opset is not None and written != opset:
            raise ExportDirError(f"{path}: key 'opset': says {opset!r}, but {info.graph_path(name).name} imports "
                                 f"opset {written}")
    for s, name in enumerate(("stage1", "stage2", "stage3")):
        dims = _static_dims(graphs[name], "cost_volume")
        if dims is None or len(dims) != 5:
            raise ExportDirError(f"{info.graph_path(name)}: has no 5-dimensional input 'cost_volume': not a stage "
                                 "graph of ucs-export")
        channels, planes = dims[1], dims[2]
        # The regression runs in the graph (onnxruntime) or beside it with the manifest's lambda
        # (OpenVINO, reduced precision): the two must be one.
        baked = graph_interval_scale(graphs[name])
        if baked is not None and abs(baked - cfg.interval_scale) > 1e-6 * cfg.interval_scale:
            raise ExportDirError(f"{path}: key 'model.interval_scale': says {cfg.interval_scale:g}, but "
                                 f"{info.graph_path(name).name} computes its intervals with {baked:g}")
        if planes is not None and planes != cfg.planes[s]:
            raise ExportDirError(f"{path}: key 'model.planes': says {cfg.planes[s]} planes for {name}, but "
                                 f"{info.graph_path(name).name} takes {planes}")
        if channels is not None and channels != cfg.feature_channels[s]:
            raise ExportDirError(f"{path}: key 'model.feature_channels': says {cfg.feature_channels[s]} for {name}, "
                                 f"but {info.graph_path(name).name} takes {channels}")
