"""Folders the tests build once per session and share: exports cost a minute or more each here,
and several modules run the same one (the bundled weights; the seeded ones of conftest.py).

Built once per ``pytest`` run, also across pytest-xdist's workers (in the run's common temporary
folder, under a file lock: the first worker to ask builds, the others wait and reuse). Read-only
for the tests: copy before changing anything inside.
"""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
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


@contextlib.contextmanager
def tracing_replaced_by(export_dir: Path):
    """The exporter's tracing of the networks (``export_feature_graph``, ``export_stage_graph``,
    a minute or two for the four graphs here) replaced by reading the graphs of ``export_dir``, an
    export of the same checkpoint with the same options: ``ucs-export`` writes those byte for byte
    the same in every process (test_export_reproducible.py traces them again in a fresh one and
    compares), so what is built with it is what a real export writes. Everything after the tracing
    (the portable graph, verification, manifest) runs as it would."""
    import json
    from unittest import mock

    import onnx

    from ucsnet_deploy.export import exporter

    manifest = json.loads((export_dir / "manifest.json").read_text())

    def same_options(config, opset):
        assert config.to_dict() == manifest["model"] and opset == manifest["opset"], \
            f"{export_dir} was exported with other options than asked for now"

    def feature(model, config, opset):
        same_options(config, opset)
        return onnx.load(str(export_dir / "feature.onnx"))

    def stage(model, config, stage, opset):
        same_options(config, opset)
        return onnx.load(str(export_dir / f"stage{stage + 1}.onnx"))

    with mock.patch.object(exporter, "export_feature_graph", feature), \
            mock.patch.object(exporter, "export_stage_graph", stage):
        yield


def plain_export(checkpoint: Path, tmp_path_factory) -> Path:
    """``ucs-export`` of ``checkpoint`` with the default options, verified: the four graphs and
    the manifest. Read-only for the tests."""
    from ucsnet_deploy.export import export_checkpoint

    def build(folder):
        folder.mkdir()
        export_checkpoint(checkpoint, folder / "ucsnet", log=lambda *a, **k: None)

    return shared_folder(tmp_path_factory, f"export-{_key(checkpoint)}", build) / "ucsnet"


def portable_export(checkpoint: Path, tmp_path_factory) -> Path:
    """``ucs-export --portable`` of ``checkpoint``, verified, its graphs traced once for this and
    :func:`plain_export` (:func:`tracing_replaced_by`). Read-only for the tests."""
    from ucsnet_deploy.export import export_checkpoint

    plain = plain_export(checkpoint, tmp_path_factory)

    def build(folder):
        folder.mkdir()
        with tracing_replaced_by(plain):
            export_checkpoint(checkpoint, folder / "ucsnet", portable=True, threads=2, log=lambda *a, **k: None)

    return shared_folder(tmp_path_factory, f"portable-export-{_key(checkpoint)}", build) / "ucsnet"


def _key(checkpoint: Path) -> str:
    return hashlib.sha256(str(checkpoint).encode()).hexdigest()[:12]


def bundled_export(tmp_path_factory) -> Path:
    """``ucs-export`` of the bundled weights, verified: what the tests of ucs-run on trained
    weights take (the split graphs, which ucs-run runs by default). Without the portable graph,
    which no test needs trained weights for (tracing it is a minute of the suite's time here): the
    tests of the portable backend run :func:`portable_export` of the seeded weights."""
    def build(out):
        from ucsnet_deploy.export.exporter import export_checkpoint
        from ucsnet_deploy.models.bundled import bundled_checkpoint

        export_checkpoint(bundled_checkpoint(), out, threads=2, log=lambda m: None)

    return shared_folder(tmp_path_factory, "bundled", build)
