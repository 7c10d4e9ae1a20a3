"""The NumPy reference operators (``custom_ops``) agree with the PyTorch model's stage operators,
and both follow the spec's conventions (corner-aligned sampling, zero taps outside, ATV bounds,
the confidence window).

Tolerances are relative, with a floor at the scale of the operands: the PyTorch warp normalises
sample positions to [-1, 1] and back in float32, which moves them by ~1e-6 px, so a bilinear
tap whose weight is nearly 0 has no meaningful relative error; likewise ATV planes near zero
come from ``depth - min(depth, interval)`` and inherit the rounding of ``depth``.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

from ucsnet_deploy.custom_ops import (adaptive_thin_volume, plane_sweep, relative_projections,
                                      upsample_bilinear, warp, warp_variance)
from ucsnet_deploy.models import network

RTOL = 1e-5
FLOOR = 1e-6


def assert_rel_close(actual, expected, rtol=RTOL, floor=FLOOR, what="values"):
    actual, expected = np.asarray(actual, np.float64), np.asarray(expected, np.float64)
    assert actual.shape == expected.shape, f"{what}: shape {actual.shape} != {expected.shape}"
    rel = np.abs(actual - expected) / np.maximum(np.abs(expected), floor)
    worst = np.unravel_index(np.argmax(rel), rel.shape)
    assert rel.max() <= rtol, (f"{what}: max relative error {rel.max():.3g} > {rtol:g} at {worst} "
                               f"(got {actual[worst]!r}, expected {expected[worst]!r})")


def t(x):
    """NumPy array to a batch-of-one tensor."""
    return torch.from_numpy(np.ascontiguousarray(x))[None]


def rotation(axis_angle) -> np.ndarray:
    """Rodrigues' formula."""
    v = np.asarray(axis_angle, np.float64)
    theta = np.linalg.norm(v)
    if theta == 0:
        return np.eye(3)
    k = v / theta
    Kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(theta) * Kx + (1 - np.cos(theta)) * Kx @ Kx


def random_cameras(rng, views, width, height, outside_view=None):
    """Reference at the origin, sources slightly rotated and shifted, all looking down +z.

    ``outside_view``: index of a source moved so far sideways that nothing it sees is in the
    reference's depth range.
    """
    Ks, Es = [], []
    for i in range(views):
        f = rng.uniform(0.8, 1.2) * width
        K = np.array([[f, 0, rng.uniform(0.4, 0.6) * width], [0, f * rng.uniform(0.95, 1.05),
                      rng.uniform(0.4, 0.6) * height], [0, 0, 1]])
        E = np.eye(4)
        if i > 0:
            E[:3, :3] = rotation(rng.normal(0, 0.12, 3))
            E[:3, 3] = rng.normal(0, 0.6, 3)
        if i == outside_view:
            E[:3, 3] = [12.0, 0.0, 0.0]
        Ks.append(K)
        Es.append(E)
    return np.stack(Ks), np.stack(Es)


def source_positions(K, E, src, hypotheses, scale):
    """Where each reference pixel at each hypothesis lands in view ``src``, by explicit geometry
    in float64 (back-project with the reference camera, project with the source camera)."""
    D, h, w = hypotheses.shape
    Ks = K.astype(np.float64).copy()
    Ks[:, :2, :] /= scale
    y, x = np.meshgrid(np.arange(h), np.arange(w), indexing="ij")
    rays = np.linalg.inv(Ks[0]) @ np.stack([x.ravel(), y.ravel(), np.ones(h * w)])  # 3, hw
    pts_cam = rays[None] * hypotheses.reshape(D, 1, h * w).astype(np.float64)  # D, 3, hw
    R0, t0 = E[0, :3, :3], E[0, :3, 3]
    world = np.einsum("ij,djn->din", R0.T, pts_cam - t0[None, :, None])
    cam = np.einsum("ij,djn->din", E[src, :3, :3], world) + E[src, :3, 3][None, :, None]
    pix = np.einsum("ij,djn->din", Ks[src], cam)
    return (pix[:, 0] / pix[:, 2]).reshape(D, h, w), (pix[:, 1] / pix[:, 2]).reshape(D, h, w), pix[:, 2]


@pytest.fixture(scope="module")
def stage_scene():
    """Stage-sized features (scale 4), cameras with one source partly and one wholly outside."""
    rng = np.random.default_rng(7)
    scale, C, D, h, w = 4, 5, 6, 12, 20
    K, E = random_cameras(rng, 4, w * scale, h * scale, outside_view=3)
    feats = rng.random((4, C, h, w), dtype=np.float32)
    hyp = np.sort(rng.uniform(2.0, 6.0, (D, h, w)), axis=0).astype(np.float32)
    inside = []
    for s in range(1, 4):
        u, v, z = source_positions(K, E, s, hyp, scale)
        assert (z > 0).all(), "test scene: every sample must be in front of the source camera"
        inside.append(float(((u >= 0) & (u <= w - 1) & (v >= 0) & (v <= h - 1)).mean()))
    # The comparison must cover samples inside, partly outside and wholly outside the source.
    assert 0.15 < inside[0] < 0.85 and 0.15 < inside[1] < 0.85, inside
    assert inside[2] == 0.0, inside
    return {"K": K, "E": E, "scale": scale, "feats": feats, "hyp": hyp}


# --------------------------------------------------------------------------- projections


@pytest.mark.parametrize("scale", [4, 2, 1])
def test_relative_projections_match_pytorch_stage_projections(scale):
    rng = np.random.default_rng(scale)
    K, E = random_cameras(rng, 5, 160, 128)
    ours = relative_projections(K, E, scale)
    theirs = network.stage_projections(t(K), t(E), scale)[0].numpy()
    assert ours.shape == (4, 4, 4)
    assert_rel_close(ours, theirs, what=f"M at scale {scale}")


@pytest.mark.parametrize("scale", [4, 2, 1])
def test_relative_projection_maps_reference_pixel_to_its_source_projection(scale):
    """``M[:3,:3] @ (x, y, 1) * d + M[:3,3]`` is the source pixel of the 3D point at depth d."""
    rng = np.random.default_rng(10 + scale)
    h, w = 8, 12
    K, E = random_cameras(rng, 3, w * scale, h * scale)
    hyp = rng.uniform(2.0, 6.0, (3, h, w))
    Ms = relative_projections(K, E, scale).astype(np.float64)
    y, x = np.meshgrid(np.arange(h), np.arange(w), indexing="ij")
    for s in (1, 2):
        u, v, _ = source_positions(K, E, s, hyp, scale)
        q = np.einsum("ij,jhw->ihw", Ms[s - 1, :3, :3], np.stack([x, y, np.ones_like(x)]))
        q = q[:, None] * hyp[None] + Ms[s - 1, :3, 3][:, None, None, None]
        assert_rel_close(q[0] / q[2], u, rtol=1e-5, floor=1.0, what=f"u in view {s}")
        assert_rel_close(q[1] / q[2], v, rtol=1e-5, floor=1.0, what=f"v in view {s}")


# --------------------------------------------------------------------------- warp and variance


@pytest.mark.parametrize("sampling", ["align_corners", "half_pixel"])
def test_warp_matches_pytorch_inside_partly_and_wholly_outside(stage_scene, sampling):
    sc = stage_scene
    Ms = relative_projections(sc["K"], sc["E"], sc["scale"])
    scale_of_values = float(np.abs(sc["feats"]).max())
    for i in range(3):
        src = sc["feats"][i + 1]
        ours = warp(src, Ms[i], sc["hyp"], sampling)
        theirs = network.warp_features(t(src), t(Ms[i]), t(sc["hyp"]), sampling)[0].numpy()
        assert_rel_close(ours, theirs, floor=scale_of_values, what=f"warp of view {i + 1} ({sampling})")
    # The wholly outside view samples nothing.
    assert not ours.any()


@pytest.mark.parametrize("sampling", ["align_corners", "half_pixel"])
def test_warp_variance_matches_pytorch_variance_cost_volume(stage_scene, sampling):
    sc = stage_scene
    f = sc["feats"]
    Ms = relative_projections(sc["K"], sc["E"], sc["scale"])
    ours = warp_variance(f[0], list(f[1:]), Ms, sc["hyp"], sampling)
    theirs = network.variance_cost_volume(t(f[0]), [t(x) for x in f[1:]], t(Ms), t(sc["hyp"]),
                                          sampling)[0].numpy()
    assert ours.shape == (f.shape[1],) + sc["hyp"].shape
    assert_rel_close(ours, theirs, floor=float(np.abs(f).max()) ** 2, what=f"cost volume ({sampling})")


def test_variance_is_population_variance_over_all_views(stage_scene):
    """``mean(f^2) - mean(f)^2`` over the reference and every warped source (not N-1, not sources only)."""
    sc = stage_scene
    f = sc["feats"]
    Ms = relative_projections(sc["K"], sc["E"], sc["scale"])
    stack = np.stack([np.broadcast_to(f[0][:, None], (f.shape[1],) + sc["hyp"].shape)]
                     + [warp(f[i + 1], Ms[i], sc["hyp"]) for i in range(3)]).astype(np.float64)
    expected = stack.var(axis=0)
    ours = warp_variance(f[0], list(f[1:]), Ms, sc["hyp"])
    assert_rel_close(ours, expected, floor=float(np.abs(f).max()) ** 2, what="variance")


def _integer_depths(h, w):
    # Powers of two: x * d / d is exact in float32, so sample positions are exact integers.
    return np.stack([np.full((h, w), d, np.float32) for d in (0.25, 1.0, 2.0, 8.0)])


def test_identity_warp_with_align_corners_returns_the_source_as_pytorch_does():
    """To rounding only: like the published code, the warp takes positions to grid_sample's
    [-1, 1] and back, which moves some by an ulp; bit for bit what PyTorch's warp gives."""
    rng = np.random.default_rng(3)
    src = rng.random((3, 10, 14), dtype=np.float32)
    hyp = _integer_depths(10, 14)
    M = np.eye(4, dtype=np.float32)
    expected = np.broadcast_to(src[:, None], (3,) + hyp.shape)
    ours = warp(src, M, hyp, "align_corners")
    assert_rel_close(ours, expected, floor=1.0, what="identity warp")
    theirs = network.warp_features(t(src), t(M), t(hyp), "align_corners")[0].numpy()
    np.testing.assert_array_equal(ours, theirs)


def test_identity_warp_with_half_pixel_is_not_the_source():
    """The other convention samples off the pixel centres: the two must be distinguishable."""
    rng = np.random.default_rng(3)
    src = rng.random((3, 10, 14), dtype=np.float32)
    hyp = _integer_depths(10, 14)
    M = np.eye(4, dtype=np.float32)
    expected = np.broadcast_to(src[:, None], (3,) + hyp.shape)
    for out in (warp(src, M, hyp, "half_pixel"),
                network.warp_features(t(src), t(M), t(hyp), "half_pixel")[0].numpy()):
        assert np.abs(out - expected).max() > 0.05


@pytest.mark.parametrize("dx,dy", [(1, 0), (-1, 0), (0, 1), (0, -1)])
def test_one_pixel_shift_reproduces_shifted_map_with_zeros_outside(dx, dy):
    rng = np.random.default_rng(4)
    C, h, w = 3, 9, 13
    src = rng.random((C, h, w), dtype=np.float32) + 0.5  # no zeros of its own
    hyp = np.ones((2, h, w), np.float32)
    M = np.eye(4, dtype=np.float32)
    M[0, 3], M[1, 3] = dx, dy  # at depth 1: (x, y) -> (x + dx, y + dy)
    expected = np.zeros((C, h, w), np.float32)
    ys, xs = np.mgrid[0:h, 0:w]
    inside = (xs + dx >= 0) & (xs + dx < w) & (ys + dy >= 0) & (ys + dy < h)
    expected[:, inside] = src[:, (ys + dy)[inside], (xs + dx)[inside]]
    expected = np.broadcast_to(expected[:, None], (C,) + hyp.shape)
    assert (~inside).sum() == (h if dx else w)  # exactly one column (row) falls outside
    # To rounding, as PyTorch's warp (see the identity warp above), and bit for bit that.
    ours = warp(src, M, hyp, "align_corners")
    assert_rel_close(ours, expected, floor=1.0, what="shifted warp")
    theirs = network.warp_features(t(src), t(M), t(hyp), "align_corners")[0].numpy()
    np.testing.assert_array_equal(ours, theirs)


# --------------------------------------------------------------------------- hypotheses


def test_plane_sweep_matches_pytorch_and_spans_depth_range_evenly():
    dmin, dmax, D, h, w = 425.0, 425.0 + 1.06 * 191.5 * 2.5, 48, 5, 7
    ours = plane_sweep(dmin, dmax, D, h, w)
    theirs = network.plane_sweep(torch.tensor([dmin]), torch.tensor([dmax]), D, h, w)[0].numpy()
    assert ours.shape == (D, h, w) and ours.dtype == np.float32
    assert_rel_close(ours, theirs, what="plane sweep")
    expected = dmin + np.arange(D) * (dmax - dmin) / (D - 1)
    assert_rel_close(ours, np.broadcast_to(expected[:, None, None], ours.shape), what="plane sweep vs spec")


@pytest.fixture(scope="module")
def previous_stage():
    """A previous stage's depth and interval with some intervals larger than the depth."""
    rng = np.random.default_rng(5)
    depth = rng.uniform(0.2, 6.0, (6, 10)).astype(np.float32)
    interval = rng.uniform(0.05, 3.0, (6, 10)).astype(np.float32)
    assert (interval > depth).any() and (interval < depth).any()
    return depth, interval


@pytest.mark.parametrize("size", [(12, 20), (6, 10), (9, 13)], ids=["x2", "same", "odd"])
def test_adaptive_thin_volume_matches_pytorch(previous_stage, size):
    depth, interval = previous_stage
    D = 8
    ours = adaptive_thin_volume(depth, interval, D, *size)
    theirs = network.adaptive_thin_volume(t(depth), t(interval), D, *size)[0].numpy()
    assert ours.shape == (D,) + size
    assert_rel_close(ours, theirs, floor=float(depth.max() + interval.max()), what=f"ATV at {size}")


def test_upsampling_matches_pytorch_half_pixel_bilinear(previous_stage):
    depth, _ = previous_stage
    for size in ((12, 20), (9, 13)):
        theirs = torch.nn.functional.interpolate(t(depth)[:, None], size=size, mode="bilinear",
                                                 align_corners=False)[0, 0].numpy()
        assert_rel_close(upsample_bilinear(depth, *size), theirs, what=f"upsampling to {size}")
    np.testing.assert_array_equal(upsample_bilinear(depth, *depth.shape), depth)


@pytest.mark.parametrize("impl", ["reference", "pytorch"])
def test_adaptive_thin_volume_is_nonnegative_ascending_and_spans_interval(previous_stage, impl):
    depth, interval = previous_stage
    D, (h, w) = 8, depth.shape
    if impl == "reference":
        hyp = adaptive_thin_volume(depth, interval, D, h, w)
    else:
        hyp = network.adaptive_thin_volume(t(depth), t(interval), D, h, w)[0].numpy()
    assert (hyp >= 0).all(), "negative hypotheses"
    assert (np.diff(hyp, axis=0) > 0).all(), "planes not ascending"
    d64, i64 = depth.astype(np.float64), interval.astype(np.float64)
    scale = float(depth.max() + interval.max())
    assert_rel_close(hyp[0], d64 - np.minimum(d64, i64), floor=scale, what="first plane")
    assert_rel_close(hyp[-1], d64 + i64, floor=scale, what="last plane")
    steps = np.diff(hyp.astype(np.float64), axis=0)
    assert_rel_close(steps, np.broadcast_to(steps.mean(0), steps.shape), rtol=1e-4,
                     floor=scale / D, what="plane spacing")


# --------------------------------------------------------------------------- regression


def _brute_force_regression(prob, hypotheses, interval_scale):
    """The spec's definitions, one pixel at a time, in float64."""
    B, D, h, w = prob.shape
    depth = np.zeros((B, h, w))
    interval = np.zeros((B, h, w))
    confidence = np.zeros((B, h, w))
    expected_index = np.zeros((B, h, w))
    for b in range(B):
        for y in range(h):
            for x in range(w):
                P = [float(p) for p in prob[b, :, y, x]]
                L = [float(v) for v in hypotheses[b, :, y, x]]
                d = sum(P[j] * L[j] for j in range(D))
                var = sum(P[j] * (L[j] - d) ** 2 for j in range(D))
                e = sum(P[j] * j for j in range(D))
                k = min(max(int(e), 0), D - 1)
                conf = sum(P[i] for i in (k - 1, k, k + 1, k + 2) if 0 <= i < D)
                depth[b, y, x], interval[b, y, x] = d, interval_scale * var ** 0.5
                confidence[b, y, x], expected_index[b, y, x] = conf, e
    return depth, interval, confidence, expected_index


def test_depth_regression_matches_brute_force_spec_definitions():
    rng = np.random.default_rng(11)
    B, D, h, w = 2, 8, 5, 6
    logits = rng.normal(0, 1.0, (B, D, h, w))
    # Pixels committed to the first or the last plane exercise the window's edges.
    logits[0, 0, 0, :] += 6.0
    logits[1, D - 1, 1, :] += 5.0
    logits[:, :, 2:, :] *= 3.0
    logits = logits.astype(np.float32)
    hyp = np.sort(rng.uniform(1.0, 9.0, (B, D, h, w)), axis=1).astype(np.float32)
    lam = 2.5
    depth, conf, interval, prob = network.depth_regression(torch.from_numpy(logits), torch.from_numpy(hyp), lam)
    prob = prob.numpy()
    d_bf, i_bf, c_bf, e = _brute_force_regression(prob, hyp, lam)
    # Preconditions: the window's lower and upper edges are reached, and no expected index sits
    # so close to an integer that float32 and float64 may truncate it differently.
    k = np.clip(np.floor(e), 0, D - 1)
    assert (k == 0).any() and (k >= D - 2).any(), np.unique(k)
    frac = np.abs(e - np.round(e))
    assert ((frac > 1e-4) | (e < 0.5)).all()
    assert_rel_close(depth.numpy(), d_bf, what="depth")
    assert_rel_close(interval.numpy(), i_bf, floor=1e-3, what="interval")
    np.testing.assert_allclose(conf.numpy(), c_bf, rtol=0, atol=1e-6, err_msg="confidence")
    np.testing.assert_allclose(prob.sum(1), 1.0, atol=1e-6)
