"""An export directory as the backends read it: its manifest, the manifest's sha256, the configuration."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from ucsnet_deploy.common.config import UCSNetConfig
from ucsnet_deploy.common.errors import ExportDirError
from ucsnet_deploy.common.fsutil import sha256_file
from ucsnet_deploy.common.manifest import GRAPH_NAMES, MANIFEST_NAME, manifest_config, read_manifest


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
        manifest = read_manifest(export_dir)
        digest = sha256_file(export_dir / MANIFEST_NAME)
    else:
        digest = None
    info = ExportInfo(export_dir, manifest, digest, manifest_config(manifest))
    if digest is not None:
        check_graph_shapes(info)
    return info


def _graph(path):
    import onnx

    return onnx.load(str(path), load_external_data=False)


def _static_dims(model, input_name):
    for inp in model.graph.input:
        if inp.name == input_name:
            return [d.dim_value if d.HasField("dim_value") else None for d in inp.type.tensor_type.shape.dim]
    return None


def check_graph_shapes(info: ExportInfo) -> None:
    """The manifest's files, opset, planes and channels must be the graphs': a manifest edited by
    hand (or from another export) would otherwise fail inside the runtime, or silently mislead it."""
    cfg, path = info.config, info.export_dir / MANIFEST_NAME
    graphs = {name: _graph(info.graph_path(name)) for name in GRAPH_NAMES}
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
        if planes is not None and planes != cfg.planes[s]:
            raise ExportDirError(f"{path}: key 'model.planes': says {cfg.planes[s]} planes for {name}, but "
                                 f"{info.graph_path(name).name} takes {planes}")
        if channels is not None and channels != cfg.feature_channels[s]:
            raise ExportDirError(f"{path}: key 'model.feature_channels': says {cfg.feature_channels[s]} for {name}, "
                                 f"but {info.graph_path(name).name} takes {channels}")
