"""``ucs-export --portable``: ``ucsnet.onnx`` in standard operators reproduces ``UCSNet.forward``
at any view count and size, the manifest documents it, the split export is unchanged beside it,
the custom operators as ``ucsnet``-domain ONNX functions match their NumPy references, and
``ucs-run --portable`` writes what the split graphs write."""

from __future__ import annotations

import hashlib
import json
import shutil

import numpy as np
import onnx
import onnxruntime as ort
import pytest
import torch
from portable_support import (DEPTH_P99_RTOL, STAGE_SUFFIXES, png_scan, portable_export, rel_diff, split_run,
                              ucs_run)
from turn_support import store_turned

from ucsnet_deploy.common.manifest import FORMAT_VERSION, GRAPH_NAMES, manifest_config
from ucsnet_deploy.custom_ops import adaptive_thin_volume, plane_sweep, warp_variance
from ucsnet_deploy.custom_ops import onnx_functions
from ucsnet_deploy.custom_ops.projection import relative_projections
from ucsnet_deploy.export.verify import verification_inputs
from ucsnet_deploy.models import load_model
from ucsnet_deploy.backends.portable import PortableGraphs, portable_inputs
from ucsnet_deploy.formats.pfm import read_pfm
from ucsnet_deploy.synth.rig import ring_rig

MAPS = ("depth", "confidence", "interval")
#: (height, width, views): neither is one of the exporter's verification cases; 2 is the fewest views.
FIDELITY_CASES = ((64, 128, 2), (96, 96, 4))
FUNCTION_ATOL = 1e-5


@pytest.fixture(scope="module")
def export_dir(peaked_checkpoint, tmp_path_factory):
    return portable_export(peaked_checkpoint, tmp_path_factory)


@pytest.fixture(scope="module")
def manifest(export_dir):
    return json.loads((export_dir / "manifest.json").read_text(encoding="utf-8"))


@pytest.fixture(scope="module")
def portable_graphs(export_dir):
    return PortableGraphs(export_dir, threads=2)


@pytest.fixture(scope="module")
def portable_model(export_dir):
    return onnx.load(str(export_dir / "ucsnet.onnx"))


def _dims(value_info):
    return [d.dim_param if d.HasField("dim_param") else d.dim_value for d in value_info.type.tensor_type.shape.dim]


# --------------------------------------------------------------------------------------------
# The export


def test_portable_export_verifies_against_pytorch_at_two_sizes_and_view_counts(manifest):
    v = manifest["portable"]["verification"]
    assert v["passed"] is True
    sizes = {(c["height"], c["width"]) for c in v["cases"]}
    views = {c["views"] for c in v["cases"]}
    assert len(sizes) >= 2 and len(views) >= 2
    assert v["depth_rtol"] == DEPTH_P99_RTOL
    assert 0 <= v["worst_depth_p99_rel"] <= DEPTH_P99_RTOL
    assert v["worst_depth_max_rel"] >= v["worst_depth_p99_rel"]
    assert set(v["stages"]) == {"stage1", "stage2", "stage3"}


@pytest.mark.parametrize("height,width,views", FIDELITY_CASES)
def test_portable_depth_matches_pytorch_forward_at_other_sizes_and_view_counts(
        portable_graphs, peaked_checkpoint, height, width, views):
    model = load_model(peaked_checkpoint)
    images, K, E, dmin, dmax = verification_inputs(height, width, views, model.config, seed=7 + views)
    with torch.no_grad():
        ref = model(torch.from_numpy(images)[None], torch.from_numpy(K)[None], torch.from_numpy(E)[None],
                    torch.tensor([dmin]), torch.tensor([dmax]))
    got = portable_graphs.infer_arrays(images, K, E, dmin, dmax)
    for s in range(3):
        expected = ref[s]["depth"][0].numpy()
        assert got[s]["depth"].shape == expected.shape
        p99 = np.percentile(rel_diff(got[s]["depth"], expected), 99)
        assert p99 <= DEPTH_P99_RTOL, f"stage {s + 1}: depth p99 relative error {p99:.3g}"


def test_portable_export_keeps_split_graphs_and_format_version(export_dir, manifest):
    assert manifest["format_version"] == FORMAT_VERSION
    assert list(manifest["graphs"]) == list(GRAPH_NAMES)
    for g in manifest["graphs"].values():
        assert hashlib.sha256((export_dir / g["file"]).read_bytes()).hexdigest() == g["sha256"]
    assert manifest["verification"]["passed"] is True  # the split graphs are verified as before
    files = {p.name for p in export_dir.iterdir()}
    split_files = {g["file"] for g in manifest["graphs"].values()}
    assert files == split_files | {"manifest.json", "ucsnet.onnx", "ucsnet_functions.onnx"}


def test_portable_graph_uses_standard_operators_and_the_sampling_convention(portable_model, manifest):
    m = portable_model
    onnx.checker.check_model(onnx.shape_inference.infer_shapes(m, strict_mode=True), full_check=True)
    assert {o.domain for o in m.opset_import} <= {"", "ai.onnx"}
    assert {n.domain for n in m.graph.node} <= {"", "ai.onnx"} and not m.functions
    grid = [n for n in m.graph.node if n.op_type == "GridSample"]
    resize = [n for n in m.graph.node if n.op_type == "Resize"]
    assert len(grid) == 3 and len(resize) == 4  # one warp per stage; depth and interval twice
    want = int(manifest["model"]["sampling"] == "align_corners")
    for n in grid:
        attrs = {a.name: onnx.helper.get_attribute_value(a) for a in n.attribute}
        assert attrs["align_corners"] == want and attrs["padding_mode"] == b"zeros"
    for n in resize:
        attrs = {a.name: onnx.helper.get_attribute_value(a) for a in n.attribute}
        assert attrs["mode"] == b"linear" and attrs["coordinate_transformation_mode"] == b"half_pixel"
    # No loop over source views: the view count is a graph axis.
    assert not {"Loop", "Scan", "If"} & {n.op_type for n in m.graph.node}


def test_manifest_documents_every_portable_input_and_output(export_dir, manifest, portable_model):
    p = manifest["portable"]
    assert p["file"] == "ucsnet.onnx"
    assert p["sha256"] == hashlib.sha256((export_dir / p["file"]).read_bytes()).hexdigest()
    g = portable_model.graph
    for declared, actual in ((p["inputs"], g.input), (p["outputs"], g.output)):
        assert [d["name"] for d in declared] == [a.name for a in actual]
        for d, a in zip(declared, actual):
            assert d["shape"] == _dims(a), d["name"]
            assert d["dtype"] == "float32" and d["layout"] and d["units"] and d["description"], d["name"]
    assert [o["name"] for o in p["outputs"]] == [f"{k}{s}" for s in STAGE_SUFFIXES for k in MAPS]
    assert {"stage_intrinsics", "projection", "relative_projection", "warp"} <= set(p["host_math"])
    assert "inverse(P_ref)" in p["host_math"]["relative_projection"]


def test_portable_inputs_are_the_projections_the_split_runtime_uses(manifest):
    rng = np.random.default_rng(3)
    K, E = ring_rig(4, 96, 64, distance=4.0, radius=0.25, jitter=0.2, rng=rng)
    feeds = portable_inputs(np.zeros((4, 3, 64, 96), np.float32), K, E, 2.0, 6.0, manifest_config(manifest))
    assert feeds["projections"].shape == (3, 3, 4, 4) and feeds["projections"].dtype == np.float32
    for s, scale in enumerate(manifest["model"]["feature_scales"]):
        np.testing.assert_array_equal(feeds["projections"][s], relative_projections(K, E, scale))
    assert feeds["depth_range"].tolist() == [2.0, 6.0]


# --------------------------------------------------------------------------------------------
# The custom operators as ONNX functions


def _session(model):
    return ort.InferenceSession(model.SerializeToString(), providers=["CPUExecutionProvider"])


def _stage_step_inputs(seed=0, h=32, w=48, C=8, S=3):
    import cv2

    rng = np.random.default_rng(seed)

    def smooth():
        noise = rng.random((h // 4 + 1, w // 4 + 1, C), dtype=np.float32)
        return cv2.resize(noise, (w, h), interpolation=cv2.INTER_CUBIC).transpose(2, 0, 1)

    feats = np.ascontiguousarray(np.stack([smooth() for _ in range(S + 1)]), np.float32)
    K, E = ring_rig(S + 1, 2 * w, 2 * h, distance=4.0, radius=0.25, jitter=0.2, rng=rng)
    return {"reference": feats[0], "sources": feats[1:], "projections": relative_projections(K, E, 2),
            "depth_previous": (3.0 + rng.random((h // 2, w // 2))).astype(np.float32),
            "interval_previous": (0.05 + 0.4 * rng.random((h // 2, w // 2))).astype(np.float32)}


@pytest.mark.parametrize("sampling", ["align_corners", "half_pixel"])
def test_onnx_functions_match_the_numpy_reference_ops(sampling):
    planes = 16
    model = onnx_functions.functions_model(planes=planes, align_corners=int(sampling == "align_corners"))
    onnx.checker.check_model(model, full_check=True)
    assert {f.domain for f in model.functions} == {onnx_functions.DOMAIN}
    feeds = _stage_step_inputs()
    hyp, cost = _session(model).run(["hypotheses", "cost_volume"], feeds)
    h, w = feeds["reference"].shape[1:]
    hyp_ref = adaptive_thin_volume(feeds["depth_previous"], feeds["interval_previous"], planes, h, w)
    cost_ref = warp_variance(feeds["reference"], list(feeds["sources"]), feeds["projections"], hyp_ref, sampling)
    np.testing.assert_allclose(hyp, hyp_ref, rtol=FUNCTION_ATOL, atol=0)
    # The variance of features in [0, 1]: absolute, on the same hypotheses.
    cost_same = warp_variance(feeds["reference"], list(feeds["sources"]), feeds["projections"], hyp, sampling)
    np.testing.assert_allclose(cost, cost_same, rtol=0, atol=FUNCTION_ATOL)
    np.testing.assert_allclose(cost, cost_ref, rtol=0, atol=FUNCTION_ATOL)
    assert float(np.abs(cost_ref).max()) > 100 * FUNCTION_ATOL  # a volume that would show a wrong warp


def test_plane_sweep_function_matches_the_numpy_reference():
    model = onnx_functions.single_function_model("PlaneSweep", planes=8)
    onnx.checker.check_model(model, full_check=True)
    (got,) = _session(model).run(None, {"depth_range": np.array([2.0, 6.0], np.float32),
                                        "size": np.array([3, 5], np.int64)})
    np.testing.assert_allclose(got, plane_sweep(2.0, 6.0, 8, 3, 5), rtol=FUNCTION_ATOL, atol=0)


def test_export_carries_the_functions_model_with_its_definitions(export_dir, manifest):
    f = manifest["portable"]["functions"]
    path = export_dir / f["file"]
    assert f["sha256"] == hashlib.sha256(path.read_bytes()).hexdigest()
    model = onnx.load(str(path))
    onnx.checker.check_model(model, full_check=True)
    assert sorted(fn.name for fn in model.functions) == sorted(f["functions"])
    assert {(n.domain, n.op_type) for n in model.graph.node if n.domain} == {
        ("ucsnet", "AdaptiveThinVolume"), ("ucsnet", "WarpVariance")}
    # Bodies in standard operators only: nothing the model does not define itself.
    assert {n.domain for fn in model.functions for n in fn.node} <= {"", "ai.onnx"}
    assert [i.name for i in model.graph.input] == [i["name"] for i in f["inputs"]]


def test_inlined_functions_model_runs_in_openvino_like_onnxruntime():
    ov = pytest.importorskip("openvino")
    import onnx.inliner

    model = onnx_functions.functions_model(planes=16, align_corners=1)
    inlined = onnx.inliner.inline_local_functions(model)
    assert not inlined.functions
    onnx.checker.check_model(inlined, full_check=True)
    feeds = _stage_step_inputs(seed=1)
    core = ov.Core()
    compiled = core.compile_model(core.read_model(inlined.SerializeToString(), b""), "CPU",
                                  {"INFERENCE_PRECISION_HINT": "f32"})
    got = compiled(feeds)
    expected = _session(model).run(["hypotheses", "cost_volume"], feeds)
    for name, e in zip(("hypotheses", "cost_volume"), expected):
        np.testing.assert_allclose(got[name], e, rtol=FUNCTION_ATOL, atol=FUNCTION_ATOL)


# --------------------------------------------------------------------------------------------
# ucs-run --portable


@pytest.fixture(scope="module")
def scan(tmp_path_factory):
    return png_scan(tmp_path_factory)


@pytest.fixture(scope="module")
def portable_run(scan, export_dir, tmp_path_factory):
    out = tmp_path_factory.mktemp("portable-run")
    rc = ucs_run(scan, export_dir, out, "--portable")
    return {"rc": rc, "out": out / scan.name}


def _outputs(out_scan):
    return sorted(str(p.relative_to(out_scan)) for p in out_scan.rglob("*")
                  if p.is_file() and p.suffix in (".pfm", ".txt", ".jpg", ".png"))


def test_ucs_run_portable_writes_the_split_layout_and_matches_its_depth(scan, export_dir, portable_run,
                                                                         tmp_path_factory):
    assert portable_run["rc"] == 0
    split = split_run(scan, export_dir, tmp_path_factory)
    got = portable_run["out"]
    assert _outputs(got) == _outputs(split) and _outputs(got)
    for p in sorted((split / "depth").glob("*.pfm")):
        diff = rel_diff(read_pfm(got / "depth" / p.name), read_pfm(p))
        assert np.percentile(diff, 99) <= DEPTH_P99_RTOL, f"{p.name}: p99 {np.percentile(diff, 99):.3g}"
    report = json.loads((got / "report.json").read_text())
    assert report["backend"] == "portable" and not report["failed"]
    assert report["ops"] == "graph"  # the graph's own warp and hypotheses ran, no ops of ours
    assert all(v["latency_ms"]["total"] > 0 and "end_to_end" in v["steps_ms"] for v in report["views"])
    # The graph runs features and stages as one: no time of theirs is made up (None, "-" printed).
    assert all(v["latency_ms"][k] is None for v in report["views"] for k in ("features", "stage1", "stage2", "stage3"))
    assert report["summary"]["latency_ms_mean"]["stage1"] is None
    assert report["summary"]["latency_ms_mean"]["total"] > 0
    from ucsnet_deploy.runtime.report import format_summary

    mean_row = next(line for line in format_summary(report).splitlines() if line.split()[:1] == ["mean"])
    cells = mean_row.split()[1:]  # features, stage1, stage2, stage3, total
    assert cells[:4] == ["-", "-", "-", "-"] and float(cells[4]) > 0


def test_ucs_run_portable_turns_a_source_stored_upside_down_back(scan, export_dir, portable_run, tmp_path):
    """The portable graph takes a reference's views as one batch of one size: a half turn keeps the
    size, so a view stored upside down is turned back there too, and the references it serves get
    the upright scan's depth (run as stored, they do not)."""
    turned = tmp_path / scan.name
    shutil.copytree(scan, turned)
    store_turned(turned, 2, 2)
    for mode in ("auto", "off"):
        assert ucs_run(turned, export_dir, tmp_path / mode, "--portable", "--turn-sources", mode) == 0
    refs = [int(p.stem) for p in (portable_run["out"] / "records").glob("*.json")]
    served = 0
    for vid in refs:
        rec = json.loads((tmp_path / "auto" / scan.name / "records" / f"{vid:08d}.json").read_text())["view"]
        if vid == 2 or 2 not in rec["sources"]:
            continue
        served += 1
        assert dict(zip(rec["sources"], rec["source_turns"]))[2] == 2
        upright = read_pfm(portable_run["out"] / "depth" / f"{vid:08d}.pfm")
        auto = rel_diff(read_pfm(tmp_path / "auto" / scan.name / "depth" / f"{vid:08d}.pfm"), upright)
        off = rel_diff(read_pfm(tmp_path / "off" / scan.name / "depth" / f"{vid:08d}.pfm"), upright)
        assert np.percentile(auto, 99) <= DEPTH_P99_RTOL, f"view {vid}: p99 {np.percentile(auto, 99):.3g}"
        assert np.percentile(off, 99) > 10 * DEPTH_P99_RTOL, f"view {vid}: as stored, p99 {np.percentile(off, 99):.3g}"
    assert served >= 2


def _copy(export_dir, dest):
    shutil.copytree(export_dir, dest)
    return dest


def test_ucs_run_portable_refuses_an_export_without_portable_graph(export_dir, scan, tmp_path, capsys):
    bare = _copy(export_dir, tmp_path / "export")
    manifest = json.loads((bare / "manifest.json").read_text())
    del manifest["portable"]
    (bare / "manifest.json").write_text(json.dumps(manifest))
    assert ucs_run(scan, bare, tmp_path / "out", "--portable") == 2
    err = capsys.readouterr().err
    assert "'portable'" in err and "ucs-export --portable" in err and "Traceback" not in err


def test_ucs_run_portable_refuses_a_modified_portable_graph(export_dir, scan, tmp_path, capsys):
    bad = _copy(export_dir, tmp_path / "export")
    with open(bad / "ucsnet.onnx", "ab") as f:
        f.write(b"\0")
    assert ucs_run(scan, bad, tmp_path / "out", "--portable") == 2
    assert "portable.sha256" in capsys.readouterr().err


def test_ucs_run_portable_refuses_another_backend(export_dir, scan, tmp_path, capsys):
    assert ucs_run(scan, export_dir, tmp_path / "out", "--portable", "--backend", "openvino") == 2
    assert "--portable" in capsys.readouterr().err


def test_ucs_run_portable_runs_a_view_stored_sideways_turned_into_its_references_batch(scan, export_dir,
                                                                                      portable_run, tmp_path):
    """A view stored a quarter turn has the other shape: turned back it fits the batch of every
    reference it serves, and as a reference it is turned to its upright sources (its maps turned
    back): the whole scan runs, with the upright scan's depth."""
    turned = tmp_path / scan.name
    shutil.copytree(scan, turned)
    store_turned(turned, 2, 1)
    assert ucs_run(turned, export_dir, tmp_path / "auto", "--portable") == 0
    report = json.loads((tmp_path / "auto" / scan.name / "report.json").read_text())
    assert report["failed"] == []
    refs = [int(p.stem) for p in (portable_run["out"] / "records").glob("*.json")]
    assert 2 in refs
    for vid in refs:
        rec = json.loads((tmp_path / "auto" / scan.name / "records" / f"{vid:08d}.json").read_text())["view"]
        upright = read_pfm(portable_run["out"] / "depth" / f"{vid:08d}.pfm")
        if vid == 2:
            assert rec["reference_turns"] == 3 and set(rec["source_turns"]) == {0}
            upright = np.rot90(upright, -1)  # as view 2 is stored
        elif 2 in rec["sources"]:
            assert dict(zip(rec["sources"], rec["source_turns"]))[2] == 3
        got = read_pfm(tmp_path / "auto" / scan.name / "depth" / f"{vid:08d}.pfm")
        assert got.shape == upright.shape
        assert np.percentile(rel_diff(got, upright), 99) <= DEPTH_P99_RTOL, vid
    # As stored, the other shape cannot join a batch: refused, naming the view and the option.
    assert ucs_run(turned, export_dir, tmp_path / "off", "--portable", "--turn-sources", "off") == 2
