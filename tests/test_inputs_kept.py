"""No tool writes over, or deletes, one of its own inputs: an output that is, holds or lies inside
an input is refused in one line before anything is written, and a folder a tool replaces as a
whole is replaced only when everything in it is that tool's own.

Each case names the input it puts in harm's way and checks that every file under the test's
folder is as it was (:class:`~hostile_support.Untouched`)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from hostile_support import Untouched, assert_one_line_error, module_scan, run_argv, run_tool, scan_copy


def tool(name: str, argv, capsys) -> tuple[int, str]:
    rc, _, err = run_tool(name, argv, capsys)
    return rc, err


def refused_untouched(name, argv, capsys, root: Path, *needles) -> str:
    """``name argv`` exits 2 with one line holding ``needles``, and nothing under ``root`` changed."""
    everything = Untouched(root)
    rc, err = tool(name, argv, capsys)
    everything.check(f"{name} {' '.join(map(str, argv))}")
    return assert_one_line_error(rc, err, *needles)


@pytest.fixture(scope="module")
def evaluated(exported, tmp_path_factory) -> Path:
    """A read-only ``ucs-run`` output of a small generated scan (the scan beside it, with depth_gt/)."""
    from ucsnet_deploy.runtime.cli import main

    scan = module_scan(tmp_path_factory, "inputs-kept")
    out = scan.parent / "out"
    assert main(run_argv(scan, exported, out)) == 0
    return out / scan.name


def _work_copy(evaluated: Path, tmp_path: Path) -> tuple[Path, Path]:
    """``(scan, run)``: copies a test may put at risk."""
    scan, run = tmp_path / "scan", tmp_path / "out" / evaluated.name
    shutil.copytree(evaluated.parent.parent / evaluated.name, scan)
    shutil.copytree(evaluated, run)
    return scan, run


EVAL_TARGETS = {
    "a ground-truth depth map": lambda scan, run: scan / "depth_gt" / "00000000.pfm",
    "the run's report.json": lambda scan, run: run / "report.json",
    "the run's own depth map": lambda scan, run: run / "depth" / "00000000.pfm",
    "the ground-truth folder": lambda scan, run: scan / "depth_gt",
}


@pytest.mark.parametrize("case", EVAL_TARGETS)
def test_ucs_eval_json_onto_an_input_is_refused(case, evaluated, tmp_path, capsys):
    scan, run = _work_copy(evaluated, tmp_path)
    target = EVAL_TARGETS[case](scan, run)
    refused_untouched("ucs-eval", [run, "--gt", scan, "--json", target], capsys, tmp_path, "--json", str(target))


def test_ucs_eval_json_onto_the_ground_truth_cloud_is_refused(evaluated, tmp_path, capsys):
    pytest.importorskip("scipy", reason="ucs-eval --points needs scipy (the eval extra)")
    from ucsnet_deploy.formats.ply import write_ply

    scan, run = _work_copy(evaluated, tmp_path)
    cloud = tmp_path / "gt.ply"
    write_ply(cloud, np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 1.0]], np.float32), np.zeros((2, 3), np.uint8))
    refused_untouched("ucs-eval", [run, "--points", cloud, "--json", cloud], capsys, tmp_path, "--json", str(cloud))


def test_ucs_eval_still_writes_its_own_eval_json_and_a_json_elsewhere(evaluated, tmp_path, capsys):
    scan, run = _work_copy(evaluated, tmp_path)
    rc, err = tool("ucs-eval", [run, "--gt", scan], capsys)
    assert rc == 0, err
    assert "stages" in json.loads((run / "eval.json").read_text())
    rc, err = tool("ucs-eval", [run, "--gt", scan, "--json", tmp_path / "metrics.json"], capsys)
    assert rc == 0, err
    assert (tmp_path / "metrics.json").is_file()


RUN_CASES = {
    # (export, --out) from (a copy of the export, the scan's name): each would mix the run into the export
    "out_scan_is_the_export": lambda exp, name: (exp / name, exp),
    "out_is_the_export": lambda exp, name: (exp / "m", exp / "m"),
    "out_is_inside_the_export": lambda exp, name: (exp / "m", exp / "m" / "results"),
}


@pytest.mark.parametrize("case", RUN_CASES)
def test_ucs_run_output_overlapping_the_export_is_refused(case, exported, tmp_path, tmp_path_factory, capsys):
    scan = scan_copy(tmp_path_factory, tmp_path / "in" / "scanA")
    model, out = RUN_CASES[case](tmp_path / "exp", scan.name)
    shutil.copytree(exported, model)
    refused_untouched("ucs-run", run_argv(scan, model, out), capsys, tmp_path, "--out", "--model")


def test_ucs_run_does_not_write_through_a_linked_folder_into_the_scan(exported, tmp_path, tmp_path_factory, capsys):
    scan = scan_copy(tmp_path_factory, tmp_path / "in" / "scanA")
    out = tmp_path / "out"
    (out / scan.name).mkdir(parents=True)
    link = out / scan.name / "images"
    link.symlink_to(scan / "images", target_is_directory=True)
    refused_untouched("ucs-run", run_argv(scan, exported, out), capsys, tmp_path, str(link), "link")


def test_ucs_export_refuses_an_out_that_holds_its_checkpoint(exported, peaked_checkpoint, tmp_path, capsys):
    out = tmp_path / "exp"
    shutil.copytree(exported, out)  # a previous export, otherwise replaceable
    ckpt = out / "my.ckpt"
    shutil.copyfile(peaked_checkpoint, ckpt)
    refused_untouched("ucs-export", [ckpt, "--out", out, "--no-verify"], capsys, tmp_path, "--out", str(ckpt))


FOREIGN = {
    "a manifest of another tool beside a web page": lambda d: (
        (d / "manifest.json").write_text('{"name": "my app"}\n'), (d / "index.html").write_text("<p>mine</p>\n")),
    "an export the user added notes to": lambda d: (d / "NOTES.txt").write_text("mine\n"),
    "an export a run was written into": lambda d: ((d / "depth").mkdir(), (d / "report.json").write_text("{}\n")),
    "an export the user put their own JSON and graph in": lambda d: (
        (d / "my_calibration.json").write_text("{}\n"), (d / "old_int8.onnx").write_bytes(b"mine")),
}
#: what the refusal names: the entries an export does not write
NAMED = {"an export the user added notes to": "holds NOTES.txt,",
         "an export a run was written into": "holds depth, report.json,",
         "an export the user put their own JSON and graph in": "holds my_calibration.json, old_int8.onnx,"}


@pytest.mark.parametrize("case", FOREIGN)
def test_ucs_export_replaces_only_a_folder_that_is_all_its_own(case, exported, peaked_checkpoint, tmp_path, capsys,
                                                               monkeypatch):
    import ucsnet_deploy.models

    def loaded(*args, **kwargs):
        raise AssertionError("the checkpoint was loaded before the refusal")

    monkeypatch.setattr(ucsnet_deploy.models, "load_model", loaded)  # the refusal comes before the work
    out = tmp_path / "exp"
    if "export" in case:
        shutil.copytree(exported, out)
    else:
        out.mkdir()
    FOREIGN[case](out)
    refused_untouched("ucs-export", [peaked_checkpoint, "--out", out, "--no-verify"], capsys, tmp_path,
                      str(out), "not a previous output", *([NAMED[case]] if case in NAMED else []))


def _synth(out: Path, capsys) -> tuple[int, str]:
    return tool("ucs-synth", [out, "--size", "64x48", "--views", "2", "--seed", "3"], capsys)


def test_ucs_synth_replaces_its_own_scan_and_not_one_holding_other_files(tmp_path, capsys, monkeypatch):
    out = tmp_path / "scan"
    assert _synth(out, capsys)[0] == 0
    before = (out / "images" / "00000000.jpg").read_bytes()
    rc, err = tool("ucs-synth", [out, "--size", "64x48", "--views", "2", "--seed", "4"], capsys)
    assert rc == 0, err  # a scan of its own is replaced
    assert (out / "images" / "00000000.jpg").read_bytes() != before
    (out / "NOTES.txt").write_text("mine\n")
    import ucsnet_deploy.synth.scene

    def rendered(*args, **kwargs):
        raise AssertionError("the scene was rendered before the refusal")

    monkeypatch.setattr(ucsnet_deploy.synth.scene, "render_scene", rendered)  # the refusal comes before the work
    refused_untouched("ucs-synth", [out, "--size", "64x48", "--views", "2"], capsys, tmp_path, str(out),
                      "NOTES.txt", "not a previous output")
    (out / "NOTES.txt").unlink()
    (out / "depth_gt" / "laser").mkdir()  # below the top: the user's own folder inside the scan's
    (out / "depth_gt" / "laser" / "scan.ply").write_bytes(b"mine")
    refused_untouched("ucs-synth", [out, "--size", "64x48", "--views", "2"], capsys, tmp_path, str(out),
                      "depth_gt/laser/", "not a previous output")
    shutil.rmtree(out / "depth_gt" / "laser")
    (out / ".ucs-contents.json").unlink()  # as after `cp -r scan/* copy/`: only the names are checked
    (out / "cams" / "calibration notes.txt").write_text("mine\n")
    refused_untouched("ucs-synth", [out, "--size", "64x48", "--views", "2"], capsys, tmp_path, str(out),
                      "cams/calibration notes.txt", "not a previous output")


def test_ucs_synth_does_not_replace_a_scan_from_a_camera(tmp_path, capsys):
    out = tmp_path / "scan"
    assert _synth(out, capsys)[0] == 0
    shutil.rmtree(out / "depth_gt")  # images, cams and pair.txt: what any MVSNet-layout scan has
    (out / "gt_points.ply").unlink()
    refused_untouched("ucs-synth", [out, "--size", "64x48", "--views", "2"], capsys, tmp_path, str(out),
                      "not a previous output")


def test_ucs_bench_json_onto_its_checkpoint_is_refused(peaked_checkpoint, tmp_path, capsys):
    ckpt = tmp_path / "my.ckpt"
    shutil.copyfile(peaked_checkpoint, ckpt)
    refused_untouched("ucs-bench", ["--checkpoint", ckpt, "--json", ckpt, "--backends", "onnxruntime:fp32",
                                    "--size", "160x128", "--views", "2", "--no-memory"], capsys, tmp_path,
                      "--json", str(ckpt))


@pytest.mark.parametrize("part", ["scene", "export", "run"])
def test_ucs_demo_refuses_a_checkpoint_inside_what_it_replaces(part, peaked_checkpoint, tmp_path, capsys):
    ckpt = tmp_path / "D" / part / "my.ckpt"
    ckpt.parent.mkdir(parents=True)
    shutil.copyfile(peaked_checkpoint, ckpt)
    refused_untouched("ucs-demo", ["--out", tmp_path / "D", "--checkpoint", ckpt, "--size", "160x128",
                                   "--views", "3"], capsys, tmp_path, "--checkpoint", str(ckpt))


def test_ucs_colmap_replaces_its_own_scan_and_not_one_the_user_added_to(tmp_path, capsys):
    from test_colmap_convert import write_workspace

    ws, out = write_workspace(tmp_path / "ws"), tmp_path / "scan"
    assert tool("ucs-colmap", [ws, "--out", out], capsys)[0] == 0
    first = out.stat().st_ino
    rc, err = tool("ucs-colmap", [ws, "--out", out], capsys)
    assert rc == 0, err  # a scan of its own is replaced, as a whole
    assert out.stat().st_ino != first and (out / "views.json").is_file()
    (out / "depth_gt").mkdir()  # the user's ground truth, put beside the converted views
    (out / "depth_gt" / "00000000.pfm").write_bytes(b"mine")
    refused_untouched("ucs-colmap", [ws, "--out", out], capsys, tmp_path, str(out), "depth_gt",
                      "not a previous output")
    shutil.rmtree(out / "depth_gt")
    (out / "images" / "IMG_0001.CR2").write_bytes(b"the raw photo, kept beside its converted view")
    refused_untouched("ucs-colmap", [ws, "--out", out], capsys, tmp_path, str(out), "images/IMG_0001.CR2",
                      "not a previous output")


COLMAP_CASES = {
    # (SOURCE, --images, --out) under the test's folder: each --out, replaced as a whole, would delete an input
    "source_inside_out": lambda t: (t / "X" / "photos", None, t / "X"),
    "images_inside_out": lambda t: (t / "ws", t / "X" / "images", t / "X"),
    "out_inside_images": lambda t: (t / "ws", t / "imgs", t / "imgs" / "scan"),
}


@pytest.mark.parametrize("case", COLMAP_CASES)
def test_ucs_colmap_out_overlapping_an_input_is_refused_before_anything_runs(case, tmp_path, capsys):
    source, images, out = COLMAP_CASES[case](tmp_path)
    for folder in (source, images):
        if folder is not None:
            folder.mkdir(parents=True, exist_ok=True)
            (folder / "a.jpg").write_bytes(b"not decoded: the refusal comes first")
    (source / "sparse").mkdir(exist_ok=True)
    argv = [source, "--out", out] + (["--images", images] if images else [])
    refused_untouched("ucs-colmap", argv, capsys, tmp_path, "--out")


def test_ucs_train_refuses_an_out_holding_another_run(tmp_path, capsys):
    out = tmp_path / "run"
    out.mkdir()
    (out / "last.ckpt").write_bytes(b"the checkpoint of an earlier run")
    (out / "step100.ckpt").write_bytes(b"kept from it")
    refused_untouched("ucs-train", [out, "--steps", "1", "--size", "64x64"], capsys, tmp_path,
                      str(out), "--resume")


def test_atomic_directory_refuses_to_replace_a_folder_holding_an_input(tmp_path):
    from ucsnet_deploy.common.errors import UcsError
    from ucsnet_deploy.common.fsutil import atomic_directory

    out = tmp_path / "site"
    (out / "sample").mkdir(parents=True)
    (out / "sample" / "pair.txt").write_text("1\n")
    everything = Untouched(tmp_path)
    with pytest.raises(UcsError, match="--sample"):
        with atomic_directory(out, inputs={"EXPORT_DIR": tmp_path / "exp", "--sample": [out / "sample"]}):
            pytest.fail("the body ran: the input would have been deleted with the folder")
    everything.check("atomic_directory")
    with atomic_directory(out, inputs={"EXPORT_DIR": tmp_path / "exp"}) as tmp:  # apart: replaced
        (tmp / "index.html").write_text("new\n")
    assert sorted(p.name for p in out.iterdir()) == ["index.html"]


def _someone_s_project(folder: Path) -> None:
    """What a person might keep in a folder of their own named like a scan: photos, and a COLMAP
    project in ``colmap/``."""
    (folder / "images").mkdir(parents=True)
    (folder / "images" / "IMG_0001.JPG").write_bytes(b"\xff\xd8 a photo")
    (folder / "colmap" / "sparse" / "0").mkdir(parents=True)
    (folder / "colmap" / "sparse" / "0" / "cameras.txt").write_text("1 PINHOLE 640 480 500 500 320 240\n")


def test_ucs_run_refuses_an_output_scan_folder_that_is_not_a_run_s(exported, tmp_path, tmp_path_factory, capsys):
    scan = scan_copy(tmp_path_factory, tmp_path / "scan")
    _someone_s_project(tmp_path / "out" / scan.name)
    target = tmp_path / "out" / scan.name
    err = refused_untouched("ucs-run", run_argv(scan, exported, tmp_path / "out"), capsys, tmp_path,
                            f"{target / 'colmap'}, {target / 'images'}", "records/")
    assert "not an output of ucs-run" in err


def test_ucs_run_writes_beside_what_else_a_new_output_folder_holds(exported, tmp_path, tmp_path_factory, capsys):
    scan = scan_copy(tmp_path_factory, tmp_path / "scan")
    target = tmp_path / "out" / scan.name
    target.mkdir(parents=True)
    (target / "NOTES.txt").write_text("my notes\n")
    rc, err = tool("ucs-run", run_argv(scan, exported, tmp_path / "out", "--views", 2), capsys)
    assert rc == 0, err
    assert (target / "NOTES.txt").read_text() == "my notes\n"
    assert (target / "depth" / "00000000.pfm").is_file() and (target / "records" / "00000000.json").is_file()


@pytest.mark.parametrize("rerun", [("--colmap-output",), ("--views", 2)], ids=["replaced", "removed"])
def test_ucs_run_keeps_what_the_user_added_to_its_colmap_workspace(rerun, exported, evaluated, tmp_path, capsys):
    from ucsnet_deploy.runtime.cli import main

    scan, run = _work_copy(evaluated, tmp_path)
    assert main(run_argv(scan, exported, run.parent, "--colmap-output")) == 0
    assert (run / "colmap" / "stereo" / "fusion.cfg").is_file()
    # COLMAP's own fusion of the workspace, written where its documentation puts it.
    (run / "colmap" / "fused.ply").write_bytes(b"ply\nformat binary_little_endian 1.0\nend_header\n")
    (run / "colmap" / "fused.ply.vis").write_bytes(b"\0" * 8)
    err = refused_untouched("ucs-run", run_argv(scan, exported, run.parent, *rerun), capsys, tmp_path,
                            str(run / "colmap"), "fused.ply, fused.ply.vis")
    assert "which this tool does not write" in err
    assert "', '" not in err and "('" not in err, err  # one sentence, not the parts of a message
    if rerun[0] == "--views":
        assert "; this run changes the maps or the options it was made with" in err, err
    # Without the additions, the same run goes ahead.
    (run / "colmap" / "fused.ply").unlink()
    (run / "colmap" / "fused.ply.vis").unlink()
    rc, err = tool("ucs-run", run_argv(scan, exported, run.parent, *rerun), capsys)
    assert rc == 0, err
    assert (run / "colmap").is_dir() == (rerun[0] == "--colmap-output")


def test_a_model_naming_an_image_outside_its_folder_is_refused_and_nothing_is_written_there(exported, tmp_path,
                                                                                            capsys):
    from test_colmap_convert import write_workspace

    ws = write_workspace(tmp_path / "ws")
    victim = tmp_path / "elsewhere" / "victim.png"
    victim.parent.mkdir()
    shutil.copyfile(ws / "images" / "a_view.png", victim)
    images_txt = ws / "sparse" / "0" / "images.txt"
    images_txt.write_text(images_txt.read_text().replace(" a_view.png", f" {victim}"))
    refused_untouched("ucs-run", run_argv(ws, exported, tmp_path / "out", "--colmap-output"), capsys, tmp_path,
                      f"{images_txt}:", repr(str(victim)), "inside the images folder")
    images_txt.write_text(images_txt.read_text().replace(f" {victim}", " ../elsewhere/victim.png"))
    everything = Untouched(tmp_path)
    rc, err = tool("ucs-colmap", [ws, "--out", tmp_path / "scan"], capsys)  # it says what it reads first
    everything.check("ucs-colmap")
    last = err.strip().splitlines()[-1]
    assert rc == 2 and last.startswith("error: ") and f"{images_txt}:" in last, err
    assert "'../elsewhere/victim.png'" in last and "Traceback" not in err, err


def test_a_converted_scan_whose_views_json_names_a_path_outside_is_refused(exported, tmp_path, capsys):
    from test_colmap_convert import write_workspace

    ws, scan = write_workspace(tmp_path / "ws"), tmp_path / "scan"
    assert tool("ucs-colmap", [ws, "--out", scan], capsys)[0] == 0
    meta = json.loads((scan / "views.json").read_text())
    meta["views"][0]["name"] = "../../outside.png"
    (scan / "views.json").write_text(json.dumps(meta))
    refused_untouched("ucs-run", run_argv(scan, exported, tmp_path / "out", "--colmap-output"), capsys, tmp_path,
                      str(scan / "views.json"), "views[0]", "'../../outside.png'")


def test_a_rerun_cleans_only_its_own_leftovers_and_keeps_the_user_s_dot_files(evaluated, exported, tmp_path,
                                                                                capsys):
    scan, run = _work_copy(evaluated, tmp_path)
    mine = [run / "mynotes" / ".thesis-figures.old" / "fig1.txt", run / "mynotes" / ".draft.tmp",
            run / ".git.partial" / "HEAD", run / ".notes.tmp", run / "depth" / ".my.own.tmp"]
    for path in mine:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text("precious\n")
    # What a killed run leaves: a staged map, a staged report, a staged workspace.
    leftovers = [run / "depth" / ".00000000.pfm.k2j4_x9a.tmp", run / ".report.json.0abcdefg.tmp",
                 run / f".colmap.{2 ** 22 + 7}.qwertyui.partial" / "stereo" / "fusion.cfg"]
    for path in leftovers:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text("half\n")
    rc, err = tool("ucs-run", run_argv(scan, exported, run.parent), capsys)
    assert rc == 0, err
    assert all(path.read_text() == "precious\n" for path in mine)
    assert not any(path.exists() for path in leftovers)
    assert not (run / f".colmap.{2 ** 22 + 7}.qwertyui.partial").exists()
