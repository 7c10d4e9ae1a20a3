"""What ``test_portable.py`` and ``test_node.py`` share: one portable export, one PNG scan and
one split-graph ``ucs-run`` of it per test session (each costs seconds to a minute).

Fixtures of one test module are not seen by another, and a session fixture imported into two
modules is computed once per module; these functions cache by key instead.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from shared_support import portable_export  # noqa: F401  (the tests import it from here)

from ucsnet_deploy.common.names import STAGE_SUFFIXES  # noqa: F401  (the tests import it from here)

WIDTH, HEIGHT = 160, 128
SCAN_SEED = 31
DEPTH_P99_RTOL = 1e-4

_cache: dict = {}


def quiet(*args, **kwargs):
    pass


def png_scan(tmp_path_factory, width=WIDTH, height=HEIGHT, views=5, seed=SCAN_SEED) -> Path:
    """A synthetic PNG scan (PNG decodes identically in OpenCV and pngjs)."""
    key = ("scan", width, height, views, seed)
    if key not in _cache:
        from ucsnet_deploy.synth.scene import synthesize

        scan = tmp_path_factory.mktemp("portable-scans") / f"scan{width}x{height}"
        synthesize(scan, seed=seed, views=views, width=width, height=height, image_format="png")
        _cache[key] = scan
    return _cache[key]


def ucs_run(scan: Path, export: Path, out: Path, *extra) -> int:
    from ucsnet_deploy.runtime.cli import main

    return main([str(scan), "--model", str(export), "--out", str(out), "--no-progress", "--threads", "2",
                 *map(str, extra)])


def split_run(scan: Path, export: Path, tmp_path_factory, *extra) -> Path:
    """``ucs-run`` with the split graphs and fast kernels; returns OUT/<scan name>."""
    key = ("split", str(scan), str(export), extra)
    if key not in _cache:
        out = tmp_path_factory.mktemp("split-run")
        rc = ucs_run(scan, export, out, *extra)
        assert rc == 0, f"ucs-run on {scan} exited {rc}"
        _cache[key] = out / scan.name
    return _cache[key]


def rel_diff(actual, expected) -> np.ndarray:
    a, e = np.asarray(actual, np.float64), np.asarray(expected, np.float64)
    return np.abs(a - e) / np.maximum(np.abs(e), 1e-6)
