"""Custom op ``depth_regression``: the NumPy reference, the numba kernel and PyTorch's
``depth_regression`` agree, and all match the specification evaluated in float64; the stage
graphs' ``logits`` output is the 3D U-Net's output, declared in the manifest.

The logits cover the cases that break a regression: flat, peaked, peaked at the first or last
plane (the four-plane confidence window is then clipped) and large magnitudes (``exp`` overflows
in float32 unless the maximum is subtracted first).
"""

from __future__ import annotations

import json
import zlib

import numpy as np
import pytest
import torch

from ucsnet_deploy.custom_ops import fast
from ucsnet_deploy.custom_ops.depth_regression import depth_regression as reference_regression
from ucsnet_deploy.models import load_model
from ucsnet_deploy.models.network import depth_regression as torch_regression

LAMBDA = 1.5
H, W = 11, 17
PLANES = (8, 32, 64)  # those of the published stages
RTOL = 1e-5
CONF_ATOL = 1e-5
#: A pixel whose expected plane index lies this close to an integer may floor either way.
FLOOR_MARGIN = 1e-4
LOGIT_CASES = ("flat", "peaked", "peak_first_plane", "peak_last_plane", "offset_80_to_100", "spread_x80")


def stable_seed(*key) -> int:
    return zlib.crc32(repr(key).encode())


def make_logits(case: str, D: int, rng) -> np.ndarray:
    noise = rng.standard_normal((D, H, W))
    if case == "flat":
        logits = 1e-3 * noise
    elif case == "peaked":
        logits = noise
        peak = rng.integers(0, D, (H, W))
        np.put_along_axis(logits, peak[None], np.take_along_axis(logits, peak[None], 0) + 8.0, 0)
    elif case in ("peak_first_plane", "peak_last_plane"):
        # Falling off from the edge plane: most mass on it, the rest on its neighbours, so the
        # expected index is a fraction of a plane inside (not an integer).
        j = np.arange(D)[:, None, None]
        ramp = -1.5 * (j if case == "peak_first_plane" else D - 1 - j)
        logits = ramp + 0.5 * noise
    elif case == "offset_80_to_100":
        # exp(90) is beyond float32: only a max-subtracted softmax survives.
        logits = rng.uniform(80.0, 100.0, (D, H, W))
    elif case == "spread_x80":
        logits = 80.0 * noise  # exp of +-300: overflow and underflow together
    else:
        raise AssertionError(case)
    return logits.astype(np.float32)


def make_hypotheses(D: int, rng) -> np.ndarray:
    """Ascending per-pixel planes: centres 400..900, half-widths from 0.01 (a thin stage-3
    volume, where float32 resolution matters) to 100; the first column a plane sweep (the same
    planes at every pixel, as stage 1)."""
    centre = rng.uniform(400.0, 900.0, (1, H, W))
    half = 10.0 ** rng.uniform(-2.0, 2.0, (1, H, W))
    hyp = centre + np.sort(rng.uniform(-1.0, 1.0, (D, H, W)), axis=0) * half
    hyp[:, :, 0] = np.linspace(425.0, 935.0, D)[:, None]
    return hyp.astype(np.float32)


def window_sum(prob: np.ndarray, k: np.ndarray) -> np.ndarray:
    """``P_{k-1} + P_k + P_{k+1} + P_{k+2}``, planes outside ``[0, D-1]`` counting 0."""
    D = prob.shape[0]
    total = np.zeros(k.shape)
    for o in (-1, 0, 1, 2):
        j = k + o
        inside = (j >= 0) & (j < D)
        total += np.where(inside, np.take_along_axis(prob, np.clip(j, 0, D - 1)[None], 0)[0], 0.0)
    return total


def spec_float64(logits, hyp, scale):
    """The specification (UCSNET_SPEC.md, "One stage", steps 4-7) in float64."""
    lg = logits.astype(np.float64)
    h = hyp.astype(np.float64)
    p = np.exp(lg - lg.max(0))
    p /= p.sum(0)
    depth = (p * h).sum(0)
    interval = scale * np.sqrt((p * (h - depth) ** 2).sum(0))
    index = (p * np.arange(p.shape[0])[:, None, None]).sum(0)
    return {"prob": p, "depth": depth, "interval": interval, "index": index}


def assert_depth_interval_close(name, depth, interval, spec, hyp):
    assert depth.dtype == np.float32 and interval.dtype == np.float32, name
    assert depth.shape == (H, W) and interval.shape == (H, W), name
    assert np.all(np.isfinite(depth)) and np.all(np.isfinite(interval)), f"{name}: non-finite output"
    d_err = np.abs(depth.astype(np.float64) - spec["depth"]) / np.abs(spec["depth"])
    assert d_err.max() <= RTOL, f"{name}: depth relative error {d_err.max():.3g}"
    # interval = lambda * sqrt(sum P (L - depth)^2): a float32 depth is off by up to an ulp, and
    # that ulp enters every (L - depth); below lambda * ulp the interval is rounding, not signal.
    ulp = np.spacing(np.abs(hyp).max(0)).astype(np.float64)
    i_err = np.abs(interval.astype(np.float64) - spec["interval"])
    allowed = RTOL * spec["interval"] + 2 * LAMBDA * ulp
    worst = np.unravel_index(np.argmax(i_err - allowed), i_err.shape)
    assert np.all(i_err <= allowed), (f"{name}: interval {interval[worst]!r}, specification "
                                      f"{spec['interval'][worst]!r} at {worst}")


def assert_confidence_close(name, conf, spec):
    """``conf`` equals the specification's to ``CONF_ATOL``; where the expected plane index is
    within ``FLOOR_MARGIN`` of an integer n, the window of either floor (n - 1 or n) is accepted."""
    D = spec["prob"].shape[0]
    idx = spec["index"]
    exact = window_sum(spec["prob"], np.clip(np.floor(idx), 0, D - 1).astype(np.int64))
    err = np.abs(conf.astype(np.float64) - exact)
    near = np.abs(idx - np.rint(idx)) < FLOOR_MARGIN
    n = np.rint(idx).astype(np.int64)
    for k in (np.clip(n - 1, 0, D - 1), np.clip(n, 0, D - 1)):
        err = np.where(near, np.minimum(err, np.abs(conf - window_sum(spec["prob"], k))), err)
    assert conf.dtype == np.float32 and conf.shape == (H, W), name
    worst = np.unravel_index(np.argmax(err), err.shape)
    assert err.max() <= CONF_ATOL, f"{name}: confidence {conf[worst]!r}, specification {exact[worst]!r} at {worst}"


@pytest.fixture(params=[(c, D) for c in LOGIT_CASES for D in PLANES], ids=lambda p: f"{p[0]}-D{p[1]}")
def regression_case(request):
    case, D = request.param
    rng = np.random.default_rng(stable_seed(case, D))
    logits, hyp = make_logits(case, D, rng), make_hypotheses(D, rng)
    return case, logits, hyp, spec_float64(logits, hyp, LAMBDA)


def implementations(logits, hyp):
    t = torch_regression(torch.from_numpy(logits)[None], torch.from_numpy(hyp)[None], LAMBDA)
    return {
        "reference": reference_regression(logits, hyp, LAMBDA),
        "numba": fast.depth_regression(logits, hyp, LAMBDA),
        "pytorch": tuple(x[0].numpy() for x in t[:3]),
    }


def test_each_implementation_gives_the_specified_depth_and_interval(regression_case):
    _, logits, hyp, spec = regression_case
    for name, (depth, _, interval) in implementations(logits, hyp).items():
        assert_depth_interval_close(name, depth, interval, spec, hyp)


def test_each_implementation_gives_the_specified_confidence(regression_case):
    _, logits, hyp, spec = regression_case
    for name, (_, conf, _) in implementations(logits, hyp).items():
        assert_confidence_close(name, conf, spec)


def test_numba_and_pytorch_match_the_numpy_reference(regression_case):
    """Pairwise, to the reference itself (not only each to float64)."""
    _, logits, hyp, spec = regression_case
    impl = implementations(logits, hyp)
    ref_depth, ref_conf, ref_interval = impl.pop("reference")
    D = logits.shape[0]
    idx = spec["index"]
    near = np.abs(idx - np.rint(idx)) < FLOOR_MARGIN
    ulp = np.spacing(np.abs(hyp).max(0))
    for name, (depth, conf, interval) in impl.items():
        d_rel = np.abs(depth.astype(np.float64) - ref_depth) / np.abs(ref_depth)
        assert d_rel.max() <= RTOL, f"{name}: depth differs from the reference by {d_rel.max():.3g} relative"
        i_err = np.abs(interval.astype(np.float64) - ref_interval)
        assert np.all(i_err <= RTOL * ref_interval + 2 * LAMBDA * ulp), f"{name}: interval differs from the reference"
        c_err = np.abs(conf.astype(np.float64) - ref_conf)
        assert np.all((c_err <= CONF_ATOL) | near), (
            f"{name}: confidence differs from the reference by {c_err[~near].max():.3g} where the plane "
            f"index is not near an integer (D={D})")


@pytest.mark.parametrize("case,side", [("peak_first_plane", "below"), ("peak_last_plane", "above")])
def test_edge_peaked_cases_really_clip_the_confidence_window(case, side):
    """The premise of the edge cases: the window k-1..k+2 reaches outside the planes, and the
    mass there is not double counted (confidence stays a probability)."""
    for D in PLANES:
        rng = np.random.default_rng(stable_seed(case, D))
        logits, hyp = make_logits(case, D, rng), make_hypotheses(D, rng)
        spec = spec_float64(logits, hyp, LAMBDA)
        k = np.clip(np.floor(spec["index"]), 0, D - 1)
        clipped = (k - 1 < 0) if side == "below" else (k + 2 > D - 1)
        assert clipped.mean() > 0.5, f"D={D}: only {clipped.mean():.0%} of pixels clip the window {side}"
        for name, (_, conf, _) in implementations(logits, hyp).items():
            assert np.all(conf <= 1 + 1e-6) and np.all(conf >= 0), name


def test_softmax_is_shift_invariant_even_past_float32_exp_range():
    """Adding 90 to every logit (exp(90) overflows float32) changes nothing beyond the rounding
    of the shifted logits themselves."""
    D = 32
    rng = np.random.default_rng(stable_seed("shift", D))
    base = make_logits("peaked", D, rng)
    hyp = make_hypotheses(D, rng)
    shifted = (base.astype(np.float64) + 90.0).astype(np.float32)
    spec = spec_float64(shifted, hyp, LAMBDA)  # the float64 truth of what the shifted input holds
    for (name, a), (_, b) in zip(implementations(base, hyp).items(), implementations(shifted, hyp).items()):
        assert np.all(np.isfinite(b[0])) and np.all(np.isfinite(b[1])) and np.all(np.isfinite(b[2])), name
        assert_depth_interval_close(f"{name} shifted", b[0], b[2], spec, hyp)
        # The shift rounds each logit by up to ulp(100) / 2 = 4e-6, which moves the depth by at
        # most about that fraction of the hypotheses' span.
        span = (hyp.max(0) - hyp.min(0)).astype(np.float64)
        assert np.all(np.abs(a[0].astype(np.float64) - b[0]) <= 1e-5 * span + 1e-6 * np.abs(a[0])), name


# --------------------------------------------------------------------------------------------
# The stage graphs' logits output


@pytest.fixture(scope="module")
def pytorch_stages(peaked_checkpoint):
    """Cost volumes, hypotheses and the 3D U-Nets' own logits for a generated view."""
    from ucsnet_deploy.export.verify import verification_inputs

    model = load_model(peaked_checkpoint)
    images, K, E, dmin, dmax = verification_inputs(96, 128, 4, model.config)
    with torch.no_grad():
        out = model(torch.from_numpy(images)[None], torch.from_numpy(K)[None], torch.from_numpy(E)[None],
                    torch.tensor([dmin]), torch.tensor([dmax]), return_cost_volume=True)
        logits = [model.cost_regularization[s](out[s]["cost_volume"]).numpy() for s in range(3)]
    return [{"cost_volume": out[s]["cost_volume"].numpy(), "hypotheses": out[s]["hypotheses"].numpy(),
             "logits": logits[s]} for s in range(3)]


@pytest.fixture(scope="module")
def onnx_graphs(exported):
    from ucsnet_deploy.backends.onnxruntime import OnnxRuntimeGraphs

    return OnnxRuntimeGraphs(exported, threads=1)


@pytest.mark.parametrize("stage", [0, 1, 2], ids=["stage1", "stage2", "stage3"])
def test_stage_graph_logits_equal_pytorch_cost_regularization(onnx_graphs, pytorch_stages, stage):
    ref = pytorch_stages[stage]
    (logits,) = onnx_graphs.sessions[f"stage{stage + 1}"].run(
        ["logits"], {"cost_volume": ref["cost_volume"], "hypotheses": ref["hypotheses"]})
    expected = ref["logits"].astype(np.float64)
    assert logits.shape == expected.shape
    assert np.std(expected) > 1.0, "PyTorch's logits are nearly constant: the comparison would mean little"
    # Relative to each logit, floored at 1 % of the largest: logits cross zero, and near zero a
    # relative error says nothing (a softmax sees absolute logit differences). Measured: 2.9e-5
    # at worst on this input (stage 1, max |logit| 93, max absolute difference 6e-5).
    floor = 0.01 * np.abs(expected).max()
    rel = np.abs(logits - expected) / np.maximum(np.abs(expected), floor)
    assert rel.max() <= 1e-4, f"logits differ from PyTorch's by {rel.max():.3g} relative"


@pytest.mark.parametrize("stage", [0, 1, 2], ids=["stage1", "stage2", "stage3"])
def test_custom_op_on_graph_logits_gives_the_graphs_own_regression(onnx_graphs, pytorch_stages, stage):
    """What a reduced-precision backend does (custom op on the logits) is what the fp32 graph does."""
    ref = pytorch_stages[stage]
    depth, conf, interval, logits = onnx_graphs.sessions[f"stage{stage + 1}"].run(
        ["depth", "confidence", "interval", "logits"],
        {"cost_volume": ref["cost_volume"], "hypotheses": ref["hypotheses"]})
    d, c, i = fast.depth_regression(logits[0], ref["hypotheses"][0], onnx_graphs.config.interval_scale)
    assert np.abs(d / depth[0] - 1).max() <= RTOL
    ulp = np.spacing(ref["hypotheses"][0].max(0))
    assert np.all(np.abs(i - interval[0]) <= RTOL * interval[0] + 2 * LAMBDA * ulp)
    spec = spec_float64(logits[0], ref["hypotheses"][0], LAMBDA)
    near = np.abs(spec["index"] - np.rint(spec["index"])) < FLOOR_MARGIN
    assert np.all((np.abs(c - conf[0]) <= CONF_ATOL) | near)


def test_manifest_declares_the_logits_output_of_every_stage_graph(exported, onnx_graphs):
    manifest = json.loads((exported / "manifest.json").read_text(encoding="utf-8"))
    planes = manifest["model"]["planes"]
    for s in range(3):
        name = f"stage{s + 1}"
        declared = {o["name"]: o for o in manifest["graphs"][name]["outputs"]}
        assert "logits" in declared, f"{name}: manifest has no logits output"
        shape = declared["logits"]["shape"]
        assert shape[1] == planes[s] and len(shape) == 4 and declared["logits"]["dtype"] == "float32"
        actual = [o.name for o in onnx_graphs.sessions[name].get_outputs()]
        assert actual == list(declared), f"{name}: graph outputs {actual}, manifest {list(declared)}"
