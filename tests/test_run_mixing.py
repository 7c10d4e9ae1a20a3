"""``ucs-run`` never leaves an output scan mixed with another run's: what a rerun leaves is what a
fresh run into an empty folder writes, whatever changed in between (a view gone from the scan, a
view that fails, the operators, an input replaced while the run reads it, the fusion's options)
and wherever the run was stopped.

Each test compares against a fresh run of the same scan and options into an empty folder, or
asserts that what is left describes what is beside it."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

import ucsnet_deploy.runtime.report as report_module
import ucsnet_deploy.runtime.run as run_module
import ucsnet_deploy.web.html_report as html_report
from ucsnet_deploy.formats.mvsnet import read_pair, write_pair
from ucsnet_deploy.formats.ply import read_ply
from ucsnet_deploy.runtime.cli import main
from ucsnet_deploy.runtime.eval_cli import main as eval_main
from ucsnet_deploy.synth.scene import synthesize

WIDTH, HEIGHT = 160, 128
MAPS = ("depth", "confidence", "interval")
STAGES = ("", "_stage1", "_stage2")
GONE = 3  # the view a scan loses
BAD = 2  # the view whose image goes bad


def ucs_run(scan, out, export, *extra) -> int:
    return main([str(scan), "--model", str(export), "--out", str(out), "--no-progress", "--threads", "1",
                 *map(str, extra)])


def layout_files(out_scan: Path, vid: int) -> list[Path]:
    """Every file the README's output layout gives view ``vid``, its record included."""
    name = f"{vid:08d}"
    files = [out_scan / kind / f"{name}{s}.pfm" for kind in MAPS for s in STAGES]
    return files + [out_scan / "cams" / f"{name}_cam.txt", out_scan / "images" / f"{name}.jpg",
                    out_scan / "preview" / f"{name}.png", out_scan / "records" / f"{name}.json"]


def names(out_scan: Path) -> set[str]:
    """Every file under ``out_scan``, by relative path (the lock, a hidden file, left out)."""
    return {str(p.relative_to(out_scan)) for p in out_scan.rglob("*")
            if p.is_file() and not p.name.startswith(".")}


def content(out_scan: Path) -> dict:
    """Bytes of the per-view outputs (maps, cams, images, previews) and the fused cloud."""
    keep = (".pfm", ".jpg", ".png", ".txt", ".ply")
    return {str(p.relative_to(out_scan)): p.read_bytes() for p in sorted(out_scan.rglob("*"))
            if p.is_file() and p.suffix in keep}


def report_of(out_scan: Path) -> dict:
    return json.loads((out_scan / "report.json").read_text())


def ref_ids(scan: Path) -> list[int]:
    return [ref for ref, _ in read_pair(scan / "pair.txt")]


def users_of(report: dict, vid: int) -> set[int]:
    """The reference views whose outputs were made from view ``vid`` (itself or a source)."""
    return {v["id"] for v in report["views"] if v["id"] == vid or vid in v["sources"]}


def assert_same_as_fresh(out_scan: Path, fresh_scan: Path, extra: set[str] = frozenset()):
    """``out_scan`` holds the files a fresh run wrote, to the byte for the views and the cloud
    (``extra``: files of the user's, which a run leaves alone)."""
    assert names(out_scan) == names(fresh_scan) | set(extra), \
        (sorted(names(out_scan) - names(fresh_scan)), sorted(names(fresh_scan) - names(out_scan)))
    assert {k: v for k, v in content(out_scan).items() if k not in extra} == content(fresh_scan)


@pytest.fixture(scope="module")
def base_scan(tmp_path_factory) -> Path:
    scan = tmp_path_factory.mktemp("mixing-scans") / "scan"
    synthesize(scan, seed=51, views=4, width=WIDTH, height=HEIGHT, cloud=True)
    return scan


@pytest.fixture
def scan(base_scan, tmp_path) -> Path:
    return Path(shutil.copytree(base_scan, tmp_path / "in" / "scan"))


def drop_view(scan: Path, vid: int) -> None:
    """The scan without view ``vid``: its files gone, and from pair.txt as reference and source."""
    (scan / "images" / f"{vid:08d}.jpg").unlink()
    (scan / "cams" / f"{vid:08d}_cam.txt").unlink()
    (scan / "depth_gt" / f"{vid:08d}.pfm").unlink()
    write_pair(scan / "pair.txt", [(r, [(s, w) for s, w in srcs if s != vid])
                                   for r, srcs in read_pair(scan / "pair.txt") if r != vid])


# --------------------------------------------------------------------------------------------
# 1. Views the scan no longer has


@pytest.mark.parametrize("extra", [(), ("--overwrite",)], ids=["rerun", "overwrite"])
def test_a_view_gone_from_the_scan_leaves_nothing_that_a_tool_would_read(extra, scan, base_scan, exported,
                                                                        tmp_path, capsys):
    out = tmp_path / "out" / scan.name
    assert ucs_run(scan, out.parent, exported, "--views", 3, "--fuse") == 0
    assert all(p.is_file() for p in layout_files(out, GONE))
    # The user's own files beside the run's, in its folders and at the top: never the run's to remove.
    mine = {"NOTES.txt", f"depth/{GONE:08d}.txt", f"preview/{GONE:08d}_marked.png", f"records/{GONE:08d}.json.bak"}
    for rel in mine:
        (out / rel).write_text("mine\n")
    drop_view(scan, GONE)
    capsys.readouterr()
    assert ucs_run(scan, out.parent, exported, "--views", 3, "--fuse", *extra) == 0
    err = capsys.readouterr().err
    assert any(f"{GONE:08d}" in line and "no longer in the scan" in line for line in err.splitlines()), err
    assert not any(p.exists() for p in layout_files(out, GONE))
    assert all((out / rel).read_text() == "mine\n" for rel in mine)

    fresh = tmp_path / "fresh" / scan.name
    assert ucs_run(scan, fresh.parent, exported, "--views", 3, "--fuse") == 0
    assert_same_as_fresh(out, fresh, mine)
    assert [v["id"] for v in report_of(out)["views"]] == [v["id"] for v in report_of(fresh)["views"]]
    # Scored against the ground truth of all four views, the two score the same views, alike.
    for run in (out, fresh):
        assert eval_main([str(run), "--gt", str(base_scan)]) == 0
    scored = [json.loads((run / "eval.json").read_text()) for run in (out, fresh)]
    assert [v["id"] for v in scored[0]["views"]] == [v["id"] for v in scored[1]["views"]] == ref_ids(scan)
    assert scored[0]["stages"] == scored[1]["stages"]


# --------------------------------------------------------------------------------------------
# 2. --keep-going: a view that fails


def test_a_view_that_fails_under_keep_going_leaves_nothing_of_an_earlier_run(scan, exported, tmp_path):
    out = tmp_path / "out" / scan.name
    assert ucs_run(scan, out.parent, exported, "--views", 3, "--fuse") == 0
    assert all(p.is_file() for p in layout_files(out, BAD))
    (scan / "images" / f"{BAD:08d}.jpg").write_bytes(
        np.random.default_rng(0).integers(0, 256, 5000, dtype=np.uint8).tobytes())
    # Other options: every view is redone, and view BAD cannot be.
    assert ucs_run(scan, out.parent, exported, "--views", 2, "--fuse", "--keep-going") == 1
    rep = report_of(out)
    assert [f["id"] for f in rep["failed"]] == [BAD]
    assert not any(p.exists() for p in layout_files(out, BAD))
    assert BAD not in [v["id"] for v in rep["views"]]

    fresh = tmp_path / "fresh" / scan.name
    assert ucs_run(scan, fresh.parent, exported, "--views", 2, "--fuse", "--keep-going") == 1
    assert_same_as_fresh(out, fresh)


# --------------------------------------------------------------------------------------------
# 3. --ops


def test_other_ops_redo_every_view(scan, exported, tmp_path):
    out = tmp_path / "out" / scan.name
    assert ucs_run(scan, out.parent, exported, "--views", 3) == 0
    assert ucs_run(scan, out.parent, exported, "--views", 3, "--ops", "reference") == 0
    rep = report_of(out)
    assert rep["ops"] == "reference"
    assert rep["skipped"] == [] and sorted(v["id"] for v in rep["views"]) == ref_ids(scan)
    assert not any(v.get("from_earlier_run") for v in rep["views"])
    fresh = tmp_path / "fresh" / scan.name
    assert ucs_run(scan, fresh.parent, exported, "--views", 3, "--ops", "reference") == 0
    assert_same_as_fresh(out, fresh)
    # The same operators again: every view is done.
    assert ucs_run(scan, out.parent, exported, "--views", 3, "--ops", "reference") == 0
    assert report_of(out)["skipped"] == ref_ids(scan)


# --------------------------------------------------------------------------------------------
# 4. An input replaced during the run


@pytest.mark.parametrize("when", ["while-read", "after-read"])
def test_an_input_replaced_during_the_run_is_recorded_as_it_was_read(when, scan, base_scan, exported, tmp_path,
                                                                     monkeypatch):
    """A view's image is replaced by another photo while the run reads it, or after it was read
    (as the first view is computed): the records must not say the views were made from the new
    photo, so the next run redoes exactly the views made from that view."""
    pairs = read_pair(scan / "pair.txt")
    # A view that not every view reads (--views 3: the first two sources), so that "exactly" means something.
    vid = next(v for v in ref_ids(scan) if len({r for r, srcs in pairs if v in [r, *(s for s, _ in srcs[:2])]})
               < len(pairs))
    target = scan / "images" / f"{vid:08d}.jpg"
    replacement = base_scan / "images" / f"{(vid + 1) % len(pairs):08d}.jpg"
    replaced = []

    def replace():
        if not replaced:
            shutil.copyfile(replacement, target)
            replaced.append(True)

    if when == "while-read":
        original = run_module.load_view_input

        def load_then_replace(scan_, vid_, *args, **kwargs):
            view = original(scan_, vid_, *args, **kwargs)
            if vid_ == vid:
                replace()
            return view

        monkeypatch.setattr(run_module, "load_view_input", load_then_replace)
    else:
        original = run_module._guarded_view

        def replace_then_run(*args, **kwargs):
            replace()
            return original(*args, **kwargs)

        monkeypatch.setattr(run_module, "_guarded_view", replace_then_run)
    out = tmp_path / "out" / scan.name
    assert ucs_run(scan, out.parent, exported, "--views", 3) == 0
    monkeypatch.undo()
    assert replaced and target.read_bytes() == replacement.read_bytes()
    stale = users_of(report_of(out), vid)
    assert 0 < len(stale) < len(ref_ids(scan)), f"every view reads view {vid}: the test could not tell them apart"

    assert ucs_run(scan, out.parent, exported, "--views", 3) == 0
    assert sorted(report_of(out)["skipped"]) == sorted(set(ref_ids(scan)) - stale)
    fresh = tmp_path / "fresh" / scan.name
    assert ucs_run(scan, fresh.parent, exported, "--views", 3) == 0
    assert_same_as_fresh(out, fresh)


# --------------------------------------------------------------------------------------------
# 5, 6. The scan's products: fused.ply, eval.json, report.html


def evaluate(out_scan: Path, scan: Path) -> dict:
    assert eval_main([str(out_scan), "--gt", str(scan), "--points", str(scan / "gt_points.ply")]) == 0
    return json.loads((out_scan / "eval.json").read_text())


def test_eval_json_goes_when_the_cloud_it_describes_changes(scan, exported, tmp_path):
    out = tmp_path / "out" / scan.name
    args = ("--views", 3, "--fuse")
    assert ucs_run(scan, out.parent, exported, *args) == 0
    evaluate(out, scan)
    # Nothing changed: the metrics still describe the maps and the cloud, and stay.
    cloud = (out / "fused.ply").read_bytes()
    assert ucs_run(scan, out.parent, exported, *args) == 0
    assert (out / "fused.ply").read_bytes() == cloud and (out / "eval.json").is_file()

    # Another fusion threshold: another cloud, which the metrics do not describe.
    assert ucs_run(scan, out.parent, exported, *args, "--fuse-confidence", 0.9) == 0
    assert (out / "fused.ply").read_bytes() != cloud, "the option changed nothing: the test would be vacuous"
    fresh = tmp_path / "fresh" / scan.name
    assert ucs_run(scan, fresh.parent, exported, *args, "--fuse-confidence", 0.9) == 0
    assert_same_as_fresh(out, fresh)
    assert not (out / "eval.json").exists()

    # pair.txt checks fewer sources (the network's own sources unchanged: every view is done), so
    # fusion keeps other points.
    evaluate(out, scan)
    cloud = (out / "fused.ply").read_bytes()
    write_pair(scan / "pair.txt", [(r, srcs[:2]) for r, srcs in read_pair(scan / "pair.txt")])
    assert ucs_run(scan, out.parent, exported, *args, "--fuse-confidence", 0.9) == 0
    assert report_of(out)["skipped"] == ref_ids(scan)
    assert (out / "fused.ply").read_bytes() != cloud, "fusion checked the same sources: the test would be vacuous"
    shutil.rmtree(fresh)
    assert ucs_run(scan, fresh.parent, exported, *args, "--fuse-confidence", 0.9) == 0
    assert_same_as_fresh(out, fresh)


def test_a_run_that_does_not_fuse_leaves_no_cloud_of_an_earlier_run(scan, exported, tmp_path):
    out = tmp_path / "out" / scan.name
    assert ucs_run(scan, out.parent, exported, "--views", 3, "--fuse") == 0
    evaluate(out, scan)
    assert ucs_run(scan, out.parent, exported, "--views", 3) == 0
    assert "fusion" not in report_of(out)
    assert not (out / "fused.ply").exists() and not (out / "eval.json").exists()
    fresh = tmp_path / "fresh" / scan.name
    assert ucs_run(scan, fresh.parent, exported, "--views", 3) == 0
    assert_same_as_fresh(out, fresh)


@pytest.mark.parametrize("killed_at", ["report.json", "report.html"])
def test_a_run_killed_while_writing_its_products_leaves_no_page_or_report_of_an_earlier_run(
        killed_at, scan, exported, tmp_path, monkeypatch):
    """Stopped (as by SIGKILL: nothing cleans up) as it writes a report, after the new cloud: no
    report that is there describes another cloud than the one beside it."""
    out = tmp_path / "out" / scan.name
    assert ucs_run(scan, out.parent, exported, "--views", 3, "--fuse") == 0
    old = {name: (out / name).read_bytes() for name in ("report.json", "report.html")}

    def killed(*args, **kwargs):
        raise KeyboardInterrupt

    module = {"report.json": report_module, "report.html": html_report}[killed_at]
    # The writers are looked up by name as they are called (report.REPORT_WRITERS).
    monkeypatch.setattr(module, {"report.json": "write_json_report", "report.html": "write_html_report"}[killed_at],
                        killed)
    assert ucs_run(scan, out.parent, exported, "--views", 3, "--fuse") != 0
    monkeypatch.undo()
    assert (out / "fused.ply").is_file()  # this run's, written before its reports
    for name, data in old.items():
        assert not ((out / name).is_file() and (out / name).read_bytes() == data), f"{name} of the earlier run"
    if (out / "report.json").is_file():
        points = len(read_ply(out / "fused.ply").points)
        assert report_of(out)["fusion"]["points"] == points


@pytest.mark.parametrize("toggled", ["on", "off"])
def test_toggling_colmap_output_alone_keeps_the_evaluation_and_replaces_only_the_workspace(
        toggled, scan, exported, tmp_path):
    """The maps and the fusion unchanged: eval.json (of those maps and that cloud) stays, and the
    output is what a fresh run with the second options writes, with that eval.json beside it."""
    out = tmp_path / "out" / scan.name
    first, second = ((), ("--colmap-output",)) if toggled == "on" else (("--colmap-output",), ())
    args = ("--views", 3, "--fuse")
    assert ucs_run(scan, out.parent, exported, *args, *first) == 0
    assert (out / "colmap").is_dir() == (toggled == "off")
    evaluate(out, scan)
    evaluation = (out / "eval.json").read_bytes()
    assert ucs_run(scan, out.parent, exported, *args, *second) == 0
    assert report_of(out)["skipped"] == ref_ids(scan)  # the views were not redone
    assert (out / "eval.json").read_bytes() == evaluation
    assert (out / "colmap").is_dir() == (toggled == "on")
    fresh = tmp_path / "fresh" / scan.name
    assert ucs_run(scan, fresh.parent, exported, *args, *second) == 0
    fusion_txt = "colmap/stereo/FUSION.txt"  # it names the workspace's own path
    if toggled == "on":
        assert ((out / fusion_txt).read_text().replace(str(out.parent), "OUT")
                == (fresh / fusion_txt).read_text().replace(str(fresh.parent), "OUT"))
        (out / fusion_txt).write_bytes((fresh / fusion_txt).read_bytes())
    assert_same_as_fresh(out, fresh, extra={"eval.json"})
    html = (out / "report.html").read_text()
    assert "stage3" in html or "stage 3" in html  # the page shows the kept evaluation's table
