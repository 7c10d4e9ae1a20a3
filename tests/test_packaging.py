"""Packaging: a wheel builds quietly and carries the bundled weights as package data.

The wheel is built from a copy of what pyproject.toml names (its package folders, the README),
so that the build's own ``build/`` and ``*.egg-info`` never land in the working tree, and a
colleague's files beside the packages cannot change the result.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
WEIGHTS = REPO / "models" / "weights"


def _source_copy(dest: Path) -> Path:
    conf = tomllib.loads((REPO / "pyproject.toml").read_text(encoding="utf-8"))
    dest.mkdir()
    shutil.copy2(REPO / "pyproject.toml", dest)
    shutil.copy2(REPO / conf["project"]["readme"], dest)
    for folder in sorted(set(conf["tool"]["setuptools"]["package-dir"].values())):
        shutil.copytree(REPO / folder, dest / folder, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    return dest


@pytest.fixture(scope="module")
def built_wheel(tmp_path_factory):
    """(wheel path, everything pip and setuptools printed while building it)."""
    root = tmp_path_factory.mktemp("packaging")
    src = _source_copy(root / "src")
    out = root / "wheel"
    # No build isolation: the venv's setuptools builds it, without reaching for the index.
    proc = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", str(src), "--no-deps", "--no-build-isolation", "-v",
         "--disable-pip-version-check", "-w", str(out)],
        capture_output=True, text=True, timeout=120)
    log = proc.stdout + proc.stderr
    assert proc.returncode == 0, log[-4000:]
    wheels = list(out.glob("ucsnet_deploy-*.whl"))
    assert len(wheels) == 1, (wheels, log[-2000:])
    return wheels[0], log


def test_wheel_build_prints_no_package_would_be_ignored_warning(built_wheel):
    _, log = built_wheel
    # The verbose log shows setuptools' output; guard against a log where it would not appear.
    assert "running bdist_wheel" in log or "running build_py" in log, log[-2000:]
    for text in ("would be ignored", "Package would be", "absent from the `packages` configuration"):
        assert text not in log, f"{text!r} in the build output:\n{log[-4000:]}"


def test_wheel_carries_every_bundled_weights_file_unchanged(built_wheel):
    wheel, _ = built_wheel
    bundled = sorted(p.name for p in WEIGHTS.iterdir() if p.is_file())
    assert "ucsnet_synth.ckpt" in bundled and "ucsnet_synth.json" in bundled, bundled
    with zipfile.ZipFile(wheel) as z:
        names = set(z.namelist())
        for name in bundled:
            member = f"ucsnet_deploy/models/weights/{name}"
            assert member in names, f"{member} not in {wheel.name}"
            assert z.read(member) == (WEIGHTS / name).read_bytes(), member
