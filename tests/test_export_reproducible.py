"""``ucs-export`` is reproducible: a second export in a fresh process writes the same bytes.
(Apart from test_export.py, the rest of whose tests it would hold up for minutes: the suite runs
one file to a worker.)"""

from __future__ import annotations

import os
import subprocess
import sys

from portable_support import portable_export
from test_export import GRAPH_FILES, snapshot


def test_reexport_with_the_same_options_is_byte_identical_in_every_file(peaked_checkpoint, tmp_path_factory,
                                                                         tmp_path):
    """``ucs-export --portable`` run again, in a fresh process with another hash seed and its five
    graphs traced two at once, in that process and a child process (``--jobs 2``; the first
    export traced them one after the other in the test's process), writes the same bytes in every file (graphs,
    portable graphs, manifest with its verification), so the manifest's sha256 still identifies
    the export."""
    first = portable_export(peaked_checkpoint, tmp_path_factory)  # export_checkpoint(portable=True, threads=2)
    second = tmp_path / "again"
    seed = os.environ.get("PYTHONHASHSEED", "")
    env = {**os.environ, "PYTHONHASHSEED": str(int(seed) + 1) if seed.isdigit() else "1"}
    proc = subprocess.run(
        [sys.executable, "-c", "import sys; from ucsnet_deploy.export.cli import main; sys.exit(main())",
         str(peaked_checkpoint), "--out", str(second), "--portable", "--threads", "2", "--jobs", "2"],
        capture_output=True, text=True, timeout=600, env=env, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "tracing 5 graphs, 2 at once (this process and 1 more)" in proc.stdout, proc.stdout
    a, b = snapshot(first), snapshot(second)
    assert sorted(a) == sorted(b)
    assert {"manifest.json", "ucsnet.onnx", "ucsnet_functions.onnx", *GRAPH_FILES} <= set(a), sorted(a)
    differing = [name for name in a if a[name] != b[name]]
    assert not differing, f"files that differ between two exports: {differing}"
