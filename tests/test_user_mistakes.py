"""The mistakes a new user makes, each answered by naming what was given for what it is and what
to do instead: one error line, exit code 2, no traceback; a folder of scans says what it skipped."""

from __future__ import annotations

import shutil

import pytest

from hostile_support import run_tool
from ucsnet_deploy.synth.scene import synthesize


@pytest.fixture(scope="module")
def scan(tmp_path_factory):
    root = tmp_path_factory.mktemp("mistakes")
    synthesize(root / "scan", seed=7, views=3, width=160, height=128)
    return root / "scan"


def refused(tool, argv, capsys) -> str:
    rc, out, err = run_tool(tool, argv, capsys)
    lines = err.strip().splitlines()
    assert rc == 2 and lines and lines[-1].startswith("error: "), (rc, out, err)
    assert "Traceback" not in err and "internal error" not in err, err
    return lines[-1]


def test_a_folder_of_photos_given_to_ucs_run_points_to_ucs_colmap(scan, exported, tmp_path, capsys):
    photos = tmp_path / "photos"
    photos.mkdir()
    for i in range(3):
        shutil.copy(next((scan / "images").glob(f"{i:08d}.*")), photos / f"IMG_{i}.JPG")
    line = refused("ucs-run", [photos, "--model", exported, "--out", tmp_path / "out"], capsys)
    assert f"ucs-colmap {photos}" in line and "3 photo(s)" in line, line
    assert not (tmp_path / "out").exists()


def test_an_empty_folder_given_to_ucs_run_says_no_photos(exported, tmp_path, capsys):
    (tmp_path / "empty").mkdir()
    line = refused("ucs-run", [tmp_path / "empty", "--model", exported, "--out", tmp_path / "out"], capsys)
    assert "nor a folder of scans" in line and "ucs-colmap" not in line, line


def test_a_checkpoint_given_as_the_export_says_to_export_it_first(scan, peaked_checkpoint, tmp_path, capsys):
    line = refused("ucs-run", [scan, "--model", peaked_checkpoint, "--out", tmp_path / "out"], capsys)
    assert f"ucs-export {peaked_checkpoint}" in line and "not an export directory" in line, line


@pytest.mark.parametrize("kind", ["export", "folder"])
def test_a_directory_given_to_ucs_export_is_named_for_what_it_is(kind, exported, tmp_path, capsys):
    given = exported if kind == "export" else tmp_path / "some_folder"
    given.mkdir(exist_ok=True)
    line = refused("ucs-export", [given, "--out", tmp_path / "out"], capsys)
    assert str(given) in line and "expected a checkpoint file" in line, line
    assert ("an export directory" in line) == (kind == "export"), line
    assert not (tmp_path / "out").exists()


def test_a_folder_of_scans_says_which_folders_it_skipped(scan, exported, tmp_path, capsys):
    root = tmp_path / "root"
    shutil.copytree(scan, root / "scan")
    (root / "photos").mkdir()
    (root / ".hidden").mkdir()
    rc, _, err = run_tool("ucs-run", [root, "--model", exported, "--out", tmp_path / "out", "--no-progress",
                                      "--threads", "1"], capsys)
    assert rc == 0, err
    notes = [s for s in err.splitlines() if s.startswith("note:") and "skipped" in s]
    assert len(notes) == 1 and str(root / "photos") in notes[0], err  # hidden folders are not said
    assert (tmp_path / "out" / "scan" / "depth").is_dir()


@pytest.mark.parametrize("below", [False, True])
def test_an_output_in_or_at_a_file_names_the_file_for_what_it_is(below, tmp_path, capsys):
    """mkdir says only "File exists" where a folder above the output is a file."""
    afile = tmp_path / "notes.txt"
    afile.write_text("mine\n")
    out = afile / "scan" if below else afile
    line = refused("ucs-synth", [out, "--views", "2", "--size", "64x64"], capsys)
    assert line.startswith(f"error: {afile}: ") and "File exists" not in line, line
    assert "a file, not a folder" in line or "is not a directory" in line, line
    assert afile.read_text() == "mine\n"


@pytest.mark.parametrize("tool, advice", [("ucs-run", "--max-size"), ("ucs-synth", "--size"),
                                          ("ucs-colmap", "see --help")])
def test_out_of_memory_advice_names_options_the_tool_has(tool, advice, monkeypatch, capsys):
    """cli_entry's advice named ucs-run's --max-size for every tool (ucs-synth has none)."""
    import sys

    from ucsnet_deploy.common.errors import cli_entry

    @cli_entry
    def main(argv=None):
        raise MemoryError

    monkeypatch.setattr(sys, "argv", [f"/usr/bin/{tool}"])
    assert main() == 1
    err = capsys.readouterr().err
    assert err.startswith("error: out of memory") and advice in err, err
    if tool != "ucs-run":
        assert "--max-size" not in err, err


@pytest.mark.parametrize("mode", ["--average", "--validate"])
def test_ucs_train_into_a_file_names_it(mode, peaked_checkpoint, tmp_path, capsys):
    afile = tmp_path / "notes.txt"
    afile.write_text("mine\n")
    line = refused("ucs-train", [afile / "run", mode, peaked_checkpoint, peaked_checkpoint], capsys)
    assert f"{afile}: a file, not a folder" in line and "File exists" not in line, line
    assert afile.read_text() == "mine\n"
