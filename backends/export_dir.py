"""An export directory as the backends read it: its manifest, the manifest's sha256, the configuration."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from ucsnet_deploy.common.config import UCSNetConfig
from ucsnet_deploy.common.fsutil import sha256_file
from ucsnet_deploy.common.manifest import MANIFEST_NAME, manifest_config, read_manifest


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
    return ExportInfo(export_dir, manifest, digest, manifest_config(manifest))
