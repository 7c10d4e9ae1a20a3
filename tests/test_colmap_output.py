"""``ucs-run --colmap-output``: the maps as a COLMAP dense workspace, kept in step with the maps."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from shared_support import bundled_export
from ucsnet_deploy.formats.colmap_dense import depth_map_path, read_array, read_fusion_cfg
from ucsnet_deploy.formats.pfm import read_pfm
from ucsnet_deploy.runtime.cli import main
from ucsnet_deploy.synth.scene import synthesize


@pytest.fixture(scope="module")
def colmap_run(exported, tmp_path_factory):
    work = tmp_path_factory.mktemp("colmap-output")
    synthesize(work / "scan", seed=41, views=3, width=160, height=128)
    out = work / "out"
    assert main([str(work / "scan"), "--model", str(exported), "--out", str(out), "--no-progress",
                 "--colmap-output"]) == 0
    return work, out / "scan"


def test_colmap_output_holds_every_view_s_depth_as_the_pfm_has_it(colmap_run):
    _, out = colmap_run
    ws = out / "colmap"
    names = read_fusion_cfg(ws / "stereo" / "fusion.cfg")
    assert len(names) == 3
    for vid, name in enumerate(sorted(names)):
        depth = read_array(depth_map_path(ws, name))
        pfm = read_pfm(out / "depth" / f"{vid:08d}.pfm")
        assert depth.shape[:2] == pfm.shape
        kept = depth > 0  # low-confidence depth is left out (0, COLMAP's "no depth")
        assert kept.mean() > 0.2, "almost no depth was kept: the comparison below would be vacuous"
        np.testing.assert_allclose(depth[kept], pfm[kept], rtol=1e-6)


def fusion_text(ws):
    """``stereo/FUSION.txt``: its ``colmap stereo_fusion`` command line (split as a shell would)
    and its pycolmap code (the indented block after ``pycolmap:``)."""
    import shlex
    import textwrap

    text = (ws / "stereo" / "FUSION.txt").read_text()
    (command,) = [s.strip() for s in text.splitlines() if s.strip().startswith("colmap stereo_fusion")]
    block = text.split("\npycolmap:\n", 1)[1]
    code = []
    for line in block.splitlines():
        if line and not line.startswith("    "):
            break
        code.append(line)
    return shlex.split(command), textwrap.dedent("\n".join(code))


def test_the_workspace_says_how_colmap_fuses_it_as_ucs_run_does(colmap_run):
    from ucsnet_deploy.colmap.dense_output import fusion_options

    _, out = colmap_run
    ws = out / "colmap"
    argv, _ = fusion_text(ws)
    assert argv[:2] == ["colmap", "stereo_fusion"]
    flags = dict(zip(argv[2::2], argv[3::2]))
    assert len(argv) % 2 == 0 and len(flags) == (len(argv) - 2) // 2, argv  # one value for each option
    assert flags.pop("--workspace_path") == str(ws) and flags.pop("--workspace_format") == "COLMAP"
    assert flags.pop("--input_type") == "geometric"
    fused = Path(flags.pop("--output_path"))
    assert fused.suffix == ".ply" and ws not in fused.parents  # ucs-run would refuse to replace the workspace
    wanted = fusion_options()
    assert {k.removeprefix("--StereoFusion."): float(v) for k, v in flags.items()} == pytest.approx(wanted)
    assert all(k.startswith("--StereoFusion.") for k in flags)


@pytest.fixture(scope="module")
def trained_run(tmp_path_factory):
    """``colmap_run``'s scene through the bundled trained checkpoint: the shared ``exported``
    fixture's seeded weights give depth too inconsistent between views for fusion to keep much."""

    work = tmp_path_factory.mktemp("colmap-output-trained")
    synthesize(work / "scan", seed=41, views=3, width=160, height=128)
    (work / "export").symlink_to(bundled_export(tmp_path_factory))
    run = ["--model", str(work / "export"), "--out", str(work / "out"), "--no-progress", "--colmap-output"]
    assert main([str(work / "scan"), *run]) == 0
    return work, work / "out" / "scan", run


def test_the_workspace_s_pycolmap_call_runs_and_fuses_far_more_than_colmap_s_defaults(trained_run):
    pycolmap = pytest.importorskip("pycolmap", reason="COLMAP's fusion needs pycolmap (the test extra)")
    from ucsnet_deploy.colmap.dense_output import fusion_options
    from ucsnet_deploy.formats.ply import read_ply

    work, out, run = trained_run
    ws = out / "colmap"
    argv, code = fusion_text(ws)
    fused = Path(dict(zip(argv[2::2], argv[3::2]))["--output_path"])
    assert set(fusion_options()) <= set(dir(pycolmap.StereoFusionOptions()))  # the CLI's --StereoFusion.<name>
    namespace = {}
    exec(compile(code, str(ws / "stereo" / "FUSION.txt"), "exec"), namespace)
    assert {k: getattr(namespace["options"], k) for k in fusion_options()} == pytest.approx(fusion_options())
    ours = len(read_ply(fused).points)
    defaults = pycolmap.stereo_fusion(str(work / "defaults.ply"), str(ws), output_type="PLY").num_points3D()
    print(f"COLMAP fused {ours} points with FUSION.txt's options, {defaults} with its defaults")
    assert ours > 2000 and ours > 10 * defaults
    # The fused cloud beside the workspace does not stop ucs-run from replacing it, FUSION.txt and all.
    before = (ws / "stereo" / "FUSION.txt").stat().st_ino
    assert main([str(work / "scan"), *run]) == 0
    assert (ws / "stereo" / "FUSION.txt").stat().st_ino != before and fused.is_file()


def test_colmap_output_is_removed_when_the_maps_change_without_it(colmap_run, exported):
    work, out = colmap_run
    assert (out / "colmap").is_dir()
    # Other options redo every view: the workspace would describe maps that are gone.
    assert main([str(work / "scan"), "--model", str(exported), "--out", str(out.parent), "--no-progress",
                 "--views", "2"]) == 0
    assert not (out / "colmap").exists()


# --------------------------------------------------------------------------------------------
# Far from the origin (a georeferenced model): the workspace is recentred


#: The georeferenced scan's offset from the generated one's frame (X_far = X + OFFSET): some 1e6
#: times the scene's depth (450 to 700), as UTM coordinates in metres are for a scene 10 m deep.
OFFSET = np.array([3.1e8, -2.2e8, 1.3e8])


def maps_of_the_truth(scan_dir: Path, run_dir: Path) -> Path:
    """What ``ucs-run`` leaves in ``OUT/<scan>`` for the maps ``write_colmap_workspace`` reads,
    with the generated scan's true depth (confidence 1) in place of the network's: cams, depth,
    confidence and images."""
    import shutil

    from ucsnet_deploy.formats.pfm import write_pfm

    for sub in ("cams", "depth", "confidence", "images"):
        (run_dir / sub).mkdir(parents=True)
    for cam in sorted((scan_dir / "cams").iterdir()):
        tag = cam.name.removesuffix("_cam.txt")
        shutil.copy(cam, run_dir / "cams" / cam.name)
        shutil.copy(scan_dir / "images" / f"{tag}.jpg", run_dir / "images" / f"{tag}.jpg")
        depth = read_pfm(scan_dir / "depth_gt" / f"{tag}.pfm")
        write_pfm(run_dir / "depth" / f"{tag}.pfm", depth)
        write_pfm(run_dir / "confidence" / f"{tag}.pfm", np.ones_like(depth))
    return run_dir


def moved_scan(scan_dir: Path, out: Path, offset) -> Path:
    """``scan_dir`` with its world frame's origin moved by ``-offset`` (every point ``X + offset``)."""
    import shutil

    from ucsnet_deploy.formats.mvsnet import read_cam, write_cam

    shutil.copytree(scan_dir, out)
    T = np.eye(4)
    T[:3, 3] = -np.asarray(offset, np.float64)
    for path in (out / "cams").iterdir():
        cam = read_cam(path)
        cam.extrinsic = cam.extrinsic @ T
        write_cam(path, cam)
    return out


@pytest.fixture(scope="module")
def far_and_near(tmp_path_factory):
    """The workspaces of one generated scene's true depth maps, in its own frame and moved by OFFSET."""
    from ucsnet_deploy.colmap.dense_output import write_colmap_workspace
    from ucsnet_deploy.formats import open_scan

    work = tmp_path_factory.mktemp("colmap-output-far")
    synthesize(work / "near" / "scan", seed=41, views=3, width=160, height=128)
    moved_scan(work / "near" / "scan", work / "far" / "scan", OFFSET)
    out = {}
    for name in ("near", "far"):
        scan = open_scan(work / name / "scan")
        run = maps_of_the_truth(scan.root, work / name / "out" / "scan")
        out[name] = (scan, run, write_colmap_workspace(run, scan, scan.view_ids))
    return out


def centres(model):
    return {iid: -im.rotation.T @ im.tvec for iid, im in model.images.items()}


def test_a_georeferenced_workspace_is_recentred_and_its_shift_gives_the_scan_s_frame_back(far_and_near):
    import json

    from ucsnet_deploy.formats.base import camera_centre
    from ucsnet_deploy.formats.colmap_model import read_model
    from ucsnet_deploy.formats.mvsnet import read_cam

    scan, run, ws = far_and_near["far"]
    _, _, near_ws = far_and_near["near"]
    shift = np.array(json.loads((ws / "shift.json").read_text())["shift"])
    model, near = read_model(ws / "sparse"), read_model(near_ws / "sparse")
    depth_max = max(read_pfm(run / "depth" / f"{v:08d}.pfm").max() for v in scan.view_ids)
    for iid, c in centres(model).items():
        assert np.linalg.norm(c) < 10 * depth_max, c  # near the origin: COLMAP's float32 holds it
        truth = camera_centre(read_cam(run / "cams" / f"{iid - 1:08d}_cam.txt").extrinsic)  # the run's, far away
        assert np.linalg.norm(c + shift - truth) < 1e-6 * np.linalg.norm(truth), (c + shift, truth)
        np.testing.assert_allclose(c + shift, centres(near)[iid] + OFFSET, rtol=0, atol=1e-6)
    assert sorted(model.points) == sorted(near.points) and model.points
    for pid, p in model.points.items():  # the sparse points moved by the same shift
        np.testing.assert_allclose(p.xyz + shift, near.points[pid].xyz + OFFSET, rtol=0, atol=1e-6)
    # FUSION.txt says the exact translation to add.
    text = (ws / "stereo" / "FUSION.txt").read_text()
    (line,) = [s.strip() for s in text.splitlines() if s.strip().startswith("shift = (")]
    assert np.array_equal(np.array([float(v) for v in line.removeprefix("shift = (").rstrip(")").split(",")]),
                          shift)


def test_a_workspace_near_the_origin_is_written_as_the_run_has_it(far_and_near):
    from ucsnet_deploy.colmap.dense_output import fusion_instructions
    from ucsnet_deploy.formats.colmap_model import read_model
    from ucsnet_deploy.formats.mvsnet import read_cam

    scan, run, ws = far_and_near["near"]
    assert not (ws / "shift.json").exists()
    assert (ws / "stereo" / "FUSION.txt").read_text() == fusion_instructions(ws)
    model = read_model(ws / "sparse")
    for iid, im in model.images.items():  # the run's translations, bit for bit
        assert np.array_equal(im.tvec, read_cam(run / "cams" / f"{iid - 1:08d}_cam.txt").extrinsic[:3, 3])


def test_colmap_fuses_a_georeferenced_workspace_as_it_fuses_the_same_scene_near_the_origin(far_and_near, tmp_path):
    pycolmap = pytest.importorskip("pycolmap", reason="COLMAP's fusion needs pycolmap (the test extra)")
    import json

    from ucsnet_deploy.colmap.dense_output import fusion_options

    clouds = {}
    for name, (_, _, ws) in far_and_near.items():
        options = pycolmap.StereoFusionOptions(**fusion_options())
        options.num_threads = 1
        rec = pycolmap.stereo_fusion(str(tmp_path / f"{name}.ply"), str(ws), options=options, output_type="PLY")
        clouds[name] = np.array([p.xyz for p in rec.points3D.values()], np.float64).reshape(-1, 3)
    near, far = clouds["near"], clouds["far"]
    print(f"COLMAP fused {len(near)} points near the origin, {len(far)} at {OFFSET}")
    assert len(near) > 2000, "COLMAP fused little of the true depth: the comparison is vacuous"
    assert abs(len(far) - len(near)) <= 0.02 * len(near)
    shift = np.array(json.loads((far_and_near["far"][2] / "shift.json").read_text())["shift"])
    centre = lambda X: np.median(X, axis=0)  # noqa: E731
    np.testing.assert_allclose(centre(far) + shift, centre(near) + OFFSET, rtol=0, atol=1e-3)


def test_a_georeferenced_scan_of_ucs_colmap_keeps_its_sparse_points_moved_by_the_shift(tmp_path):
    """The workspace's sparse points come from the scan's model there (not from depth maps): they
    move by the same shift as the cameras."""
    import json

    import cv2

    from ucsnet_deploy.colmap.cli import main as colmap_main
    from ucsnet_deploy.colmap.dense_output import write_colmap_workspace
    from ucsnet_deploy.formats import open_scan
    from ucsnet_deploy.formats.colmap_model import read_model
    from ucsnet_deploy.formats.pfm import write_pfm
    from test_colmap_convert import IMAGES, POINTS, write_workspace

    offset = np.array([4.5e6, 3.2e6, 120.0])  # UTM-like, in the model's unit
    far = {name: (iid, cid, q, tuple(np.asarray(t) - R @ offset), R) for name, (iid, cid, q, t, R) in IMAGES.items()}
    ws = write_workspace(tmp_path / "ws", images=far, points=POINTS + offset)
    assert colmap_main([str(ws), "--out", str(tmp_path / "scan")]) == 0
    scan = open_scan(tmp_path / "scan")
    run = tmp_path / "out" / "scan"
    for sub in ("cams", "depth", "confidence", "images"):
        (run / sub).mkdir(parents=True)
    for v in scan.view_ids:  # maps of any depth: the sparse points do not come from them
        tag = f"{v:08d}"
        (run / "cams" / f"{tag}_cam.txt").write_bytes((scan.root / "cams" / f"{tag}_cam.txt").read_bytes())
        cv2.imwrite(str(run / "images" / f"{tag}.jpg"), cv2.imread(str(scan.image_path(v))))
        write_pfm(run / "depth" / f"{tag}.pfm", np.full((120, 160), 5.0, np.float32))
        write_pfm(run / "confidence" / f"{tag}.pfm", np.ones((120, 160), np.float32))
    out = write_colmap_workspace(run, scan, scan.view_ids)
    shift = np.array(json.loads((out / "shift.json").read_text())["shift"])
    points = read_model(out / "sparse").points
    assert len(points) == len(POINTS)
    np.testing.assert_allclose(sorted((p.xyz + shift).tolist() for p in points.values()),
                               sorted((POINTS + offset).tolist()), rtol=0, atol=1e-6)
    assert all(np.linalg.norm(p.xyz) < 1e3 for p in points.values())


def test_a_keep_going_run_of_a_ucs_colmap_scan_writes_the_workspace_of_the_views_it_did(exported, tmp_path, capsys):
    """A view whose image went bad is skipped; the workspace holds the others, their sparse points
    tracked in them only (it stopped with an internal KeyError naming the skipped view)."""
    from test_colmap_convert import write_workspace

    from ucsnet_deploy.colmap.cli import main as colmap_main
    from ucsnet_deploy.formats.colmap_model import read_model

    ws = write_workspace(tmp_path / "ws")
    assert colmap_main([str(ws), "--out", str(tmp_path / "scan")]) == 0
    bad = tmp_path / "scan" / "images" / "00000001.png"
    bad.write_bytes(bad.read_bytes()[:100])
    capsys.readouterr()
    rc = main([str(tmp_path / "scan"), "--model", str(exported), "--out", str(tmp_path / "out"), "--no-progress",
               "--threads", "1", "--keep-going", "--colmap-output"])
    err = capsys.readouterr().err
    assert rc == 1 and "internal error" not in err and "view 00000001 skipped" in err, err
    model = read_model(tmp_path / "out" / "scan" / "colmap" / "sparse")
    assert len(model.images) == 2 and len(model.points) > 0
    listed = {int(i) for p in model.points.values() for i in p.image_ids}
    assert listed <= set(model.images), (listed, sorted(model.images))
