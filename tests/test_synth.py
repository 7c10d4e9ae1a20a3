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


@pytest.mark.parametrize("size", ["16x2048", "2048x16", "100x900"])
def test_a_size_too_far_from_square_for_a_camera_is_refused_naming_it(size, tmp_path, capsys):
    assert cli.main([str(tmp_path / "s"), "--size", size, "--views", "2"]) == 2
    err = capsys.readouterr().err
    assert f"--size {size}" in err and "8:1" in err and "Traceback" not in err, err
    assert not (tmp_path / "s").exists()
