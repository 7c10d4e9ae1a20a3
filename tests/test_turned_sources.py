"""Sources rolled against their reference (``ucs-run --turn-sources``, ``runtime/turns.py``).

The geometry first, from first principles (a ray through a pixel of the image and the ray through
where that pixel lands in the turned image are one ray), then the network: one rendered scene is
written upright and with three of its views stored turned (a quarter turn, a half turn and three
quarters, each camera describing the stored image exactly, as a photo stored sideways with its
EXIF tag is described by COLMAP). Run as stored (``off``), the bundled weights match the turned
sources worse; with ``auto`` each is turned back before its features are computed, which gives
the upright scan's depth for every upright reference.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import cv2
import numpy as np
import pytest
from render_support import new_scan, write_rendered_view

from shared_support import bundled_export
from ucsnet_deploy.formats.pfm import read_pfm
from ucsnet_deploy.runtime import cli as run_cli
from ucsnet_deploy.runtime.pipeline import turned_back
from ucsnet_deploy.runtime.turns import (MIN_ROLL_DEG, relative_roll, roll_turns, source_turns, turn_image,
                                         turn_matrices, turned_size, view_turns)
from ucsnet_deploy.synth.scene import render_scene, view_pairs

SEED, SIZE = 11, (320, 256)
#: The views stored turned, and by how many quarter turns (clockwise as seen).
STORED_TURNS = {2: 1, 3: 3, 4: 2}


def _random_camera(rng, w, h):
    f = rng.uniform(0.6, 1.4) * w
    K = np.array([[f * rng.uniform(0.9, 1.1), rng.uniform(-2, 2), rng.uniform(0.3, 0.7) * (w - 1)],
                  [0, f, rng.uniform(0.3, 0.7) * (h - 1)], [0, 0, 1]])
    q = rng.normal(size=4)
    a, b, c, d = q / np.linalg.norm(q)
    R = np.array([[a * a + b * b - c * c - d * d, 2 * (b * c - a * d), 2 * (b * d + a * c)],
                  [2 * (b * c + a * d), a * a - b * b + c * c - d * d, 2 * (c * d - a * b)],
                  [2 * (b * d - a * c), 2 * (c * d + a * b), a * a - b * b - c * c + d * d]])
    E = np.eye(4)
    E[:3, :3], E[:3, 3] = R, rng.normal(size=3) * 3
    return K, E


def _pixel_after_turns(u, v, w, h, k):
    """Where pixel (u, v) of a w x h image lands after k clockwise quarter turns (counted by hand:
    one turn takes column u to row u and row v to column h - 1 - v)."""
    for _ in range(k % 4):
        u, v, w, h = h - 1 - v, u, h, w
    return u, v


@pytest.mark.parametrize("k", [0, 1, 2, 3, 5])
def test_a_turned_camera_sees_each_ray_at_the_pixel_the_turned_image_moves_it_to(k):
    rng = np.random.default_rng(40 + k)
    w, h = 37, 23  # odd, unequal sides: an off-by-one or a swapped side shows
    K, E = _random_camera(rng, w, h)
    K2, E2 = turn_matrices(K, E, k, (h, w))
    assert E2[3].tolist() == [0, 0, 0, 1]
    # The camera centre is where it was; only the axes turn, about the optical axis.
    centre = -E[:3, :3].T @ E[:3, 3]
    assert np.allclose(-E2[:3, :3].T @ E2[:3, 3], centre, atol=1e-12)
    assert np.allclose(E2[2, :3], E[2, :3])
    image = rng.integers(0, 255, (h, w, 3), dtype=np.uint8)
    turned = turn_image(image, k)
    assert turned.shape[:2] == turned_size((h, w), k)
    for u, v in [(0, 0), (w - 1, 0), (0, h - 1), (w - 1, h - 1), (11, 7), (30, 19)]:
        depth = rng.uniform(1, 10)
        X_cam = depth * np.linalg.solve(K, [u, v, 1.0])
        X = E[:3, :3].T @ (X_cam - E[:3, 3])
        p = K2 @ (E2[:3, :3] @ X + E2[:3, 3])
        got = p[:2] / p[2]
        expected = _pixel_after_turns(u, v, w, h, k)
        assert np.allclose(got, expected, atol=1e-9), (u, v, got, expected)
        assert np.isclose(p[2], depth)  # depth along the optical axis is unchanged
        assert (turned[expected[1], expected[0]] == image[v, u]).all()


def test_four_turns_give_back_the_camera_and_the_image():
    rng = np.random.default_rng(3)
    K, E = _random_camera(rng, 64, 48)
    K4, E4 = turn_matrices(K, E, 4, (48, 64))
    assert np.allclose(K4, K, atol=1e-12) and np.array_equal(E4, E)
    K1, E1 = turn_matrices(K, E, 1, (48, 64))
    K13, E13 = turn_matrices(K1, E1, 3, turned_size((48, 64), 1))
    assert np.allclose(K13, K, atol=1e-12) and np.array_equal(E13, E)
    image = rng.random((48, 64, 3), dtype=np.float32)
    assert np.array_equal(turn_image(turn_image(image, 1), 3), image)
    assert turn_image(image, 0) is image


def _rolled(E, degrees):
    """``E`` with its camera rolled about its optical axis by ``degrees``."""
    t = math.radians(degrees)
    Rz = np.array([[math.cos(t), -math.sin(t), 0], [math.sin(t), math.cos(t), 0], [0, 0, 1]])
    out = E.copy()
    out[:3] = Rz @ E[:3]
    return out


@pytest.mark.parametrize("roll", [-175, -130, -100, -80, -60, -50, -20, 0, 15, 50, 58, 90, 120, 140, 180])
def test_the_turns_chosen_leave_a_source_within_45_degrees_of_the_reference_roll(roll):
    rng = np.random.default_rng(int(roll) + 500)
    _, ref = _random_camera(rng, 64, 48)
    # The source looks a little elsewhere (a yaw and a pitch of up to 20 degrees), then rolls.
    yaw, pitch = np.radians(rng.uniform(-20, 20, 2))
    Ry = np.array([[math.cos(yaw), 0, math.sin(yaw)], [0, 1, 0], [-math.sin(yaw), 0, math.cos(yaw)]])
    Rx = np.array([[1, 0, 0], [0, math.cos(pitch), -math.sin(pitch)], [0, math.sin(pitch), math.cos(pitch)]])
    src = ref.copy()
    src[:3] = Ry @ Rx @ ref[:3]
    src = _rolled(src, roll)
    k = roll_turns(ref, src)
    before = relative_roll(ref, src)
    _, turned = turn_matrices(np.eye(3), src, k, (48, 64))
    after = relative_roll(ref, turned)
    assert after is not None and before is not None
    if abs(before) <= MIN_ROLL_DEG:
        assert k == 0, (roll, before, k)
    else:
        assert k != 0 and abs(after) <= 45 + 1e-9, (roll, before, k, after)
        assert abs(after) < abs(before)


def test_a_roll_is_read_while_one_image_axis_is_shared_and_not_from_a_source_facing_the_reference():
    ref = np.eye(4)
    across = np.eye(4)
    across[:3, :3] = [[0, 0, 1], [0, 1, 0], [-1, 0, 0]]  # a quarter yaw: only the y axis is in both images
    assert roll_turns(ref, across) == 0
    assert roll_turns(ref, _rolled(across, 90)) == 3  # the shared vertical shows sideways: turned back
    facing = np.eye(4)
    facing[:3, :3] = np.diag([1.0, -1.0, -1.0])  # looking back at the reference: its image seen mirrored
    for roll in (0, 90, 180):
        assert relative_roll(ref, _rolled(facing, roll)) is None and roll_turns(ref, _rolled(facing, roll)) == 0


def test_off_and_one_batch_backends_keep_what_they_cannot_turn():
    ref = np.eye(4)
    srcs = [_rolled(ref, a) for a in (0, 90, 180, -90)]
    assert source_turns([ref, *srcs]) == [0, 3, 2, 1]
    assert source_turns([ref, *srcs], "off") == [0, 0, 0, 0]
    # One batch of one size, every view stored 4 x 6: a quarter turn would change the shape.
    assert source_turns([ref, *srcs], sizes=[(4, 6)] * 5) == [0, 0, 2, 0]
    with pytest.raises(ValueError, match="turn_sources"):
        source_turns([ref, *srcs], "sometimes")


def test_run_options_refuse_an_unknown_turn_rule_when_made():
    from ucsnet_deploy.runtime.run import RunOptions

    for bad in ("bogus", "Auto", None):
        with pytest.raises(ValueError, match="turn_sources: expected one of auto, off"):
            RunOptions(turn_sources=bad)
    assert RunOptions(turn_sources="off").turn_sources == "off"


def test_one_batch_backends_take_the_quarter_turn_that_gives_a_sideways_source_the_reference_shape():
    ref = np.eye(4)
    # Stored 6 x 4 against the reference's 4 x 6: a quarter turn fits it where its camera is rolled so.
    assert source_turns([ref, _rolled(ref, 90)], sizes=[(4, 6), (6, 4)]) == [3]
    assert source_turns([ref, _rolled(ref, -80)], sizes=[(4, 6), (6, 4)]) == [1]
    # Not rolled a quarter (a portrait crop of an upright camera): left as stored, for the batch's refusal.
    assert source_turns([ref, _rolled(ref, 10)], sizes=[(4, 6), (6, 4)]) == [0]
    # A square view turns freely; a half turn is the nearest a one-shape batch has to 134 degrees.
    assert source_turns([ref, _rolled(ref, 90)], sizes=[(6, 6), (6, 6)]) == [3]
    assert source_turns([ref, _rolled(ref, 134)], sizes=[(4, 6), (4, 6)]) == [2]


def test_a_reference_rolled_against_most_of_its_views_is_turned_to_them():
    up = np.eye(4)
    sideways = _rolled(up, 90)
    # A sideways reference among upright sources: turned (3 = back by a quarter), they run as stored.
    turns = view_turns([sideways, up, up, up])
    assert turns[0] != 0 and turns[1:] == [0, 0, 0]
    # Turned, the reference's roll is the sources': its camera turned by turns[0] has no roll against them.
    _, E = turn_matrices(np.eye(3), sideways, turns[0], (48, 64))
    assert abs(relative_roll(E, up)) < 1e-9
    # A tie (a pair; half the views each way) keeps the reference as stored and turns the others.
    assert view_turns([sideways, up]) == [0, 1]
    assert view_turns([sideways, up, sideways]) == [0, 1, 0]
    # Most views rolled alike with the reference: nothing turned; off: nothing at all.
    assert view_turns([up, up, up, sideways]) == [0, 0, 0, 3]
    assert view_turns([sideways, up, up, up], "off") == [0, 0, 0, 0]


@pytest.mark.parametrize("k", [1, 2, 3])
def test_maps_of_a_turned_reference_turned_back_sit_on_the_stored_grid(k):
    """Stage 3 (full resolution): exactly the stored pixels; stages 1 and 2 (a quarter and a half,
    samples at 4 and 2 times their index): within one full-resolution pixel, three at stage 1's
    first row or column where the turn flips that axis (the turned map has no nearer sample)."""
    H, W = 64, 96
    u, v = np.meshgrid(np.arange(W, dtype=np.float64), np.arange(H, dtype=np.float64))
    turned_u, turned_v = turn_image(u, k), turn_image(v, k)  # each turned pixel's stored coordinates
    full = turned_u.shape
    for s in (1, 2, 4):
        stage = {"u": turned_u[::s, ::s], "v": turned_v[::s, ::s], "p": np.stack([turned_u[::s, ::s]] * 3)}
        back = turned_back(stage, k, full)
        grid_v, grid_u = np.mgrid[0:H:s, 0:W:s]
        err = np.maximum(np.abs(back["u"] - grid_u), np.abs(back["v"] - grid_v))
        assert back["u"].shape == (H // s, W // s) and back["p"].shape == (3, H // s, W // s)
        assert np.array_equal(back["p"][1], back["u"])
        if s == 1:
            assert err.max() == 0
        else:
            assert err[1:, 1:].max() <= 1 and err.max() <= s - 1, (s, err.max())


# --------------------------------------------------------------------------------------------
# The network on a scene with views stored turned


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    root = tmp_path_factory.mktemp("turns")
    scene = render_scene(SEED, views=5, width=SIZE[0], height=SIZE[1])
    pairs = view_pairs(scene)
    for name in ("upright", "turned"):
        scan = new_scan(root / name, pairs)
        for vid in range(5):
            image, depth = scene.images[vid], scene.depths[vid]
            K, E = scene.intrinsics[vid], scene.extrinsics[vid]
            k = STORED_TURNS.get(vid, 0) if name == "turned" else 0
            K, E = turn_matrices(K, E, k, depth.shape)
            write_rendered_view(scan, vid, turn_image(image, k), turn_image(depth, k), K, E)
    (root / "export").symlink_to(bundled_export(tmp_path_factory))
    # A square box: no view is scaled, so a turned view turned back is its upright self, pixel for pixel.
    common = ["--model", str(root / "export"), "--no-progress", "--threads", "2", "--max-size", "320x320"]
    for scan, out, mode in (("upright", "up", "auto"), ("turned", "auto", "auto"), ("turned", "off", "off")):
        assert run_cli.main([str(root / scan), "--out", str(root / out), "--turn-sources", mode, *common]) == 0
    return root


def _within_2pct(out: Path, scan: Path, vid: int) -> float:
    depth, truth = read_pfm(out / "depth" / f"{vid:08d}.pfm"), read_pfm(scan / "depth_gt" / f"{vid:08d}.pfm")
    assert depth.shape == truth.shape
    ok = truth > 0
    return float((np.abs(depth[ok] - truth[ok]) / truth[ok] < 0.02).mean())


def _record(out: Path, vid: int) -> dict:
    return json.loads((out / "records" / f"{vid:08d}.json").read_text())["view"]


def test_turned_sources_are_turned_back_and_upright_references_get_the_upright_depth(runs):
    for vid in (0, 1):  # upright references; sources 2, 3, 4 stored turned
        rec = _record(runs / "auto" / "turned", vid)
        turns = dict(zip(rec["sources"], rec["source_turns"]))
        assert turns == {s: (-STORED_TURNS.get(s, 0)) % 4 for s in rec["sources"]}, turns
        assert _record(runs / "off" / "turned", vid)["source_turns"] == [0] * len(rec["sources"])
        upright = read_pfm(runs / "up" / "upright" / "depth" / f"{vid:08d}.pfm")
        auto = read_pfm(runs / "auto" / "turned" / "depth" / f"{vid:08d}.pfm")
        rel = np.abs(auto - upright) / upright
        assert float(np.percentile(rel, 99)) <= 1e-4, f"view {vid}: p99 {np.percentile(rel, 99):.3g}"


def test_the_report_says_views_were_turned_and_how(runs):
    auto = json.loads((runs / "auto" / "turned" / "report.json").read_text())
    said = [n for n in auto["notes"] if "turned" in n]
    # Views 0 and 1 turn their three turned sources back; views 2, 3 and 4 are turned themselves
    # (to views 0 and 1, as stored), and turn the other two turned views to that roll too.
    assert said == ["5 views ran views rolled against each other turned to one roll (sources turned back to their "
                    "reference's roll: 4 by a quarter turn, 4 by a half turn, 4 by three quarters; 3 references turned "
                    "to the roll of most of their views, their maps turned back; each record's source_turns and "
                    "reference_turns say which; --turn-sources off runs every view as stored)"], auto["notes"]
    for name in ("up/upright", "off/turned"):
        assert not [n for n in json.loads((runs / name / "report.json").read_text())["notes"] if "turn" in n]


def test_run_as_stored_the_turned_sources_match_worse(runs):
    """What ``auto`` is for: the same views, sources left turned, lose accuracy (this fails if the
    network were invariant to a quarter turn, and then ``auto`` would be pointless)."""
    for vid in (0, 1):
        up = _within_2pct(runs / "up" / "upright", runs / "upright", vid)
        off = _within_2pct(runs / "off" / "turned", runs / "turned", vid)
        auto = _within_2pct(runs / "auto" / "turned", runs / "turned", vid)
        print(f"view {vid}: within 2 %: upright {up:.3f}, turned sources turned back {auto:.3f}, as stored {off:.3f}")
        assert up > 0.6, up  # the weights work on this scene: the comparison means something
        assert abs(auto - up) < 0.005
        assert off < up - 0.03, (vid, up, off)


@pytest.mark.parametrize("vid", sorted(STORED_TURNS))
def test_a_turned_reference_runs_in_its_upright_sources_frame_and_gets_the_upright_depth(runs, vid):
    """Views 2, 3 and 4 stored turned: as references they run turned back to the roll of views 0
    and 1 (most of their views), every view then upright, and their maps come back in the stored
    frame: the upright scan's depth, turned as the view is stored, at stage 3 to 1e-4."""
    rec = _record(runs / "auto" / "turned", vid)
    assert rec["reference_turns"] == (-STORED_TURNS[vid]) % 4
    turns = dict(zip(rec["sources"], rec["source_turns"]))
    assert turns == {s: (-STORED_TURNS.get(s, 0)) % 4 for s in rec["sources"]}, turns
    auto = read_pfm(runs / "auto" / "turned" / "depth" / f"{vid:08d}.pfm")
    upright = turn_image(read_pfm(runs / "up" / "upright" / "depth" / f"{vid:08d}.pfm"), STORED_TURNS[vid])
    assert auto.shape == turned_size((256, 320), STORED_TURNS[vid])
    rel = np.abs(auto - upright) / upright
    assert float(np.percentile(rel, 99)) <= 1e-4, f"view {vid}: p99 {np.percentile(rel, 99):.3g}"
    for kind in ("confidence", "interval"):  # the other maps turned back alike
        got = read_pfm(runs / "auto" / "turned" / kind / f"{vid:08d}.pfm")
        want = turn_image(read_pfm(runs / "up" / "upright" / kind / f"{vid:08d}.pfm"), STORED_TURNS[vid])
        assert np.percentile(np.abs(got - want), 99) <= 1e-3 * max(1.0, float(np.abs(want).max())), kind
    up = _within_2pct(runs / "up" / "upright", runs / "upright", vid)
    got = _within_2pct(runs / "auto" / "turned", runs / "turned", vid)
    off = _within_2pct(runs / "off" / "turned", runs / "turned", vid)
    print(f"view {vid} (stored turned {STORED_TURNS[vid]}): within 2 %: upright scan {up:.3f}, auto {got:.3f}, "
          f"off {off:.3f}")
    assert abs(got - up) < 0.005 and got > off + 0.03, (up, got, off)


def test_the_python_api_turns_sources_as_ucs_run_does(runs):
    from ucsnet_deploy.api import ArgumentError, open_export
    from ucsnet_deploy.formats.mvsnet import read_cam

    model = open_export(runs / "export", threads=2)
    calls = []
    features = model.backend.features
    model.backend.features = lambda images: calls.append(images.shape) or features(images)
    for mode, out in (("auto", "auto"), ("off", "off")):
        for ref in (0, 2):
            calls.clear()
            result = model.infer_view(runs / "turned", ref, max_size=(320, 320), turn_sources=mode)
            assert len(calls) == len(result.view_ids), "a view featurised at a turn it does not run at"
            expected = [(-STORED_TURNS.get(s, 0)) % 4 if mode == "auto" else 0 for s in result.view_ids[1:]]
            assert result.source_turns == expected
            assert result.reference_turns == ((-STORED_TURNS.get(ref, 0)) % 4 if mode == "auto" else 0)
            rel = np.abs(result.depth - read_pfm(runs / out / "turned" / "depth" / f"{ref:08d}.pfm"))
            assert float(rel.max()) <= 1e-4 * float(result.depth.max()), (mode, ref)
    model.backend.features = features
    # Arrays in (one (N, H, W, 3) array: the views of one size, the half-turned source among them).
    ids = [v for v in model.infer_view(runs / "turned", 0, max_size=(320, 320)).view_ids
           if STORED_TURNS.get(v, 0) % 2 == 0]
    images = np.stack([cv2.cvtColor(cv2.imread(str(runs / "turned" / "images" / f"{v:08d}.png")), cv2.COLOR_BGR2RGB)
                       for v in ids])
    cams = [read_cam(runs / "turned" / "cams" / f"{v:08d}_cam.txt") for v in ids]
    K, E = [c.intrinsic for c in cams], [c.extrinsic for c in cams]
    d_range = tuple(float(x) for x in model.config.depth_range(cams[0]))
    arrays = model.infer(images, K, E, d_range, max_size=(320, 320))
    assert arrays.source_turns == [(-STORED_TURNS.get(v, 0)) % 4 for v in ids[1:]] and 2 in arrays.source_turns
    off = model.infer(images, K, E, d_range, max_size=(320, 320), turn_sources="off")
    assert off.source_turns == [0] * (len(ids) - 1)
    truth = read_pfm(runs / "turned" / "depth_gt" / "00000000.pfm")
    ok = truth > 0
    scores = [float((np.abs(r.depth[ok] - truth[ok]) / truth[ok] < 0.02).mean()) for r in (arrays, off)]
    assert scores[0] > scores[1] + 0.01, scores
    with pytest.raises(ArgumentError, match="turn_sources"):
        model.infer(images, K, E, d_range, turn_sources="yes")


def test_a_view_stored_sideways_fits_max_size_turned_as_its_upright_self(runs, tmp_path):
    """--max-size 160x128 (half the scene's size): views 2 and 3, stored 256 wide and 320 high and
    run turned wherever they are used, fit the box turned (128x160), so that turned back they are
    their upright selves at the upright views' scale; the references get the depth of the upright
    scan run with the same box."""
    common = ["--model", str(runs / "export"), "--no-progress", "--threads", "2", "--max-size", "160x128"]
    for scan, out in (("upright", "up"), ("turned", "auto")):
        assert run_cli.main([str(runs / scan), "--out", str(tmp_path / out), *common]) == 0
    for vid in range(5):
        rec = _record(tmp_path / "auto" / "turned", vid)
        assert rec["size"] == ([128, 160] if STORED_TURNS.get(vid, 0) % 2 else [160, 128]), (vid, rec["size"])
        upright = turn_image(read_pfm(tmp_path / "up" / "upright" / "depth" / f"{vid:08d}.pfm"),
                             STORED_TURNS.get(vid, 0))
        got = read_pfm(tmp_path / "auto" / "turned" / "depth" / f"{vid:08d}.pfm")
        assert got.shape == upright.shape
        assert float(np.percentile(np.abs(got - upright) / upright, 99)) <= 1e-4, vid


def test_views_made_under_an_earlier_turn_rule_are_redone(runs, tmp_path):
    """The rule --turn-sources auto turns by is part of a view's identity: records of an earlier
    rule (session 34's recorded none) are not taken for done."""
    import shutil

    out = tmp_path / "out"
    shutil.copytree(runs / "auto", out)
    for path in (out / "turned" / "records").glob("*.json"):
        record = json.loads(path.read_text())
        assert record["identity"]["turn_rule"] == 2
        del record["identity"]["turn_rule"]
        path.write_text(json.dumps(record))
    argv = [str(runs / "turned"), "--out", str(out), "--model", str(runs / "export"), "--no-progress",
            "--threads", "2", "--max-size", "320x320"]
    assert run_cli.main(argv) == 0
    assert json.loads((out / "turned" / "report.json").read_text())["skipped"] == []
    assert run_cli.main(argv) == 0  # now made under this rule: done
    assert json.loads((out / "turned" / "report.json").read_text())["skipped"] == list(range(5))


def test_the_option_is_part_of_what_a_view_is_made_with(runs):
    """Last in this file: it reruns into the ``off`` output."""
    report = json.loads((runs / "off" / "turned" / "report.json").read_text())
    assert report["options"]["turn_sources"] == "off"
    argv = [str(runs / "turned"), "--out", str(runs / "off"), "--model", str(runs / "export"), "--no-progress",
            "--threads", "2", "--max-size", "320x320"]
    assert run_cli.main(argv + ["--turn-sources", "off"]) == 0  # the same options: nothing to redo
    assert json.loads((runs / "off" / "turned" / "report.json").read_text())["skipped"] == list(range(5))
    assert run_cli.main(argv + ["--turn-sources", "auto"]) == 0  # another: every view redone
    assert json.loads((runs / "off" / "turned" / "report.json").read_text())["skipped"] == []
    for vid in range(5):
        a = read_pfm(runs / "off" / "turned" / "depth" / f"{vid:08d}.pfm")
        assert np.array_equal(a, read_pfm(runs / "auto" / "turned" / "depth" / f"{vid:08d}.pfm")), vid
