"""The export manifest: what a runtime needs to chain the graphs, and nothing it must guess."""

from __future__ import annotations

import json
from pathlib import Path

from .config import UCSNetConfig
from .errors import ExportDirError, UcsError
from .fsutil import sha256_file

MANIFEST_NAME = "manifest.json"
FORMAT = "ucsnet-deploy/export"
FORMAT_VERSION = 1
GRAPH_NAMES = ("feature", "stage1", "stage2", "stage3")


def load_manifest(export_dir) -> dict:
    """``EXPORT_DIR/manifest.json`` read, and checked to be one ucs-export wrote (its ``format``);
    an :class:`ExportDirError` naming the file otherwise. :func:`read_manifest` checks the rest."""
    export_dir = Path(export_dir)
    path = export_dir / MANIFEST_NAME
    if not export_dir.is_dir():
        raise ExportDirError(f"{export_dir}: no such export directory")
    if not path.is_file():
        raise ExportDirError(f"{path}: missing; expected the manifest written by ucs-export")
    try:
        manifest = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError) as exc:
        raise ExportDirError(f"{path}: cannot read ({exc})") from None
    except json.JSONDecodeError as exc:
        raise ExportDirError(f"{path}:{exc.lineno}: not valid JSON ({exc.msg})") from None
    except RecursionError:
        raise ExportDirError(f"{path}: nested too deeply to be a manifest written by ucs-export") from None
    if not isinstance(manifest, dict) or manifest.get("format") != FORMAT:
        raise ExportDirError(f"{path}: key 'format': expected {FORMAT!r}, got {manifest.get('format') if isinstance(manifest, dict) else type(manifest).__name__!r}")
    return manifest


def read_manifest(export_dir, check_files: bool = True) -> dict:
    """Read and check ``EXPORT_DIR/manifest.json``; with ``check_files`` every graph's sha256 too."""
    export_dir = Path(export_dir)
    path = export_dir / MANIFEST_NAME
    manifest = load_manifest(export_dir)
    if manifest.get("format_version") != FORMAT_VERSION:
        raise ExportDirError(f"{path}: key 'format_version': expected {FORMAT_VERSION}, got {manifest.get('format_version')!r}")
    for key in ("model", "graphs"):
        if not isinstance(manifest.get(key), dict):
            raise ExportDirError(f"{path}: key {key!r}: missing or not an object")
    try:
        UCSNetConfig.from_dict(manifest["model"]).validate()
    except (TypeError, ValueError, UcsError) as exc:
        raise ExportDirError(f"{path}: key 'model': {exc}") from None
    for name in GRAPH_NAMES:
        g = manifest["graphs"].get(name)
        if not isinstance(g, dict) or not isinstance(g.get("file"), str) or not isinstance(g.get("sha256"), str):
            raise ExportDirError(f"{path}: key 'graphs.{name}': expected an object with 'file' and 'sha256'")
        f = export_dir / g["file"]
        if Path(g["file"]).is_absolute() or not f.resolve().is_relative_to(export_dir.resolve()):
            raise ExportDirError(f"{path}: key 'graphs.{name}.file': {g['file']!r} lies outside the export "
                                 "folder; expected a file name in it")
        if not check_files:
            continue
        if not f.is_file():
            raise ExportDirError(f"{f}: missing; the manifest names graph {name!r} in this file")
        digest = sha256_file(f)
        if digest != g["sha256"]:
            raise ExportDirError(
                f"{f}: does not match the manifest (sha256 {digest[:12]}..., manifest says "
                f"{g['sha256'][:12]}...): truncated, modified or from another export"
            )
    return manifest


def manifest_config(manifest: dict) -> UCSNetConfig:
    return UCSNetConfig.from_dict(manifest["model"]).validate()
