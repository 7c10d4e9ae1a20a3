"""Folders the tests build once per session and share: exports cost a minute or more each here,
and several modules run the same one (the bundled weights, unverified, as ucs-run takes them).

Built once per ``pytest`` run, also across pytest-xdist's workers (in the run's common temporary
folder, under a file lock: the first worker to ask builds, the others wait and reuse). Read-only
for the tests: copy before changing anything inside.
"""

from __future__ import annotations

import fcntl
import os
import shutil
from pathlib import Path

_cache: dict[str, Path] = {}


def shared_folder(tmp_path_factory, name: str, build) -> Path:
    """The folder ``name`` that ``build(path)`` fills, built once for the whole run."""
    if name in _cache:
        return _cache[name]
    base = tmp_path_factory.getbasetemp()
    if os.environ.get("PYTEST_XDIST_WORKER"):
        base = base.parent  # the run's folder, above each worker's own
    root = base / "shared"
    root.mkdir(exist_ok=True)
    target, done = root / name, root / f"{name}.done"
    with open(root / f"{name}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if not done.exists():
            if target.exists():  # left by a build that failed in another worker
                shutil.rmtree(target)
            build(target)
            done.touch()
    _cache[name] = target
    return target


def bundled_export(tmp_path_factory, portable: bool = False) -> Path:
    """``ucs-export`` of the bundled weights without verification (``portable``: with the
    portable graph), as ucs-run's tests take it."""
    def build(out):
        from ucsnet_deploy.export.exporter import export_checkpoint
        from ucsnet_deploy.models.bundled import bundled_checkpoint

        export_checkpoint(bundled_checkpoint(), out, verify=False, portable=portable, log=lambda m: None)

    return shared_folder(tmp_path_factory, "bundled-portable" if portable else "bundled", build)
