"""The OpenVINO backend: fp32 gives onnxruntime's depth; bf16 really runs reduced and stays close;
onnxruntime refuses reduced precision; ``ucs-run --backend openvino --precision bf16`` writes
its outputs and records backend and precision, and a rerun with another redoes the views."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("openvino", reason="OpenVINO (a dependency of the package) cannot be imported here: "
                    "pip install openvino")

from ucsnet_deploy.common.errors import ExportDirError  # noqa: E402
from ucsnet_deploy.export.verify import verification_inputs  # noqa: E402
from ucsnet_deploy.runtime.cli import main  # noqa: E402
from ucsnet_deploy.backends import open_backend  # noqa: E402
from ucsnet_deploy.backends.onnxruntime import OnnxRuntimeGraphs  # noqa: E402
from ucsnet_deploy.backends.openvino import OpenVinoGraphs, cpu_capabilities, runs_precision  # noqa: E402
from ucsnet_deploy.runtime.pipeline import get_ops, infer_view  # noqa: E402
from ucsnet_deploy.formats.mvsnet import read_pair  # noqa: E402
from ucsnet_deploy.formats.pfm import read_pfm  # noqa: E402
from ucsnet_deploy.synth.scene import synthesize  # noqa: E402

VIEWS = 4
FP32_P99_RTOL = 1e-4
#: Median relative stage depth difference of bf16 from fp32, measured on this input on an
#: AMX / AVX512-BF16 CPU: stage 1 1.2e-4, stage 2 1.35e-3, stage 3 1.33e-3 (p99 2.6e-2 to
#: 3.8e-2). The bound leaves a factor of about 4.
BF16_MEDIAN_RTOL = 5e-3
#: bf16 must differ from fp32 by more than fp32 rounding: OpenVINO fp32 against onnxruntime was
#: measured at a median of 2.7e-7 relative, bf16 against fp32 at 1.3e-3.
BF16_MIN_MEDIAN_DIFF = 1e-5
#: Largest probability difference from onnxruntime per stage, fp32. Stage 3 reads hypotheses each
#: backend made from its own stage-2 interval, so its differences are the chain's: 1.1e-4 and
#: 1.3e-4 measured on this input, against under 1e-4 for stages 1 and 2.
PROBABILITY_ATOL = (1e-4, 1e-4, 3e-4)


#: Why a bf16 test does not run on this CPU (OpenVINO refuses bf16 where the CPU has neither
#: AVX512-BF16 nor AMX; test_ucs_run_bf16_where_the_cpu_has_none_is_refused_before_anything_is_written
#: checks that refusal on every CPU).
BF16_SKIP = (f"this CPU has no BF16 in OpenVINO (its CPU plugin offers {', '.join(cpu_capabilities() or ())}): "
             "bf16 cannot run here")
needs_bf16 = pytest.mark.skipif(not runs_precision("bf16"), reason=BF16_SKIP)


def rel_diff(a, b):
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    return np.abs(a - b) / np.abs(b)


def run_view(graphs, inputs):
    images, K, E, dmin, dmax = inputs
    feats = graphs.features(images)
    return infer_view(graphs, get_ops("fast"), feats, range(len(images)), K, E, dmin, dmax)


@pytest.fixture(scope="module")
def depths(exported):
    """Every stage's depth of one generated view from onnxruntime and OpenVINO fp32 / bf16."""
    ort = OnnxRuntimeGraphs(exported, threads=1)
    inputs = verification_inputs(96, 128, VIEWS, ort.config)
    out = {"onnxruntime": run_view(ort, inputs)}
    for precision in ("fp32", "bf16") if runs_precision("bf16") else ("fp32",):
        graphs = OpenVinoGraphs(exported, threads=1, precision=precision)
        assert graphs.name == "openvino" and graphs.precision == precision
        out[precision] = run_view(graphs, inputs)
    return out


@pytest.mark.parametrize("stage", [0, 1, 2], ids=["stage1", "stage2", "stage3"])
def test_openvino_fp32_depth_equals_onnxruntime_depth_at_p99(depths, stage):
    a, b = depths["fp32"][stage]["depth"], depths["onnxruntime"][stage]["depth"]
    assert a.shape == b.shape and np.all(np.isfinite(a))
    p99 = np.percentile(rel_diff(a, b), 99)
    assert p99 <= FP32_P99_RTOL, f"OpenVINO fp32 depth differs from onnxruntime's: p99 {p99:.3g} relative"


@needs_bf16
@pytest.mark.parametrize("stage", [0, 1, 2], ids=["stage1", "stage2", "stage3"])
def test_bf16_median_depth_difference_from_fp32_is_small(depths, stage):
    bf16, fp32 = depths["bf16"][stage], depths["fp32"][stage]
    for kind in ("depth", "confidence", "interval"):
        assert bf16[kind].shape == fp32[kind].shape and np.all(np.isfinite(bf16[kind])), kind
    assert np.all((bf16["confidence"] >= 0) & (bf16["confidence"] <= 1 + 1e-6))
    median = np.median(rel_diff(bf16["depth"], fp32["depth"]))
    assert median < BF16_MEDIAN_RTOL, f"bf16 depth differs from fp32 by a median {median:.3g} relative"


@needs_bf16
def test_bf16_really_runs_reduced_so_its_depth_differs_from_fp32(depths):
    """A bf16 hint the CPU plugin ignored would give fp32's depth to rounding."""
    fp32_rounding = np.median(rel_diff(depths["fp32"][2]["depth"], depths["onnxruntime"][2]["depth"]))
    median = np.median(rel_diff(depths["bf16"][2]["depth"], depths["fp32"][2]["depth"]))
    assert median > BF16_MIN_MEDIAN_DIFF, (f"bf16 stage-3 depth equals fp32's (median difference {median:.3g}, "
                                           f"fp32 rounding {fp32_rounding:.3g}): it did not run reduced")
    assert median > 10 * fp32_rounding


def test_graphs_compiled_per_shape_give_each_size_its_own_correct_result(exported):
    """Each graph is compiled for the shapes it is called with: alternating two sizes, every call
    gives what onnxruntime gives at that size, and a size seen before gives the same bits again."""
    ov_graphs = OpenVinoGraphs(exported, threads=1, precision="fp32")
    ort = OnnxRuntimeGraphs(exported, threads=1)
    rng = np.random.default_rng(3)
    images = {size: rng.uniform(0, 1, (1, 3, *size)).astype(np.float32) for size in ((64, 96), (96, 64))}
    first = {}
    for size in [(64, 96), (96, 64), (64, 96), (96, 64)]:
        got = ov_graphs.features(images[size])
        want = ort.features(images[size])
        for g, w in zip(got, want):
            assert g.shape == w.shape
            assert np.abs(g - w).max() <= 1e-4 * max(1.0, np.abs(w).max())
        if size in first:
            assert all(np.array_equal(a, b) for a, b in zip(got, first[size]))
        first[size] = got


@pytest.mark.parametrize("precision,keep", [("fp32", False), ("bf16", False), ("fp32", True), ("bf16", True)])
def test_prepare_compiles_what_the_first_view_would_and_changes_no_result(exported, precision, keep):
    """prepare(h, w) readies the graphs for that size before the first view (the scan's start-up,
    timed as prepare_ms): giving buffers back, the feature graph and stage 1's network (stages 2
    and 3 compile in the background during the view); keeping them, all four graphs, each stage
    run once, so that the first view compiles nothing. The results are those of a backend that
    was not prepared."""
    if precision == "bf16" and not runs_precision("bf16"):
        pytest.skip(BF16_SKIP)
    images, K, E, dmin, dmax = verification_inputs(64, 96, 3, OpenVinoGraphs(exported, threads=1).config)

    def view(backend):  # as ucs-run runs a view: features one view at a time, the backend's ops
        feats = [backend.features(images[i:i + 1]) for i in range(len(images))]
        per_stage = [np.concatenate([f[s] for f in feats]) for s in range(3)]
        return backend.infer_view(per_stage, K, E, dmin, dmax, get_ops("fast"))

    plain = view(OpenVinoGraphs(exported, threads=1, precision=precision, keep_buffers=keep))
    prepared = OpenVinoGraphs(exported, threads=1, precision=precision, keep_buffers=keep)
    prepared.prepare(64, 96)
    assert prepared.describe()["prepare_ms"] > 0
    assert prepared.compiled == (4 if keep else 2), prepared.compiled
    again = view(prepared)
    assert prepared.compiled == 4, "the features or a prepared stage were compiled again, or a stage was not compiled"
    for a, b in zip(plain, again):
        for kind in ("depth", "confidence", "interval"):
            assert np.array_equal(a[kind], b[kind]), kind


def test_keeping_buffers_changes_no_result(exported):
    inputs = verification_inputs(64, 96, 3, OpenVinoGraphs(exported, threads=1).config)
    lean = run_view(OpenVinoGraphs(exported, threads=1, precision="fp32", keep_buffers=False), inputs)
    kept = run_view(open_backend("openvino", exported, threads=1, keep_buffers=True), inputs)
    for a, b in zip(lean, kept):
        for kind in ("depth", "confidence", "interval"):
            assert np.array_equal(a[kind], b[kind]), kind


def test_fp32_probability_output_matches_onnxruntime(exported):
    """The stage graphs are cut to the outputs asked for: asking for the probability volume too
    still gives onnxruntime's, and a distribution over the planes."""
    ort = OnnxRuntimeGraphs(exported, threads=1)
    inputs = verification_inputs(64, 96, 3, ort.config)
    images, K, E, dmin, dmax = inputs
    ops = get_ops("fast")
    ov_graphs = OpenVinoGraphs(exported, threads=1)
    got = infer_view(ov_graphs, ops, ov_graphs.features(images), range(3), K, E, dmin, dmax, with_probability=True)
    want = infer_view(ort, ops, ort.features(images), range(3), K, E, dmin, dmax, with_probability=True)
    for g, w, bound in zip(got, want, PROBABILITY_ATOL):
        assert g["probability"].shape == w["probability"].shape
        assert np.allclose(g["probability"].sum(axis=0), 1.0, atol=1e-4)
        assert np.abs(g["probability"] - w["probability"]).max() <= bound


def test_a_precision_the_cpu_cannot_run_is_refused_not_run_in_another():
    """On a CPU without bf16, OpenVINO's bf16 hint would run fp32 with nothing said."""
    from ucsnet_deploy.backends.openvino import check_precision

    check_precision("bf16", capabilities=["FP32", "BF16"], compiled_type="bf16")  # what it should run
    with pytest.raises(ExportDirError, match="--precision bf16: this CPU has no BF16"):
        check_precision("bf16", capabilities=["FP32", "FP16", "INT8"])
    with pytest.raises(ExportDirError, match="--precision fp16: OpenVINO compiled the graph for bf16"):
        check_precision("fp16", compiled_type="bf16")
    with pytest.raises(ExportDirError, match="compiled the graph for f32"):
        check_precision("bf16", compiled_type="f32")


def test_buffers_are_kept_by_default_for_reduced_precision_and_given_back_in_fp32(exported):
    assert OpenVinoGraphs(exported, threads=1, precision="fp32").keep_buffers is False
    assert OpenVinoGraphs(exported, threads=1, precision="fp32", keep_buffers=True).keep_buffers is True
    if runs_precision("bf16"):
        assert OpenVinoGraphs(exported, threads=1, precision="bf16").keep_buffers is True
        assert OpenVinoGraphs(exported, threads=1, precision="bf16", keep_buffers=False).keep_buffers is False


def test_release_buffers_is_refused_for_onnxruntime_and_not_taken_with_keep_buffers(tiny_scan, exported, tmp_path, capsys):
    with pytest.raises(ExportDirError, match="--release-buffers"):
        OnnxRuntimeGraphs(exported, keep_buffers=False)
    assert ucs_run(tiny_scan, exported, tmp_path / "a", "--backend", "onnxruntime", "--release-buffers") == 2
    assert ucs_run(tiny_scan, exported, tmp_path / "b", "--keep-buffers", "--release-buffers") == 2
    err = capsys.readouterr().err
    assert "--release-buffers" in err and "not allowed with" in err and "Traceback" not in err


def test_keep_buffers_is_refused_for_onnxruntime(exported):
    with pytest.raises(ExportDirError, match="--keep-buffers"):
        OnnxRuntimeGraphs(exported, keep_buffers=True)


@pytest.mark.parametrize("precision", ["bf16", "fp16"])
def test_onnxruntime_backend_refuses_reduced_precision_naming_the_option(exported, precision):
    with pytest.raises(ExportDirError, match="--precision") as info:
        OnnxRuntimeGraphs(exported, precision=precision)
    assert precision in str(info.value)


# --------------------------------------------------------------------------------------------
# ucs-run


def ucs_run(scan, export, out, *extra) -> int:
    return main([str(scan), "--model", str(export), "--out", str(out), "--no-progress", "--threads", "1",
                 "--views", "3", *map(str, extra)])


def report_of(out_scan: Path) -> dict:
    return json.loads((out_scan / "report.json").read_text())


def stage3_depths(out_scan: Path, refs) -> dict:
    return {r: read_pfm(out_scan / "depth" / f"{r:08d}.pfm") for r in refs}


@pytest.fixture(scope="module")
def tiny_scan(tmp_path_factory) -> Path:
    scan = tmp_path_factory.mktemp("openvino-scan") / "tiny"
    synthesize(scan, seed=31, views=3, width=128, height=96)
    return scan


@pytest.fixture(scope="module")
def bf16_run(tiny_scan, exported, tmp_path_factory):
    if not runs_precision("bf16"):
        pytest.skip(BF16_SKIP)
    out = tmp_path_factory.mktemp("openvino-run")
    rc = ucs_run(tiny_scan, exported, out, "--backend", "openvino", "--precision", "bf16")
    return {"rc": rc, "out": out}


@pytest.mark.parametrize("backend", ["openvino", "auto"])
def test_ucs_run_bf16_where_the_cpu_has_none_is_refused_before_anything_is_written(tiny_scan, exported, tmp_path,
                                                                                  monkeypatch, capsys, backend):
    """A CPU without AVX512-BF16 or AMX (OpenVINO's capabilities as such a CPU reports them): bf16
    is refused naming the option and what the CPU offers, not run in fp32 under a bf16 label."""
    import ucsnet_deploy.backends.openvino as ov_backend

    monkeypatch.setattr(ov_backend, "cpu_capabilities", lambda: ("WINOGRAD", "FP32", "INT8", "BIN", "EXPORT_IMPORT"))
    assert not ov_backend.runs_precision("bf16")
    assert ucs_run(tiny_scan, exported, tmp_path / "out", "--backend", backend, "--precision", "bf16") == 2
    err = capsys.readouterr().err
    assert "--precision bf16: this CPU has no BF16 support in OpenVINO (it offers WINOGRAD, FP32" in err
    assert "use --precision fp32" in err and "Traceback" not in err
    assert not (tmp_path / "out").exists()


def test_ucs_run_openvino_bf16_writes_outputs_and_records_backend_and_precision(bf16_run, tiny_scan):
    assert bf16_run["rc"] == 0
    out = bf16_run["out"] / tiny_scan.name
    refs = [r for r, _ in read_pair(tiny_scan / "pair.txt")]
    for r in refs:
        for kind in ("depth", "confidence", "interval"):
            for suffix, shape in (("", (96, 128)), ("_stage1", (24, 32)), ("_stage2", (48, 64))):
                m = read_pfm(out / kind / f"{r:08d}{suffix}.pfm")
                assert m.shape == shape and np.all(np.isfinite(m)), f"{kind} {r} {suffix}"
    rep = report_of(out)
    assert rep["backend"] == "openvino" and rep["precision"] == "bf16"
    # The scan's start-up readied the graphs before the first view (prepare): with buffers kept,
    # all four, so that no view compiled one.
    assert rep["prepare_ms"] > 0 and rep["startup_ms"] > 0 and rep["graphs_compiled"] == 4
    assert rep["keep_buffers"] is True, "bf16 keeps its buffers unless --release-buffers says otherwise"
    assert sorted(v["id"] for v in rep["views"]) == refs and rep["skipped"] == [] and rep["failed"] == []
    for r in refs:
        identity = json.loads((out / "records" / f"{r:08d}.json").read_text())["identity"]
        assert identity["backend"] == "openvino" and identity["precision"] == "bf16"


def test_ucs_run_keep_buffers_is_recorded_and_refused_where_it_does_not_apply(tiny_scan, exported, tmp_path, capsys):
    assert ucs_run(tiny_scan, exported, tmp_path / "a", "--backend", "openvino", "--keep-buffers") == 0
    assert report_of(tmp_path / "a" / tiny_scan.name)["keep_buffers"] is True
    capsys.readouterr()
    assert ucs_run(tiny_scan, exported, tmp_path / "b", "--backend", "onnxruntime", "--keep-buffers") == 2
    err = capsys.readouterr().err
    assert "--keep-buffers" in err and "openvino" in err and "Traceback" not in err
    assert not (tmp_path / "b").exists()


def test_a_view_recorded_with_other_providers_is_redone(bf16_run, tiny_scan, exported, tmp_path):
    """The record identity carries the execution providers: a view done on another device (here a
    record edited to say CUDA) is redone, the others are found done."""
    out_root = tmp_path / "out"
    shutil.copytree(bf16_run["out"], out_root)
    out = out_root / tiny_scan.name
    refs = [r for r, _ in read_pair(tiny_scan / "pair.txt")]
    path = out / "records" / f"{refs[0]:08d}.json"
    record = json.loads(path.read_text())
    assert record["identity"]["providers"] == ["openvino-CPU-bf16"]
    record["identity"]["providers"] = ["CUDAExecutionProvider", "CPUExecutionProvider"]
    path.write_text(json.dumps(record))
    assert ucs_run(tiny_scan, exported, out_root, "--backend", "openvino", "--precision", "bf16") == 0
    assert report_of(out)["skipped"] == refs[1:]


def test_rerun_with_other_precision_or_backend_redoes_the_views(bf16_run, tiny_scan, exported, tmp_path):
    out_root = tmp_path / "out"
    shutil.copytree(bf16_run["out"], out_root)
    out = out_root / tiny_scan.name
    refs = [r for r, _ in read_pair(tiny_scan / "pair.txt")]
    bf16_depth = stage3_depths(out, refs)

    # Control: the same backend and precision finds every view done.
    assert ucs_run(tiny_scan, exported, out_root, "--backend", "openvino", "--precision", "bf16") == 0
    assert report_of(out)["skipped"] == refs

    assert ucs_run(tiny_scan, exported, out_root, "--backend", "openvino", "--precision", "fp32") == 0
    rep = report_of(out)
    assert rep["skipped"] == [] and rep["precision"] == "fp32" and rep["backend"] == "openvino"
    fp32_depth = stage3_depths(out, refs)
    # The maps were really recomputed in fp32, not left from the bf16 run.
    assert all(not np.array_equal(fp32_depth[r], bf16_depth[r]) for r in refs)

    assert ucs_run(tiny_scan, exported, out_root, "--backend", "onnxruntime") == 0
    rep = report_of(out)
    assert rep["skipped"] == [] and rep["backend"] == "onnxruntime" and rep["precision"] == "fp32"
    ort_depth = stage3_depths(out, refs)
    for r in refs:
        assert np.percentile(rel_diff(ort_depth[r], fp32_depth[r]), 99) <= FP32_P99_RTOL


# --------------------------------------------------------------------------------------------
# The cost volume in the layout and precision the networks read


def backend_view(graphs, inputs, with_probability=False):
    """One view through the backend's own per-view step (as ucs-run runs it): its ops write the
    volume as the backend reads it."""
    images, K, E, dmin, dmax = inputs
    feats = [[graphs.prepare_features(f[0], get_ops("fast")) for f in graphs.features(images[i:i + 1])]
             for i in range(len(images))]
    return graphs.infer_view([list(s) for s in zip(*feats)], K, E, dmin, dmax, get_ops("fast"),
                             with_probability=with_probability)


@pytest.mark.parametrize("precision, dtype", [("fp32", np.float32), ("bf16", np.uint16)])
def test_openvino_is_handed_the_volume_channels_last_in_its_networks_precision(exported, monkeypatch, precision,
                                                                                dtype):
    from ucsnet_deploy.backends.base import ChannelsLastVolume

    if precision == "bf16" and not runs_precision("bf16"):
        pytest.skip(BF16_SKIP)

    graphs = OpenVinoGraphs(exported, threads=1, precision=precision)
    seen = []
    stage = graphs.stage
    monkeypatch.setattr(graphs, "stage", lambda s, cost, hyp, p=False: seen.append(cost) or stage(s, cost, hyp, p))
    inputs = verification_inputs(64, 96, 3, graphs.config)
    backend_view(graphs, inputs)
    cfg = graphs.config
    assert [type(c) for c in seen] == [ChannelsLastVolume] * 3
    assert [c.dtype for c in seen] == [np.dtype(dtype)] * 3
    assert [c.shape for c in seen] == [(1, d, 64 // s, 96 // s, ch)
                                       for d, s, ch in zip(cfg.planes, cfg.feature_scales, cfg.feature_channels)]


@pytest.mark.parametrize("precision, bound", [("fp32", FP32_P99_RTOL), ("bf16", BF16_MEDIAN_RTOL)])
def test_channels_last_depth_equals_the_graphs_layout_depth(exported, precision, bound):
    """fp32: the same networks on the same values, another layout and the regression as the
    custom op: equal to rounding; bf16: the volume rounded to bf16 by us instead of by OpenVINO."""
    if precision == "bf16" and not runs_precision("bf16"):
        pytest.skip(BF16_SKIP)
    graphs = OpenVinoGraphs(exported, threads=1, precision=precision)
    inputs = verification_inputs(64, 96, 3, graphs.config)
    ours = backend_view(graphs, inputs)
    theirs = run_view(graphs, inputs)
    for s in range(3):
        diff = rel_diff(ours[s]["depth"], theirs[s]["depth"])
        stat = np.percentile(diff, 99) if precision == "fp32" else np.median(diff)
        assert stat <= bound, f"{precision} stage {s + 1}: {stat:.3g}"


def test_channels_last_probability_is_a_distribution_matching_onnxruntime(exported):
    ort = OnnxRuntimeGraphs(exported, threads=1)
    inputs = verification_inputs(64, 96, 3, ort.config)
    images, K, E, dmin, dmax = inputs
    got = backend_view(OpenVinoGraphs(exported, threads=1), inputs, with_probability=True)
    want = infer_view(ort, get_ops("fast"), ort.features(images), range(3), K, E, dmin, dmax, with_probability=True)
    for g, w, bound in zip(got, want, PROBABILITY_ATOL):
        assert np.allclose(g["probability"].sum(axis=0), 1.0, atol=1e-4)
        assert np.abs(g["probability"] - w["probability"]).max() <= bound


def test_a_views_stage_networks_compile_in_the_background_ahead_of_their_use(exported, monkeypatch):
    """features() of an image of a new size compiles stage 1's network for it in the background,
    each stage the next one's: the view's own thread compiles none of them."""
    import threading

    graphs = OpenVinoGraphs(exported, threads=1)
    threads = []
    compile = graphs._compile
    monkeypatch.setattr(graphs, "_compile", lambda name, *a: threads.append((name, threading.current_thread().name))
                        or compile(name, *a))
    inputs = verification_inputs(64, 96, 3, graphs.config)
    backend_view(graphs, inputs)
    graphs.wait_compiled()
    on_main = [name for name, thread in threads if thread == threading.current_thread().name]
    assert on_main == ["feature"], threads
    assert sorted(name for name, thread in threads if thread.startswith("ucs-openvino-compile")) == \
        ["stage1", "stage2", "stage3"]
    # A second view of the same size compiles nothing at all.
    before = len(threads)
    backend_view(graphs, inputs)
    assert len(threads) == before


def test_a_views_later_stages_compile_ahead_for_its_own_size_not_the_last_features_size(exported, monkeypatch):
    """Views of a scan may differ in size: features of another size computed after a reference's
    (a later view's) must not make its stages 2 and 3 compile for that other size on its thread."""
    import threading

    graphs = OpenVinoGraphs(exported, threads=1)
    threads = []
    compile = graphs._compile
    monkeypatch.setattr(graphs, "_compile", lambda name, key, *a: threads.append(
        (name, key[0][0][1], threading.current_thread().name)) or compile(name, key, *a))
    images, K, E, dmin, dmax = verification_inputs(64, 96, 3, graphs.config)
    ops = get_ops("fast")
    feats = [[graphs.prepare_features(f[0], ops) for f in graphs.features(images[i:i + 1])] for i in range(3)]
    graphs.features(np.zeros((1, 3, 96, 64), np.float32))  # a portrait view's features, after the reference's
    graphs.infer_view([list(s) for s in zip(*feats)], K, E, dmin, dmax, ops)
    graphs.wait_compiled()
    on_main = [(name, shape) for name, shape, thread in threads if thread == threading.current_thread().name]
    assert [name for name, _ in on_main] == ["feature", "feature"], threads
    ahead = {(name, shape) for name, shape, thread in threads if thread != threading.current_thread().name}
    cfg = graphs.config
    for s, name in enumerate(("stage1", "stage2", "stage3")):
        k = cfg.feature_scales[s]
        assert (name, (1, cfg.planes[s], 64 // k, 96 // k, cfg.feature_channels[s])) in ahead, (name, ahead)


def test_a_scan_of_three_image_sizes_compiles_each_graph_once_per_size(exported):
    """Views of several sizes read in id order (sizes cycling): every prepared size keeps its
    compiled graphs, so none is compiled twice."""
    graphs = OpenVinoGraphs(exported, threads=1)
    sizes = [(64, 96), (96, 64), (64, 64)]
    for h, w in sizes:
        graphs.prepare(h, w)
    graphs.wait_compiled()
    before = graphs.compiled
    for _ in range(2):
        for h, w in sizes:
            graphs.features(np.zeros((1, 3, h, w), np.float32))
    graphs.wait_compiled()
    assert graphs.compiled == before, f"{graphs.compiled - before} graphs compiled again"


def test_the_compiled_shapes_kept_per_graph_are_bounded_however_many_sizes_are_prepared(exported):
    """Each compiled shape holds its memory: a long-lived process that meets many sizes (the API,
    a Ray actor) keeps at most CACHE_MAX of them per graph, the latest, and still runs the others."""
    graphs = OpenVinoGraphs(exported, threads=1)
    sizes = [(64, 64 + 32 * k) for k in range(graphs.CACHE_MAX + 2)]
    for h, w in sizes:
        graphs.prepare(h, w)
        graphs.features(np.zeros((1, 3, h, w), np.float32))
    graphs.wait_compiled()
    assert max(len(c) for c in graphs._compiled.values()) <= graphs.CACHE_MAX, \
        {k: len(c) for k, c in graphs._compiled.items()}
    feats = graphs.features(np.zeros((1, 3, *sizes[0]), np.float32))  # an evicted size compiles again
    assert feats[0].shape[-2:] == (sizes[0][0] // 4, sizes[0][1] // 4)
