"""The synthetic scans' ground truth is true: depths reproject, colours agree, ranges cover."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from ucsnet_deploy.common.errors import UcsError
from ucsnet_deploy.formats import open_scan
from ucsnet_deploy.formats.images import load_image
from ucsnet_deploy.formats.mvsnet import read_cam
from ucsnet_deploy.formats.pfm import read_pfm
from ucsnet_deploy.synth import cli
from ucsnet_deploy.synth.scene import fronto_parallel_plane, render_scene, write_scan

W, H = 320, 240


@pytest.fixture(scope="module")
def scene():
    return render_scene(seed=3, views=5, width=W, height=H)


def reproject(depth0, K0, E0, K1, E1):
    """Pixel coordinates (u, v) and depth z in view 1 of every pixel of view 0."""
    h, w = depth0.shape
    ys, xs = np.mgrid[0:h, 0:w].astype(np.float64)
    X0 = np.linalg.solve(K0, np.stack([xs, ys, np.ones_like(xs)]).reshape(3, -1)) * depth0.reshape(-1)
    Xw = np.linalg.inv(E0) @ np.vstack([X0, np.ones(X0.shape[1])])
    X1 = (E1 @ Xw)[:3]
    q = K1 @ X1
    return (q[0] / q[2]).reshape(h, w), (q[1] / q[2]).reshape(h, w), X1[2].reshape(h, w)


def bilinear(img, u, v):
    return cv2.remap(np.ascontiguousarray(img, np.float32), u.astype(np.float32), v.astype(np.float32),
                     cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0)


def correspondences(scene, a, b):
    """View ``a``'s pixels reprojected into ``b``, and which of them ``b`` sees (its depth agrees)."""
    u, v, z = reproject(scene.depths[a], scene.intrinsics[a], scene.extrinsics[a],
                        scene.intrinsics[b], scene.extrinsics[b])
    inside = (u >= 1) & (u <= W - 2) & (v >= 1) & (v <= H - 2)
    nearest = scene.depths[b][np.clip(np.round(v), 0, H - 1).astype(int),
                              np.clip(np.round(u), 0, W - 1).astype(int)]
    visible = inside & (np.abs(nearest - z) < 0.01 * z)
    return u, v, z, visible


@pytest.mark.parametrize("a, b", [(0, 1), (0, 3), (2, 4)])
def test_rendered_depth_reprojects_onto_the_other_views_depth(scene, a, b):
    u, v, z, visible = correspondences(scene, a, b)
    assert visible.mean() > 0.6
    # 1/depth is affine in pixel coordinates on a plane, so bilinear interpolation of it is exact
    # inside a surface: any error there is an error of the rendered depth.
    inv = bilinear(1.0 / scene.depths[b], u, v)
    rel = np.abs(inv * z - 1.0)[visible]
    assert np.mean(rel < 1e-4) > 0.93, np.percentile(rel, [50, 90, 95])


def test_corresponding_points_have_the_same_colour(scene):
    u, v, _, visible = correspondences(scene, 0, 1)
    img0, img1 = scene.images[0] / 255.0, scene.images[1] / 255.0
    matched = np.abs(bilinear(img1, u, v) - img0).mean(-1)[visible]
    shifted = np.abs(bilinear(img1, u + 3, v) - img0).mean(-1)[visible]
    assert np.median(matched) < 0.03
    assert np.median(shifted) > 3 * np.median(matched)  # the texture tells positions apart


def test_texture_has_detail_at_quarter_resolution(scene):
    small = cv2.resize(scene.images[0].astype(np.float32) / 255, (W // 4, H // 4),
                       interpolation=cv2.INTER_AREA).mean(-1)
    local_std = np.sqrt(np.maximum(cv2.blur(small**2, (3, 3)) - cv2.blur(small, (3, 3)) ** 2, 0))
    assert np.mean(local_std > 0.02) > 0.9


def test_every_pixel_of_the_random_scene_hits_a_surface(scene):
    assert np.all(scene.depths > 0)


def test_depths_lie_inside_the_published_depth_range(scene):
    for i in range(len(scene.depths)):
        d = scene.depths[i]
        lo, hi = float(d.min()), float(d.max())
        d_min, d_max = scene.depth_min[i], scene.depth_max[i]
        assert 0.9 * lo < d_min < lo
        assert hi < d_max < 1.1 * hi
        assert d_max == pytest.approx(d_min + 1.06 * 191.5 * scene.depth_interval[i])
    d0 = scene.depths[0]
    assert 400 < d0.min() < 600 and 750 < d0.max() < 1000  # DTU-like millimetres


def test_fronto_parallel_plane_has_its_analytic_depth_in_every_view():
    Z = 600.0
    sc = render_scene(seed=0, views=3, width=96, height=64, surfaces=fronto_parallel_plane(Z))
    assert np.allclose(sc.depths[0], Z, rtol=1e-6)
    ys, xs = np.mgrid[0:64, 0:96].astype(np.float64)
    for i in (1, 2):
        K, E = sc.intrinsics[i], sc.extrinsics[i]
        R, t = E[:3, :3], E[:3, 3]
        centre = -R.T @ t
        rays = R.T @ np.linalg.solve(K, np.stack([xs, ys, np.ones_like(xs)]).reshape(3, -1))
        expected = (Z - centre[2]) / rays[2]  # ray z = 1 in the camera, so this is the depth
        assert not np.allclose(expected, Z, rtol=1e-3)  # a tilted camera: depth is not constant
        assert np.allclose(sc.depths[i].reshape(-1), expected, rtol=1e-6)


def test_rendering_is_deterministic_for_a_seed():
    a = render_scene(seed=5, views=2, width=64, height=48)
    b = render_scene(seed=5, views=2, width=64, height=48)
    c = render_scene(seed=6, views=2, width=64, height=48)
    assert np.array_equal(a.images, b.images) and np.array_equal(a.depths, b.depths)
    assert not np.array_equal(a.depths, c.depths)


# --------------------------------------------------------------------------------------------
# Writing


@pytest.mark.parametrize("fmt", ["png", "jpg"])
def test_write_scan_writes_the_published_layout_that_reads_back(scene, tmp_path, fmt):
    out = write_scan(tmp_path / "scan", scene, fmt)
    scan = open_scan(out)
    assert scan.view_ids == list(range(5))
    for i in range(5):
        assert scan.image_path(i).name == f"{i:08d}.{fmt}"
        assert read_cam(out / "cams" / f"{i:08d}_cam.txt") == scene.camera(i)
        assert np.array_equal(read_pfm(out / "depth_gt" / f"{i:08d}.pfm"), scene.depths[i])
        expected = scene.images[i].astype(np.float32) / 255
        err = np.abs(load_image(scan.image_path(i)) - expected)
        assert err.max() == 0 if fmt == "png" else err.mean() < 0.03
    for ref, sources in scan.pairs:
        assert sorted(s for s, _ in sources) == [j for j in range(5) if j != ref]
        scores = [c for _, c in sources]
        assert scores == sorted(scores, reverse=True) and scores[-1] > 0


def test_pair_scores_rank_the_centre_camera_above_the_opposite_ring_camera(scene, tmp_path):
    scan = open_scan(write_scan(tmp_path / "scan", scene, "png"))
    for ref, opposite in [(1, 3), (2, 4), (3, 1), (4, 2)]:  # twice the baseline, half the overlap
        order = [s for s, _ in dict(scan.pairs)[ref]]
        assert order.index(0) < order.index(opposite)


def test_write_scan_refuses_to_replace_a_directory_that_is_not_a_scan(scene, tmp_path):
    target = tmp_path / "documents"
    target.mkdir()
    (target / "thesis.txt").write_text("precious")
    with pytest.raises(UcsError, match="refusing to replace"):
        write_scan(target, scene)
    assert (target / "thesis.txt").read_text() == "precious"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["documents"]


def test_ucs_synth_writes_a_scan(tmp_path, capsys):
    out = tmp_path / "s"
    assert cli.main([str(out), "--views", "3", "--size", "96x64", "--seed", "1", "--format", "png"]) == 0
    scan = open_scan(out)
    assert scan.view_ids == [0, 1, 2]
    assert load_image(scan.image_path(0)).shape == (64, 96, 3)
    assert "wrote" in capsys.readouterr().out


@pytest.mark.parametrize("args", [["--size", "640by480"], ["--size", "640x"], ["--size", "8x8"],
                                  ["--size", "20000x20000"], ["--size", "640x9000"], ["--seed", "-1"]])
def test_ucs_synth_rejects_a_bad_size_or_seed_without_writing(tmp_path, capsys, args):
    assert cli.main([str(tmp_path / "s"), *args]) == 2
    err = capsys.readouterr().err
    assert args[0] in err and "internal error" not in err and "Traceback" not in err, err
    assert not (tmp_path / "s").exists()


def test_an_interrupted_rebuild_keeps_the_previous_scan_with_its_cloud(tmp_path, monkeypatch):
    """The ground-truth cloud is made in the staged scan: a run stopped while it is made leaves
    the previous scan whole (with its gt_points.ply), never a new scan without one."""
    from ucsnet_deploy.runtime import points_eval

    out = tmp_path / "scan"
    assert cli.main([str(out), "--seed", "1", "--views", "2", "--size", "160x128"]) == 0
    before = {p.relative_to(out): p.read_bytes() for p in out.rglob("*") if p.is_file()}
    assert (out / "gt_points.ply").relative_to(out) in before

    def interrupted(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(points_eval, "ground_truth_cloud", interrupted)
    assert cli.main([str(out), "--seed", "2", "--views", "2", "--size", "160x128"]) == 130
    after = {p.relative_to(out): p.read_bytes() for p in out.rglob("*") if p.is_file()}
    assert after == before
    assert [p.name for p in tmp_path.iterdir()] == ["scan"]


def test_texture_sampling_in_blocks_of_rows_is_the_one_remap(monkeypatch):
    """Large renders sample their textures in blocks of rows (OpenCV remaps fewer than 32767 rows
    at once: 16x8192 failed): the blocks give exactly what one remap gives."""
    from types import SimpleNamespace

    from ucsnet_deploy.synth import scene

    rng = np.random.default_rng(3)
    atlas = rng.uniform(0, 1, (64, 48, 3)).astype(np.float32)
    surface = SimpleNamespace(half=(2.0, 3.0))
    s, t = rng.uniform(-2, 2, 5000), rng.uniform(-3, 3, 5000)
    whole = scene._sample(atlas, 0.1, surface, s, t)
    monkeypatch.setattr(scene, "REMAP_ROWS", 2)  # 5000 samples: 5 rows of 1024, in 3 blocks
    assert np.array_equal(scene._sample(atlas, 0.1, surface, s, t), whole)


def test_the_depth_range_of_a_wide_span_stays_positive():
    """A view from near to over 34 times as far padded its nearest depth below 0 (ucs-synth then
    refused its own cam file)."""
    from ucsnet_deploy.synth.scene import depth_range

    for lo, hi in ((1.0, 40.0), (1.0, 100.0), (2.0, 1e4)):
        d_min, interval = depth_range(np.array([lo, hi]))
        assert 0 < d_min < lo and interval > 0
    # Where the padded range was positive (a span up to about 30 x), it is as it always was.
    for lo, hi in ((1717.0, 37016.9), (10.0, 40.0), (5.0, 6.0)):
        pad = max(0.03 * (hi - lo), 0.01 * lo)
        assert depth_range(np.array([lo, hi]))[0] == lo - pad


@pytest.mark.parametrize("size", ["32x4096", "4096x32", "100x900"])
def test_a_size_too_far_from_square_for_a_camera_is_refused_naming_it(size, tmp_path, capsys):
    assert cli.main([str(tmp_path / "s"), "--size", size, "--views", "2"]) == 2
    err = capsys.readouterr().err
    assert f"--size {size}" in err and "8:1" in err and "Traceback" not in err, err
    assert not (tmp_path / "s").exists()


# --------------------------------------------------------------------------------------------
# Tall and narrow scans: cam files ucs-run reads unambiguously


#: Sizes whose cameras see from the ground at their feet to a wall far off: ranges over 200 x
#: wide, whose two-value depth line ucs-run refuses as ambiguous (and some over its 1000 x).
TALL_SIZES = [(32, 256), (40, 320)]
SWEEP_SEEDS = range(12)
#: Seeds with a view from near to over 97 x as far (its range was d_min = 0.1 x the nearest depth,
#: over 1000 x wide: 1109 x, 1052 x and 1241 x at 32x256).
WIDEST_SEEDS = {"street": (21, 22, 56)}


def _flat_radiance(world, view, width, height, parts=None):
    """A grey image in place of the textured render: the cam files do not depend on it."""
    return np.full((height, width, 3), 0.5, np.float32)


def _line_12(path) -> list[str]:
    return path.read_text().splitlines()[11].split()


#: Ring, street and garden had a third to three quarters of their views refused; tabletop few
#: (2 of 150 at 32x256), planes and stereo none: they go with it, to show their lines unchanged.
@pytest.mark.parametrize("families", [("ring",), ("street",), ("garden",), ("tabletop", "planes", "stereo")])
def test_every_cam_file_of_a_tall_or_narrow_scene_is_read_by_ucs_run_as_intended(families, tmp_path, monkeypatch):
    """Where the padded range was over about 200 x wide, the two-value line ``DEPTH_MIN
    DEPTH_INTERVAL`` (DEPTH_INTERVAL >= DEPTH_MIN) was refused by ucs-run as ambiguous (104 of 150
    ring views at 32x256), and some street views spanned over its 1000 x (:data:`WIDEST_SEEDS`),
    which no depth line could state: every cam file now passes
    the runtime's reading and checks, gives the same range read by the published rule or by its
    DEPTH_MAX, and that range covers the view's ground-truth depths. Lines that were fine keep
    their two values, byte for byte."""
    from ucsnet_deploy.synth import world

    monkeypatch.setattr(world, "render_radiance", _flat_radiance)
    for family in families:
        _check_tall_cam_files(family, tmp_path)


def _check_tall_cam_files(family, tmp_path):
    from ucsnet_deploy.formats.base import MAX_DEPTH_RATIO, check_depth_range
    from ucsnet_deploy.formats.mvsnet import PUBLISHED_PLANES, write_cam
    from ucsnet_deploy.synth import world
    from ucsnet_deploy.synth.scene import PUBLISHED

    forms = {2: 0, 4: 0}
    for width, height in TALL_SIZES:
        for seed in (*SWEEP_SEEDS, *WIDEST_SEEDS.get(family, ())):
            if family == "planes":
                scene = render_scene(seed, 5, width, height)
            else:
                scene = world.render_world(family, seed, 5, width, height, effects=0.0)
            for i in range(len(scene.depths)):
                path = tmp_path / f"{family}-{width}x{height}-{seed}-{i}_cam.txt"
                write_cam(path, scene.camera(i))
                cam = read_cam(path)
                tokens = _line_12(path)
                at = f"{family} seed {seed} {width}x{height} view {i}: {' '.join(tokens)}"
                published = PUBLISHED.depth_range(cam)
                check_depth_range(cam, published, "published rule")  # ucs-run's check, as it reads the file
                assert PUBLISHED.depth_range(cam, use_depth_max=True) == published, at
                assert published[1] / published[0] <= MAX_DEPTH_RATIO, at
                d_min, interval = scene.depth_min[i], scene.depth_interval[i]
                assert published == (d_min, scene.depth_max[i]), at  # the range the scene was made with
                valid = scene.depths[i][scene.depths[i] > 0]
                assert published[0] < valid.min() and valid.max() < published[1], at
                forms[len(tokens)] += 1
                if interval < d_min:  # unambiguous: the two-value line, as it always was
                    assert tokens == [repr(float(d_min)), repr(float(interval))], at
                else:
                    assert len(tokens) == 4 and tokens[2] == str(PUBLISHED_PLANES), at
    if family != "street":  # street's tall views all see the ground under the camera (drawn since
        assert forms[2] > 0, forms  # triangles are clipped at the near plane): all wide
    if family in ("ring", "street", "garden"):  # a third to three quarters of their views, all of street's
        assert forms[4] > 0, forms


def test_the_depth_range_of_a_rendered_view_stays_inside_what_ucs_run_takes():
    """A view from near to over about 97 x as far got d_min = 0.1 x its nearest depth and a range
    over ucs-run's 1000 x; a rendered view's range is kept within it (while it can still cover the
    view), and the converters' plain ``depth_range`` is as it was."""
    from ucsnet_deploy.formats.base import MAX_DEPTH_RATIO
    from ucsnet_deploy.synth.scene import PUBLISHED, depth_range, view_depth_range

    for lo, hi in ((1.0, 100.0), (3.0, 360.0), (1.0, 900.0)):
        d_min, interval = view_depth_range(np.array([lo, hi]))
        d_max = PUBLISHED.depth_max(d_min, interval)
        assert d_min < 0.99 * lo and hi < d_max and d_max / d_min <= MAX_DEPTH_RATIO, (lo, hi, d_min, d_max)
        assert depth_range(np.array([lo, hi]))[0] == 0.1 * lo
    for lo, hi in ((1.0, 50.0), (10.0, 40.0), (5.0, 6.0)):  # narrower spans: as they always were
        assert view_depth_range(np.array([lo, hi])) == depth_range(np.array([lo, hi]))


def test_ucs_synth_writes_a_tall_scan_whose_cameras_pass_ucs_runs_checks(tmp_path, capsys):
    """The reviewer's scan (street, 40x320, seed 5): ucs-run refused its view 0 as ambiguous. Each
    reference view of the written scan, read as ucs-run reads it, passes ucs-run's checks."""
    from ucsnet_deploy.formats.base import check_view, select_sources
    from ucsnet_deploy.synth.scene import PUBLISHED

    out = tmp_path / "x"
    assert cli.main([str(out), "--family", "street", "--size", "40x320", "--views", "3", "--seed", "5"]) == 0
    scan = open_scan(out)
    assert len(_line_12(out / "cams" / "00000000_cam.txt")) == 4
    for entry in scan.pairs:
        ref, sources = select_sources(entry, 3)
        cam = scan.camera(ref)
        check_view(cam, ref, [(s, scan.camera(s)) for s in sources], PUBLISHED.depth_range(cam), "published rule",
                   scan.pairs_source)
        gt = read_pfm(out / "depth_gt" / f"{ref:08d}.pfm")
        d_min, d_max = PUBLISHED.depth_range(cam)
        assert d_min < gt[gt > 0].min() and gt.max() < d_max


# --------------------------------------------------------------------------------------------
# Options


@pytest.mark.parametrize("size", ["31x31", "64x24", "32x31", "16x16", "24x64"])
def test_a_size_under_32_a_side_that_ucs_run_cannot_run_is_refused_naming_it(size, tmp_path, capsys):
    """16-31 px a side was written, but ucs-run resizes each side down to a multiple of 32 and
    refuses what is left under 32."""
    assert cli.main([str(tmp_path / "s"), "--size", size, "--views", "2"]) == 2
    err = capsys.readouterr().err
    assert "--size" in err and "32" in err and size in err and "Traceback" not in err, err
    assert len(err.strip().splitlines()) == 1, err
    assert not (tmp_path / "s").exists() and list(tmp_path.iterdir()) == []


def test_the_smallest_size_ucs_synth_takes_is_one_the_network_runs(tmp_path, capsys):
    from ucsnet_deploy.formats.images import DEFAULT_MAX_SIZE, network_size

    assert cli.MIN_SIDE == 32
    assert cli.main([str(tmp_path / "s"), "--size", "32x32", "--views", "2", "--format", "png"]) == 0
    assert network_size(32, 32, *DEFAULT_MAX_SIZE, 32) == (32, 32)
    with pytest.raises(UcsError, match="--size"):
        cli.check_size(31, 32)


@pytest.mark.parametrize("views", ["40", "3", "1"])
def test_views_other_than_two_with_the_stereo_family_are_refused_naming_both(views, tmp_path, capsys):
    """--family stereo wrote 2 views whatever --views asked (and said "2 views")."""
    assert cli.main([str(tmp_path / "s"), "--family", "stereo", "--views", views, "--size", "64x48"]) == 2
    err = capsys.readouterr().err
    assert f"--views {views}" in err and "--family stereo" in err and "2" in err and "Traceback" not in err, err
    assert list(tmp_path.iterdir()) == []


def test_the_stereo_family_takes_its_default_or_two_views_and_the_help_says_so(tmp_path, capsys):
    for extra in ([], ["--views", "2"]):
        out = tmp_path / f"s{len(extra)}"
        assert cli.main([str(out), "--family", "stereo", "--size", "64x48", "--format", "png", *extra]) == 0
        assert "2 views" in capsys.readouterr().out
        assert open_scan(out).view_ids == [0, 1]
    help_text = " ".join(cli.build_parser().format_help().split())
    assert "stereo is always 2" in help_text, help_text
    assert cli.main([str(tmp_path / "p"), "--size", "64x48", "--format", "png"]) == 0  # planes: 5 by default
    assert open_scan(tmp_path / "p").view_ids == list(range(5))
