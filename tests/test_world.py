"""synth.world: scenes are deterministic, their depth is the rendered geometry's, camera effects
leave the geometry alone, every rig's cams cover its depths by the published rule, and the
training source and the real validation pair are assembled consistently."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from ucsnet_deploy.common.config import UCSNetConfig
from ucsnet_deploy.formats.mvsnet import read_cam
from ucsnet_deploy.synth import textures
from ucsnet_deploy.synth.raster import rasterize
from ucsnet_deploy.synth.scene import write_scan
from ucsnet_deploy.synth.shapes import merge, plane, sphere
from ucsnet_deploy.synth.world import (FAMILIES, HELD_OUT_FAMILIES, TRAIN_FAMILIES, World, compose,
                                       render_depth, render_world)

W, H = 96, 64


@pytest.fixture(scope="module")
def scenes():
    return {f: render_world(f, 11, 4, W, H) for f in FAMILIES}


def backproject(depth, K, E):
    """World points (H*W, 3) of every pixel of a depth map."""
    ys, xs = np.mgrid[0:depth.shape[0], 0:depth.shape[1]].astype(np.float64)
    Xc = np.linalg.solve(K, np.stack([xs, ys, np.ones_like(xs)]).reshape(3, -1)) * depth.reshape(-1)
    return (E[:3, :3].T @ (Xc - E[:3, 3:4])).T


def project(X, K, E):
    Xc = X @ E[:3, :3].T + E[:3, 3]
    q = Xc @ K.T
    return q[:, 0] / q[:, 2], q[:, 1] / q[:, 2], Xc[:, 2]


@pytest.mark.parametrize("family", FAMILIES)
def test_a_scene_is_the_same_for_the_same_seed_and_differs_for_another(family, scenes):
    again = render_world(family, 11, 4, W, H)
    other = render_world(family, 12, 4, W, H)
    assert np.array_equal(again.images, scenes[family].images)
    assert np.array_equal(again.depths, scenes[family].depths)
    assert not np.array_equal(other.depths[0], scenes[family].depths[0])


def test_depth_of_a_sphere_back_projects_onto_the_sphere():
    centre, r = np.array([30.0, -20.0, 1000.0]), 150.0
    ball = sphere(centre, r, n_lon=96, n_lat=48, material=0)
    wall = plane([0, 0, 1600.0], np.eye(3), (2000, 2000), material=1)
    K = np.array([[120.0, 0, W / 2 - 0.5], [0, 120.0, H / 2 - 0.5], [0, 0, 1]])
    world = World([ball, wall], [None, None], K[None], np.eye(4)[None], np.array([0, 0, -1.0]), 0.5, 1000.0)
    depth = render_depth(world, 0, W, H)
    X = backproject(depth.astype(np.float64), K, np.eye(4))
    dist = np.linalg.norm(X - centre, axis=1)
    on_ball = depth.reshape(-1) < 1400
    assert on_ball.sum() > 200, "the sphere covers too few pixels: the test is vacuous"
    # a chord of a 48 x 96 tessellation lies at most r (1 - cos(pi / 48)) inside the sphere
    assert np.all(dist[on_ball] <= r * (1 + 1e-9))
    assert np.all(dist[on_ball] >= r * np.cos(np.pi / 48) - 1e-6)
    assert np.allclose(depth.reshape(-1)[~on_ball], 1600.0, rtol=1e-6)


@pytest.mark.parametrize("family", ["tabletop", "garden"])
def test_every_depth_back_projects_onto_the_triangle_the_pixel_sees(family):
    world = compose(family, 5, 3, W, H)
    mesh = merge(world.meshes)
    E, K = world.E[1], world.K[1]
    depth, tri, _ = rasterize(mesh.vertices @ E[:3, :3].T + E[:3, 3], mesh.faces, K, W, H, 1e-3 * world.distance)
    hit = tri.reshape(-1) >= 0
    X = backproject(np.where(np.isfinite(depth), depth, 0), K, E)[hit]
    v = mesh.vertices[mesh.faces[tri.reshape(-1)[hit]]]
    n = np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0])
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    off = np.abs(((X - v[:, 0]) * n).sum(1))
    assert hit.mean() > 0.9
    assert np.percentile(off / depth.reshape(-1)[hit], 99.9) < 1e-6


@pytest.mark.parametrize("size", [(64, 512), (160, 128)])
def test_ground_reaching_under_the_camera_covers_every_pixel_that_looks_down_on_it(size):
    """A ground of two triangles from behind the camera to far ahead, seen from 1.5 above it:
    every pixel whose ray meets the ground beyond the near plane sees it at the ray's depth, and
    the perspective-correct weights give that very point (a tall view's bottom rows look almost
    straight down, at ground triangles whose corners lie behind the camera)."""
    w, h = size
    K = np.array([[0.6 * w, 0, (w - 1) / 2], [0, 0.6 * w, (h - 1) / 2], [0, 0, 1.0]])
    # camera frame: y down, the ground the plane y = 1.5, from z = -50 (behind) to z = 400
    verts = np.array([[-300, 1.5, -50], [300, 1.5, -50], [300, 1.5, 400], [-300, 1.5, 400.0]])
    faces = np.array([[0, 1, 2], [0, 2, 3]], np.int32)
    near = 0.05
    depth, tri, bary = rasterize(verts, faces, K, w, h, near)
    ys, xs = np.mgrid[0:h, 0:w].astype(np.float64)
    ray_y = (ys - K[1, 2]) / K[1, 1]  # the ray (x, y, 1) meets y = 1.5 at z = 1.5 / ray_y
    with np.errstate(divide="ignore"):
        z = np.where(ray_y > 0, 1.5 / ray_y, np.inf)
    x = (xs - K[0, 2]) / K[0, 0] * z
    sees = (z >= near) & (z <= 400) & (np.abs(x) < 300 * (1 - 1e-9))
    assert sees.mean() > 0.3 and (~sees).any()
    missing = ~np.isfinite(depth[sees]) | (tri[sees] < 0)
    assert not missing.any(), f"{missing.mean():.1%} of the pixels that see the ground have no depth"
    assert np.allclose(depth[sees], z[sees], rtol=1e-9)
    assert not np.isfinite(depth[(z < near * 0.99) | (ray_y <= 0)]).any()  # nothing nearer than near, no sky
    v = verts[faces[tri[sees]]]
    point = (1 - bary[sees].sum(1))[:, None] * v[:, 0] + bary[sees][:, :1] * v[:, 1] + bary[sees][:, 1:] * v[:, 2]
    assert np.allclose(point, np.stack([x[sees], np.full(sees.sum(), 1.5), z[sees]], 1), rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("family", FAMILIES)
def test_a_point_reprojects_into_another_view_at_that_views_depth(family, scenes):
    s = scenes[family]
    X = backproject(s.depths[0].astype(np.float64), s.intrinsics[0], s.extrinsics[0])
    agree_per_view = []
    for b in range(1, len(s.images)):
        u, v, z = project(X, s.intrinsics[b], s.extrinsics[b])
        ok = (s.depths[0].reshape(-1) > 0) & (u > 1) & (u < W - 2) & (v > 1) & (v < H - 2)
        # 1/depth is affine in pixel coordinates over a triangle: bilinear interpolation of it
        # is exact inside one, so where view b sees the same surface its depth is z exactly
        inv = cv2.remap((1.0 / s.depths[b]).astype(np.float32), u[ok].astype(np.float32)[None],
                        v[ok].astype(np.float32)[None], cv2.INTER_LINEAR)[0]
        agree_per_view.append(float((np.abs(inv * z[ok] - 1) < 1e-3).sum() / ok.size))
    # a wrong camera would agree nowhere; occlusions, the image border and edges between
    # triangles (where bilinear interpolation mixes two planes) take their share
    assert max(agree_per_view) > 0.55 and min(agree_per_view) > 0.3, agree_per_view


@pytest.mark.parametrize("family", ["street", "stereo"])
def test_camera_effects_change_the_images_but_not_the_depth(family, scenes):
    plain = render_world(family, 11, 4, W, H, effects=0.0)
    assert np.array_equal(plain.depths, scenes[family].depths)
    assert np.array_equal(plain.extrinsics, scenes[family].extrinsics)
    assert np.abs(plain.images.astype(int) - scenes[family].images).mean() > 1.0


@pytest.mark.parametrize("family", FAMILIES)
def test_written_cams_cover_every_ground_truth_depth_by_the_published_rule(family, scenes, tmp_path):
    s = scenes[family]
    write_scan(tmp_path / "scan", s, "png")
    rule = UCSNetConfig()
    for i in range(len(s.images)):
        cam = read_cam(tmp_path / "scan" / "cams" / f"{i:08d}_cam.txt")
        d = s.depths[i][s.depths[i] > 0]
        assert (d > 0).mean() == 1 and d.size > 0.9 * W * H
        assert cam.depth_min < d.min() and rule.depth_max(cam.depth_min, cam.depth_interval) > d.max()


def test_stereo_pair_is_rectified_rows_agree_and_disparity_is_positive(scenes):
    s = scenes["stereo"]
    assert len(s.images) == 2
    assert np.allclose(s.extrinsics[0][:3, :3], s.extrinsics[1][:3, :3])
    X = backproject(s.depths[0].astype(np.float64), s.intrinsics[0], s.extrinsics[0])
    u0, v0, _ = project(X, s.intrinsics[0], s.extrinsics[0])
    u1, v1, _ = project(X, s.intrinsics[1], s.extrinsics[1])
    assert np.allclose(v0, v1, atol=1e-6)
    shift = s.intrinsics[1][0, 2] - s.intrinsics[0][0, 2]
    assert np.all(u0 - (u1 - shift) > 0)  # the right camera sees a point further left


def test_every_rig_kind_is_used_and_views_look_at_what_the_reference_sees(scenes):
    for family, s in scenes.items():
        centres = [-E[:3, :3].T @ E[:3, 3] for E in s.extrinsics]
        baseline = max(np.linalg.norm(c - centres[0]) for c in centres[1:])
        median_depth = np.median(s.depths[0][s.depths[0] > 0])
        # baselines a small fraction of the depth, as multi-view stereo needs
        assert 0.003 < baseline / median_depth < 0.6, (family, baseline / median_depth)


def test_held_out_family_uses_photographs_no_training_scene_uses():
    assert set(textures.HELD_OUT_PHOTOS).isdisjoint(textures.TRAIN_PHOTOS)
    assert not any("motorcycle" in n for n in (*textures.HELD_OUT_PHOTOS, *textures.TRAIN_PHOTOS))
    assert set(HELD_OUT_FAMILIES).isdisjoint(TRAIN_FAMILIES)
    rng = np.random.default_rng(0)
    for _ in range(20):
        m = textures.random_material(rng, 1.0, held_out=True)
        assert m.image.shape[-1] == 3 and 0 <= m.image.min() and m.image.max() <= 1


def test_world_source_yields_batches_of_the_published_sample_shape():
    from ucsnet_deploy.training.data import WorldSource

    src = WorldSource(["tabletop", "stereo"], width=64, height=64, views=3, pool=3, reuse=1, legacy_fraction=0.3)
    rng = np.random.default_rng(1)
    for _ in range(4):
        batch = src.sample(rng, 2)
        n = batch[0]["images"].shape[0]
        assert n in (2, 3) and all(b["images"].shape == (n, 3, 64, 64) for b in batch)
        for b in batch:
            assert b["intrinsics"].shape == (n, 3, 3) and b["extrinsics"].shape == (n, 4, 4)
            assert b["depth_gt"].shape == (64, 64)
            valid = b["depth_gt"][b["depth_gt"] > 0]
            assert b["depth_min"] < valid.min() and valid.max() < b["depth_max"]
    assert src.rendered > 3  # reuse=1: every sample renders a new scene


def test_render_workers_give_the_same_first_pool_and_feed_new_scenes_beside_training():
    import time

    from ucsnet_deploy.training.data import WorldSource

    kw = dict(width=64, height=48, views=3, pool=4, reuse=1, seed=5, legacy_fraction=0.3)
    alone = WorldSource(["tabletop", "ring", "stereo"], **kw)
    helped = WorldSource(["tabletop", "ring", "stereo"], workers=2, **kw)
    try:
        assert len(helped.pool) == 4 and helped.rendered == 4
        for (a, pa), (b, pb) in zip(alone.pool, helped.pool):
            assert np.array_equal(a.images, b.images) and np.array_equal(a.depths, b.depths) and pa == pb
        rng = np.random.default_rng(2)
        first = {id(scene) for scene, _ in helped.pool}
        deadline = time.monotonic() + 120
        while helped.rendered < 8 and time.monotonic() < deadline:
            batch = helped.sample(rng, 1)  # never waits for a worker
            assert batch[0]["depth_gt"].shape == (48, 64)
            time.sleep(0.02)
        assert helped.rendered >= 8 and {id(scene) for scene, _ in helped.pool} != first
    finally:
        helped.close()
    assert helped._executor is None


def test_training_on_a_gpu_this_torch_cannot_see_is_refused_before_any_scene(tmp_path, capsys):
    import torch

    from ucsnet_deploy.training import cli as train_cli

    if torch.cuda.is_available():
        pytest.skip("this machine has a CUDA GPU: the refusal is for machines without one")
    rc = train_cli.main([str(tmp_path / "run"), "--generator", "world", "--device", "cuda", "--steps", "1"])
    err = capsys.readouterr().err
    assert rc == 2 and "--device cuda" in err and "no CUDA GPU" in err and "Traceback" not in err
    assert not (tmp_path / "run").exists()


def test_real_pair_cams_put_a_left_pixel_on_its_match_in_the_right_image():
    from ucsnet_deploy.training.validate import motorcycle_pair

    sample, extra = motorcycle_pair()
    gt = sample["depth_gt"].astype(np.float64)
    K, E = sample["intrinsics"].astype(np.float64), sample["extrinsics"].astype(np.float64)
    has_gt = gt.reshape(-1) > 0
    u, v, _ = project(backproject(gt, K[0], E[0])[has_gt], K[1], E[1])
    ok = (u >= 0) & (u <= gt.shape[1] - 1)
    left = extra["left"].reshape(-1, 3)[has_gt][ok].astype(float)

    def diff(du):
        ui = np.round(u[ok] + du).astype(int).clip(0, gt.shape[1] - 1)
        vi = np.round(v[ok]).astype(int)
        return np.abs(extra["right"][vi, ui].astype(float) - left).mean()
    assert diff(0) < 0.5 * min(diff(-3), diff(3)), (diff(0), diff(-3), diff(3))
    assert sample["depth_min"] < gt[gt > 0].min() and gt.max() < sample["depth_max"]


def test_published_weights_load_strictly_and_their_provenance_names_their_hash(tmp_path):
    import json

    import torch

    from ucsnet_deploy.common.fsutil import sha256_file
    from ucsnet_deploy.models import UCSNet, load_model, save_checkpoint
    from ucsnet_deploy.training.provenance import publish

    model = UCSNet()
    opt = torch.optim.Adam(model.parameters())
    save_checkpoint(model, tmp_path / "run.ckpt", epoch=3, optimizer=opt, step=30,
                    history=[{"step": 30, "seconds": 12.5}])
    info = publish(tmp_path / "run.ckpt", tmp_path / "w.ckpt", {"commands": ["x"]}, weights_only=True)
    prov = json.loads((tmp_path / "w.json").read_text())
    assert prov["sha256"] == sha256_file(tmp_path / "w.ckpt") == info["sha256"]
    assert prov["step"] == 30 and prov["commands"] == ["x"] and prov["history"][0]["step"] == 30
    assert torch.load(tmp_path / "w.ckpt", weights_only=True)["optimizer"] is None
    loaded = load_model(tmp_path / "w.ckpt")
    assert all(torch.equal(a, b) for a, b in zip(loaded.state_dict().values(), model.state_dict().values()))


def test_ucs_synth_family_writes_a_scan_that_opens_with_its_views(tmp_path, capsys):
    from ucsnet_deploy.formats import open_scan
    from ucsnet_deploy.synth import cli

    assert cli.main([str(tmp_path / "s"), "--family", "stereo", "--size", "64x48", "--format", "png"]) == 0
    assert "2 views" in capsys.readouterr().out  # a rectified pair whatever --views says
    scan = open_scan(tmp_path / "s")
    assert sorted(scan.view_ids) == [0, 1]
    # argparse refuses a family that does not exist (main returns its exit status)
    assert cli.main([str(tmp_path / "t"), "--family", "volcano"]) == 2


def test_real_pair_scores_model_and_sgbm_on_the_same_sgbm_filled_pixels_too():
    """On the ``sgbm_filled`` region, SGBM's score over every ground-truth pixel equals its
    score over its own valid pixels (no hole is left there), and the region is the pixels
    where SGBM gives a disparity: a proper subset of the ground truth."""
    from ucsnet_deploy.training.validate import motorcycle_pair, sgbm_table

    pair = motorcycle_pair()
    sample, extra = pair
    gt = sample["depth_gt"]
    filled = extra["regions"]["sgbm_filled"]
    covered = (filled & (gt > 0)).sum() / (gt > 0).sum()
    assert 0.5 < covered < 1.0, covered
    table = sgbm_table(pair)
    same = table["sgbm_filled"]
    assert same["all_gt_pixels"] == same["sgbm_valid"]
    assert table["all"]["sgbm_valid"]["pixels"] == same["sgbm_valid"]["pixels"]
    assert table["all"]["all_gt_pixels"]["within_2pct"] < same["all_gt_pixels"]["within_2pct"]


def test_held_out_validation_takes_the_views_asked_for_and_refuses_more_than_a_scene_has(tmp_path, capsys):
    """``ucs-train --validate --views N``: N views per held-out sample (the reference and its
    N - 1 best-scored sources, all distinct); more than a held-out scene has is refused before
    anything is rendered or loaded."""
    from ucsnet_deploy.training import cli as train_cli
    from ucsnet_deploy.training.validate import held_out_samples

    three, five = held_out_samples((W, H), 1, 3)[0], held_out_samples((W, H), 1, 5)[0]
    assert len(three["images"]) == 3 and len(five["images"]) == 5
    # The same reference view, and the 3-view sample's sources are the 5-view sample's first two.
    assert np.array_equal(three["images"][:3], five["images"][:3])
    cams = five["extrinsics"].reshape(5, -1)
    assert len({c.tobytes() for c in cams}) == 5
    missing = tmp_path / "none.ckpt"  # never opened: the refusal comes first
    for bad in ("6", "1"):
        assert train_cli.main(["--validate", str(missing), "--views", bad, "--size", f"{W}x{H}"]) == 2
        err = capsys.readouterr().err
        assert "--views" in err and bad in err and "Traceback" not in err


def test_world_family_without_scikit_image_names_the_extra(tmp_path, monkeypatch, capsys):
    """Without scikit-image, ucs-synth --family garden stops with one line naming the extra to install."""
    import sys

    from ucsnet_deploy.synth.cli import main

    monkeypatch.setitem(sys.modules, "skimage", None)  # `import skimage...` now raises ImportError
    monkeypatch.setitem(sys.modules, "skimage.data", None)
    textures.photo.cache_clear()
    try:
        code = main([str(tmp_path / "scan"), "--family", "garden", "--size", "64x48", "--views", "2"])
    finally:
        textures.photo.cache_clear()
    err = capsys.readouterr().err
    assert code == 2, err
    assert "scikit-image" in err and "Traceback" not in err
    assert not (tmp_path / "scan").exists()
    # The extra it names exists and brings scikit-image without torch (a runtime install would
    # otherwise pull a torch build to render scenes).
    import re
    import tomllib
    from pathlib import Path

    extra = re.search(r"ucsnet-deploy\[(\w+)\]", err).group(1)
    project = tomllib.loads((Path(__file__).resolve().parents[1] / "pyproject.toml").read_text(encoding="utf-8"))
    needs = project["project"]["optional-dependencies"][extra]
    assert any(d.startswith("scikit-image") for d in needs) and not any(d.startswith("torch") for d in needs), needs


def test_a_render_worker_that_dies_leaves_training_rendering_in_its_own_process(capsys):
    import os
    import signal
    import time

    from ucsnet_deploy.training.data import WorldSource

    src = WorldSource(["stereo"], width=64, height=48, views=2, pool=2, reuse=1, seed=1, legacy_fraction=0,
                      workers=1)
    try:
        for pid in list(src._executor._processes):
            os.kill(pid, signal.SIGKILL)
        rng = np.random.default_rng(0)
        deadline = time.monotonic() + 60
        while src._executor is not None and time.monotonic() < deadline:
            src.sample(rng, 1)
            time.sleep(0.05)
        assert src._executor is None and "rendering in the training process" in capsys.readouterr().err
        before = src.rendered
        src.sample(rng, 1)
        src.sample(rng, 1)
        assert src.rendered > before  # reuse=1: new scenes, rendered here now
    finally:
        src.close()
