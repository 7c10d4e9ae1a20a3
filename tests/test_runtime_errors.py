"""``ucs-run`` on bad input: one clear ``error:`` line naming the file (and line) and what was
expected, a non-zero exit, no traceback and nothing half-written; ``--keep-going`` skips the bad
view and still processes the others."""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest

from ucsnet_deploy.runtime.cli import main
from ucsnet_deploy.formats.mvsnet import read_pair, write_pair
from ucsnet_deploy.synth.scene import synthesize

WIDTH, HEIGHT = 160, 128
BAD = 2  # the view the single-view mutations break


def ucs_run(scan, export, out, *extra) -> int:
    return main([str(scan), "--model", str(export), "--out", str(out), "--no-progress", *map(str, extra)])


def files_under(directory: Path) -> list[Path]:
    return sorted(p for p in directory.rglob("*") if p.is_file()) if directory.exists() else []


def view_outputs(out_scan: Path, vid: int) -> list[Path]:
    name = f"{vid:08d}"
    files = [out_scan / kind / f"{name}{s}.pfm" for kind in ("depth", "confidence", "interval")
             for s in ("", "_stage1", "_stage2")]
    return files + [out_scan / "cams" / f"{name}_cam.txt", out_scan / "images" / f"{name}.jpg",
                    out_scan / "preview" / f"{name}.png"]


def cam(scan: Path, vid: int = BAD) -> Path:
    return scan / "cams" / f"{vid:08d}_cam.txt"


def image(scan: Path, vid: int = BAD) -> Path:
    return scan / "images" / f"{vid:08d}.jpg"


def edit_line(path: Path, line: int, text: str | None) -> None:
    """Replace 1-based ``line`` with ``text`` (``None``: delete it)."""
    lines = path.read_text().splitlines()
    if text is None:
        del lines[line - 1]
    else:
        lines[line - 1] = text
    path.write_text("\n".join(lines) + "\n")


def pair_line_of_source(scan: Path, vid: int) -> int:
    """1-based line of pair.txt where ``vid`` first appears as a source (lines are 1 + 2k + 2)."""
    for k, (_, sources) in enumerate(read_pair(scan / "pair.txt")):
        if vid in [s for s, _ in sources]:
            return 3 + 2 * k
    raise AssertionError(f"view {vid} is nobody's source")


@pytest.fixture(scope="module")
def base_scan(tmp_path_factory) -> Path:
    scan = tmp_path_factory.mktemp("error-scans") / "scan"
    synthesize(scan, seed=33, views=5, width=WIDTH, height=HEIGHT)
    return scan


@pytest.fixture
def scan(base_scan, tmp_path) -> Path:
    return Path(shutil.copytree(base_scan, tmp_path / "scan"))


@pytest.fixture
def export_copy(exported, tmp_path) -> Path:
    return Path(shutil.copytree(exported, tmp_path / "export"))


def assert_clean_failure(capsys, rc, out: Path, *needles):
    """Non-zero exit, ``error:`` with every needle on stderr, no traceback, no file written."""
    err = capsys.readouterr().err
    assert rc != 0
    assert "error:" in err
    assert "Traceback" not in err
    for needle in needles:
        if isinstance(needle, re.Pattern):
            assert needle.search(err), (needle.pattern, err)
        else:
            assert needle in err, (needle, err)
    assert files_under(out) == [], "a failed run left files behind"
    return err


# --------------------------------------------------------------------------------------------
# Bad scans


def _missing_image(s):
    image(s).unlink()
    return [f"{image(s)}", f"{s / 'pair.txt'}:{pair_line_of_source(s, BAD)}", "no such file"]


def _corrupt_image(s):
    image(s).write_bytes(np.random.default_rng(0).integers(0, 256, 5000, dtype=np.uint8).tobytes())
    return [f"{image(s)}", re.compile("not a readable image|corrupt")]


def _truncated_image(s):
    data = image(s).read_bytes()
    image(s).write_bytes(data[:20])
    return [f"{image(s)}", re.compile("not a readable image|corrupt")]


def _cam_missing_depth_line(s):
    edit_line(cam(s), 12, None)
    return [f"{cam(s)}:12", "missing", "DEPTH_MIN DEPTH_INTERVAL"]


def _cam_missing_matrix_row(s):
    lines = cam(s).read_text().splitlines()[:9]  # the file ends after the intrinsic's 2nd row
    cam(s).write_text("\n".join(lines) + "\n")
    return [f"{cam(s)}:10", "missing", "intrinsic"]


def _cam_non_numeric(s):
    edit_line(cam(s), 8, "171.5 0.0 abc")
    return [f"{cam(s)}:8", "expected a number", "'abc'"]


def _cam_nan(s):
    edit_line(cam(s), 3, "0.0 nan 0.0 0.0")
    return [f"{cam(s)}:3", "finite"]


def _cam_singular_extrinsic(s):
    for line in (2, 3, 4):
        edit_line(cam(s), line, "1.0 0.0 0.0 0.0")
    return [f"{cam(s)}:2", "singular", "extrinsic"]


def _cam_zero_interval(s):
    edit_line(cam(s), 12, "448.0 0")
    return [f"{cam(s)}:12", "DEPTH_INTERVAL", "> 0"]


def _cam_negative_interval(s):
    edit_line(cam(s), 12, "448.0 -2.1")
    return [f"{cam(s)}:12", "DEPTH_INTERVAL", "> 0"]


def _cam_zero_depth_min(s):
    edit_line(cam(s), 12, "0 2.1")
    return [f"{cam(s)}:12", "DEPTH_MIN", "> 0"]


def _pair_names_missing_view(s):
    pairs = read_pair(s / "pair.txt")
    ref, sources = pairs[1]
    pairs[1] = (ref, [(77, sources[0][1])] + sources[1:])
    write_pair(s / "pair.txt", pairs)
    return [f"{s / 'images' / '00000077.jpg'}", f"{s / 'pair.txt'}:5", "no such file"]


def _pair_count_too_large(s):
    lines = (s / "pair.txt").read_text().splitlines()
    n = int(lines[0])
    (s / "pair.txt").write_text("\n".join([str(n + 1)] + lines[1:]) + "\n")
    return [f"{s / 'pair.txt'}:{len(lines)}", "truncated", f"{n + 1}"]


def _pair_count_too_small(s):
    lines = (s / "pair.txt").read_text().splitlines()
    n = int(lines[0])
    (s / "pair.txt").write_text("\n".join([str(n - 1)] + lines[1:]) + "\n")
    return [f"{s / 'pair.txt'}:{2 * (n - 1) + 2}", "more entries"]


def _pair_sources_count_mismatch(s):
    edit_line(s / "pair.txt", 3, "4 1 0.5 2 0.5")
    return [f"{s / 'pair.txt'}:3", "announces 4", "8"]


def _image_resized_without_its_intrinsic(s):
    # Views may be of several sizes (tests/test_run_sizes.py), but this one's cam file is still
    # that of the full-size image.
    img = cv2.imread(str(image(s, 3)))
    cv2.imwrite(str(image(s, 3)), cv2.resize(img, (WIDTH // 2, HEIGHT // 2)))
    return [f"{s / 'cams' / '00000003_cam.txt'}", f"{image(s, 3)}", "principal point", f"{WIDTH // 2}x{HEIGHT // 2}",
            "resized by about 0.5", "another size"]


def _too_small_for_the_network(s):
    for p in sorted((s / "images").iterdir()):
        cv2.imwrite(str(p), cv2.resize(cv2.imread(str(p)), (40, 20)))
    return [f"{image(s, 0)}", "too small", "40x20", "32"]


SCAN_CASES = {f.__name__[1:]: f for f in (
    _missing_image, _corrupt_image, _truncated_image, _cam_missing_depth_line, _cam_missing_matrix_row,
    _cam_non_numeric, _cam_nan, _cam_singular_extrinsic, _cam_zero_interval, _cam_negative_interval,
    _cam_zero_depth_min, _pair_names_missing_view, _pair_count_too_large, _pair_count_too_small,
    _pair_sources_count_mismatch, _image_resized_without_its_intrinsic, _too_small_for_the_network)}


@pytest.mark.parametrize("case", SCAN_CASES)
def test_bad_scan_fails_cleanly_naming_the_file_line_and_expectation(case, scan, exported, tmp_path, capsys):
    needles = SCAN_CASES[case](scan)
    out = tmp_path / "out"
    rc = ucs_run(scan, exported, out)
    assert_clean_failure(capsys, rc, out, *needles)


# --------------------------------------------------------------------------------------------
# Bad exports


def _missing_graph(e):
    (e / "stage2.onnx").unlink()
    return [f"{e / 'stage2.onnx'}", "missing", "stage2"]


def _truncated_graph(e):
    data = (e / "stage2.onnx").read_bytes()
    (e / "stage2.onnx").write_bytes(data[: len(data) // 2])
    return [f"{e / 'stage2.onnx'}", "does not match the manifest"]


def _manifest_sha_edited(e):
    m = json.loads((e / "manifest.json").read_text())
    sha = m["graphs"]["stage3"]["sha256"]
    m["graphs"]["stage3"]["sha256"] = ("0" if sha[0] != "0" else "1") + sha[1:]
    (e / "manifest.json").write_text(json.dumps(m, indent=2))
    return [f"{e / 'stage3.onnx'}", "does not match the manifest"]


def _graphs_swapped(e):
    a, b = e / "stage1.onnx", e / "stage2.onnx"
    tmp = e / "swap"
    a.rename(tmp)
    b.rename(a)
    tmp.rename(b)
    return [f"{e / 'stage1.onnx'}", "does not match the manifest"]


def _manifest_not_json(e):
    (e / "manifest.json").write_text('{"format": "ucsnet-deploy/export",\n  "graphs": {oops}\n')
    return [f"{e / 'manifest.json'}:2", "not valid JSON"]


def _manifest_missing(e):
    (e / "manifest.json").unlink()
    return [f"{e / 'manifest.json'}", "missing"]


def _edit_manifest(e, edit):
    m = json.loads((e / "manifest.json").read_text())
    edit(m)
    (e / "manifest.json").write_text(json.dumps(m, indent=2))


def _rehash(e, name):
    import hashlib

    _edit_manifest(e, lambda m: m["graphs"][name].update(sha256=hashlib.sha256((e / f"{name}.onnx").read_bytes())
                                                          .hexdigest()))


def _manifest_interval_scale_edited(e):
    # The graphs compute their intervals with the export's lambda; a backend that regresses beside
    # the graph (OpenVINO, bf16) would take the manifest's: the two would give other maps.
    _edit_manifest(e, lambda m: m["model"].update(interval_scale=3.0))
    return [f"{e / 'manifest.json'}", "model.interval_scale", "says 3", "1.5"]


def _manifest_setting_missing(e):
    _edit_manifest(e, lambda m: m["model"].pop("interval_scale"))
    return [f"{e / 'manifest.json'}", "model.interval_scale", "missing"]


def _manifest_format_version_true(e):
    _edit_manifest(e, lambda m: m.update(format_version=True))
    return [f"{e / 'manifest.json'}", "format_version", "True"]


def _manifest_graph_name_with_nul(e):
    _edit_manifest(e, lambda m: m["graphs"]["stage1"].update(file="stage1.onnx\u0000x"))
    return [f"{e / 'manifest.json'}", "graphs.stage1.file", "not a file name inside the export folder"]


def _manifest_number_too_long(e):
    text = (e / "manifest.json").read_text().replace('"opset": ', '"opset": ' + "9" * 5000 + ", \"was\": ", 1)
    (e / "manifest.json").write_text(text)
    return [f"{e / 'manifest.json'}", "not a manifest written by ucs-export"]


def _manifest_factor_too_large_for_a_float(e):
    _edit_manifest(e, lambda m: m["model"].update(depth_interval_factor=10 ** 400))
    return [f"{e / 'manifest.json'}", "depth_interval_factor"]


def _manifest_huge(e):
    with open(e / "manifest.json", "a") as f:
        f.truncate(17 * 2**20)  # sparse: no 17 MiB written
    return [f"{e / 'manifest.json'}", "bytes", "at most 16 MiB"]


def _stage_graph_truncated_with_its_hash_updated(e):
    data = (e / "stage2.onnx").read_bytes()
    (e / "stage2.onnx").write_bytes(data[: len(data) // 2])
    _rehash(e, "stage2")
    return [f"{e / 'stage2.onnx'}", "not an ONNX graph"]


EXPORT_CASES = {f.__name__[1:]: f for f in (
    _missing_graph, _truncated_graph, _manifest_sha_edited, _graphs_swapped, _manifest_not_json,
    _manifest_missing, _manifest_interval_scale_edited, _manifest_setting_missing, _manifest_format_version_true,
    _manifest_graph_name_with_nul, _manifest_number_too_long, _manifest_factor_too_large_for_a_float,
    _manifest_huge, _stage_graph_truncated_with_its_hash_updated)}


@pytest.mark.parametrize("case", EXPORT_CASES)
def test_bad_export_fails_cleanly_naming_the_file(case, base_scan, export_copy, tmp_path, capsys):
    needles = EXPORT_CASES[case](export_copy)
    out = tmp_path / "out"
    rc = ucs_run(base_scan, export_copy, out)
    assert_clean_failure(capsys, rc, out, *needles)


# --------------------------------------------------------------------------------------------
# Bad output directory and options


def test_output_under_a_regular_file_fails_cleanly_naming_it(base_scan, exported, tmp_path, capsys):
    blocker = tmp_path / "a_file"
    blocker.write_text("not a directory\n")
    out = blocker / "out"
    rc = ucs_run(base_scan, exported, out)
    assert_clean_failure(capsys, rc, tmp_path / "nothing", str(blocker), "cannot be written")
    assert blocker.read_text() == "not a directory\n"


def test_output_path_that_is_a_regular_file_fails_cleanly(base_scan, exported, tmp_path, capsys):
    out = tmp_path / "out"
    out.write_text("x")
    rc = ucs_run(base_scan, exported, out)
    assert_clean_failure(capsys, rc, tmp_path / "nothing", str(out), "cannot be written")


@pytest.mark.parametrize("args, needle", [(["--views", "1"], "--views 1"), (["--threads", "0"], "--threads 0"),
                                          (["--threads", "10000"], "expected 1 to 1024"),
                                          (["--fuse", "--fuse-min-views", "1000000"], "--fuse-min-views 1000000"),
                                          (["--providers", "NoSuchExecutionProvider"], "NoSuchExecutionProvider")])
def test_bad_option_fails_cleanly_naming_it(args, needle, base_scan, exported, tmp_path, capsys):
    out = tmp_path / "out"
    rc = ucs_run(base_scan, exported, out, *args)
    assert_clean_failure(capsys, rc, out, needle)


def test_a_max_size_below_the_exports_size_multiple_is_refused_before_any_view(base_scan, exported, tmp_path,
                                                                               capsys, monkeypatch):
    """--max-size 20x128 was taken and every image then refused in turn ("too small for the
    network after resizing"); now refused at once, naming the flag and the export's multiple."""
    import ucsnet_deploy.runtime.run as run

    monkeypatch.setattr(run, "run_scan", lambda *a, **k: pytest.fail("a scan was run"))
    out = tmp_path / "out"
    rc = ucs_run(base_scan, exported, out, "--max-size", "20x128")
    assert rc == 2
    assert_clean_failure(capsys, rc, out, "--max-size 20x128: a width of 20", "32 pixels", "size multiple")


def test_missing_scan_directory_fails_cleanly(exported, tmp_path, capsys):
    rc = ucs_run(tmp_path / "no_such_scan", exported, tmp_path / "out")
    assert_clean_failure(capsys, rc, tmp_path / "out", str(tmp_path / "no_such_scan"))


# --------------------------------------------------------------------------------------------
# --keep-going


def test_keep_going_processes_every_other_view_and_lists_the_bad_one(scan, exported, tmp_path, capsys):
    good = image(scan).read_bytes()
    _corrupt_image(scan)
    refs = [r for r, _ in read_pair(scan / "pair.txt")]
    out_root = tmp_path / "out"
    rc = ucs_run(scan, exported, out_root, "--keep-going")
    err = capsys.readouterr().err
    assert rc == 1
    assert "Traceback" not in err and str(image(scan)) in err
    out = out_root / scan.name
    rep = json.loads((out / "report.json").read_text())
    assert [f["id"] for f in rep["failed"]] == [BAD]
    assert str(image(scan)) in rep["failed"][0]["error"]
    for vid in refs:
        if vid == BAD:
            assert not any(p.exists() for p in view_outputs(out, vid))
        else:
            assert all(p.is_file() for p in view_outputs(out, vid)), vid
    views = {v["id"]: v for v in rep["views"]}
    assert sorted(views) == [r for r in refs if r != BAD]
    assert all(BAD not in v["sources"] for v in views.values())
    # Each view that lost its source says so in the notes.
    assert all(any(f"{vid:08d}" in n for n in rep["notes"]) for vid in views), rep["notes"]

    # Once the image is repaired, a rerun completes the scan: the failed view, and the views
    # that had to do without it as a source.
    image(scan).write_bytes(good)
    assert ucs_run(scan, exported, out_root, "--keep-going") == 0
    rep = json.loads((out / "report.json").read_text())
    assert rep["failed"] == [] and rep["skipped"] == []
    assert all(len(v["sources"]) == 4 for v in rep["views"])
    assert all(p.is_file() for vid in refs for p in view_outputs(out, vid))


def test_without_keep_going_a_bad_view_stops_the_run_before_writing_anything(scan, exported, tmp_path, capsys):
    _corrupt_image(scan)
    out = tmp_path / "out"
    rc = ucs_run(scan, exported, out)
    assert_clean_failure(capsys, rc, out, str(image(scan)))


def test_keep_going_with_a_missing_view_processes_the_others(scan, exported, tmp_path, capsys):
    image(scan).unlink()
    out_root = tmp_path / "out"
    rc = ucs_run(scan, exported, out_root, "--keep-going")
    err = capsys.readouterr().err
    assert rc == 1 and "Traceback" not in err
    rep = json.loads((out_root / scan.name / "report.json").read_text())
    assert [f["id"] for f in rep["failed"]] == [BAD]
    assert len(rep["views"]) == 4


@pytest.mark.parametrize("broken", ["pair_txt", "cam"])
def test_keep_going_over_a_root_skips_a_broken_scan_says_so_and_runs_the_others(base_scan, exported, tmp_path,
                                                                                capsys, broken):
    """A root of two scans, one with a broken file (its pair.txt: the scan cannot be opened; or a
    camera: one view fails): with --keep-going the other scan is processed, the broken file is
    named, and the exit code says something failed. Without it, the broken scan writes nothing."""
    root = tmp_path / "root"
    good, bad = (Path(shutil.copytree(base_scan, root / name)) for name in ("a_good", "b_bad"))
    if broken == "pair_txt":
        (bad / "pair.txt").write_text("garbage\n")
        where = f"{bad / 'pair.txt'}:1"
    else:
        edit_line(cam(bad, 0), 1, "not a matrix row")
        where = str(cam(bad, 0))
    assert ucs_run(root, exported, tmp_path / "strict") == 2
    assert not files_under(tmp_path / "strict" / "b_bad")
    capsys.readouterr()
    rc = ucs_run(root, exported, tmp_path / "out", "--keep-going")
    err = capsys.readouterr().err
    assert rc == 1 and "Traceback" not in err
    assert "b_bad" in err and where in err
    refs = [r for r, _ in read_pair(good / "pair.txt")]
    assert all(all(p.is_file() for p in view_outputs(tmp_path / "out" / "a_good", r)) for r in refs)
