"""An output scan folder (``OUT/<scan>/``) kept safe: one writer at a time, never an input, no
leftovers of a killed run, no products describing maps that have changed.

Convention: every file in it is written by :mod:`ucsnet_deploy.common.fsutil` under a temporary
name ``.<name>.<random>.tmp`` (directories ``.<name>.<random>.partial``) and renamed, so any such
name found when a run starts belongs to a run that was killed.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import re
import shutil
from pathlib import Path

from ucsnet_deploy.common.errors import UcsError
from ucsnet_deploy.common.options import Option
from ucsnet_deploy.common.fsutil import (STAGED_FILE, TEMPFILE_RANDOM, cannot_write_in, check_replaceable,
                                         clean_stale_directories, missing_folders, overlapping_input,
                                         remove_empty_folders, staged_file_name)

LOCK_NAME = ".ucs-run.lock"
#: The name of the file a run makes to test that it can write (``tempfile``'s random part after it).
WRITE_TEST_PREFIX = ".write-test-"
WRITE_TEST = re.compile(rf"{re.escape(WRITE_TEST_PREFIX)}{TEMPFILE_RANDOM}")
#: Files and folders that describe the scan's views as a whole: stale as soon as any view changes,
#: or the options they were made with (the fusion's, say: ``run.products_identity``).
PRODUCTS = ("fused.ply", "eval.json", "report.json", "report.html", "colmap")
#: The products made with each key of ``run.products_identity`` (beyond the views' maps): a run
#: whose key differs from the earlier run's removes those only. The fusion's go with ``eval.json``
#: (its ``--points`` figures are of the cloud) and the reports (which show both).
PRODUCTS_OF = {"fusion": ("fused.ply", "eval.json", "report.json", "report.html"),
               "colmap_output": ("colmap",)}
#: Where a run keeps its views' records; made before anything else is written, so a folder that
#: has it is an output of ucs-run (one whose first run was killed included).
RECORDS = "records"
#: The names a run writes (or removes) at the top of an output scan folder.
RUN_ENTRIES = frozenset({"depth", "confidence", "interval", "cams", "images", "preview", RECORDS, "input",
                         *PRODUCTS})


def check_no_overlap(scan_root: Path, out_scan: Path, export_dir=None) -> None:
    """Refuse an output folder that is, contains or lies inside the input scan (a run would
    rewrite the scan's own images and cams) or the export ``export_dir`` (the run's files would
    mix into it), and one holding a link to a folder (what is written there lands where it points,
    an input's folder perhaps)."""
    scan_root, out_scan = Path(scan_root).resolve(), Path(out_scan).resolve()
    if overlapping_input(out_scan, {"PATH": scan_root}):
        raise UcsError(Option("out"), f": the output folder {out_scan} would overlap the input scan {scan_root}; "
                       "choose an ", Option("out"), " outside the scan (outputs go to OUT/<scan name>/)")
    if export_dir is not None and overlapping_input(out_scan, {"--model": export_dir}):
        raise UcsError(Option("out"), f": the output folder {out_scan} would overlap the export "
                       f"{Path(export_dir).resolve()} (", Option("export_dir"), "); choose an ", Option("out"),
                       " apart from the export")
    for root, dirs, _ in os.walk(out_scan):  # nothing when it does not exist yet; links are not followed
        for name in dirs:
            if os.path.islink(os.path.join(root, name)):
                raise UcsError(f"{os.path.join(root, name)}: a link to a folder, inside the output scan; ucs-run "
                               "writes only into folders of its own (remove the link or choose another ",
                               Option("out"), ")")


class OutputLock:
    """An exclusive lock on one output folder, held while a run writes into it; the kernel
    releases it when the process ends, however it ends, so a killed run leaves no stale lock.

    By default ucs-run's lock on an output scan (:data:`LOCK_NAME`); another tool names itself
    (``tool``: its lock file is ``.<tool>.lock``) and what the folder is to it (``what``), which
    the refusal of a second writer states. ``lock_file``: the lock file's path instead, for a
    folder replaced as a whole (a lock inside it would go with it): beside it."""

    def __init__(self, out_scan: Path, tool: str = "ucs-run", what: str = "output scan", by: str | None = None,
                 lock_file: Path | None = None):
        # by: the program holding the lock, where another than ``tool`` takes its lock (ucs-eval
        # writing into a run's folder holds ucs-run's), named to a second writer.
        self.tool, self.what, self.by, self.folder = tool, what, by or tool, Path(out_scan)
        self.path = Path(lock_file) if lock_file is not None else \
            self.folder / (LOCK_NAME if tool == "ucs-run" else f".{tool}.lock")
        self._fd = None

    def __enter__(self):
        while True:
            try:
                fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o666)
            except OSError as exc:
                raise UcsError(f"{self.path}: cannot create the run's lock file ({exc.strerror})") from None
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                holder = os.pread(fd, 200, 0).decode("utf-8", "replace").strip() or "another process"
                os.close(fd)
                raise UcsError(f"{self.folder}: another run ({holder}) is writing this {self.what}; "
                               "wait for it to finish or stop it, then run again") from None
            # The holder before us removes the file as it lets go: a lock on a removed file guards
            # nothing, so take the one at the path now.
            try:
                same = os.stat(self.path).st_ino == os.fstat(fd).st_ino
            except FileNotFoundError:
                same = False
            if same:
                break
            os.close(fd)
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{self.by} pid {os.getpid()}".encode(), 0)
        self._fd = fd
        return self

    def __exit__(self, *exc):
        if self._fd is not None:
            with contextlib.suppress(OSError):
                self.path.unlink()
            os.close(self._fd)  # closing releases the lock
            self._fd = None


@contextlib.contextmanager
def lock_in_folder(folder, lock: OutputLock):
    """Make ``folder`` where missing (a file in the way named, not mkdir's "File exists"), hold
    ``lock`` (whose file lies in it) for the block, and take back the folders this made where the
    run left them empty (refused, failed, interrupted: nothing was written)."""
    made = missing_folders(folder)
    try:
        Path(folder).mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise cannot_write_in(Path(folder), exc) from None
    try:
        with lock:
            yield lock
    finally:
        remove_empty_folders(made)


def check_output(out_scan: Path, colmap_output: bool = False) -> None:
    """Refuse, before a run writes or removes anything, an output scan folder that is not its to
    write: one that is not an output of ucs-run (no ``records/``) but holds names a run writes or
    removes (someone's ``images/``, a COLMAP project in ``colmap/``: the run would write into them
    or delete them); with ``colmap_output``, a ``colmap/`` the run could not replace
    (:func:`check_workspace`). Anything else at the top is left as it is; a folder that does not
    exist yet passes."""
    out_scan = Path(out_scan)
    if not out_scan.is_dir():
        return
    if not (out_scan / RECORDS).is_dir():
        taken = sorted(str(p) for p in out_scan.iterdir() if p.name in RUN_ENTRIES)
        if taken:
            shown = ", ".join(taken[:3]) + (f" and {len(taken) - 3} more" if len(taken) > 3 else "")
            raise UcsError(f"{out_scan}: not an output of ucs-run (it has no {RECORDS}/ folder), but it holds {shown}, "
                           "names a run writes: it would write into them or remove them, so the folder is refused "
                           "(choose another ", Option("out"), ", or move those out)")
    if colmap_output:
        check_workspace(out_scan, Option("colmap_output", True), " replaces it")


def claim_output(out_scan: Path, colmap_output: bool = False) -> None:
    """:func:`check_output`, then mark ``out_scan`` as the run's (its ``records/``) before anything
    else is written there. Call it holding the lock."""
    check_output(out_scan, colmap_output)
    try:
        (Path(out_scan) / RECORDS).mkdir(exist_ok=True)
    except OSError as exc:
        raise UcsError(f"{Path(out_scan) / RECORDS}: cannot be created ({exc.strerror})") from None


def check_workspace(out_scan: Path, *why) -> None:
    """Refuse ``OUT/<scan>/colmap/`` where a run must replace or remove it (``why``, parts of a
    message as :class:`~ucsnet_deploy.common.errors.UcsError` takes them, says which) but it is not
    a workspace of ucs-run's, or it holds what the user added (COLMAP's own ``fused.ply``, say):
    those would be deleted with it."""
    from ucsnet_deploy.colmap.dense_output import REPLACE_RULE

    try:
        check_replaceable(Path(out_scan) / "colmap", **REPLACE_RULE)
    except UcsError as exc:
        raise UcsError(f"{exc}; ", *why) from None


def clean_leftovers(out_scan: Path) -> list[Path]:
    """Remove what a killed run left half-written, in the forms the run stages under (the
    module's convention): at the top, temporaries of the names a run writes (:data:`RUN_ENTRIES`),
    its write test, and staged folders (:func:`~ucsnet_deploy.common.fsutil.clean_stale_directories`);
    inside the run's own folders, staged files. Nothing else, and nothing in the user's folders,
    is touched. Call it holding the lock."""
    out_scan = Path(out_scan)
    removed = []
    if not out_scan.is_dir():
        return removed
    top = [staged_file_name(name) for name in RUN_ENTRIES] + [WRITE_TEST]
    for path in out_scan.iterdir():
        if path.is_file() and not path.is_symlink() and any(p.fullmatch(path.name) for p in top):
            path.unlink(missing_ok=True)
            removed.append(path)
    for name in RUN_ENTRIES:
        removed += clean_stale_directories(out_scan / name)
        folder = out_scan / name
        if folder.is_dir() and not folder.is_symlink():
            for path in folder.iterdir():
                if path.is_file() and not path.is_symlink() and STAGED_FILE.fullmatch(path.name):
                    path.unlink(missing_ok=True)
                    removed.append(path)
    return removed


def remove_products(out_scan: Path, names=PRODUCTS) -> None:
    """Remove the scan's products ``names`` (default all: :data:`PRODUCTS`); a ``colmap/``
    holding more than the workspace a run wrote is refused first (:func:`check_workspace`)."""
    if "colmap" in names and (Path(out_scan) / "colmap").exists():
        check_workspace(out_scan, "this run changes the maps or the options it was made with, so it would be removed")
    for name in names:
        path = Path(out_scan) / name
        if path.is_dir():
            shutil.rmtree(path)
        else:
            path.unlink(missing_ok=True)
