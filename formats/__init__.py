"""File formats: scans, depth maps, point clouds. Leaves that the pipeline imports, never the
other way round.

The registry below lists the scan formats; :func:`open_scan` asks each, in order, whether a
directory is one of its scans. A new format is a new module with ``detect(path)`` and
``open_scan(path, strict)`` returning a :class:`~.base.Scan`, plus one line here.
"""

from __future__ import annotations

import importlib
from pathlib import Path

from ucsnet_deploy.common.errors import ScanError

from .base import Camera, Scan, select_sources

#: Scan formats by name: the module that reads each (``detect``, ``open_scan``), tried in order.
SCAN_FORMATS = {
    "mvsnet": "ucsnet_deploy.formats.mvsnet",
    "colmap": "ucsnet_deploy.formats.colmap_workspace",
}


def _format_modules():
    return [(name, importlib.import_module(mod)) for name, mod in SCAN_FORMATS.items()]


def scan_format(path) -> str | None:
    """The name of the format ``path`` is a scan in, or None."""
    for name, mod in _format_modules():
        if mod.detect(Path(path)):
            return name
    return None


def open_scan(path, strict: bool = True) -> Scan:
    """The scan at ``path`` in whichever registered format it is.

    ``strict=False``: a view whose files are missing is recorded in ``Scan.missing`` instead of
    stopping the scan, so that the other views can still be processed.
    """
    root = Path(path)
    if not root.is_dir():
        raise ScanError(f"{root}: no such directory")
    # ``.`` and ``..`` become real names: a scan's name is its output folder's.
    root = root.resolve()
    name = scan_format(root)
    if name is None:
        raise ScanError(f"{root}: not a scan in any known format ({', '.join(SCAN_FORMATS)}); "
                        "an MVSNet scan has pair.txt, images/ and cams/; a COLMAP workspace has "
                        "images/ and sparse/")
    return importlib.import_module(SCAN_FORMATS[name]).open_scan(root, strict)


def _photos_hint(folder: Path) -> str:
    """Where ``folder`` holds photos: how they become a scan (ucs-colmap), for a refusal."""
    from .images import PHOTO_SUFFIXES

    photos = sum(1 for p in folder.iterdir() if p.suffix.lower() in PHOTO_SUFFIXES and p.is_file())
    if not photos:
        return ""
    return (f"; it holds {photos} photo(s): make them a scan first with ucs-colmap {folder} --out SCAN "
            "(structure from motion), then give SCAN")


def find_scans(path, strict: bool = True, failed: list | None = None, skipped: list | None = None) -> list[Scan]:
    """``[scan]`` where ``path`` is a scan, else the scans among its immediate subdirectories,
    sorted by name. ``failed``: where given, a scan of a root that cannot be opened is appended
    to it as ``(path, ScanError)`` instead of stopping the others. ``skipped``: where given, the
    root's subdirectories that are no scan are appended to it (hidden ones left out)."""
    root = Path(path)
    if not root.is_dir():
        raise ScanError(f"{root}: no such directory")
    if scan_format(root) is not None:
        return [open_scan(root, strict)]
    # Hidden directories are skipped: a ``.name.*.partial`` is an interrupted write, not a scan.
    subdirs = sorted((p for p in root.iterdir()
                      if p.is_dir() and not p.name.startswith(".") and scan_format(p) is not None),
                     key=lambda p: p.name)
    if not subdirs:
        raise ScanError(f"{root}: neither a scan ({', '.join(SCAN_FORMATS)} layout; an MVSNet scan has "
                        "pair.txt) nor a folder of scans (no subdirectory is one)" + _photos_hint(root))
    if skipped is not None:
        skipped.extend(p for p in sorted(root.iterdir(), key=lambda p: p.name)
                       if p.is_dir() and not p.name.startswith(".") and p not in subdirs)
    scans = []
    for p in subdirs:
        try:
            scans.append(open_scan(p, strict))
        except ScanError as exc:
            if failed is None:
                raise
            failed.append((p, exc))
    return scans


__all__ = ["Camera", "SCAN_FORMATS", "Scan", "find_scans", "open_scan", "scan_format", "select_sources"]
