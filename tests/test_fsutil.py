"""``common.fsutil``: what the atomic writers publish has the modes the umask gives ordinary
files and directories (0644/0755 under umask 022), not the tempfile's private 0600/0700."""

from __future__ import annotations

import os
import shutil
import stat

import pytest

import ucsnet_deploy.common.fsutil as fsutil
from ucsnet_deploy.common.errors import UcsError
from ucsnet_deploy.common.fsutil import (atomic_directory, atomic_path, check_replaceable, current_umask,
                                         write_bytes_atomic,
                                         write_text_atomic)

# (umask, file mode, directory mode): the usual one, the private one, a group-shared one.
UMASKS = [(0o022, 0o644, 0o755), (0o077, 0o600, 0o700), (0o002, 0o664, 0o775)]
IDS = ["022", "077", "002"]


def mode(path) -> int:
    return stat.S_IMODE(os.stat(path).st_mode)


@pytest.fixture(params=UMASKS, ids=IDS)
def umask(request):
    """Run the test under the umask of ``request.param[0]``; yield (file mode, directory mode)."""
    mask, file_mode, dir_mode = request.param
    previous = os.umask(mask)
    try:
        yield file_mode, dir_mode
    finally:
        os.umask(previous)


def _no_proc_status(real_open):
    def fake_open(file, *args, **kwargs):
        if str(file) == "/proc/self/status":
            raise FileNotFoundError(2, "No such file or directory", file)
        return real_open(file, *args, **kwargs)

    return fake_open


@pytest.mark.parametrize("source", ["proc", "fallback"])
@pytest.mark.parametrize("mask", [0o022, 0o077, 0o002, 0o027])
def test_current_umask_is_the_umask_and_leaves_it_unchanged(monkeypatch, source, mask):
    if source == "fallback":
        monkeypatch.setattr(fsutil, "open", _no_proc_status(open), raising=False)
    previous = os.umask(mask)
    try:
        assert current_umask() == mask
        assert os.umask(mask) == mask, "current_umask changed the umask"
    finally:
        os.umask(previous)


def test_write_bytes_and_text_atomic_files_follow_the_umask(tmp_path, umask):
    file_mode, _ = umask
    write_bytes_atomic(tmp_path / "a.bin", b"\x00\x01")
    write_text_atomic(tmp_path / "b.txt", "text\n")
    assert mode(tmp_path / "a.bin") == file_mode
    assert mode(tmp_path / "b.txt") == file_mode


def test_atomic_path_file_follows_the_umask_whatever_the_writer_left(tmp_path, umask):
    file_mode, _ = umask
    executable = tmp_path / "tool.sh"
    executable.write_text("#!/bin/sh\n")
    executable.chmod(0o700)
    with atomic_path(tmp_path / "plain.txt") as tmp:
        tmp.write_text("written in place")
    with atomic_path(tmp_path / "copied.sh") as tmp:
        shutil.copy(executable, tmp)  # copies the source's 0700 onto the temporary
    assert mode(tmp_path / "plain.txt") == file_mode
    assert mode(tmp_path / "copied.sh") == file_mode


def test_atomic_path_creates_missing_parents_with_the_umask_modes(tmp_path, umask):
    file_mode, dir_mode = umask
    write_text_atomic(tmp_path / "a" / "b" / "c.txt", "x")
    assert mode(tmp_path / "a") == mode(tmp_path / "a" / "b") == dir_mode
    assert mode(tmp_path / "a" / "b" / "c.txt") == file_mode


@pytest.mark.parametrize("before", ["nothing", "previous_directory"])
def test_atomic_directory_and_its_files_follow_the_umask(tmp_path, umask, before):
    file_mode, dir_mode = umask
    out = tmp_path / "parent" / "out"
    if before == "previous_directory":
        out.mkdir(parents=True)
        out.chmod(0o700)
        (out / "old.txt").write_text("old")
    with atomic_directory(out) as tmp:
        (tmp / "opened.txt").write_text("by open()")
        write_text_atomic(tmp / "atomic.txt", "by write_text_atomic")
        (tmp / "sub").mkdir()
        write_bytes_atomic(tmp / "sub" / "deep.bin", b"1")
    assert sorted(p.name for p in out.iterdir()) == ["atomic.txt", "opened.txt", "sub"]
    assert mode(out) == dir_mode
    assert mode(out.parent) == dir_mode
    assert mode(out / "sub") == dir_mode
    for f in ("opened.txt", "atomic.txt", "sub/deep.bin"):
        assert mode(out / f) == file_mode, f



def _own_output(out, names):
    out.mkdir()
    for name in names:
        if name.endswith("/"):  # a folder: the user's, whatever its name
            (out / name).mkdir()
            (out / name / "mine.txt").write_text("mine\n")
        else:
            (out / name).write_text("earlier output\n")


@pytest.mark.parametrize("litter", [[], [".DS_Store", "._a.txt"], ["Thumbs.db", "desktop.ini"], [".ds_store"]])
def test_atomic_directory_replaces_a_previous_output_holding_only_its_own_entries(tmp_path, litter):
    out = tmp_path / "out"
    _own_output(out, ["a.txt", "b", *litter])  # what a file browser leaves behind does not count
    with atomic_directory(out, own_entries=("a.txt", "b", "c")) as tmp:
        (tmp / "a.txt").write_text("new\n")
    assert sorted(p.name for p in out.iterdir()) == ["a.txt"]  # no subfolder: no listing either
    assert (out / "a.txt").read_text() == "new\n"


@pytest.mark.parametrize("added", [["NOTES.txt"], [".hidden"], [f"mine{i}" for i in range(7)], [".DS_Store/"]])
def test_atomic_directory_refuses_a_previous_output_the_user_added_to_naming_what_was_added(tmp_path, added):
    out = tmp_path / "out"
    _own_output(out, ["a.txt", *added])
    with pytest.raises(UcsError) as err:
        with atomic_directory(out, own_entries=("a.txt",)) as tmp:
            (tmp / "a.txt").write_text("new\n")
    msg = str(err.value)
    assert str(out) in msg and "not a previous output" in msg
    names = sorted(name.rstrip("/") for name in added)
    assert all(name in msg for name in names[:5])
    assert all(name not in msg for name in names[5:])
    if len(added) > 5:
        assert f"and {len(added) - 5} more" in msg
    assert sorted(p.name for p in out.iterdir()) == sorted(["a.txt", *names])
    assert (out / "a.txt").read_text() == "earlier output\n"
    assert [p.name for p in tmp_path.iterdir()] == ["out"]  # no temporary folder left beside it


def test_a_folder_holding_only_a_file_browsers_litter_counts_as_empty(tmp_path):
    out = tmp_path / "made-in-finder"
    _own_output(out, [".DS_Store"])
    with atomic_directory(out, is_replaceable=lambda p: False, own_entries=()) as tmp:
        (tmp / "a.txt").write_text("new\n")
    assert sorted(p.name for p in out.iterdir()) == ["a.txt"]


def test_a_foreign_name_with_a_line_break_is_shown_escaped_on_the_one_line(tmp_path):
    out = tmp_path / "out"
    _own_output(out, ["a.txt", "evil\nname"])
    with pytest.raises(UcsError) as err:
        check_replaceable(out, own_entries=("a.txt",))
    msg = str(err.value)
    assert "\n" not in msg and "'evil\\nname'" in msg, msg


def _published(out):
    """A folder as :func:`atomic_directory` publishes it for a tool: ``a.txt``, ``images/`` with
    two files and a subfolder, ``sparse/0/``."""
    with atomic_directory(out, own_entries=("a.txt", "images", "sparse")) as tmp:
        (tmp / "a.txt").write_text("new\n")
        (tmp / "images" / "deep").mkdir(parents=True)
        for name in ("00000000.jpg", "00000001.jpg", "deep/x.bin"):
            (tmp / "images" / name).write_bytes(b"own")
        (tmp / "sparse" / "0").mkdir(parents=True)
    assert (out / fsutil.CONTENTS_NAME).is_file()


@pytest.mark.parametrize("added, named", [
    (["images/IMG_0001.JPG"], ["images/IMG_0001.JPG"]),
    (["images/deep/notes.txt"], ["images/deep/notes.txt"]),
    (["images/raw/", "images/raw/a.cr2", "images/raw/b.cr2"], ["images/raw/"]),  # the folder, not its contents
    (["sparse/0/cameras.txt"], ["sparse/0/cameras.txt"]),
])
def test_what_the_user_added_below_the_top_of_a_published_folder_is_refused_by_name(tmp_path, added, named):
    out = tmp_path / "out"
    _published(out)
    for rel in added:
        (out / rel).mkdir() if rel.endswith("/") else (out / rel).write_bytes(b"the user's")
    with pytest.raises(UcsError) as err:
        check_replaceable(out, own_entries=("a.txt", "images", "sparse"))
    msg = str(err.value)
    assert all(n in msg for n in named), msg
    assert "a.cr2" not in msg and "00000000.jpg" not in msg, msg
    assert all((out / rel).exists() for rel in added)


def test_a_published_folder_with_litter_below_its_top_or_files_removed_is_still_replaced(tmp_path):
    out = tmp_path / "out"
    _published(out)
    (out / "images" / ".DS_Store").write_bytes(b"finder")
    (out / "images" / "deep" / "._x.bin").write_bytes(b"finder")
    (out / "images" / "00000001.jpg").unlink()
    with atomic_directory(out, own_entries=("a.txt", "images", "sparse")) as tmp:
        (tmp / "a.txt").write_text("newer\n")
    assert (out / "a.txt").read_text() == "newer\n" and not (out / "images").exists()


@pytest.mark.parametrize("listing", [None, "not json", '{"a": 1}'])
def test_without_a_readable_listing_only_the_top_of_a_folder_is_checked(tmp_path, listing):
    out = tmp_path / "out"
    _published(out)
    (out / "images" / "extra.jpg").write_bytes(b"?")
    if listing is None:
        (out / fsutil.CONTENTS_NAME).unlink()  # an output written before the listing existed
    else:
        (out / fsutil.CONTENTS_NAME).write_text(listing)
    check_replaceable(out, own_entries=("a.txt", "images", "sparse"))
    (out / "NOTES.txt").write_text("mine\n")
    with pytest.raises(UcsError, match="NOTES.txt"):
        check_replaceable(out, own_entries=("a.txt", "images", "sparse"))


def test_only_folders_in_the_form_atomic_directory_stages_are_cleaned_beside_it(tmp_path):
    out = tmp_path / "sy"
    dead = 2 ** 22 + 12345  # above Linux's default pid_max (4194304): no process has it
    staged = tmp_path / f".sy.{dead}.abcd_123.partial"
    staged.mkdir()
    users = [tmp_path / ".sy.20240501.pre-fix.old", tmp_path / ".sy.1.backup.partial", tmp_path / ".sy.old"]
    for folder in users:
        folder.mkdir()
        (folder / "keep.txt").write_text("backup\n")
    with atomic_directory(out) as tmp:
        (tmp / "a.txt").write_text("new\n")
    assert not staged.exists()
    assert all((folder / "keep.txt").read_text() == "backup\n" for folder in users)
    assert sorted(p.name for p in out.iterdir()) == ["a.txt"]  # no user folder was put in its place


def test_without_a_listing_a_tool_s_flat_folders_may_hold_only_its_own_file_names(tmp_path):
    own = {"a.txt": None, "images": r"\d{8}\.jpg", "sparse": None}
    out = tmp_path / "out"
    _published(out)
    (out / fsutil.CONTENTS_NAME).unlink()  # copied with `cp -r out/* elsewhere/`, say
    shutil.rmtree(out / "images" / "deep")
    (out / "images" / ".DS_Store").write_bytes(b"finder")
    (out / "sparse" / "mine.txt").write_text("not checked: sparse has no pattern\n")
    check_replaceable(out, own_entries=own)
    (out / "images" / "IMG_0001.CR2").write_bytes(b"raw")
    (out / "images" / "raw").mkdir()
    with pytest.raises(UcsError) as err:
        check_replaceable(out, own_entries=own)
    assert "images/IMG_0001.CR2, images/raw/" in str(err.value), err.value


def test_a_link_is_not_replaced_by_a_folder_of_its_own(tmp_path):
    real = tmp_path / "real"
    _own_output(real, ["a.txt"])
    link = tmp_path / "site"
    link.symlink_to(real, target_is_directory=True)
    with pytest.raises(UcsError, match="a link"):
        with atomic_directory(link, own_entries=("a.txt",)) as tmp:
            (tmp / "a.txt").write_text("new\n")
    assert link.is_symlink() and (real / "a.txt").read_text() == "earlier output\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["real", "site"]


def test_only_dead_processes_scratch_folders_are_cleaned(tmp_path):
    dead = tmp_path / f".ucs-colmap-{2 ** 22 + 99}-abcd_123"
    alive = tmp_path / f".ucs-colmap-{os.getpid()}-abcd_123"
    users = [tmp_path / ".ucs-colmap-notes", tmp_path / f".ucs-colmap-{2 ** 22 + 99}-my-backup"]
    for folder in (dead, alive, *users):
        folder.mkdir()
        (folder / "x").write_text("x\n")
    assert fsutil.clean_dead_workdirs(tmp_path, ".ucs-colmap-") == [dead]
    assert not dead.exists() and alive.exists() and all(u.exists() for u in users)


def test_a_file_the_user_adds_to_the_previous_output_while_a_run_works_is_kept(tmp_path):
    """The previous output is checked again at the swap: what was added meanwhile would go with it."""
    out = tmp_path / "scan"
    with atomic_directory(out, own_entries={"a.txt"}) as tmp:
        (tmp / "a.txt").write_text("first")
    with pytest.raises(UcsError, match="my_notes.txt"):
        with atomic_directory(out, own_entries={"a.txt"}) as tmp:
            (out / "my_notes.txt").write_text("notes added while the second run works")
            (tmp / "a.txt").write_text("second")
    assert (out / "my_notes.txt").read_text().startswith("notes") and (out / "a.txt").read_text() == "first"
    assert [p.name for p in tmp_path.iterdir()] == ["scan"]  # no staged folder left beside it


def test_published_files_are_synced_to_the_disk_before_their_rename(tmp_path, monkeypatch):
    """After a power cut a published name never shows a file whose data were lost: each file's
    data are synced before the rename that publishes it (a file alone, or a staged folder)."""
    events = []
    real_fsync, real_replace = os.fsync, os.replace

    def fsync(fd):
        events.append(("sync", os.path.basename(os.readlink(f"/proc/self/fd/{fd}"))))
        return real_fsync(fd)

    def replace(src, dst):
        events.append(("rename", os.path.basename(str(dst))))
        return real_replace(src, dst)

    monkeypatch.setattr(os, "fsync", fsync)
    monkeypatch.setattr(os, "replace", replace)
    fsutil.write_text_atomic(tmp_path / "eval.json", "{}")
    assert events[-1] == ("rename", "eval.json") and events[-2][0] == "sync" and events[-2][1].startswith(".eval.json.")
    events.clear()
    with atomic_directory(tmp_path / "d") as tmp:
        (tmp / "f.pfm").write_bytes(b"data")
        (tmp / "sub").mkdir()
        (tmp / "sub" / "g.txt").write_text("more")
    synced = {name for kind, name in events if kind == "sync"}
    assert {"f.pfm", "g.txt"} <= synced and events[-1] == ("rename", "d")
    assert all(kind == "sync" for kind, _ in events[:-1]), events


@pytest.mark.parametrize("where", ["the folder itself", "a folder inside it"])
def test_a_folder_holding_the_current_folder_is_not_replaced(tmp_path, monkeypatch, where):
    """``ucs-synth .``: replacing the folder a shell stands in would leave it in a deleted folder
    (it then lists nothing, and the next run cannot name its own folder)."""
    out = tmp_path / "out"
    (out / "sub").mkdir(parents=True)
    here = out if where == "the folder itself" else out / "sub"
    monkeypatch.chdir(here)
    said = "is the current folder" if where == "the folder itself" else "holds the current folder"
    with pytest.raises(UcsError, match=said):
        check_replaceable(out)
    with pytest.raises(UcsError, match=said):
        with atomic_directory(out) as tmp:
            (tmp / "a").write_text("x")
    assert os.path.samefile(os.getcwd(), here) and (out / "sub").is_dir()  # still where it was
    # A new folder inside the current one is written as before.
    with atomic_directory(here / "new") as tmp:
        (tmp / "a").write_text("x")
    assert (here / "new" / "a").read_text() == "x"


def test_a_folder_that_is_no_previous_output_is_refused_naming_what_it_holds(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    for name in ("notes.txt", "photo.jpg"):
        (out / name).write_text("mine\n")
    with pytest.raises(UcsError) as err:
        check_replaceable(out, is_replaceable=lambda p: False)
    msg = str(err.value)
    assert "not a previous output" in msg and "notes.txt" in msg and "photo.jpg" in msg
    assert sorted(p.name for p in out.iterdir()) == ["notes.txt", "photo.jpg"]
