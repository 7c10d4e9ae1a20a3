"""Hostile exports and checkpoints: a manifest that lies or is built to hurt the parser, and
checkpoints with non-finite or absurd weights, impossible opsets or foreign contents (issue 11,
cases 6, 10 and 13).

A manifest's numbers are checked against the graphs they describe and against the architecture
before anything runs; a checkpoint's weights before anything is exported. Every refusal is one
line naming the file and the key (or the tensors), exit 2, no traceback, nothing written.

The checkpoint refusals must come before graph export starts: ``torch.onnx.export`` is replaced
by a function that fails the test, which also keeps each of these cases to a second or two.
"""

from __future__ import annotations

import argparse
import json
import re
import os
import shutil
import zipfile
from pathlib import Path

import pytest
from hostile_support import (Untouched, assert_one_line_error, edit_manifest, module_scan, run_argv, run_tool,
                             tree_state)


@pytest.fixture(scope="module")
def base_scan(tmp_path_factory) -> Path:
    return module_scan(tmp_path_factory, "hostile-exports")


@pytest.fixture
def export_copy(exported, tmp_path) -> Path:
    return Path(shutil.copytree(exported, tmp_path / "export"))


# --------------------------------------------------------------------------------------------
# 6. The manifest, trusted blindly no more


def _set_model(key, value):
    def edit(export: Path):
        edit_manifest(export, lambda m: m["model"].__setitem__(key, value))
        return [key]
    return edit


def _opset_unlike_the_graphs(export: Path):
    edit_manifest(export, lambda m: m.__setitem__("opset", 99))
    return ["opset"]


def _deeply_nested(export: Path):
    path = export / "manifest.json"
    text = path.read_text().rstrip()
    assert text.endswith("}")
    depth = 100_000
    path.write_text(text[:-1] + ', "nested": ' + "[" * depth + "]" * depth + "\n}\n")
    return []


def _graph_file_outside_the_export(export: Path):
    outside = export.parent / "elsewhere.onnx"
    shutil.copyfile(export / "stage2.onnx", outside)  # the sha256 still matches: only the place is wrong
    edit_manifest(export, lambda m: m["graphs"]["stage2"].__setitem__("file", "../elsewhere.onnx"))
    return ["stage2"]


MANIFEST_CASES = {
    "depth_interval_factor_nan": _set_model("depth_interval_factor", float("nan")),
    "depth_interval_factor_a_string": _set_model("depth_interval_factor", "202.99"),
    "depth_interval_factor_negative": _set_model("depth_interval_factor", -5.0),
    "interval_scale_nan": _set_model("interval_scale", float("nan")),
    "size_multiple_zero": _set_model("size_multiple", 0),
    "size_multiple_not_a_multiple_of_the_first_stage": _set_model("size_multiple", 48),
    "planes_unlike_the_graphs": _set_model("planes", [64, 32, 16]),
    "feature_scales_wrong": _set_model("feature_scales", [8, 4, 2]),
    "feature_channels_unlike_the_graphs": _set_model("feature_channels", [16, 16, 8]),
    "opset_unlike_the_graphs": _opset_unlike_the_graphs,
    "nested_100000_deep": _deeply_nested,
    "graph_file_outside_the_export": _graph_file_outside_the_export,
}


@pytest.mark.parametrize("case", MANIFEST_CASES)
def test_a_manifest_that_lies_or_hurts_the_parser_is_refused_in_one_line_naming_it_and_the_key(
        case, export_copy, base_scan, tmp_path, capsys):
    keys = MANIFEST_CASES[case](export_copy)
    out = tmp_path / "out"
    watch = Untouched(tmp_path, out)
    rc, _, err = run_tool("ucs-run", run_argv(base_scan, export_copy, out), capsys)
    watch.check()
    assert_one_line_error(rc, err, str(export_copy / "manifest.json"), *keys)
    assert [k for k, v in tree_state(out).items() if v != "dir"] == [], "a refused export still wrote outputs"


# --------------------------------------------------------------------------------------------
# 10. Checkpoints with weights no network should have; opsets no ONNX has


class ExportStarted(Exception):
    """Raised by the stand-in for ``torch.onnx.export``: the refusal came too late."""


@pytest.fixture
def no_graph_export(monkeypatch):
    import torch

    def refuse(*args, **kwargs):
        raise ExportStarted("graph export started: the checkpoint or option should have been refused before")

    monkeypatch.setattr(torch.onnx, "export", refuse)


def _state(peaked_checkpoint):
    import torch

    return torch.load(peaked_checkpoint, map_location="cpu", weights_only=True)


def _save(obj, path: Path) -> Path:
    import torch

    torch.save(obj, path)
    return path


def ucs_export(capsys, checkpoint, out, *extra):
    try:
        return run_tool("ucs-export", [checkpoint, "--out", out, *extra], capsys)
    except ExportStarted as exc:
        pytest.fail(str(exc))


FIRST_CONV = "feature_extraction.conv0.0.conv.weight"
A_VARIANCE = "feature_extraction.conv1.0.bn.running_var"
A_HEAD = "cost_regularization.2.prob.weight"


@pytest.mark.parametrize("extra", [[], ["--no-verify"]], ids=["verify", "no_verify"])
def test_a_checkpoint_with_nan_and_inf_weights_is_refused_naming_the_tensors(
        extra, peaked_checkpoint, tmp_path, capsys, no_graph_export):
    obj = _state(peaked_checkpoint)
    obj["model"][FIRST_CONV][0, 0, 0, 0] = float("nan")
    obj["model"][A_VARIANCE][3] = float("inf")
    bad = _save(obj, tmp_path / "nan.pth")
    out = tmp_path / "export"
    watch = Untouched(tmp_path)
    rc, _, err = ucs_export(capsys, bad, out, *extra)
    watch.check()
    assert_one_line_error(rc, err, str(bad), FIRST_CONV, A_VARIANCE)


def test_a_checkpoint_with_absurd_weights_is_refused_naming_the_tensor(peaked_checkpoint, tmp_path, capsys,
                                                                       no_graph_export):
    obj = _state(peaked_checkpoint)
    obj["model"][A_HEAD].fill_(1e30)
    bad = _save(obj, tmp_path / "absurd.pth")
    watch = Untouched(tmp_path)
    rc, _, err = ucs_export(capsys, bad, tmp_path / "export", "--no-verify")
    watch.check()
    assert_one_line_error(rc, err, str(bad), A_HEAD)


def test_an_opset_no_onnx_release_defines_is_refused_before_exporting(peaked_checkpoint, tmp_path, capsys,
                                                                      no_graph_export):
    """``--opset 99`` cannot be honoured (the installed onnx defines opsets up to its own
    ``onnx_opset_version()``): refused, naming the flag, instead of a manifest saying 99 over
    graphs of another opset."""
    import onnx

    assert onnx.defs.onnx_opset_version() < 99
    watch = Untouched(tmp_path)
    rc, _, err = ucs_export(capsys, peaked_checkpoint, tmp_path / "export", "--opset", "99", "--no-verify")
    watch.check()
    assert_one_line_error(rc, err, "--opset", "99")


# --------------------------------------------------------------------------------------------
# 13. Foreign checkpoint files


def _with_python_objects(peaked_checkpoint, path):
    # What many published training scripts save: the argparse namespace beside the weights.
    obj = _state(peaked_checkpoint)
    obj["args"] = argparse.Namespace(lr=1e-3, dataset="dtu")
    return _save(obj, path)


def _random_bytes(_, path):
    import numpy as np

    path.write_bytes(np.random.default_rng(5).integers(0, 256, 4096, dtype=np.uint8).tobytes())
    return path


def _text(_, path):
    path.write_text("epoch: 16\nmodel: ucsnet\n")
    return path


def _empty(_, path):
    path.write_bytes(b"")
    return path


def _another_network(_, path):
    import torch

    return _save({"model": {"fc.weight": torch.zeros(10, 512), "fc.bias": torch.zeros(10)}}, path)


def _zip_not_a_checkpoint(_, path):
    with zipfile.ZipFile(path, "w") as z:
        z.writestr("readme.txt", "not a checkpoint")
    return path


def _a_directory(_, path):
    path.mkdir()
    return path


FOREIGN = {f.__name__[1:]: f for f in (_with_python_objects, _random_bytes, _text, _empty, _another_network,
                                       _zip_not_a_checkpoint, _a_directory)}


@pytest.mark.parametrize("case", FOREIGN)
def test_a_foreign_checkpoint_is_one_line_naming_it_without_torchs_advice(case, peaked_checkpoint, tmp_path,
                                                                          capsys, no_graph_export):
    bad = FOREIGN[case](peaked_checkpoint, tmp_path / "foreign.pth")
    watch = Untouched(tmp_path)
    rc, _, err = ucs_export(capsys, bad, tmp_path / "export")
    watch.check()
    line = assert_one_line_error(rc, err, str(bad))
    # torch's advice (pass weights_only=False, allow-list globals) is the wrong advice for a
    # file of unknown origin, and its terminal escapes do not belong in a one-line message.
    assert not re.search(r"weights_only|two options|safe_globals|In PyTorch 2\.6|trust the source", line), line
    assert "\x1b[" not in line, line


def test_export_refuses_to_replace_a_directory_that_is_not_an_export(peaked_checkpoint, base_scan, tmp_path, capsys,
                                                                     no_graph_export):
    target = Path(shutil.copytree(base_scan, tmp_path / "scan"))
    watch = Untouched(tmp_path)
    rc, _, err = ucs_export(capsys, peaked_checkpoint, target, "--no-verify")
    watch.check()
    assert_one_line_error(rc, err, str(target))


def test_the_manifests_opset_is_the_graphs_opset(exported):
    """What ``--opset`` records is what the graphs import (a manifest must not say 99 over 18)."""
    import onnx

    manifest = json.loads((exported / "manifest.json").read_text())
    for name, graph in manifest["graphs"].items():
        model = onnx.load(exported / graph["file"], load_external_data=False)
        default = [o.version for o in model.opset_import if o.domain in ("", "ai.onnx")]
        assert default == [manifest["opset"]], f"{name}: graph opset {default}, manifest {manifest['opset']}"


def test_an_export_in_a_folder_whose_name_is_not_utf8_loads_in_onnxruntime(exported, tmp_path):
    from ucsnet_deploy.backends.onnxruntime import create_session

    odd = Path(shutil.copytree(exported, tmp_path / os.fsdecode(b"export\xff")))
    session = create_session(odd / "feature.onnx", 1, ["CPUExecutionProvider"])
    assert [i.name for i in session.get_inputs()]
