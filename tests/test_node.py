"""``examples/node/run.js``: the portable export in Node.js (onnxruntime-node) reproduces the Python
runtime's depth, with the scan parsing, the published resize rule and the camera math in JS.

Skipped, with the reason, where ``node`` is absent or ``examples/node/node_modules`` is not
installed (``scripts/node_setup.sh`` installs it).
"""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from portable_support import DEPTH_P99_RTOL, STAGE_SUFFIXES, png_scan, portable_export, rel_diff, split_run

from ucsnet_deploy.formats.mvsnet import read_pair
from ucsnet_deploy.formats.pfm import read_pfm

NODE_DIR = Path(__file__).resolve().parents[1] / "examples" / "node"
#: Needs a resize by the published rule: 176x150 floors to 160x128.
RESIZED = (176, 150)


def _node() -> str:
    node = shutil.which("node")
    if node is None:
        pytest.skip("node is not installed: the Node.js example cannot run")
    for pkg in ("onnxruntime-node", "pngjs", "jpeg-js"):
        if not (NODE_DIR / "node_modules" / pkg).is_dir():
            pytest.skip(f"{NODE_DIR / 'node_modules' / pkg} is missing: run scripts/node_setup.sh "
                        "to install the Node.js example's dependencies")
    return node


def run_node(*args, check=True) -> subprocess.CompletedProcess:
    proc = subprocess.run([_node(), str(NODE_DIR / "run.js"), *map(str, args)], capture_output=True, text=True,
                          timeout=300)
    if check:
        assert proc.returncode == 0, f"node run.js exited {proc.returncode}:\n{proc.stdout}\n{proc.stderr}"
    return proc


@pytest.fixture(scope="module")
def export_dir(peaked_checkpoint, tmp_path_factory):
    _node()  # skip before the export costs anything
    return portable_export(peaked_checkpoint, tmp_path_factory)


@pytest.fixture(scope="module")
def scan(tmp_path_factory):
    return png_scan(tmp_path_factory)


def _compare_depth(node_out: Path, py_out: Path, ref: int):
    name = f"{ref:08d}"
    for suffix in STAGE_SUFFIXES:
        py = read_pfm(py_out / "depth" / f"{name}{suffix}.pfm")
        js = read_pfm(node_out / "depth" / f"{name}{suffix}.pfm")
        assert js.shape == py.shape, f"{name}{suffix}"
        p99 = np.percentile(rel_diff(js, py), 99)
        assert p99 <= DEPTH_P99_RTOL, f"{name}{suffix}.pfm: depth p99 relative difference {p99:.3g}"


def test_node_runner_reproduces_python_runtime_depth_for_every_view(export_dir, scan, tmp_path, tmp_path_factory):
    py_out = split_run(scan, export_dir, tmp_path_factory)
    run_node(export_dir, scan, tmp_path, "--all", "--views", 5, "--threads", 2)
    refs = [ref for ref, _ in read_pair(scan / "pair.txt")]
    written = sorted(p.name for p in (tmp_path / "depth").iterdir())
    assert written == sorted(f"{r:08d}{s}.pfm" for r in refs for s in STAGE_SUFFIXES)
    for kind in ("confidence", "interval"):
        assert len(list((tmp_path / kind).glob("*.pfm"))) == len(written)
    for ref in refs:
        _compare_depth(tmp_path, py_out, ref)


def test_node_runner_resizes_and_scales_intrinsics_like_python(export_dir, tmp_path, tmp_path_factory):
    scan = png_scan(tmp_path_factory, *RESIZED, views=4, seed=32)
    py_out = split_run(scan, export_dir, tmp_path_factory, "--views", 3)
    ref = read_pair(scan / "pair.txt")[1][0]
    proc = run_node(export_dir, scan, tmp_path, "--ref", ref, "--views", 3, "--threads", 2)
    assert "160x128" in proc.stdout
    assert read_pfm(tmp_path / "depth" / f"{ref:08d}.pfm").shape == (128, 160)
    _compare_depth(tmp_path, py_out, ref)


def test_node_runner_refuses_an_export_without_portable_graph(export_dir, scan, tmp_path):
    bare = tmp_path / "export"
    shutil.copytree(export_dir, bare)
    manifest = json.loads((bare / "manifest.json").read_text())
    del manifest["portable"]
    (bare / "manifest.json").write_text(json.dumps(manifest))
    proc = run_node(bare, scan, tmp_path / "out", check=False)
    assert proc.returncode == 2
    assert "'portable'" in proc.stderr and "--portable" in proc.stderr
    assert not (tmp_path / "out").exists()
