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
#: A manifest is a few kilobytes; a larger file is not read whole.
MAX_MANIFEST_BYTES = 16 * 2**20


def load_manifest(export_dir) -> dict:
    """``EXPORT_DIR/manifest.json`` read, and checked to be one ucs-export wrote (its ``format``);
    an :class:`ExportDirError` naming the file otherwise. :func:`read_manifest` checks the rest."""
    export_dir = Path(export_dir)
    path = export_dir / MANIFEST_NAME
    if export_dir.is_file():
        raise ExportDirError(f"{export_dir}: a file, not an export directory; a checkpoint is exported first: "
                             f"ucs-export {export_dir} --out EXPORT_DIR, then give EXPORT_DIR")
    if not export_dir.is_dir():
        raise ExportDirError(f"{export_dir}: no such export directory")
    if not path.is_file():
        raise ExportDirError(f"{path}: missing; expected the manifest written by ucs-export")
    try:
        if path.stat().st_size > MAX_MANIFEST_BYTES:
            raise ExportDirError(f"{path}: {path.stat().st_size} bytes; a manifest written by ucs-export has a few "
                                 f"kilobytes (at most {MAX_MANIFEST_BYTES // 2**20} MiB are read)")
        manifest = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError) as exc:
        raise ExportDirError(f"{path}: cannot read ({exc})") from None
    except json.JSONDecodeError as exc:
        raise ExportDirError(f"{path}:{exc.lineno}: not valid JSON ({exc.msg})") from None
    except ValueError as exc:  # an integer too long for Python to convert
        raise ExportDirError(f"{path}: not a manifest written by ucs-export ({exc})") from None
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
    version = manifest.get("format_version")
    if type(version) is not int or version != FORMAT_VERSION:  # noqa: E721 (true is not 1 here)
        raise ExportDirError(f"{path}: key 'format_version': expected {FORMAT_VERSION}, got {version!r}")
    for key in ("model", "graphs"):
        if not isinstance(manifest.get(key), dict):
            raise ExportDirError(f"{path}: key {key!r}: missing or not an object")
    # Every setting the exporter writes: a missing one would be filled in with a default that need
    # not be what the graphs were exported with.
    missing = [k for k in UCSNetConfig().to_dict() if k not in manifest["model"]]
    if missing:
        raise ExportDirError(f"{path}: key 'model.{missing[0]}': missing; the exporter writes every setting of "
                             f"the configuration ({len(missing)} missing: {', '.join(missing[:5])})")
    try:
        UCSNetConfig.from_dict(manifest["model"]).validate()
    except (TypeError, ValueError, OverflowError, UcsError) as exc:
        raise ExportDirError(f"{path}: key 'model': {exc}") from None
    for name in GRAPH_NAMES:
        g = manifest["graphs"].get(name)
        if not isinstance(g, dict) or not isinstance(g.get("file"), str) or not isinstance(g.get("sha256"), str):
            raise ExportDirError(f"{path}: key 'graphs.{name}': expected an object with 'file' and 'sha256'")
        f = file_in_export(export_dir, g["file"], f"graphs.{name}.file")
        if check_files:
            check_file(f, g["sha256"], f"the manifest names graph {name!r} in this file", "the manifest")
    return manifest


def file_in_export(export_dir, name, key: str) -> Path:
    """``EXPORT_DIR/name`` for the manifest's key ``key``; refused where the name is not a file
    name inside the export folder (absolute, ``..`` out of it, a NUL)."""
    export_dir = Path(export_dir)
    path = export_dir / MANIFEST_NAME
    inside = False
    if isinstance(name, str) and "\x00" not in name and not Path(name).is_absolute():
        try:
            inside = (export_dir / name).resolve().is_relative_to(export_dir.resolve())
        except (OSError, RuntimeError, ValueError):  # a link loop
            inside = False
    if not inside:
        raise ExportDirError(f"{path}: key {key!r}: {name!r:.120} is not a file name inside the export folder")
    return export_dir / name


def check_file(f: Path, sha256, missing: str, named_by: str) -> None:
    """``f`` exists and has the sha256 the manifest gives for it."""
    if not f.is_file():
        raise ExportDirError(f"{f}: missing; {missing}")
    check_digest(f, sha256_file(f), sha256, named_by)


def check_digest(f: Path, digest: str, sha256, named_by: str) -> None:
    """``digest`` (of ``f``'s bytes) is the sha256 ``named_by`` gives for ``f``."""
    if digest != sha256:
        raise ExportDirError(f"{f}: does not match {named_by} (sha256 {digest[:12]}..., it says "
                             f"{str(sha256)[:12]}...): truncated, modified or from another export")


def portable_graph(manifest: dict, export_dir, check_files: bool = True) -> Path:
    """The portable graph ``ucsnet.onnx`` the manifest's ``portable`` section names, checked as
    the other graphs are (a file inside the export, its sha256)."""
    section = manifest.get("portable")
    if not isinstance(section, dict) or not isinstance(section.get("file"), str):
        raise ExportDirError(f"{Path(export_dir) / MANIFEST_NAME}: key 'portable': missing; this export has no "
                             "portable graph (export again with ucs-export --portable)")
    graph = file_in_export(export_dir, section["file"], "portable.file")
    if check_files:
        check_file(graph, section.get("sha256"), "the manifest names the portable graph in this file",
                   "the manifest's key 'portable.sha256'")
    return graph


def manifest_config(manifest: dict) -> UCSNetConfig:
    return UCSNetConfig.from_dict(manifest["model"]).validate()
