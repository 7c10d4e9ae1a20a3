"""The numba kernels of ``custom_ops.fast`` compute what the NumPy reference operators specify.

The warp is checked on rigs and on arbitrary projection matrices, with samples inside, partly
outside and wholly outside the source map, behind the camera (``q2 < 0``) and on the camera's
plane (``q2 == 0``), under both sampling conventions.
"""

from __future__ import annotations

import zlib

import numpy as np
import pytest

from ucsnet_deploy.custom_ops import fast
from ucsnet_deploy.custom_ops.adaptive_thin_volume import adaptive_thin_volume as ref_adaptive_thin_volume
from ucsnet_deploy.custom_ops.projection import relative_projections
from ucsnet_deploy.custom_ops.warp_variance import sample_positions
from ucsnet_deploy.custom_ops.warp_variance import warp_variance as ref_warp_variance
from ucsnet_deploy.synth.rig import ring_rig

RTOL = 1e-5
FLOOR = 1e-6
SAMPLINGS = ("align_corners", "half_pixel")
#: (reference h, w), (source h, w): square, non-square, tiny, and sources of another size.
SIZES = (((16, 16), (16, 16)), ((12, 19), (12, 19)), ((2, 3), (2, 3)), ((2, 2), (2, 2)),
         ((7, 5), (11, 13)))


def stable_seed(*key) -> int:
    """A seed from the test's parameters, the same in every run (``hash`` of str is salted)."""
    return zlib.crc32(repr(key).encode())


def assert_rel_close(actual, expected, rtol=RTOL, floor=FLOOR):
    assert actual.shape == expected.shape
    assert actual.dtype == np.float32
    assert np.all(np.isfinite(expected)), "the reference itself is not finite: a broken test case"
    assert np.all(np.isfinite(actual)), "fast result has non-finite values"
    err = np.abs(actual.astype(np.float64) - expected.astype(np.float64))
    rel = err / np.maximum(np.abs(expected.astype(np.float64)), floor)
    worst = np.unravel_index(np.argmax(rel), rel.shape)
    assert rel.max() <= rtol, (f"relative error {rel.max():.3g} at {worst}: fast {actual[worst]!r}, "
                               f"reference {expected[worst]!r}")


def random_rotation(rng, max_angle=np.pi):
    axis = rng.standard_normal(3)
    axis /= np.linalg.norm(axis)
    angle = rng.uniform(-max_angle, max_angle)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * k @ k


def rigid(R, t):
    E = np.eye(4)
    E[:3, :3], E[:3, 3] = R, t
    return E


def features(rng, C, size, n):
    return [rng.standard_normal((C, *size)).astype(np.float32) for _ in range(n)]


def hypotheses(rng, D, size, lo, hi):
    """Per-pixel planes (like an adaptive thin volume): ascending from a random base."""
    base = rng.uniform(lo, hi, size)
    step = rng.uniform(0.01, 0.1, size) * (hi - lo)
    return (base[None] + np.arange(D)[:, None, None] * step[None]).astype(np.float32)


def random_intrinsics(rng, size):
    h, w = size
    f = rng.uniform(0.7, 1.5) * max(w, h)
    return np.array([[f, 0, (w - 1) / 2 + rng.uniform(-1, 1)], [0, f * rng.uniform(0.9, 1.1), (h - 1) / 2],
                     [0, 0, 1]])


def make_case(kind, size, src_size, views, seed, channels=None, planes=None):
    """``(ref, srcs, Ms, hyp)`` for one regime of the warp (``channels`` and ``planes`` drawn
    at random unless given)."""
    rng = np.random.default_rng(seed)
    C, D, S = int(rng.integers(1, 9)), int(rng.integers(1, 7)), views - 1
    C, D = channels or C, planes or D
    feats = features(rng, C, size, 1) + features(rng, C, src_size, S)
    ref, srcs = feats[0], feats[1:]
    K = np.stack([random_intrinsics(rng, size)] + [random_intrinsics(rng, src_size)] * S)
    if kind == "ring":
        _, E = ring_rig(views, size[1], size[0], distance=5.0, radius=1.5, jitter=0.3, rng=rng)
        Ms = relative_projections(K, E, 1)
        hyp = hypotheses(rng, D, size, 1.0, 9.0)  # far from the rig's target: partly off-map
    elif kind == "random_cameras":
        E_ref = rigid(random_rotation(rng), rng.uniform(-3, 3, 3))
        E = [E_ref] + [rigid(random_rotation(rng, 0.3), rng.uniform(-1, 1, 3)) @ E_ref for _ in range(S)]
        Ms = relative_projections(K, np.stack(E), 1)
        hyp = hypotheses(rng, D, size, 2.0, 6.0)
    elif kind == "random_matrices":
        Ms = rng.standard_normal((S, 4, 4)).astype(np.float32)
        Ms[:, 0] *= src_size[1]
        Ms[:, 1] *= src_size[0]
        hyp = hypotheses(rng, D, size, 0.5, 3.0)
    elif kind == "looking_away":
        # The source camera turned around: every reference point in front is behind it.
        E_ref = rigid(random_rotation(rng), rng.uniform(-1, 1, 3))
        turn = rigid(random_rotation(rng, 0.1) @ np.diag([-1.0, 1.0, -1.0]), rng.uniform(-0.2, 0.2, 3))
        E = np.stack([E_ref] + [turn @ E_ref] * S)
        Ms = relative_projections(K, E, 1)
        hyp = hypotheses(rng, D, size, 2.0, 6.0)
    elif kind == "off_map":
        E_ref = rigid(random_rotation(rng), rng.uniform(-1, 1, 3))
        E = np.stack([E_ref] + [rigid(np.eye(3), [1e4 * (i + 1), -3e3, 0.0]) @ E_ref for i in range(S)])
        Ms = relative_projections(K, E, 1)
        hyp = hypotheses(rng, D, size, 2.0, 6.0)
    elif kind == "behind_camera":
        _, E = ring_rig(views, size[1], size[0], distance=5.0, radius=1.5, jitter=0.3, rng=rng)
        Ms = relative_projections(K, E, 1)
        hyp = hypotheses(rng, D, size, -6.0, -2.0)  # negative depths: behind every camera
    elif kind == "q2_zero":
        # q2 = (x - x_0) * d: zero on column x_0. Source 0's q0 is zero there too (0 / 0),
        # the other sources' q0 is not (+-1 / 0); the rest of the map projects normally.
        x0 = size[1] // 2
        Ms = np.zeros((S, 4, 4), np.float32)
        for i in range(S):
            Ms[i, 2, :3] = (1.0, 0.0, -x0)
            Ms[i, 0, :3] = (1.0, 0.0, -x0) if i == 0 else (0.5 * i, 0.0, 0.0)
            Ms[i, 0, 3] = 0.0 if i == 0 else (-1.0) ** i
            Ms[i, 1, :3] = (0.0, 1.0, 0.0)
            Ms[i, 3, 3] = 1.0
        hyp = hypotheses(rng, D, size, 1.0, 2.0)
    else:
        raise ValueError(kind)
    return ref, srcs, np.asarray(Ms, np.float32), hyp


def positions(srcs, Ms, hyp, sampling):
    """Every source's sample positions and q2, from the reference's own projection."""
    out = []
    D, h, w = hyp.shape
    y, x = np.meshgrid(np.arange(h, dtype=np.float32), np.arange(w, dtype=np.float32), indexing="ij")
    for src, M in zip(srcs, Ms):
        with np.errstate(divide="ignore", invalid="ignore"):
            u, v = sample_positions(M, hyp, src.shape[1], src.shape[2], sampling)
        q2 = (M[2, 0] * x + M[2, 1] * y + M[2, 2])[None] * hyp + M[2, 3]
        out.append((u, v, q2, src.shape[1:]))
    return out


def inside_fraction(srcs, Ms, hyp, sampling):
    """Fraction of (source, plane, pixel) samples with at least one tap inside the map."""
    n = inside = 0
    for u, v, _, (hs, ws) in positions(srcs, Ms, hyp, sampling):
        with np.errstate(invalid="ignore"):
            ok = (u > -1) & (u < ws) & (v > -1) & (v < hs)
        n += ok.size
        inside += int(ok.sum())
    return inside / n


KINDS = ("ring", "random_cameras", "random_matrices", "looking_away", "off_map", "behind_camera", "q2_zero")


@pytest.mark.parametrize("sampling", SAMPLINGS)
@pytest.mark.parametrize("views", (2, 3, 5))
@pytest.mark.parametrize("sizes", SIZES, ids=lambda s: f"{s[0][0]}x{s[0][1]}-src{s[1][0]}x{s[1][1]}")
@pytest.mark.parametrize("kind", KINDS)
def test_fast_warp_variance_matches_reference(kind, sizes, views, sampling):
    size, src_size = sizes
    seed = stable_seed(kind, size, src_size, views, sampling)
    ref, srcs, Ms, hyp = make_case(kind, size, src_size, views, seed)
    expected = ref_warp_variance(ref, srcs, Ms, hyp, sampling)
    assert_rel_close(fast.warp_variance(ref, srcs, Ms, hyp, sampling), expected)


@pytest.mark.parametrize("sampling", SAMPLINGS)
def test_rig_cases_cover_samples_inside_and_outside_the_source_map(sampling):
    """The rig cases are not trivially all inside or all outside (else they test little)."""
    fractions = [inside_fraction(*make_case(kind, (16, 16), (16, 16), 5, seed)[1:], sampling)
                 for kind in ("ring", "random_cameras") for seed in range(4)]
    assert all(0.0 < f < 1.0 for f in fractions), fractions


@pytest.mark.parametrize("sampling", SAMPLINGS)
def test_special_cases_are_what_they_claim(sampling):
    """Looking away and behind the camera give q2 < 0; q2 == 0 happens; off-map is all outside."""
    for kind in ("looking_away", "behind_camera"):
        _, srcs, Ms, hyp = make_case(kind, (12, 19), (12, 19), 3, 7)
        assert all(np.all(q2 < 0) for _, _, q2, _ in positions(srcs, Ms, hyp, sampling)), kind
    _, srcs, Ms, hyp = make_case("q2_zero", (12, 19), (12, 19), 3, 7)
    pos = positions(srcs, Ms, hyp, sampling)
    assert all(np.any(q2 == 0) and np.any(q2 != 0) for _, _, q2, _ in pos)
    assert np.any(np.isnan(pos[0][0])) and np.any(np.isinf(pos[1][0]))
    _, srcs, Ms, hyp = make_case("off_map", (12, 19), (12, 19), 3, 7)
    assert inside_fraction(srcs, Ms, hyp, sampling) == 0.0


@pytest.mark.parametrize("sampling", SAMPLINGS)
@pytest.mark.parametrize("views", (2, 4))
def test_fast_warp_variance_wholly_off_map_is_variance_with_zero_sources(sampling, views):
    ref, srcs, Ms, hyp = make_case("off_map", (9, 14), (9, 14), views, 3)
    n = np.float64(views)
    expected = (ref.astype(np.float64) ** 2 * (1 / n - 1 / n ** 2))[:, None].repeat(hyp.shape[0], 1)
    got = fast.warp_variance(ref, srcs, Ms, hyp, sampling)
    assert np.allclose(got, expected, rtol=1e-5, atol=1e-7)


def test_fast_warp_variance_of_identical_views_under_identity_warp_is_zero():
    rng = np.random.default_rng(5)
    f = rng.standard_normal((4, 6, 9)).astype(np.float32)
    Ms = np.repeat(np.eye(4, dtype=np.float32)[None], 3, 0)
    hyp = np.ones((3, 6, 9), np.float32)
    assert np.abs(fast.warp_variance(f, [f, f, f], Ms, hyp, "align_corners")).max() <= 1e-6


@pytest.mark.parametrize("sampling", SAMPLINGS)
def test_fast_warp_variance_writes_into_and_returns_out(sampling):
    ref, srcs, Ms, hyp = make_case("ring", (12, 19), (12, 19), 4, 11)
    out = np.full((ref.shape[0], *hyp.shape), np.nan, np.float32)
    got = fast.warp_variance(ref, srcs, Ms, hyp, sampling, out=out)
    assert got is out
    assert_rel_close(out, ref_warp_variance(ref, srcs, Ms, hyp, sampling))
    # Reused for other inputs of the same shape: every element is overwritten.
    rng = np.random.default_rng(12)
    ref2 = rng.standard_normal(ref.shape).astype(np.float32)
    srcs2 = [rng.standard_normal(s.shape).astype(np.float32) for s in srcs]
    hyp2 = (hyp * np.float32(1.1)).astype(np.float32)
    before = out.copy()
    got2 = fast.warp_variance(ref2, srcs2, Ms, hyp2, sampling, out=out)
    assert got2 is out
    assert not np.array_equal(out, before)
    assert_rel_close(out, ref_warp_variance(ref2, srcs2, Ms, hyp2, sampling))


#: The network's channel counts: 32 and 16 take the kernel's 16-wide vector path (as 48 does), 8
#: (and 24) its 8-wide one, 12 and 5 its scalar loop; 19 planes make two full blocks of eight and
#: a partial one.
@pytest.mark.parametrize("sampling", SAMPLINGS)
@pytest.mark.parametrize("kind", ("ring", "random_matrices", "q2_zero", "off_map"))
@pytest.mark.parametrize("channels", (8, 16, 32, 24, 48, 12, 5))
def test_fast_warp_variance_matches_reference_at_network_channel_counts(channels, kind, sampling):
    ref, srcs, Ms, hyp = make_case(kind, (9, 14), (11, 13), 4, stable_seed(channels, kind, sampling),
                                   channels=channels, planes=19)
    assert ref.shape[0] == channels and hyp.shape[0] == 19
    assert_rel_close(fast.warp_variance(ref, srcs, Ms, hyp, sampling), ref_warp_variance(ref, srcs, Ms, hyp, sampling))


@pytest.mark.parametrize("channels", (8, 5))
def test_prepared_channels_last_maps_give_the_same_volume_as_plain_arrays(channels):
    ref, srcs, Ms, hyp = make_case("ring", (12, 19), (12, 19), 4, stable_seed("prepared", channels),
                                   channels=channels, planes=10)
    prepared = [fast.prepare_features(f) for f in [ref, *srcs]]
    assert prepared[0].shape == ref.shape  # the logical (C, h, w) shape the pipeline asks for
    assert prepared[0].data.shape == (12, 19, channels) and prepared[0].data.flags.c_contiguous
    assert fast.prepare_features(prepared[0]) is prepared[0]  # preparing twice copies nothing
    plain = fast.warp_variance(ref, srcs, Ms, hyp, "align_corners")
    assert np.array_equal(fast.warp_variance(prepared[0], prepared[1:], Ms, hyp, "align_corners"), plain)
    # Mixed forms are accepted too.
    assert np.array_equal(fast.warp_variance(ref, prepared[1:], Ms, hyp, "align_corners"), plain)


def test_fast_warp_variance_with_sources_of_different_sizes_matches_reference():
    rng = np.random.default_rng(21)
    C, size = 16, (10, 12)
    ref = rng.standard_normal((C, *size)).astype(np.float32)
    srcs = [rng.standard_normal((C, *s)).astype(np.float32) for s in ((10, 12), (7, 9), (13, 17))]
    Ms = rng.standard_normal((3, 4, 4)).astype(np.float32)
    Ms[:, :2] *= 10
    hyp = hypotheses(rng, 9, size, 0.5, 3.0)
    expected = ref_warp_variance(ref, srcs, Ms, hyp, "half_pixel")
    assert inside_fraction(srcs, Ms, hyp, "half_pixel") > 0.05, "a broken test case: nothing samples the maps"
    assert_rel_close(fast.warp_variance(ref, srcs, Ms, hyp, "half_pixel"), expected)


def test_fast_warp_variance_accepts_non_contiguous_float64_inputs():
    ref, srcs, Ms, hyp = make_case("ring", (12, 19), (12, 19), 3, 13)
    expected = ref_warp_variance(ref, srcs, Ms, hyp, "align_corners")
    ref_f = np.asfortranarray(ref.astype(np.float64))
    srcs_t = [np.ascontiguousarray(s.transpose(0, 2, 1)).transpose(0, 2, 1) for s in srcs]
    assert not srcs_t[0].flags.c_contiguous
    assert_rel_close(fast.warp_variance(ref_f, srcs_t, Ms.astype(np.float64), hyp, "align_corners"), expected)


def previous_stage(seed, size):
    rng = np.random.default_rng(seed)
    depth = rng.uniform(2.0, 8.0, size).astype(np.float32)
    # Some intervals exceed the depth: the lower bound is clamped there.
    interval = (rng.uniform(0.05, 1.0, size) * rng.choice([1.0, 20.0], size, p=[0.8, 0.2])).astype(np.float32)
    return depth, interval


@pytest.mark.parametrize("src, dst", [((8, 10), (16, 20)), ((16, 20), (32, 40)), ((8, 10), (8, 10)),
                                      ((5, 7), (11, 13)), ((7, 9), (10, 6)), ((1, 1), (3, 4)),
                                      ((9, 3), (9, 3)), ((12, 20), (5, 7))],
                         ids=lambda s: f"{s[0]}x{s[1]}")
@pytest.mark.parametrize("planes", (2, 8, 32))
def test_fast_adaptive_thin_volume_matches_reference(src, dst, planes):
    depth, interval = previous_stage(stable_seed(src, dst, planes), src)
    expected = ref_adaptive_thin_volume(depth, interval, planes, *dst)
    got = fast.adaptive_thin_volume(depth, interval, planes, *dst)
    assert got.shape == (planes, *dst)
    assert_rel_close(got, expected)


def test_adaptive_thin_volume_cases_exercise_the_clamp_at_zero():
    depth, interval = previous_stage(3, (8, 10))
    assert np.any(interval > depth) and np.any(interval < depth)
    got = fast.adaptive_thin_volume(depth, interval, 8, 16, 20)
    assert got.min() >= 0.0


# --------------------------------------------------------------------------------------------
# The published code's float32 arithmetic, bit for bit
#
# The stage-3 depth moves by ~1.5e-5 (p99) when the sampling geometry moves by one ulp, so the
# operators reproduce the published PyTorch path's float32 operations exactly (custom_ops/float32.py);
# these tests hold them to bench/published.py, which is that path.


@pytest.fixture(scope="module")
def published():
    pytest.importorskip("torch", reason="the published path to compare with is PyTorch (the export extra)")
    from ucsnet_deploy.bench import published

    return published


def camera_case(seed, size=(24, 32), views=4):
    """A ring of cameras 600 units from their target, as the generated scenes have them."""
    rng = np.random.default_rng(seed)
    h, w = size
    K, E = ring_rig(views, w, h, distance=600.0, radius=150.0, jitter=0.1, rng=rng)
    return K, E, rng


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("scale", (4, 2, 1))
def test_relative_projections_are_bit_for_bit_the_published_pytorch_ones(published, seed, scale):
    import torch

    K, E, _ = camera_case(seed)
    ours = relative_projections(K, E, scale)
    theirs = published.stage_projections(torch.from_numpy(K)[None], torch.from_numpy(E)[None], scale)[0].numpy()
    assert ours.dtype == np.float32
    np.testing.assert_array_equal(ours, theirs)


@pytest.mark.parametrize("sampling", SAMPLINGS)
@pytest.mark.parametrize("channels", (8, 5))
def test_fast_and_reference_cost_volumes_are_bit_for_bit_the_published_one(published, sampling, channels):
    import torch

    K, E, rng = camera_case(stable_seed("published", sampling, channels))
    h, w = 24, 32
    feats = [rng.standard_normal((channels, h, w)).astype(np.float32) for _ in range(len(K))]
    Ms = relative_projections(K, E, 1)
    hyp = hypotheses(rng, 8, (h, w), 450.0, 750.0)
    assert 0.2 < inside_fraction(feats[1:], Ms, hyp, sampling) < 1.0, "a broken test case: every sample inside or none"
    theirs = published.variance_cost_volume(torch.from_numpy(feats[0])[None],
                                            [torch.from_numpy(f)[None] for f in feats[1:]], torch.from_numpy(Ms)[None],
                                            torch.from_numpy(hyp)[None], sampling)[0].numpy()
    np.testing.assert_array_equal(ref_warp_variance(feats[0], feats[1:], Ms, hyp, sampling), theirs)
    np.testing.assert_array_equal(fast.warp_variance(feats[0], feats[1:], Ms, hyp, sampling), theirs)


@pytest.mark.parametrize("seed", range(3))
def test_fast_and_reference_thin_volumes_are_bit_for_bit_the_published_one(published, seed):
    """At stage-map sizes (PyTorch rounds maps of a few thousand pixels differently, see the op)."""
    import torch

    depth, interval = previous_stage(seed, (48, 64))
    depth *= np.float32(100)  # depths of hundreds, where the interpolation rounds
    theirs = published.adaptive_thin_volume(torch.from_numpy(depth)[None], torch.from_numpy(interval)[None], 8, 96, 128)[0]
    np.testing.assert_array_equal(ref_adaptive_thin_volume(depth, interval, 8, 96, 128), theirs.numpy())
    np.testing.assert_array_equal(fast.adaptive_thin_volume(depth, interval, 8, 96, 128), theirs.numpy())


def test_plane_sweep_is_bit_for_bit_the_published_one(published):
    import torch

    ours = fast.plane_sweep(425.3, 936.7, 64, 2, 3)
    theirs = published.plane_sweep(torch.tensor([425.3]), torch.tensor([936.7]), 64, 2, 3)[0].numpy()
    np.testing.assert_array_equal(ours, theirs)


# --------------------------------------------------------------------------------------------
# The volume written channels last, and in bfloat16


def bf16_round(x: np.ndarray) -> np.ndarray:
    """float32 to bfloat16 bits, round to nearest even, computed independently of the kernel."""
    u = x.astype(np.float32).view(np.uint32).astype(np.uint64)
    return ((u + 0x7FFF + ((u >> 16) & 1)) >> 16).astype(np.uint16)


@pytest.mark.parametrize("channels", (8, 16, 5))
def test_channels_last_volume_is_the_transposed_volume_bit_for_bit(channels):
    ref, srcs, Ms, hyp = make_case("ring", (12, 19), (12, 19), 4, stable_seed("cl", channels), channels=channels,
                                   planes=10)
    planar = fast.warp_variance(ref, srcs, Ms, hyp)
    last = fast.warp_variance(ref, srcs, Ms, hyp, channels_last=True)
    assert last.shape == (10, 12, 19, channels)
    np.testing.assert_array_equal(last, planar.transpose(1, 2, 3, 0))


def test_bfloat16_volume_is_the_float32_volume_rounded_to_nearest_even():
    ref, srcs, Ms, hyp = make_case("random_cameras", (12, 19), (12, 19), 4, 17, channels=16, planes=9)
    last = fast.warp_variance(ref, srcs, Ms, hyp, channels_last=True)
    half = fast.warp_variance(ref, srcs, Ms, hyp, channels_last=True, dtype=fast.BFLOAT16)
    assert half.dtype == np.uint16
    np.testing.assert_array_equal(half, bf16_round(last))
    # Not a truncation: some values round up.
    assert np.any(half != (last.view(np.uint32) >> 16).astype(np.uint16))


def test_an_out_array_of_another_layout_or_type_is_refused():
    ref, srcs, Ms, hyp = make_case("ring", (12, 19), (12, 19), 3, 5, channels=8, planes=4)
    with pytest.raises(ValueError, match="out"):
        fast.warp_variance(ref, srcs, Ms, hyp, out=np.empty((8, 4, 12, 19), np.float32), channels_last=True)
    with pytest.raises(ValueError, match="out"):
        fast.warp_variance(ref, srcs, Ms, hyp, out=np.empty((4, 12, 19, 8), np.float32), channels_last=True,
                           dtype=fast.BFLOAT16)
