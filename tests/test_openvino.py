"""The OpenVINO backend: fp32 gives onnxruntime's depth; bf16 really runs reduced and stays close;
onnxruntime refuses reduced precision; ``ucs-run --backend openvino --precision bf16`` writes
its outputs and records backend and precision, and a rerun with another redoes the views."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("openvino", reason="the OpenVINO backend is an optional extra: "
                    "pip install 'ucsnet-deploy[openvino]' (the 'test' extra installs it)")

from ucsnet_deploy.common.errors import ExportDirError  # noqa: E402
from ucsnet_deploy.export.verify import verification_inputs  # noqa: E402
from ucsnet_deploy.runtime.cli import main  # noqa: E402
from ucsnet_deploy.runtime.graphs import OnnxRuntimeGraphs, OpenVinoGraphs, open_graphs  # noqa: E402
from ucsnet_deploy.runtime.pipeline import get_ops, infer_view  # noqa: E402
from ucsnet_deploy.runtime.scan import read_pair, read_pfm  # noqa: E402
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
    for precision in ("fp32", "bf16"):
        graphs = OpenVinoGraphs(exported, threads=1, precision=precision)
        assert graphs.backend == "openvino" and graphs.precision == precision
        out[precision] = run_view(graphs, inputs)
    return out


@pytest.mark.parametrize("stage", [0, 1, 2], ids=["stage1", "stage2", "stage3"])
def test_openvino_fp32_depth_equals_onnxruntime_depth_at_p99(depths, stage):
    a, b = depths["fp32"][stage]["depth"], depths["onnxruntime"][stage]["depth"]
    assert a.shape == b.shape and np.all(np.isfinite(a))
    p99 = np.percentile(rel_diff(a, b), 99)
    assert p99 <= FP32_P99_RTOL, f"OpenVINO fp32 depth differs from onnxruntime's: p99 {p99:.3g} relative"


@pytest.mark.parametrize("stage", [0, 1, 2], ids=["stage1", "stage2", "stage3"])
def test_bf16_median_depth_difference_from_fp32_is_small(depths, stage):
    bf16, fp32 = depths["bf16"][stage], depths["fp32"][stage]
    for kind in ("depth", "confidence", "interval"):
        assert bf16[kind].shape == fp32[kind].shape and np.all(np.isfinite(bf16[kind])), kind
    assert np.all((bf16["confidence"] >= 0) & (bf16["confidence"] <= 1 + 1e-6))
    median = np.median(rel_diff(bf16["depth"], fp32["depth"]))
    assert median < BF16_MEDIAN_RTOL, f"bf16 depth differs from fp32 by a median {median:.3g} relative"


def test_bf16_really_runs_reduced_so_its_depth_differs_from_fp32(depths):
    """A bf16 hint the CPU plugin ignored would give fp32's depth to rounding."""
    fp32_rounding = np.median(rel_diff(depths["fp32"][2]["depth"], depths["onnxruntime"][2]["depth"]))
    median = np.median(rel_diff(depths["bf16"][2]["depth"], depths["fp32"][2]["depth"]))
    assert median > BF16_MIN_MEDIAN_DIFF, (f"bf16 stage-3 depth equals fp32's (median difference {median:.3g}, "
                                           f"fp32 rounding {fp32_rounding:.3g}): it did not run reduced")
    assert median > 10 * fp32_rounding


@pytest.mark.parametrize("precision", ["bf16", "fp16"])
def test_onnxruntime_backend_refuses_reduced_precision_naming_the_option(exported, precision):
    with pytest.raises(ExportDirError, match="--precision") as info:
        open_graphs(exported, backend="onnxruntime", precision=precision)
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
    out = tmp_path_factory.mktemp("openvino-run")
    rc = ucs_run(tiny_scan, exported, out, "--backend", "openvino", "--precision", "bf16")
    return {"rc": rc, "out": out}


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
    assert sorted(v["id"] for v in rep["views"]) == refs and rep["skipped"] == [] and rep["failed"] == []
    for r in refs:
        identity = json.loads((out / "records" / f"{r:08d}.json").read_text())["identity"]
        assert identity["backend"] == "openvino" and identity["precision"] == "bf16"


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
