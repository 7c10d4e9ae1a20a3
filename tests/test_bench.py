"""``ucs-bench`` measures what it says: its parity figures equal an independent comparison with
the published PyTorch path (its baseline), its totals and ratios add up, its table shows them,
its peak memory comes from a child process per contender, its GFLOP count is the architecture's,
and a size the network cannot take is refused."""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import torch

import ucsnet_deploy.bench.bench as bench_module
from ucsnet_deploy.bench.bench import format_result, load_view, run_bench
from ucsnet_deploy.bench.cli import main as bench_main
from ucsnet_deploy.models import load_model, save_checkpoint
from ucsnet_deploy.backends import backend_class
from ucsnet_deploy.backends.openvino import cpu_capabilities, runs_precision
from ucsnet_deploy.common.config import UCSNetConfig
from ucsnet_deploy.runtime.pipeline import get_ops, infer_view

WIDTH, HEIGHT, VIEWS, REPS = 128, 96, 3, 2
#: OpenVINO in bf16 where this CPU runs it (AVX512-BF16 or AMX; OpenVINO refuses it elsewhere), else
#: in fp32: a second backend beside onnxruntime either way.
OV_CONTENDER = "openvino:bf16" if runs_precision("bf16") else "openvino:fp32"
BACKENDS = ("onnxruntime:fp32", OV_CONTENDER)
#: The baseline: the published path in eager PyTorch; and UCSNet.forward beside it.
PYTORCH = "pytorch-published:fp32"
EAGER = "pytorch-eager:fp32"
STAGES = ("stage1", "stage2", "stage3")


def close_enough(ours: float, theirs: float) -> bool:
    """Within a factor 2, or 1e-7 apart (both near exact agreement)."""
    if abs(ours - theirs) <= 1e-7:
        return True
    return ours > 0 and theirs > 0 and 0.5 <= ours / theirs <= 2.0


@pytest.fixture
def keep_threads():
    """run_bench sets torch's and numba's thread counts for the whole process; put them back."""
    import numba

    before = torch.get_num_threads(), numba.get_num_threads()
    yield
    torch.set_num_threads(before[0])
    numba.set_num_threads(before[1])


def bench(checkpoint, work_dir, **kw):
    args = dict(width=WIDTH, height=HEIGHT, views=VIEWS, backends=BACKENDS, reps=REPS, warmup=1, threads=1,
                checkpoint=checkpoint, memory=False, work_dir=work_dir, log=lambda m: None)
    args.update(kw)
    return run_bench(**args)


@pytest.fixture(scope="module")
def bench_run(peaked_checkpoint, exported, tmp_path_factory):
    pytest.importorskip("openvino", reason=f"the bench's {OV_CONTENDER} contender needs OpenVINO (a dependency of "
                        "the package), which cannot be imported here: pip install openvino")
    import numba

    before = torch.get_num_threads(), numba.get_num_threads()
    work = tmp_path_factory.mktemp("bench")
    # The suite's export of the same checkpoint, where the bench keeps its own: it is reused (an
    # export takes 20 s here), which test_work_dir_export_is_reused_only_for_its_checkpoint checks.
    shutil.copytree(exported, work / "export")
    try:
        result = bench(peaked_checkpoint, work)
    finally:
        torch.set_num_threads(before[0])
        numba.set_num_threads(before[1])
    scans = [p.parent for p in work.rglob("pair.txt")]
    assert len(scans) == 1, f"expected one generated scan under the work dir, found {scans}"
    return {"result": result, "work": work, "scan": scans[0]}


@pytest.fixture(scope="module")
def independent_depths(bench_run, peaked_checkpoint, exported):
    """Every stage's depth of the bench's view from the published path, from ``UCSNet.forward`` and
    from ``infer_view`` with each backend on the test suite's own export, features computed one
    view at a time as ucs-run does."""
    from ucsnet_deploy.bench.published import published_forward

    view = load_view(bench_run["scan"], VIEWS, UCSNetConfig(), max_size=(WIDTH, HEIGHT))
    assert view["images"].shape == (VIEWS, 3, HEIGHT, WIDTH)
    model = load_model(peaked_checkpoint)
    args = (torch.from_numpy(view["images"])[None], torch.from_numpy(view["intrinsics"])[None],
            torch.from_numpy(view["extrinsics"])[None], torch.tensor([view["depth_range"][0]]),
            torch.tensor([view["depth_range"][1]]))
    with torch.no_grad():
        depths = {PYTORCH: [o["depth"][0].numpy() for o in published_forward(model, *args)],
                  EAGER: [o["depth"][0].numpy() for o in model(*args)]}
    for name in BACKENDS:
        backend, precision = name.split(":")
        graphs = backend_class(backend)(exported, threads=1, precision=precision)
        per_view = [graphs.features(view["images"][i:i + 1]) for i in range(VIEWS)]
        feats = [np.concatenate([f[s] for f in per_view]) for s in range(3)]
        stages = infer_view(graphs, get_ops("fast"), feats, range(VIEWS), view["intrinsics"], view["extrinsics"],
                            *view["depth_range"])
        depths[name] = [s["depth"] for s in stages]
    return depths


# --------------------------------------------------------------------------------------------
# (a) parity


@pytest.mark.parametrize("contender", (EAGER, *BACKENDS))
def test_reported_parity_equals_an_independent_comparison_with_the_published_path(
        bench_run, independent_depths, contender):
    reported = bench_run["result"]["contenders"][contender]["parity_vs_pytorch"]
    for s, stage in enumerate(STAGES):
        expected = independent_depths[PYTORCH][s].astype(np.float64)
        rel = np.abs(independent_depths[contender][s] - expected) / np.abs(expected)
        ours = {"median_rel": float(np.median(rel)), "p99_rel": float(np.percentile(rel, 99))}
        for key, value in ours.items():
            assert close_enough(value, reported[stage][key]), (
                f"{contender} {stage} {key}: bench reports {reported[stage][key]:.3g}, "
                f"independent comparison {value:.3g}")


def test_parity_figures_of_fp32_contenders_agree_to_rounding(bench_run):
    c = bench_run["result"]["contenders"]
    assert c[PYTORCH]["parity_vs_pytorch"]["stage3"]["max_rel"] == 0.0
    # UCSNet.forward is another implementation (float64 projections, sums out of place): close, not equal.
    eager = c[EAGER]["parity_vs_pytorch"]["stage3"]
    assert 0 < eager["max_rel"] and eager["p99_rel"] < 1e-4
    for name in (n for n in BACKENDS if n.endswith(":fp32")):
        assert c[name]["parity_vs_pytorch"]["stage3"]["p99_rel"] < 1e-4, name


@pytest.mark.skipif(OV_CONTENDER != "openvino:bf16", reason=f"this CPU has no BF16 in OpenVINO (its CPU plugin "
                    f"offers {', '.join(cpu_capabilities() or ())}): the bench runs {OV_CONTENDER}, no bf16")
def test_parity_figures_tell_fp32_from_bf16(bench_run):
    """The comparison is not degenerate: fp32 agrees to rounding, bf16 measurably less."""
    c = bench_run["result"]["contenders"]
    fp32, bf16 = c["onnxruntime:fp32"]["parity_vs_pytorch"]["stage3"], c["openvino:bf16"]["parity_vs_pytorch"]["stage3"]
    assert fp32["p99_rel"] < 1e-4
    assert bf16["median_rel"] > 10 * fp32["median_rel"]


# --------------------------------------------------------------------------------------------
# (b) the figures add up


@pytest.mark.parametrize("contender", (PYTORCH, EAGER, *BACKENDS))
def test_stage_and_total_figures_are_sums_and_medians_of_the_measurements(bench_run, contender):
    result = bench_run["result"]
    assert result["reps"] == REPS and result["size"] == [WIDTH, HEIGHT] and result["views"] == VIEWS
    r = result["contenders"][contender]
    steps = r["steps_ms"]
    assert all(v > 0 for v in steps.values()), f"a step was never timed: {steps}"
    assert r["features_ms"] == pytest.approx(steps["features"])
    for stage in STAGES:
        parts = [v for k, v in steps.items() if k.startswith(stage + ".")]
        assert len(parts) == 3, f"{stage}: steps {sorted(steps)}"
        assert r[f"{stage}_ms"] == pytest.approx(sum(parts), rel=1e-9)
    assert r["stages_ms"] == pytest.approx(sum(r[f"{s}_ms"] for s in STAGES), rel=1e-9)
    assert len(r["total_ms_all"]) == REPS
    assert r["total_ms"] == pytest.approx(float(np.median(r["total_ms_all"])), rel=1e-12)
    # With two repetitions a median is a mean, and means add: the total is features + stages.
    assert r["total_ms"] == pytest.approx(r["features_ms"] + r["stages_ms"], rel=1e-9)


@pytest.mark.parametrize("contender", (PYTORCH, EAGER, *BACKENDS))
def test_speedups_are_the_published_paths_time_over_the_contenders(bench_run, contender):
    c = bench_run["result"]["contenders"]
    r = c[contender]
    assert r["speedup_total"] == pytest.approx(c[PYTORCH]["total_ms"] / r["total_ms"], rel=1e-12)
    assert r["speedup_stages"] == pytest.approx(c[PYTORCH]["stages_ms"] / r["stages_ms"], rel=1e-12)


def spec_gflop(width, height, views, planes=(64, 32, 8)):
    """The convolutions' GFLOP from the spec sheet's layer list (two per multiply-add; a transposed
    convolution per input position): the 2D U-Net on ``views`` images and the three 3D U-Nets."""
    hw = width * height

    def conv(cin, cout, k, positions, dims=2):
        return 2 * cin * cout * k ** dims * positions

    features = (conv(3, 8, 3, hw) + conv(8, 8, 3, hw)
                + conv(8, 16, 5, hw / 4) + 2 * conv(16, 16, 3, hw / 4)
                + conv(16, 32, 5, hw / 16) + 2 * conv(32, 32, 3, hw / 16) + conv(32, 32, 1, hw / 16)
                + conv(32, 16, 3, hw / 16) + conv(32, 16, 3, hw / 4) + conv(16, 16, 1, hw / 4)
                + conv(16, 8, 3, hw / 4) + conv(16, 8, 3, hw) + conv(8, 8, 1, hw))
    stages = 0
    for cin, d, scale in zip((32, 16, 8), planes, (4, 2, 1)):
        v = d * hw / scale ** 2

        def c3(a, b, positions):
            return conv(a, b, 3, positions, dims=3)

        stages += (c3(cin, 8, v) + c3(8, 16, v / 8) + c3(16, 16, v / 8) + c3(16, 32, v / 64) + c3(32, 32, v / 64)
                   + c3(32, 64, v / 512) + c3(64, 64, v / 512)
                   + c3(64, 32, v / 512) + c3(32, 16, v / 64) + c3(16, 8, v / 8) + c3(8, 1, v))
    return {"features_per_view": features / 1e9, "stages": stages / 1e9}


def test_gflop_count_is_the_architectures_and_the_peak_fraction_follows(bench_run):
    result = bench_run["result"]
    expected = spec_gflop(WIDTH, HEIGHT, VIEWS)
    for key, value in expected.items():
        assert result["gflop"][key] == pytest.approx(value, rel=1e-12), key
    for name, r in result["contenders"].items():
        per_view = VIEWS if name in (PYTORCH, EAGER) else 1  # PyTorch recomputes every view's features
        assert r["gflop"] == pytest.approx(expected["features_per_view"] * per_view + expected["stages"], rel=1e-12)
        if result["fp32_peak_gflops"]:
            assert r["peak_fraction"] == pytest.approx(r["gflop"] / (r["total_ms"] / 1e3) / result["fp32_peak_gflops"])


def test_the_published_figure_of_106_gflop_per_view_is_the_count_at_640x480():
    assert sum(v * (5 if k == "features_per_view" else 1) for k, v in spec_gflop(640, 480, 5).items()) == \
        pytest.approx(106, abs=0.5)


# --------------------------------------------------------------------------------------------
# (c) the table


def numbers_in_row(table: str, name: str) -> list[float]:
    rows = [line for line in table.splitlines() if line.split()[:1] == [name]]
    assert len(rows) == 1, f"{name}: {len(rows)} table rows\n{table}"
    return [float(t) for t in rows[0][len(name):].split() if t != "-"]


def shown(value: float, numbers: list[float], rel: float, abs_: float) -> bool:
    return any(abs(n - value) <= rel * abs(value) + abs_ for n in numbers)


def test_table_shows_every_contender_with_its_ratios_and_parity(bench_run):
    result = bench_run["result"]
    table = format_result(result)
    for name, r in result["contenders"].items():
        nums = numbers_in_row(table, name)
        for key in ("speedup_total", "speedup_stages"):
            assert shown(r[key], nums, 0, 0.0051), f"{name}: {key} {r[key]:.3f} not in its row\n{table}"
        for key in ("median_rel", "p99_rel"):
            v = r["parity_vs_pytorch"]["stage3"][key]
            assert shown(v, nums, 0.051, 1e-300), f"{name}: stage-3 {key} {v:.2e} not in its row\n{table}"
        assert shown(r["total_ms"], nums, 0, 0.51)


# --------------------------------------------------------------------------------------------
# (d) peak memory


@pytest.fixture
def child_runs(monkeypatch):
    """Records every child process the bench starts, with what it printed."""
    calls = []

    def spy(cmd, **kw):
        res = subprocess.run(cmd, **kw)
        calls.append({"cmd": [str(c) for c in cmd], "rc": res.returncode, "stdout": res.stdout, "stderr": res.stderr})
        return res

    monkeypatch.setattr(bench_module, "subprocess", SimpleNamespace(run=spy))
    return calls


def test_peak_memory_of_each_contender_comes_from_its_own_child_process(
        bench_run, peaked_checkpoint, child_runs, keep_threads):
    result = bench(peaked_checkpoint, bench_run["work"], memory=True, reps=1, warmup=0)
    contenders = result["contenders"]
    assert len(child_runs) == len(contenders), [c["cmd"] for c in child_runs]
    for name, r in contenders.items():
        (call,) = [c for c in child_runs if name in c["cmd"]]
        assert "ucsnet_deploy.bench.memory" in call["cmd"], call["cmd"]
        assert call["rc"] == 0, call["stderr"][-2000:]
        printed = json.loads(call["stdout"].strip().splitlines()[-1])
        assert r["peak_rss_mb"] == pytest.approx(printed["peak_rss_mb"])
        assert printed["size"] == [WIDTH, HEIGHT], f"{name}: the child measured another image size"
        assert r["peak_rss_mb"] > 0
        assert r["memory_ratio"] == pytest.approx(r["peak_rss_mb"] / contenders[PYTORCH]["peak_rss_mb"])
    assert contenders[PYTORCH]["peak_rss_mb"] > 100, "the PyTorch child loads torch: it cannot peak under 100 MB"
    nums = numbers_in_row(format_result(result), "onnxruntime:fp32")
    assert shown(contenders["onnxruntime:fp32"]["peak_rss_mb"], nums, 0, 0.51)


def test_memory_child_processes_the_benchs_size_even_beyond_the_run_default(
        exported, peaked_checkpoint, tmp_path, child_runs):
    """A size wider than ucs-run's default maximum (1600) must not be shrunk in the child."""
    from ucsnet_deploy.synth.scene import synthesize

    scan = tmp_path / "wide"
    synthesize(scan, seed=3, views=2, width=1632, height=64)
    peak = bench_module.measure_peak_rss("onnxruntime:fp32", exported, scan, 2, 1, peaked_checkpoint,
                                         max_size=(1632, 64))
    assert peak and peak > 0
    (call,) = child_runs
    assert json.loads(call["stdout"].strip().splitlines()[-1])["size"] == [1632, 64]


# --------------------------------------------------------------------------------------------
# The work dir is reused only for what it was made from


def test_work_dir_export_is_reused_only_for_its_checkpoint(bench_run, peaked_checkpoint, tmp_path, monkeypatch,
                                                           keep_threads):
    """The export kept in a work dir is of one checkpoint: benching another must export that one,
    not compare the other PyTorch model with the first one's graphs."""
    import ucsnet_deploy.export.exporter as exporter

    class ExportRequested(Exception):
        pass

    exports = []

    def spy(checkpoint, out_dir, **kw):
        exports.append(Path(checkpoint))
        raise ExportRequested

    monkeypatch.setattr(exporter, "export_checkpoint", spy)
    # Control: the same checkpoint reuses the kept export (and still gives fp32 parity).
    same = bench(peaked_checkpoint, bench_run["work"], backends=("onnxruntime:fp32",), reps=1, warmup=0)
    assert exports == []
    assert same["contenders"]["onnxruntime:fp32"]["parity_vs_pytorch"]["stage3"]["p99_rel"] < 1e-4

    model = load_model(peaked_checkpoint)
    with torch.no_grad():
        for reg in model.cost_regularization:
            reg.prob.weight.neg_()  # other logits everywhere: other depths
    other = tmp_path / "other.pth"
    save_checkpoint(model, other, epoch=1)
    with pytest.raises(ExportRequested):
        bench(other, bench_run["work"], backends=("onnxruntime:fp32",), reps=1, warmup=0)
    assert exports == [other]


# --------------------------------------------------------------------------------------------
# (e) the command line


@pytest.mark.parametrize("size", ["100x96", "128x100", "0x96"])
def test_size_not_a_multiple_of_32_is_refused_without_traceback(size, capsys, monkeypatch):
    def must_not_run(*a, **k):
        raise AssertionError("run_bench was called for a refused size")

    monkeypatch.setattr(bench_module, "run_bench", must_not_run)
    # main returns argparse's exit status (the console script exits with it)
    assert bench_main(["--size", size, "--no-memory"]) == 2
    err = capsys.readouterr().err
    assert size in err and "32" in err, err
    assert "Traceback" not in err


# --------------------------------------------------------------------------------------------
# The sweep's summary of how time grows


def fake_result(size, views, totals, warps, planes=(64, 32, 8)):
    """A run_bench-shaped result whose contenders took ``totals[name]`` ms per view, of which
    ``warps[name]`` in the warp (split over the three stages)."""
    contenders = {}
    for name, total in totals.items():
        steps = {f"stage{s}.cost_volume": warps[name] / 3 for s in (1, 2, 3)}
        steps["stage1.network"] = total - warps[name]
        contenders[name] = {"total_ms": total, "steps_ms": steps, "peak_rss_mb": 100 + total / 10}
    return {"size": list(size), "views": views, "planes": list(planes), "contenders": contenders}


def test_sweep_covers_sizes_views_and_planes_each_once():
    configs = bench_module.sweep_configs()
    assert len(configs) == len(set(configs))
    published = bench_module.DEFAULT_PLANES
    assert {(w, h) for w, h, v, p in configs if v == 5 and p == published} == set(bench_module.SWEEP_SIZES)
    assert {v for w, h, v, p in configs if (w, h) == (640, 480) and p == published} == set(bench_module.SWEEP_VIEWS)
    assert {p for w, h, v, p in configs if (w, h, v) == (640, 480, 5)} == set(bench_module.SWEEP_PLANES)


def test_plane_pixels_sums_planes_times_pixels_over_the_stages():
    r = {"size": [640, 480], "planes": [64, 32, 8]}
    assert bench_module.plane_pixels(r) == 64 * 160 * 120 + 32 * 320 * 240 + 8 * 640 * 480


def test_scaling_summary_finds_the_growth_exponents_and_the_cost_of_one_more_view():
    """Synthetic timings with known laws: A grows linearly in pixels and in planes x pixels, B as
    their 1.5th and 1.2th power; each view costs A 40 ms of warp and nothing else, B 40 ms of warp
    and 60 ms more."""
    sizes = [(320, 256), (640, 480), (1280, 960)]
    results = []
    for w, h in sizes:
        mp = w * h / 1e6
        results.append(fake_result((w, h), 5, {"A": 1000 * mp, "B": 1000 * mp ** 1.5}, {"A": 100 * mp, "B": 100 * mp}))
    mp = 640 * 480 / 1e6
    for v in (3, 9):
        results.append(fake_result((640, 480), v, {"A": 1000 * mp + 40 * (v - 5), "B": 1000 * mp ** 1.5 + 100 * (v - 5)},
                                   {"A": 100 * mp + 40 * (v - 5), "B": 100 * mp + 40 * (v - 5)}))
    base = bench_module.plane_pixels({"size": [640, 480], "planes": [64, 32, 8]})
    for planes in ((32, 16, 8), (128, 64, 16)):
        k = bench_module.plane_pixels({"size": [640, 480], "planes": planes}) / base
        results.append(fake_result((640, 480), 5, {"A": 1000 * mp * k, "B": 1000 * mp ** 1.5 * k ** 1.2},
                                   {"A": 100 * mp, "B": 100 * mp}, planes))
    summary = bench_module.scaling_summary(results)
    a, b = summary["pixels"]["contenders"]["A"], summary["pixels"]["contenders"]["B"]
    assert [r["size"] for r in a["rows"]] == [list(s) for s in sizes]
    assert "growth_exponent" not in a["rows"][0]
    assert all(abs(r["growth_exponent"] - 1.0) < 1e-9 for r in a["rows"][1:])
    assert all(abs(r["growth_exponent"] - 1.5) < 1e-9 for r in b["rows"][1:])
    assert abs(a["overall_exponent"] - 1.0) < 1e-9 and abs(b["overall_exponent"] - 1.5) < 1e-9
    assert abs(a["rows"][0]["ms_per_megapixel"] - 1000) < 1e-6
    assert [r["peak_rss_mb"] for r in a["rows"]] == [100 + r["total_ms"] / 10 for r in a["rows"]]
    pa, pb = summary["planes"]["contenders"]["A"], summary["planes"]["contenders"]["B"]
    assert [r["planes"] for r in pa["rows"]] == [[32, 16, 8], [64, 32, 8], [128, 64, 16]]
    assert abs(pa["overall_exponent"] - 1.0) < 1e-9 and abs(pb["overall_exponent"] - 1.2) < 1e-9
    views = summary["views"]
    assert views["size"] == [640, 480] and summary["pixels"]["views"] == 5
    va, vb = views["contenders"]["A"], views["contenders"]["B"]
    assert va["views"] == [3, 5, 9]
    assert abs(va["ms_per_view"] - 40) < 1e-9 and abs(va["warp_ms_per_source"] - 40) < 1e-9
    assert abs(va["view_over_source_warp"] - 1.0) < 1e-9
    assert abs(vb["ms_per_view"] - 100) < 1e-9 and abs(vb["view_over_source_warp"] - 2.5) < 1e-9
    text = bench_module.format_scaling(summary)
    assert "^1.50" in text and "overall ^1.20" in text and "ratio 2.50" in text and "ratio 1.00" in text


def test_misspelt_contender_is_refused_before_any_work(capsys, monkeypatch):
    monkeypatch.setattr(bench_module, "run_bench", lambda *a, **k: pytest.fail("ran the bench"))
    assert bench_main(["--backends", "openvino:bf16:fast"]) == 2
    err = capsys.readouterr().err
    assert "openvino:bf16:fast" in err and "BACKEND:PRECISION" in err and "Traceback" not in err


@pytest.mark.parametrize("spec, expect, absent", [
    ("onnxruntime:bf16", ["runs fp32 only", "openvino:bf16"], "--backend "),
    ("onnxruntime:fp32:keep", [":keep: does not apply", "only openvino"], "--keep-buffers"),
])
def test_a_contender_a_backend_cannot_run_is_refused_in_the_options_own_terms(spec, expect, absent, capsys,
                                                                                monkeypatch):
    """The refusal names what to write in --backends (not ucs-run's flags, which the bench lacks)."""
    monkeypatch.setattr(bench_module, "run_bench", lambda *a, **k: pytest.fail("ran the bench"))
    assert bench_main(["--backends", spec]) == 2
    err = capsys.readouterr().err
    assert spec in err and all(e in err for e in expect) and absent not in err and "Traceback" not in err, err


@pytest.mark.parametrize("argv, needle", [(["--backends", ",,"], "names no contender"),
                                          (["--backends", "auto:fp32, auto:fp32"], "given twice"),
                                          (["--threads", "99999"], "at most 1024")])
def test_bench_options_no_run_can_honour_are_refused_before_any_work(argv, needle, capsys, monkeypatch):
    """An empty --backends ran only PyTorch; 99999 threads exhausted the machine's processes."""
    monkeypatch.setattr(bench_module, "run_bench", lambda *a, **k: pytest.fail("ran the bench"))
    assert bench_main(argv) == 2
    err = capsys.readouterr().err
    assert needle in err and "Traceback" not in err, err


def test_a_contender_without_precision_runs_fp32():
    from ucsnet_deploy.backends import BackendOptions

    assert bench_module.parse_contender("onnxruntime") == ("onnxruntime", BackendOptions(precision="fp32"))


def test_gpu_contenders_name_their_providers_and_join_the_default_where_available():
    from ucsnet_deploy.backends import BackendOptions, backend_class

    assert bench_module.parse_contender("onnxruntime-cuda:fp32") == ("onnxruntime-cuda", BackendOptions())
    assert backend_class("onnxruntime-cuda").default_providers == ("CUDAExecutionProvider", "CPUExecutionProvider")
    assert bench_module.parse_contender("openvino:bf16:keep") == (
        "openvino", BackendOptions(precision="bf16", keep_buffers=True))
    assert bench_module.parse_contender("auto:bf16:release") == (
        "auto", BackendOptions(precision="bf16", keep_buffers=False))
    assert bench_module.parse_contender("auto:bf16") == ("auto", BackendOptions(precision="bf16"))
    assert bench_module.default_contenders(["CPUExecutionProvider"]) == ["auto:fp32", "auto:bf16", "onnxruntime:fp32"]
    assert bench_module.default_contenders(["CPUExecutionProvider"], openvino=False) == ["auto:fp32", "onnxruntime:fp32"]
    assert bench_module.default_contenders(["CPUExecutionProvider"], bf16=False) == ["auto:fp32", "onnxruntime:fp32"]
    assert bench_module.default_contenders(["TensorrtExecutionProvider", "CUDAExecutionProvider",
                                            "CPUExecutionProvider"]) == [
        "auto:fp32", "auto:bf16", "onnxruntime:fp32", "onnxruntime-cuda:fp32", "onnxruntime-tensorrt:fp32"]


@pytest.mark.parametrize("caps, bf16", [(("WINOGRAD", "FP32", "INT8", "BIN", "EXPORT_IMPORT"), False),
                                         (("FP32", "BF16", "INT8"), True)], ids=["without-bf16", "with-bf16"])
def test_default_contenders_run_bf16_only_where_this_cpu_has_it_and_say_so(monkeypatch, capsys, caps, bf16):
    """With no --backends, a CPU without BF16 (OpenVINO's capabilities as such a CPU reports them)
    benches fp32 only, saying why, instead of failing on the auto:bf16 contender it cannot run."""
    import ucsnet_deploy.backends.openvino as ov_backend
    import ucsnet_deploy.bench.cli as bench_cli

    seen = []
    monkeypatch.setattr(ov_backend, "cpu_capabilities", lambda: caps)
    monkeypatch.setattr(bench_cli, "_bench", lambda args, backends, work_dir: seen.append(backends) or 0)
    assert bench_main([]) == 0
    assert ("auto:bf16" in seen[0]) is bf16 and "auto:fp32" in seen[0] and "onnxruntime:fp32" in seen[0]
    err = capsys.readouterr().err
    if bf16:
        assert "left out" not in err
    else:
        assert "auto:bf16 left out: this CPU has no BF16 support in OpenVINO (it offers WINOGRAD, FP32" in err


@pytest.mark.parametrize("name, expected", [("auto:fp64", "fp64"), ("onnxruntime:bf16", "bf16"),
                                            ("onnxruntime:fp32:keep", ":keep: does not apply")])
def test_contender_its_backend_cannot_run_is_refused_before_anything_is_built(name, expected, tmp_path, capsys):
    from ucsnet_deploy.bench.cli import main

    work = tmp_path / "work"
    assert main([name.join(["--backends=", ""]), "--work-dir", str(work), "--no-memory"]) == 2
    err = capsys.readouterr().err
    assert name in err and expected in err and "Traceback" not in err
    assert not work.exists() or not any(work.iterdir()), "the scan or export was built before the refusal"


def test_gpu_contender_without_its_provider_is_refused_naming_it(exported):
    import onnxruntime as ort

    if "CUDAExecutionProvider" in ort.get_available_providers():
        pytest.skip("this onnxruntime has CUDA: the refusal cannot be shown here")
    from ucsnet_deploy.common.errors import ExportDirError

    with pytest.raises(ExportDirError, match="CUDAExecutionProvider"):
        bench_module.make_contender("onnxruntime-cuda:fp32", exported, 1)
