"""Scans whose views are of several sizes (photos of two cameras; portrait and landscape files).

One rendered scene is written twice: every view 320x256 (``uniform``), and with view 1 a
portrait photo (256x320: the same upright camera with a taller, narrower field, as a phone held
upright stores it) and view 3 from a smaller camera (256x192, focal length 0.8 times)
(``mixed``). The bundled weights run both; each view's depth is
scored against its own rendered ground truth. Views 0, 2 and 4 are the same images in both
scans, so what differs for them is only that some of their sources are of another size: a warp
that sampled a source as though it had the reference's size would ruin them.
"""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest
from render_support import new_scan, write_rendered_view

from shared_support import bundled_export, portable_export
from ucsnet_deploy.formats.mvsnet import read_cam
from ucsnet_deploy.formats.pfm import read_pfm
from ucsnet_deploy.runtime import cli as run_cli
from ucsnet_deploy.synth.scene import render_scene, render_view, view_pairs

SEED, SIZE = 11, (320, 256)


@pytest.fixture(scope="module")
def scans(tmp_path_factory):
    root = tmp_path_factory.mktemp("sizes")
    scene = render_scene(SEED, views=5, width=SIZE[0], height=SIZE[1])
    pairs = view_pairs(scene)
    w, h = SIZE
    f = scene.intrinsics[0][0, 0]
    portrait_K = np.array([[f, 0, (h - 1) / 2], [0, f, (w - 1) / 2], [0, 0, 1]])
    small = (256, 192)
    small_K = np.array([[0.8 * f, 0, (small[0] - 1) / 2], [0, 0.8 * f, (small[1] - 1) / 2], [0, 0, 1]])
    atlases = {}
    for name in ("uniform", "mixed"):
        scan = new_scan(root / name, pairs)
        for vid in range(5):
            K, E = scene.intrinsics[vid], scene.extrinsics[vid]
            if name == "mixed" and vid == 1:
                image, depth = render_view(scene.surfaces, portrait_K, E, h, w, atlases)
                K = portrait_K
            elif name == "mixed" and vid == 3:
                image, depth = render_view(scene.surfaces, small_K, E, *small, atlases)
                K = small_K
            else:
                image, depth = scene.images[vid], scene.depths[vid]
            write_rendered_view(scan, vid, image, depth, K, E)
    (root / "export").symlink_to(bundled_export(tmp_path_factory))
    for name in ("uniform", "mixed"):
        assert run_cli.main([str(root / name), "--model", str(root / "export"), "--out", str(root / "out"),
                             "--fuse", "--no-progress", "--threads", "2"]) == 0
    # The default backend is OpenVINO where it is installed; onnxruntime runs the same scan too.
    assert run_cli.main([str(root / "mixed"), "--model", str(root / "export"), "--out", str(root / "ort"),
                         "--backend", "onnxruntime", "--no-progress", "--threads", "2"]) == 0
    return root


def within_2pct(run: Path, scan: Path, vid: int, window=np.s_[:, :]) -> float:
    depth = read_pfm(run / "depth" / f"{vid:08d}.pfm")
    truth = read_pfm(scan / "depth_gt" / f"{vid:08d}.pfm")
    assert depth.shape == truth.shape, (vid, depth.shape, truth.shape)  # sizes are multiples of 32: kept
    depth, truth = depth[window], truth[window]
    ok = truth > 0
    return float((np.abs(depth[ok] - truth[ok]) / truth[ok] < 0.02).mean())


def test_each_view_is_run_and_written_at_its_own_size(scans):
    out = scans / "out" / "mixed"
    expected = {0: (320, 256), 1: (256, 320), 2: (320, 256), 3: (256, 192), 4: (320, 256)}
    report = json.loads((out / "report.json").read_text())
    assert {v["id"]: tuple(v["size"]) for v in report["views"]} == expected
    for vid, (w, h) in expected.items():
        assert read_pfm(out / "depth" / f"{vid:08d}.pfm").shape == (h, w)
        assert cv2.imread(str(out / "images" / f"{vid:08d}.jpg")).shape[:2] == (h, w)
        written = read_cam(out / "cams" / f"{vid:08d}_cam.txt")
        given = read_cam(scans / "mixed" / "cams" / f"{vid:08d}_cam.txt")
        assert np.allclose(written.intrinsic, given.intrinsic) and np.allclose(written.extrinsic, given.extrinsic)


def test_the_first_view_of_each_size_is_marked_as_the_warm_up(scans):
    for out in ("out", "ort"):
        report = json.loads((scans / out / "mixed" / "report.json").read_text())
        assert [v["warm_up"] for v in report["views"]] == [True, True, False, True, False], out


def test_sources_of_another_size_serve_a_reference_as_well_as_sources_of_its_own(scans):
    uniform, mixed = scans / "out" / "uniform", scans / "out" / "mixed"
    for vid in (0, 2, 4):
        a = within_2pct(uniform, scans / "uniform", vid)
        b = within_2pct(mixed, scans / "mixed", vid)
        assert a > 0.6, (vid, a)  # the comparison means something: the weights work on this scene
        assert b > a - 0.04, f"view {vid}: {b:.3f} within 2 % with mixed-size sources, {a:.3f} with one size"


def test_both_backends_give_one_depth_on_views_of_several_sizes(scans):
    names = {json.loads((scans / out / "mixed" / "report.json").read_text())["backend"] for out in ("out", "ort")}
    from ucsnet_deploy.backends.auto import openvino_import_error

    assert names == ({"onnxruntime"} if openvino_import_error() else {"openvino", "onnxruntime"}), names
    for vid in range(5):
        a = read_pfm(scans / "out" / "mixed" / "depth" / f"{vid:08d}.pfm")
        b = read_pfm(scans / "ort" / "mixed" / "depth" / f"{vid:08d}.pfm")
        assert a.shape == b.shape
        p99 = np.percentile(np.abs(a - b) / np.maximum(np.abs(b), 1e-12), 99)
        assert p99 <= 1e-4, f"view {vid}: depth of the two backends differs, p99 {p99:.3g} relative"


def test_views_of_another_size_are_themselves_accurate(scans):
    out, uniform = scans / "out", scans / "uniform"
    # The portrait view and the landscape one share their central 256x256 pixels, ray for ray.
    square = (320 - 256) // 2
    a = within_2pct(out / "uniform", uniform, 1, np.s_[:, square:square + 256])
    b = within_2pct(out / "mixed", scans / "mixed", 1, np.s_[square:square + 256, :])
    assert b > a - 0.04, f"portrait view 1: {b:.3f} within 2 % on the shared square, landscape {a:.3f}"
    # The smaller camera sees about what view 3 of the uniform scan sees, with fewer pixels.
    a = within_2pct(out / "uniform", uniform, 3)
    b = within_2pct(out / "mixed", scans / "mixed", 3)
    assert b > a - 0.06, f"view 3 (256x192): {b:.3f} within 2 %, at 320x256 {a:.3f}"


def test_fusion_keeps_the_points_of_views_of_every_size(scans):
    kept = {name: json.loads((scans / "out" / name / "report.json").read_text())["fusion"]["kept_per_view"]
            for name in ("uniform", "mixed")}
    for vid in range(5):
        a, b = kept["uniform"][f"{vid:08d}"], kept["mixed"][f"{vid:08d}"]
        # Views 1 and 3 have other pixels (fewer for view 3); the others the same ones.
        assert b > (0.4 if vid in (1, 3) else 0.8) * a, (vid, a, b)


@pytest.fixture(scope="module")
def portable(peaked_checkpoint, tmp_path_factory):
    """A portable export (the seeded weights': what is refused here does not depend on them)."""
    return portable_export(peaked_checkpoint, tmp_path_factory)


def test_the_portable_graph_refuses_views_of_several_sizes_naming_them(scans, portable, tmp_path, capsys):
    rc = run_cli.main([str(scans / "mixed"), "--model", str(portable), "--out", str(tmp_path / "out"),
                       "--backend", "portable", "--no-progress"])
    err = capsys.readouterr().err
    assert rc != 0 and "Traceback" not in err
    assert "--backend portable" in err and "00000001.png" in err and "256x320" in err and "320x256" in err, err
    assert "--backend onnxruntime" in err, err


def test_the_api_refuses_views_of_several_sizes_for_one_batch_and_takes_them_otherwise(scans, portable):
    from ucsnet_deploy import api
    from ucsnet_deploy.common.errors import UcsError
    from ucsnet_deploy.distributed.data import scan_rows

    with pytest.raises(UcsError) as info:
        api.open_export(portable, backend="portable", threads=2).infer_view(scans / "mixed", 0, views=5)
    assert "backend='portable'" in str(info.value) and "320x256" in str(info.value), info.value
    model = api.open_export(scans / "export", backend="onnxruntime", threads=2)
    result = model.infer_view(scans / "mixed", 1, views=5)  # the portrait view with landscape sources
    assert result.stages[-1]["depth"].shape == (320, 256)
    with pytest.raises(UcsError) as info:
        scan_rows(scans / "mixed", scans / "export", views=5)
    assert "one (N, H, W, 3) array" in str(info.value) and "ucs-run" in str(info.value), info.value


def test_the_api_refuses_an_intrinsic_of_another_image_size_naming_it(scans):
    from ucsnet_deploy import api
    from ucsnet_deploy.common.errors import ArrayError

    model = api.open_export(scans / "export", backend="onnxruntime", threads=2)
    scan = scans / "uniform"
    cams = [read_cam(scan / "cams" / f"{v:08d}_cam.txt") for v in range(3)]
    images = np.stack([cv2.cvtColor(cv2.imread(str(scan / "images" / f"{v:08d}.png")), cv2.COLOR_BGR2RGB)
                       for v in range(3)])
    K = np.stack([c.intrinsic for c in cams])
    E = np.stack([c.extrinsic for c in cams])
    depth_range = (cams[0].depth_min, cams[0].depth_min + 200 * cams[0].depth_interval)
    assert model.infer(images, K, E, depth_range).stages[-1]["depth"].shape == (256, 320)
    K[2, :2] *= 2  # the intrinsic of an image twice the size
    with pytest.raises(ArrayError) as info:
        model.infer(images, K, E, depth_range)
    assert "intrinsics[2]" in str(info.value) and "principal point" in str(info.value), info.value


@pytest.mark.parametrize("text", [
    '{"format": "ucsnet-deploy/colmap-scan", "views": [5, "x", null, {"id": true, "size": [320, 256]}]}',
    '{"format": "ucsnet-deploy/colmap-scan", "views": [{"id": 0, "size": [320, 256.5]}, {"id": 1, "size": "big"}]}',
    '{"format": "another tool", "views": [{"id": 0, "size": [1, 1]}]}',
    "[" * 200000 + "]" * 200000,
    "not json",
])
def test_a_views_json_of_any_content_neither_crashes_a_run_nor_stands_for_the_cameras(text, scans, tmp_path, capsys):
    """views.json is read for the image sizes ucs-colmap states; anything else in it (entries
    that are not objects, a bool for an id, sizes that are not two whole numbers, another tool's
    file, nesting too deep for the parser, not JSON) states nothing, and the cameras are judged
    by their principal point as in any scan (here, one of an image halved is refused)."""
    import shutil

    from ucsnet_deploy.formats.mvsnet import stated_image_sizes

    scan = tmp_path / "scan"
    shutil.copytree(scans / "uniform", scan)
    (scan / "views.json").write_text(text)
    assert stated_image_sizes(scan) == {}
    image = scan / "images" / "00000002.png"
    img = cv2.imread(str(image))
    cv2.imwrite(str(image), cv2.resize(img, (160, 128), interpolation=cv2.INTER_AREA))
    rc = run_cli.main([str(scan), "--model", str(scans / "export"), "--out", str(tmp_path / "out"), "--views", "3",
                       "--no-progress", "--threads", "2", "--backend", "onnxruntime"])
    err = capsys.readouterr().err
    assert rc == 2 and "internal error" not in err and "principal point" in err and str(image) in err, err


def test_a_views_json_link_states_no_sizes(scans, tmp_path):
    from ucsnet_deploy.formats.mvsnet import stated_image_sizes

    target = tmp_path / "elsewhere.json"
    target.write_text('{"format": "ucsnet-deploy/colmap-scan", "views": [{"id": 0, "size": [320, 256]}]}')
    (tmp_path / "views.json").symlink_to(target)
    assert stated_image_sizes(tmp_path) == {}
    (tmp_path / "views.json").unlink()
    (tmp_path / "views.json").write_text(target.read_text())
    assert stated_image_sizes(tmp_path) == {0: (320, 256)}
