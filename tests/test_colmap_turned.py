"""Phone photos held both ways, end to end: photos in through ``ucs-colmap`` (structure from
motion), depth out of ``ucs-run``.

Two of six rendered photos are taken with the camera held upright (rolled a quarter turn about
its optical axis) and stored as a phone stores them: the sensor's landscape pixels, with an EXIF
orientation (6) that viewers apply. COLMAP reads the stored pixels, and its cameras describe them
(rolled against the others); ``ucs-run --turn-sources auto`` runs those sources turned back, and
the upright references that use them come within a few points of the same scene photographed with
every camera upright (the two photos held upright frame a taller, narrower part of the scene, so
they share less with the references), far above what they get with those sources as stored.
"""

from __future__ import annotations

import json
import math

import cv2
import numpy as np
import pytest
from exif_support import png_with_orientation

from shared_support import bundled_export
from ucsnet_deploy.colmap.align import pose_errors
from ucsnet_deploy.colmap.cli import main as colmap_main
from ucsnet_deploy.formats.mvsnet import read_cam
from ucsnet_deploy.formats.pfm import read_pfm
from ucsnet_deploy.runtime import cli as run_cli
from ucsnet_deploy.synth.scene import render_scene, render_view

pytest.importorskip("pycolmap", reason="structure from motion needs pycolmap (the test extra)")

VIEWS, SIZE, SEED = 6, (320, 240), 3
#: The photos taken with the phone held upright.
HELD_UPRIGHT = (2, 4)


def _rolled_quarter(E):
    t = math.radians(90)
    Rz = np.array([[math.cos(t), -math.sin(t), 0], [math.sin(t), math.cos(t), 0], [0, 0, 1]])
    out = np.array(E, np.float64)
    out[:3] = Rz @ out[:3]
    return out


@pytest.fixture(scope="module")
def photos(tmp_path_factory):
    root = tmp_path_factory.mktemp("colmap-turned")
    scene = render_scene(SEED, views=VIEWS, width=SIZE[0], height=SIZE[1])
    truth, depths = [], []
    for name in ("upright", "mixed"):
        (root / name).mkdir()
    atlases = {}
    for vid in range(VIEWS):
        K, E = scene.intrinsics[vid], scene.extrinsics[vid]
        for name in ("upright", "mixed"):
            image, depth = scene.images[vid], scene.depths[vid]
            if name == "mixed" and vid in HELD_UPRIGHT:
                E = _rolled_quarter(E)
                image, depth = render_view(scene.surfaces, K, E, SIZE[0], SIZE[1], atlases)
            ok, png = cv2.imencode(".png", cv2.cvtColor(image, cv2.COLOR_RGB2BGR))
            assert ok
            data = png.tobytes()
            if name == "mixed" and vid in HELD_UPRIGHT:
                data = png_with_orientation(data, 6)  # "turn me a quarter clockwise to view"
            (root / name / f"{vid:08d}.png").write_bytes(data)
            if name == "mixed":
                truth.append(E)
                depths.append(depth)
    (root / "export").symlink_to(bundled_export(tmp_path_factory))
    for name in ("upright", "mixed"):
        assert colmap_main([str(root / name), "--out", str(root / f"{name}-scan"), "--threads", "2"]) == 0
    common = ["--model", str(root / "export"), "--no-progress", "--threads", "2", "--views", str(VIEWS)]
    for scan, out, mode in (("upright-scan", "up", "auto"), ("mixed-scan", "auto", "auto"),
                            ("mixed-scan", "off", "off")):
        assert run_cli.main([str(root / scan), "--out", str(root / out), "--turn-sources", mode, *common]) == 0
    return root, np.stack(truth), depths, scene


def _scores(root, run, scan, truth, depths, views):
    """Within 2 % of the rendered truth per view, after the one scale that maps the scan's
    cameras onto the true ones."""
    est = np.stack([read_cam(root / scan / "cams" / f"{v:08d}_cam.txt").extrinsic for v in range(VIEWS)])
    scale, centre_err, _ = pose_errors(est, truth)
    out = {}
    for v in views:
        depth = scale * read_pfm(root / run / scan / "depth" / f"{v:08d}.pfm")
        gt = cv2.resize(depths[v], depth.shape[::-1], interpolation=cv2.INTER_NEAREST)
        ok = gt > 0
        out[v] = float(np.mean(np.abs(depth[ok] - gt[ok]) < 0.02 * gt[ok]))
    return out


def test_photos_held_upright_register_and_their_cameras_are_rolled(photos):
    root, truth, _, _ = photos
    meta = json.loads((root / "mixed-scan" / "views.json").read_text())
    assert meta["registered"] == VIEWS, meta
    est = np.stack([read_cam(root / "mixed-scan" / "cams" / f"{v:08d}_cam.txt").extrinsic for v in range(VIEWS)])
    _, _, rot_err = pose_errors(est, truth)
    assert rot_err.max() < 0.5, rot_err  # the quarter roll is in COLMAP's cameras, as in the truth


def test_upright_references_are_as_accurate_as_with_every_photo_upright(photos):
    root, truth, depths, scene = photos
    upright_truth = np.stack([np.asarray(E, np.float64) for E in scene.extrinsics])
    refs = [v for v in range(VIEWS) if v not in HELD_UPRIGHT]
    up = _scores(root, "up", "upright-scan", upright_truth, scene.depths, refs)
    auto = _scores(root, "auto", "mixed-scan", truth, depths, refs)
    off = _scores(root, "off", "mixed-scan", truth, depths, refs)
    turned = {}
    for v in refs:
        rec = json.loads((root / "auto" / "mixed-scan" / "records" / f"{v:08d}.json").read_text())["view"]
        turned[v] = [s for s, k in zip(rec["sources"], rec["source_turns"]) if k]
        assert all(s in HELD_UPRIGHT for s in turned[v]), (v, rec)
    served = [v for v in refs if turned[v]]
    print("within 2 %, upright references: all photos upright", {v: round(up[v], 3) for v in refs},
          "held upright, turned back", {v: round(auto[v], 3) for v in refs},
          "as stored", {v: round(off[v], 3) for v in refs})
    assert served, "no reference used a photo held upright: vacuous"
    m_up, m_auto, m_off = (float(np.mean([d[v] for v in served])) for d in (up, auto, off))
    assert m_up > 0.6, m_up
    assert m_auto > m_up - 0.05, (m_up, m_auto)
    assert m_auto > m_off + 0.03, (m_auto, m_off)


def test_photos_held_upright_as_references_run_in_the_others_frame(photos):
    """A photo held upright as a reference: most of its views are the landscape photos, so it runs
    turned to their roll (its maps turned back to its stored frame) and beats itself run as stored."""
    root, truth, depths, _ = photos
    auto = _scores(root, "auto", "mixed-scan", truth, depths, HELD_UPRIGHT)
    off = _scores(root, "off", "mixed-scan", truth, depths, HELD_UPRIGHT)
    for v in HELD_UPRIGHT:
        rec = json.loads((root / "auto" / "mixed-scan" / "records" / f"{v:08d}.json").read_text())["view"]
        assert rec["reference_turns"] in (1, 3), rec
        assert all(k == 0 for s, k in zip(rec["sources"], rec["source_turns"]) if s not in HELD_UPRIGHT), rec
    print("within 2 %, references held upright: turned to the others", {v: round(auto[v], 3) for v in HELD_UPRIGHT},
          "as stored", {v: round(off[v], 3) for v in HELD_UPRIGHT})
    assert float(np.mean(list(auto.values()))) > float(np.mean(list(off.values()))) + 0.03, (auto, off)
