"""ucs-synth against what a user may do: scans ucs-run must take whatever their shape, and two
runs into one OUT."""

from __future__ import annotations

import json
import os
import signal

import numpy as np

from hostile_support import Child, assert_one_line_error
from ucsnet_deploy.formats import open_scan
from ucsnet_deploy.formats.pfm import read_pfm
from ucsnet_deploy.synth import cli as synth_cli
from ucsnet_deploy.synth.scene import PUBLISHED, render_scene


def test_ucs_run_runs_every_view_of_a_tall_narrow_scan(exported, tmp_path, capsys):
    """``ucs-synth X --family street --size 40x320 --views 3 --seed 5`` exited 0, then ucs-run
    refused view 0's cam file as an ambiguous depth line (exit 2). Now ucs-run runs every view,
    over the range the scan was made with, which covers the view's ground-truth depths."""
    from ucsnet_deploy.runtime.cli import main as run_main

    scan = tmp_path / "x"
    assert synth_cli.main([str(scan), "--family", "street", "--size", "40x320", "--views", "3", "--seed", "5"]) == 0
    capsys.readouterr()
    rc = run_main([str(scan), "--model", str(exported), "--out", str(tmp_path / "out"), "--threads", "1",
                   "--views", "3", "--no-progress"])
    err = capsys.readouterr().err
    assert rc == 0, err
    report = json.loads((tmp_path / "out" / "x" / "report.json").read_text())
    views = {v["id"]: v for v in report["views"]}
    assert sorted(views) == [0, 1, 2], err
    s = open_scan(scan)
    for vid, view in views.items():
        cam = s.camera(vid)
        assert tuple(view["depth_range"]) == PUBLISHED.depth_range(cam)
        gt = read_pfm(scan / "depth_gt" / f"{vid:08d}.pfm")
        assert view["depth_range"][0] < gt[gt > 0].min() and gt.max() < view["depth_range"][1]


def test_a_second_ucs_synth_into_the_same_out_is_refused_naming_the_run_that_holds_it(tmp_path, capsys):
    """Two runs into one OUT both said "wrote OUT", the second's scene replaced by the first's
    behind its back: the second is now refused at once, naming the first's process, and the first
    publishes its scan."""
    out = tmp_path / "scan"
    argv = [out, "--size", "64x48", "--views", "2", "--format", "png"]
    # Stopped while it writes its staged scan: after rendering, before publishing.
    first = Child("ucs-synth", [*argv, "--seed", "1"], tmp_path / "logs",
                  env={"HOSTILE_AFTER_RE": r"cams/00000000_cam\.txt$", "HOSTILE_AFTER_SIGNAL": "STOP"})
    try:
        assert first.wait_stopped(), first.stderr_so_far()
        capsys.readouterr()
        rc = synth_cli.main([str(a) for a in [*argv, "--seed", "2"]])
        out_text, err = capsys.readouterr()
        assert_one_line_error(rc, err, str(out), f"ucs-synth pid {first.pid}")
        assert "wrote" not in out_text
        os.kill(first.pid, signal.SIGCONT)
        result = first.wait(timeout=120)
    finally:
        if first.poll() is None:
            first.kill()
    assert result.rc == 0, result.stderr
    assert f"wrote {out}" in result.stdout
    # The scan is the first run's (seed 1), and nothing else is left beside it (no lock file).
    expected = render_scene(1, 2, 64, 48)
    assert np.array_equal(read_pfm(out / "depth_gt" / "00000000.pfm"), expected.depths[0])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["logs", "scan"]
    # Once the first run has ended, OUT is free again.
    assert synth_cli.main([str(a) for a in [*argv, "--seed", "2"]]) == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["logs", "scan"]


def test_an_out_spelled_with_dotdot_is_the_folder_a_shell_means_and_leaves_nothing_behind(tmp_path, capsys):
    """``a/new/..`` is ``a``: refused there as a folder holding the user's files, and neither the
    ``new`` folder nor a lock file is left behind."""
    (tmp_path / "a").mkdir()
    (tmp_path / "a" / "notes.txt").write_text("mine")
    rc = synth_cli.main([str(tmp_path / "a" / "new" / ".."), "--size", "64x48", "--views", "2"])
    err = capsys.readouterr().err
    assert_one_line_error(rc, err, str(tmp_path / "a"), "not empty")
    assert sorted(p.name for p in (tmp_path / "a").iterdir()) == ["notes.txt"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a"]
