"""``ucs-export``: the four graphs and their manifest, their fidelity to PyTorch, atomic output,
options refused up front, and packaging (the runtime never needs torch)."""

from __future__ import annotations

import hashlib
import json
import os
import re
import shutil
import subprocess
import sys
import textwrap
import tomllib
from pathlib import Path

import numpy as np
import onnx
import onnxruntime
import pytest
import torch
import torch.nn.functional as F

import ucsnet_deploy.export.exporter as exporter
from ucsnet_deploy.common.config import UCSNetConfig
from ucsnet_deploy.common.errors import UcsError
from ucsnet_deploy.export import cli, export_checkpoint
from ucsnet_deploy.models import load_model, network
from ucsnet_deploy.backends.onnxruntime import OnnxRuntimeGraphs
from ucsnet_deploy.runtime.pipeline import REFERENCE_OPS, infer_view
from ucsnet_deploy.synth.rig import ring_rig

REPO = Path(__file__).resolve().parents[1]
GRAPH_FILES = ("feature.onnx", "stage1.onnx", "stage2.onnx", "stage3.onnx")
DEPTH_RTOL = 1e-4


def quiet(*args, **kwargs):
    pass


def manifest_of(export_dir: Path) -> dict:
    return json.loads((export_dir / "manifest.json").read_text(encoding="utf-8"))


def snapshot(directory: Path) -> dict:
    """Every file under ``directory`` with its bytes."""
    return {str(p.relative_to(directory)): p.read_bytes() for p in sorted(directory.rglob("*")) if p.is_file()}


def published_configuration(tsv: Path) -> dict:
    """Planes and lambda from the official key list's ``# configuration:`` comment."""
    text = tsv.read_text(encoding="utf-8")
    planes = re.search(r"^#.*stage planes ([\d, ]+)", text, re.MULTILINE)
    lam = re.search(r"^#.*lambda ([\d.]+)", text, re.MULTILINE)
    assert planes and lam, f"{tsv}: no '# configuration:' line with stage planes and lambda"
    return {"planes": [int(p) for p in planes.group(1).split(",")], "lambda": float(lam.group(1))}


def scene(height, width, views, seed):
    """Smooth random images and a ring of cameras looking at depths around 4."""
    gen = torch.Generator().manual_seed(seed)
    noise = torch.rand(views, 3, height // 8, width // 8, generator=gen)
    images = F.interpolate(noise, size=(height, width), mode="bicubic", align_corners=False).clamp(0, 1)
    K, E = ring_rig(views, width, height, distance=4.0, radius=0.3, jitter=0.2,
                    rng=np.random.default_rng(seed))
    return images.numpy(), K, E, 1.8, 6.5


@pytest.fixture(scope="module")
def graphs(exported):
    return OnnxRuntimeGraphs(exported)


@pytest.fixture(scope="module")
def peaked_model(peaked_checkpoint):
    return load_model(peaked_checkpoint)


@pytest.fixture(scope="module")
def onnx_graphs(exported):
    return {f: onnx.load(str(exported / f)) for f in GRAPH_FILES}


@pytest.fixture
def cached_graph_export(monkeypatch, onnx_graphs):
    """Make the exporter reuse the session export's graphs instead of re-tracing the network
    (seconds per graph); what is under test is what happens around them."""
    monkeypatch.setattr(exporter, "export_feature_graph", lambda *a, **k: onnx_graphs["feature.onnx"])
    monkeypatch.setattr(exporter, "export_stage_graph",
                        lambda model, config, stage, opset: onnx_graphs[f"stage{stage + 1}.onnx"])


@pytest.fixture
def previous_export(exported, tmp_path) -> Path:
    """A private copy of a complete export, to be overwritten."""
    out = tmp_path / "out" / "ucsnet"
    shutil.copytree(exported, out)
    return out


# --------------------------------------------------------------------------- the export directory


def test_export_writes_four_graphs_and_manifest(exported):
    assert sorted(p.name for p in exported.iterdir()) == sorted(GRAPH_FILES + ("manifest.json",))
    assert [g["file"] for g in manifest_of(exported)["graphs"].values()] == list(GRAPH_FILES)


def test_manifest_records_published_configuration(exported, official_keys_tsv, graphs):
    model = manifest_of(exported)["model"]
    published = published_configuration(official_keys_tsv)
    assert model["planes"] == published["planes"]
    assert model["interval_scale"] == published["lambda"]
    assert model["sampling"] == "align_corners"  # the spec: the published weights' convention
    # Channels as the official tensors have them, scales as the feature graph produces them.
    tsv = official_keys_tsv.read_text(encoding="utf-8")
    channels = [int(re.search(rf"^feature_extraction\.out{i}\.weight\t(\d+)x", tsv, re.MULTILINE).group(1))
                for i in (1, 2, 3)]
    assert model["feature_channels"] == channels
    H, W = 64, 96
    feats = graphs.features(np.zeros((2, 3, H, W), np.float32))
    assert [f.shape[1] for f in feats] == channels
    assert model["feature_scales"] == [H // f.shape[2] for f in feats] == [W // f.shape[3] for f in feats]


def _dims(value_info):
    return [d.dim_param if d.HasField("dim_param") else d.dim_value for d in value_info.type.tensor_type.shape.dim]


def test_manifest_names_and_shapes_match_the_graphs(exported, onnx_graphs):
    manifest = manifest_of(exported)
    symbols = set()
    for name, g in manifest["graphs"].items():
        m = onnx_graphs[g["file"]]
        for declared, actual in ((g["inputs"], m.graph.input), (g["outputs"], m.graph.output)):
            assert [d["name"] for d in declared] == [a.name for a in actual], name
            for d, a in zip(declared, actual):
                assert d["shape"] == _dims(a), f"{name}.{d['name']}"
                symbols |= {s for s in _dims(a) if isinstance(s, str) and "/" not in s}
    # Every symbolic axis of the graphs is a documented dynamic axis.
    documented = {s.strip() for key in manifest["dynamic_axes"] for s in key.split(",")}
    assert symbols and symbols <= documented, symbols - documented


def test_manifest_opset_matches_graphs_and_is_at_least_17(exported, onnx_graphs):
    opset = manifest_of(exported)["opset"]
    assert opset >= 17
    for f, m in onnx_graphs.items():
        default = [o.version for o in m.opset_import if o.domain in ("", "ai.onnx")]
        assert default == [opset], f


def test_manifest_sha256_match_checkpoint_and_graph_files(exported, peaked_checkpoint):
    manifest = manifest_of(exported)
    assert manifest["checkpoint"]["sha256"] == hashlib.sha256(peaked_checkpoint.read_bytes()).hexdigest()
    for g in manifest["graphs"].values():
        assert g["sha256"] == hashlib.sha256((exported / g["file"]).read_bytes()).hexdigest(), g["file"]


def test_manifest_records_tool_versions(exported):
    tools = manifest_of(exported)["tools"]
    assert tools["torch"] == torch.__version__
    assert tools["onnx"] == onnx.__version__
    assert tools["onnxruntime"] == onnxruntime.__version__
    assert tools["python"] == ".".join(map(str, sys.version_info[:3]))


def test_manifest_records_passing_verification(exported):
    v = manifest_of(exported)["verification"]
    assert v["passed"] is True
    assert v["cases"] and all({"height", "width", "views"} <= set(c) for c in v["cases"])
    assert 0 <= v["worst_depth_max_rel"] <= v["depth_rtol"] <= DEPTH_RTOL
    assert {"stage1", "stage2", "stage3"} <= set(v["chained"]) and "feature" in v["graphs"]


@pytest.mark.parametrize("name", GRAPH_FILES)
def test_graph_passes_strict_checker_and_uses_only_default_domain(exported, name):
    m = onnx.load(str(exported / name))
    onnx.checker.check_model(onnx.shape_inference.infer_shapes(m, strict_mode=True), full_check=True)
    domains = {n.domain for n in m.graph.node} | {n.domain for f in m.functions for n in f.node}
    assert domains <= {"", "ai.onnx"}, domains
    assert {o.domain for o in m.opset_import} <= {"", "ai.onnx"}
    assert max(o.version for o in m.opset_import) >= 17


# --------------------------------------------------------------------------- fidelity


def _max_rel(actual, expected):
    a, e = np.asarray(actual, np.float64), np.asarray(expected, np.float64)
    return float((np.abs(a - e) / np.maximum(np.abs(e), 1e-6)).max())


def pytorch_stage(model, stage, features, K, E, depth_min, depth_max, previous=None):
    """One stage of ``UCSNet.forward`` in PyTorch, its ATV built from ``previous`` (a stage's
    ``depth`` and ``interval`` as NumPy maps) instead of PyTorch's own previous stage."""
    cfg = model.config
    f = features[stage]
    h, w = f.shape[-2:]
    if stage == 0:
        hyp = network.plane_sweep(torch.tensor([depth_min]), torch.tensor([depth_max]), cfg.planes[0], h, w)
    else:
        hyp = network.adaptive_thin_volume(torch.from_numpy(previous["depth"])[None],
                                           torch.from_numpy(previous["interval"])[None], cfg.planes[stage], h, w)
    Ms = network.stage_projections(torch.from_numpy(K)[None], torch.from_numpy(E)[None], cfg.feature_scales[stage])
    cost = network.variance_cost_volume(f[:1], [f[i:i + 1] for i in range(1, f.shape[0])], Ms, hyp, cfg.sampling)
    logits = model.cost_regularization[stage](cost)
    return network.depth_regression(logits, hyp, cfg.interval_scale)[0][0].numpy()


# Neither is one of the exporter's own verification cases.
CASES = [(128, 96, 3), (96, 160, 4)]


@pytest.fixture(scope="module", params=CASES, ids=[f"{h}x{w}x{n}" for h, w, n in CASES])
def fidelity_case(request, peaked_model, graphs):
    height, width, views = request.param
    images, K, E, dmin, dmax = scene(height, width, views, seed=height + views)
    with torch.no_grad():
        ref = peaked_model(torch.from_numpy(images)[None], torch.from_numpy(K)[None],
                           torch.from_numpy(E)[None], torch.tensor([dmin]), torch.tensor([dmax]),
                           return_cost_volume=True)
        features = peaked_model.feature_extraction(torch.from_numpy(images))
    ref = [{k: v[0].numpy() for k, v in r.items()} for r in ref]
    chained = infer_view(graphs, REFERENCE_OPS, graphs.features(images), range(views), K, E, dmin, dmax)
    # Guard against a degenerate model: near-uniform probabilities put every depth mid-range
    # and make any graph look right.
    max_prob = ref[0]["probability"].max(axis=0)
    assert np.median(max_prob) > 0.2, f"stage 1 probabilities are not peaked ({np.median(max_prob):.3f})"
    assert np.ptp(ref[0]["depth"]) > 0.25 * (dmax - dmin), "stage 1 depth barely varies"
    return {"images": images, "K": K, "E": E, "dmin": dmin, "dmax": dmax, "ref": ref,
            "features": features, "chained": chained}


@pytest.mark.parametrize("stage", [0, 1, 2], ids=["stage1", "stage2", "stage3"])
def test_stage_graph_matches_pytorch_on_its_cost_volume(graphs, fidelity_case, stage):
    r = fidelity_case["ref"][stage]
    depth, confidence, interval, prob = graphs.stage(stage, r["cost_volume"][None], r["hypotheses"][None],
                                                     with_probability=True)
    err = _max_rel(depth[0], r["depth"])
    assert err <= DEPTH_RTOL, f"stage{stage + 1}.onnx depth max relative error {err:.3g}"
    assert np.abs(interval[0] - r["interval"]).max() <= DEPTH_RTOL * np.abs(r["depth"]).min()
    # Confidence picks its window by the truncated expected plane index: a pixel whose index
    # sits on an integer may legitimately flip; nothing systematic may.
    assert np.mean(np.abs(confidence[0] - r["confidence"]) > 1e-4) <= 1e-3
    assert np.abs(prob[0] - r["probability"]).max() <= 1e-3


@pytest.mark.parametrize("stage", [0, 1, 2], ids=["stage1", "stage2", "stage3"])
def test_chained_stage_matches_pytorch_stage_from_the_same_previous_stage(peaked_model, fidelity_case, stage):
    """Each stage of the runtime chain (hypotheses, warp + variance, graph) reproduces PyTorch's
    stage built on the same previous-stage depth and interval, at every pixel."""
    c = fidelity_case
    previous = c["chained"][stage - 1] if stage else None
    with torch.no_grad():
        expected = pytorch_stage(peaked_model, stage, c["features"], c["K"], c["E"], c["dmin"], c["dmax"], previous)
    if stage == 0:  # the helper is UCSNet.forward's stage
        np.testing.assert_array_equal(expected, c["ref"][0]["depth"])
    err = _max_rel(c["chained"][stage]["depth"], expected)
    assert err <= DEPTH_RTOL, f"chained stage {stage + 1}: depth max relative error {err:.3g}"


@pytest.mark.parametrize("stage", [0, 1, 2], ids=["stage1", "stage2", "stage3"])
def test_chained_pipeline_matches_full_pytorch_model_end_to_end(fidelity_case, stage):
    """Against the full model, stage 1 holds at every pixel. Later stages inherit the previous
    stage's ~1e-5 differences through the ATV, and where the probabilities are bimodal across a
    wide interval PyTorch itself moves by a few 1e-4 when fed them (measured: up to 5e-4 on
    ~0.03 % of pixels); so there the bound is on all but 0.1 % of pixels, which any
    systematic error (a convention, a border row or column) exceeds."""
    c = fidelity_case
    actual, expected = c["chained"][stage]["depth"], c["ref"][stage]["depth"]
    assert actual.shape == expected.shape
    rel = np.abs(actual.astype(np.float64) - expected) / np.abs(expected)
    if stage == 0:
        assert rel.max() <= DEPTH_RTOL, f"chained stage 1: depth max relative error {rel.max():.3g}"
    frac = float(np.mean(rel > DEPTH_RTOL))
    assert frac <= 1e-3, f"chained stage {stage + 1}: {frac:.2%} of pixels beyond {DEPTH_RTOL:g} (max {rel.max():.3g})"


class _OffGraphs(OnnxRuntimeGraphs):
    """Graphs whose stage depth is off by a relative 1e-3: ten times the tolerance."""

    def stage(self, stage, cost_volume, hypotheses, with_probability=False):
        out = super().stage(stage, cost_volume, hypotheses, with_probability)
        return [out[0] * np.float32(1 + 1e-3)] + list(out[1:])


@pytest.mark.parametrize("before", ["nothing", "previous_export"])
def test_verification_beyond_tolerance_fails_export_and_keeps_previous_state(
        tmp_path, peaked_checkpoint, previous_export, cached_graph_export, monkeypatch, before):
    out = previous_export if before == "previous_export" else tmp_path / "fresh" / "ucsnet"
    state = snapshot(out) if out.exists() else None
    siblings = sorted(p.name for p in out.parent.iterdir()) if out.parent.exists() else None
    import ucsnet_deploy.backends.onnxruntime as runtime_graphs

    monkeypatch.setattr(runtime_graphs, "OnnxRuntimeGraphs", _OffGraphs)
    with pytest.raises(UcsError, match=r"(?i)depth"):
        export_checkpoint(peaked_checkpoint, out, cases=((64, 96, 3),), log=quiet)
    if state is None:
        assert not out.exists()
        assert not out.parent.exists() or not any(out.parent.iterdir()), list(out.parent.iterdir())
    else:
        assert snapshot(out) == state
        assert sorted(p.name for p in out.parent.iterdir()) == siblings


class _NanGraphs(OnnxRuntimeGraphs):
    """Graphs whose stage-3 depth has one NaN pixel."""

    def stage(self, stage, cost_volume, hypotheses, with_probability=False):
        out = list(super().stage(stage, cost_volume, hypotheses, with_probability))
        if stage == 2:
            out[0] = out[0].copy()
            out[0][0, 0, 0] = np.nan
        return out


def test_verification_fails_when_a_graph_outputs_nan(exported, peaked_model):
    from ucsnet_deploy.export.verify import failure_summary, verify_export

    result = verify_export(peaked_model, _NanGraphs(exported), cases=((64, 96, 3),))
    assert result["passed"] is False
    assert "stage3" in failure_summary(result)


def test_failure_summary_names_each_failing_stage():
    from ucsnet_deploy.export.verify import failure_summary

    ok = {"depth": {"max_rel": DEPTH_RTOL / 10, "p99_rel": DEPTH_RTOL / 10}}
    bad = {"depth": {"max_rel": DEPTH_RTOL * 10, "p99_rel": DEPTH_RTOL * 10}}
    # Chained, a few split-probability pixels may exceed the bound: only the 99th percentile counts.
    few_pixels = {"depth": {"max_rel": DEPTH_RTOL * 10, "p99_rel": DEPTH_RTOL / 10}}
    result = {"graphs": {"stage1": ok, "stage2": bad},
              "chained": {"stage1": ok, "stage2": few_pixels, "stage3": bad}}
    summary = failure_summary(result)
    assert "stage2.onnx" in summary and "chained stage3" in summary, summary
    assert "stage1" not in summary and "chained stage2" not in summary, summary


# --------------------------------------------------------------------------- atomic output


def _fail_after_feature_graph(out: Path, exc: BaseException):
    """An ``export_stage_graph`` that first checks the feature graph is already on disk beside
    ``out`` (so the failure really is midway), then raises ``exc``."""

    def fake(model, config, stage, opset):
        partial = [p for p in out.parent.glob(f".{out.name}*") if p.is_dir()]
        assert any((p / "feature.onnx").is_file() for p in partial), "feature graph not written yet"
        raise exc

    return fake


@pytest.mark.parametrize("before", ["nothing", "previous_export"])
@pytest.mark.parametrize("exc", [RuntimeError("tracer crashed"), KeyboardInterrupt()], ids=["error", "interrupt"])
def test_export_failing_midway_leaves_previous_export_or_nothing(
        tmp_path, peaked_checkpoint, previous_export, onnx_graphs, monkeypatch, before, exc):
    out = previous_export if before == "previous_export" else tmp_path / "fresh" / "ucsnet"
    out.parent.mkdir(parents=True, exist_ok=True)
    state = snapshot(out) if out.exists() else None
    siblings = sorted(p.name for p in out.parent.iterdir())
    monkeypatch.setattr(exporter, "export_feature_graph", lambda *a, **k: onnx_graphs["feature.onnx"])
    monkeypatch.setattr(exporter, "export_stage_graph", _fail_after_feature_graph(out, exc))
    with pytest.raises(type(exc)):
        export_checkpoint(peaked_checkpoint, out, log=quiet)
    assert sorted(p.name for p in out.parent.iterdir()) == siblings, "leftovers beside the export"
    if state is None:
        assert not out.exists()
    else:
        assert snapshot(out) == state


def test_cli_interrupted_export_exits_nonzero_and_leaves_nothing(
        tmp_path, peaked_checkpoint, onnx_graphs, monkeypatch, capsys):
    out = tmp_path / "ucsnet"
    monkeypatch.setattr(exporter, "export_feature_graph", lambda *a, **k: onnx_graphs["feature.onnx"])
    monkeypatch.setattr(exporter, "export_stage_graph", _fail_after_feature_graph(out, KeyboardInterrupt()))
    rc = cli.main([str(peaked_checkpoint), "--out", str(out), "--jobs", "1"])  # traced here: the stand-in is used
    err = capsys.readouterr().err
    assert rc != 0 and "Traceback" not in err
    assert list(tmp_path.iterdir()) == [], "leftovers of the interrupted export"


def test_export_refuses_nonempty_directory_that_is_not_an_export(tmp_path, peaked_checkpoint, cached_graph_export):
    out = tmp_path / "results"
    out.mkdir()
    (out / "notes.txt").write_text("my notes")
    with pytest.raises(UcsError, match="not empty|not a previous"):
        export_checkpoint(peaked_checkpoint, out, verify=False, log=quiet)
    assert snapshot(out) == {"notes.txt": b"my notes"}
    assert [p.name for p in tmp_path.iterdir()] == ["results"]


def test_export_replaces_previous_export_as_a_whole(tmp_path, peaked_checkpoint, previous_export,
                                                    cached_graph_export):
    # A graph an earlier export wrote and this one does not (a --portable export's): replaced with the rest.
    # (Files no export writes, a user's notes, keep the folder from being replaced: test_inputs_kept.py.)
    (previous_export / "ucsnet.onnx").write_bytes(b"from an older, portable export")
    old_manifest = manifest_of(previous_export)
    manifest = export_checkpoint(peaked_checkpoint, previous_export, verify=False, log=quiet)
    assert sorted(p.name for p in previous_export.iterdir()) == sorted(GRAPH_FILES + ("manifest.json",))
    assert manifest_of(previous_export) == manifest and manifest["verification"] is None
    assert old_manifest["verification"] is not None
    assert [p.name for p in previous_export.parent.iterdir()] == [previous_export.name]


# --------------------------------------------------------------------------- reproducibility, file modes


@pytest.mark.parametrize("name", GRAPH_FILES)
def test_exported_graph_holds_no_path_of_the_machine_it_was_exported_on(exported, name):
    """A graph traced from another checkout or environment must not differ by its source paths."""
    data = (exported / name).read_bytes()
    for folder in (REPO, Path(torch.__file__).resolve().parent):
        assert str(folder).encode() not in data, f"{name} holds the path {folder}"


@pytest.mark.parametrize("mask,file_mode,dir_mode", [(0o022, 0o644, 0o755), (0o077, 0o600, 0o700)],
                         ids=["umask022", "umask077"])
def test_export_directory_and_files_follow_the_umask(tmp_path, peaked_checkpoint, cached_graph_export,
                                                     mask, file_mode, dir_mode):
    out = tmp_path / "ucsnet"
    previous = os.umask(mask)
    try:
        export_checkpoint(peaked_checkpoint, out, verify=False, log=quiet)
    finally:
        os.umask(previous)
    assert oct(out.stat().st_mode & 0o777) == oct(dir_mode)
    modes = {p.name: oct(p.stat().st_mode & 0o777) for p in out.iterdir()}
    assert modes == {n: oct(file_mode) for n in GRAPH_FILES + ("manifest.json",)}


# --------------------------------------------------------------------------- options refused up front


@pytest.mark.parametrize("args,option", [
    (["--planes", "64,30,8"], "planes"),
    (["--planes", "64,32"], "planes"),
    (["--lambda", "0"], "lambda"),
    (["--lambda", "-1.5"], "lambda"),
    (["--lambda", "nan"], "lambda"),
    (["--lambda", "inf"], "lambda"),
    (["--lambda", "1e300"], "lambda"),
    (["--planes", "8,8,80000000000000000000000"], "at most 512"),
    (["--opset", "16"], "opset"),
    (["--threads", "0"], "--threads"),  # it was refused only after every graph was exported
    (["--threads", "-1", "--no-verify"], "--threads"),  # and taken without verification
])
def test_invalid_option_is_refused_before_any_export_work(tmp_path, peaked_checkpoint, monkeypatch, capsys,
                                                          args, option):
    def no_work(*a, **k):
        raise AssertionError("export work started before the options were checked")

    import ucsnet_deploy.models as models
    import ucsnet_deploy.models.checkpoint as checkpoint

    monkeypatch.setattr(models, "load_model", no_work)
    monkeypatch.setattr(checkpoint, "read_checkpoint", no_work)  # what the export loads the file with
    monkeypatch.setattr(exporter, "export_feature_graph", no_work)
    monkeypatch.setattr(exporter, "export_stage_graph", no_work)
    out = tmp_path / "ucsnet"
    rc = cli.main([str(peaked_checkpoint), "--out", str(out), *args])
    err = capsys.readouterr().err
    assert rc != 0
    assert "error:" in err and "Traceback" not in err, err
    assert option in err, err
    assert not out.exists()


# --------------------------------------------------------------------------- recorded inference settings


def _with_recorded(checkpoint: Path, out: Path, inference) -> Path:
    obj = torch.load(checkpoint, weights_only=True)
    torch.save({**obj, "inference": inference}, out)
    return out


def test_the_interval_scale_a_checkpoint_records_is_exported_unless_lambda_is_given(peaked_checkpoint, exported,
                                                                                      onnx_graphs, monkeypatch,
                                                                                      tmp_path, capsys):
    """The networks handed to the tracer carry the recorded lambda, or the one --lambda gives; the
    manifest says which. That the traced graphs compute with the lambda of the network they were
    traced from is shown on the bundled weights, whose checkpoint records one
    (test_trained.py: their stage-1 interval is 1.75 / 1.5 times that of the published lambda),
    so the graphs here are the session export's, not traced six times more (a minute and a half)."""
    traced = []

    def stage(model, config, stage, opset):
        head = model.stage_head(stage)  # what export_stage_graph traces
        traced.append((stage, head.interval_scale, config.interval_scale))
        return onnx_graphs[f"stage{stage + 1}.onnx"]

    monkeypatch.setattr(exporter, "export_feature_graph", lambda *a, **k: onnx_graphs["feature.onnx"])
    monkeypatch.setattr(exporter, "export_stage_graph", stage)
    ckpt = _with_recorded(peaked_checkpoint, tmp_path / "calibrated.pth", {"interval_scale": 2.0})
    # --jobs 1: traced in this process, where the stand-in tracer is (a child would trace for real).
    assert cli.main([str(ckpt), "--out", str(tmp_path / "rec"), "--no-verify", "--jobs", "1"]) == 0
    assert "interval_scale 2.0: recorded in the checkpoint" in capsys.readouterr().out
    assert traced == [(s, 2.0, 2.0) for s in range(3)], traced
    traced.clear()
    assert cli.main([str(ckpt), "--out", str(tmp_path / "given"), "--no-verify", "--lambda", "1.25", "--jobs", "1"]) == 0
    assert "recorded in the checkpoint" not in capsys.readouterr().out
    assert traced == [(s, 1.25, 1.25) for s in range(3)], traced
    rec, given = manifest_of(tmp_path / "rec"), manifest_of(tmp_path / "given")
    assert rec["model"]["interval_scale"] == 2.0 and rec["checkpoint"]["inference"] == {"interval_scale": 2.0}
    assert given["model"]["interval_scale"] == 1.25
    assert manifest_of(exported)["model"]["interval_scale"] == 1.5 and "inference" not in manifest_of(exported)["checkpoint"]
    # ucs-train --validate and the other PyTorch paths load it the same way; an explicit config wins.
    assert load_model(ckpt).config.interval_scale == 2.0
    assert load_model(ckpt, UCSNetConfig()).config.interval_scale == 1.5


@pytest.mark.parametrize("inference, expect", [
    ({"interval_scale": -1.0}, "interval_scale (lambda) must be a number from 0.01 to 100"),
    ({"interval_scale": float("nan")}, "interval_scale (lambda) must be a number from 0.01 to 100"),
    ({"interval_scale": 1e308}, "interval_scale (lambda) must be a number from 0.01 to 100"),
    ({"interval_scale": 10 ** 400}, "interval_scale (lambda) must be a number from 0.01 to 100"),
    ({"interval_scale": "2.0"}, "got '2.0'"),
    ({"planes": [64, 30, 8]}, "multiple of 8"),
    ({"planes": [64, 32, 8 * 10 ** 30]}, "at most 512"),
    ({"planes": {64: 1, 32: 1, 8: 1}}, "expected 3 values"),
    ({"sampling": "half_pixel"}, "must map some of planes, interval_scale"),
    ("2.0", "must map some of planes, interval_scale"),
])
def test_malformed_recorded_settings_are_refused_naming_the_key(peaked_checkpoint, inference, expect, tmp_path,
                                                                capsys):
    ckpt = _with_recorded(peaked_checkpoint, tmp_path / "bad.pth", inference)
    assert cli.main([str(ckpt), "--out", str(tmp_path / "out"), "--no-verify"]) == 2
    err = capsys.readouterr().err
    assert f"{ckpt}: 'inference'" in err and expect in err and "Traceback" not in err, err
    assert not (tmp_path / "out").exists()


# --------------------------------------------------------------------------- packaging


def test_pyproject_installs_every_package_under_ucsnet_deploy():
    conf = tomllib.loads((REPO / "pyproject.toml").read_text(encoding="utf-8"))["tool"]["setuptools"]
    packages = conf["packages"]
    assert packages and all(p == "ucsnet_deploy" or p.startswith("ucsnet_deploy.") for p in packages), packages
    for pkg in packages:
        folder = REPO / conf.get("package-dir", {}).get(pkg, pkg.replace(".", "/"))
        assert (folder / "__init__.py").is_file(), f"{pkg}: {folder} is not a package"


def test_runtime_imports_and_runs_an_export_without_torch(exported):
    code = textwrap.dedent(f"""
        import sys
        sys.modules["torch"] = None  # any import of torch now fails
        import numpy as np
        import ucsnet_deploy.backends.onnxruntime as graphs_mod
        import ucsnet_deploy.runtime.pipeline as pipeline
        from ucsnet_deploy.synth.rig import ring_rig
        graphs = graphs_mod.OnnxRuntimeGraphs({str(exported)!r}, threads=1)
        images = np.random.default_rng(0).random((3, 3, 64, 96), dtype=np.float32)
        K, E = ring_rig(3, 96, 64, distance=4.0, radius=0.3)
        out = pipeline.infer_view(graphs, pipeline.REFERENCE_OPS, graphs.features(images), range(3), K, E, 2.0, 6.0)
        assert out[2]["depth"].shape == (64, 96) and np.isfinite(out[2]["depth"]).all()
        assert sys.modules["torch"] is None
        print("ok")
    """)
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0 and proc.stdout.strip() == "ok", proc.stderr[-3000:]
