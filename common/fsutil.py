"""Atomic writes: nothing this toolkit writes is ever left half-written.

*Convention*: what these functions publish has the modes an ordinary ``open``/``mkdir`` would
give it, ``0o666 & ~umask`` for a file and ``0o777 & ~umask`` for a directory (``0644``/``0755``
under the usual umask ``022``), not the ``0600``/``0700`` of the ``tempfile`` entries they are
staged in: outputs are meant to be shared like any other file the user writes.
"""

from __future__ import annotations

import contextlib
import errno
import glob
import hashlib
import json
import os
import re
import shutil
import tempfile
from pathlib import Path

from .errors import UcsError


def current_umask() -> int:
    """The process's umask, read without changing it where Linux shows it (``/proc/self/status``,
    Linux 4.7+); elsewhere set and restored, which another thread could observe in between."""
    try:
        with open("/proc/self/status", encoding="ascii") as f:
            for line in f:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    mask = os.umask(0o077)  # restrictive meanwhile: what another thread creates is private, not open
    os.umask(mask)
    return mask


def _chmod_as_created(path: Path, mode: int) -> None:
    """Give ``path`` the mode ``open``/``mkdir`` would have: ``mode`` (0o666, 0o777) less the umask."""
    os.chmod(path, mode & ~current_umask())


def cannot_write_in(folder: Path, exc: OSError) -> UcsError:
    """The error for a ``folder`` that cannot be made or written in; where a folder above it is a
    file (``mkdir`` says only "File exists"), that file named for what it is."""
    for p in (folder, *folder.parents):
        if p.exists():
            if not p.is_dir():
                inside = "" if p == folder else f", so {folder} cannot be made in it"
                return UcsError(f"{p}: a file, not a folder{inside}; expected a folder to write into")
            break
    return UcsError(f"{folder}: cannot write here ({exc.strerror or exc})")


def sync_file(path) -> None:
    """Flush ``path``'s data to the disk (before a rename publishes it: after a power cut the new
    name never shows a file whose data were lost). A file system that cannot sync is left be."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    except OSError as exc:
        if exc.errno not in (errno.EINVAL, errno.ENOTSUP, errno.EROFS):
            raise
    finally:
        os.close(fd)


def _sync_tree(root: Path) -> None:
    """:func:`sync_file` every regular file below ``root`` (a staged folder, before its swap)."""
    for folder, _, files in os.walk(root):
        for name in files:
            p = os.path.join(folder, name)
            if os.path.isfile(p) and not os.path.islink(p):
                sync_file(p)


@contextlib.contextmanager
def atomic_path(path):
    """Yield a temporary path beside ``path``; rename it onto ``path`` only on success.

    The file published has mode ``0o666 & ~umask`` whatever the writer left on the temporary.
    """
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    except OSError as exc:
        raise cannot_write_in(path.parent, exc) from None
    os.close(fd)
    tmp = Path(tmp)
    try:
        yield tmp
        _chmod_as_created(tmp, 0o666)
        sync_file(tmp)
        os.replace(tmp, path)
    except OSError as exc:
        with contextlib.suppress(OSError):
            tmp.unlink()
        # Named by the file meant, not its temporary; nothing was published under that name.
        hint = "; free space and run again (what is complete is kept)" if exc.errno == errno.ENOSPC else ""
        raise UcsError(f"{path}: cannot be written ({exc.strerror or exc}){hint}") from None
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise


def write_bytes_atomic(path, data: bytes) -> None:
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)


def write_text_atomic(path, text: str) -> None:
    write_bytes_atomic(path, text.encode("utf-8"))


def check_file_writable(out, name: str, what: str = "the output") -> None:
    """Refuse, before any work, a file that could not be written as a whole: a directory,
    something other than a file (a FIFO, a device), or a path under a file or in a folder that
    cannot be written. ``name``: how the message names it (``--json FILE``); ``what``: what is
    to be written there (``the metrics``)."""
    out = Path(out)
    if out.is_dir():
        raise UcsError(f"{name}: a directory; expected the path of a file to write {what} to")
    if os.path.lexists(out) and not out.is_symlink() and not out.is_file():
        raise UcsError(f"{name}: not a regular file; expected the path of a file to write {what} to "
                       "(it is replaced as a whole)")
    parent = out.absolute().parent
    while not os.path.lexists(parent) and parent != parent.parent:
        parent = parent.parent
    if not parent.is_dir():
        raise UcsError(f"{name}: {parent} is not a directory; expected the folder of the file to write {what} to")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise UcsError(f"{name}: the folder {parent} cannot be written (permission denied); choose another path")


def overlapping_input(out, inputs: dict):
    """The first ``(flag, path)`` of ``inputs`` (flag: a path or a list of paths; None skipped) that
    ``out`` is, holds or lies inside, symlinks followed; None when every input is apart from it."""
    o = Path(out).resolve()
    for flag, paths in inputs.items():
        for p in ([paths] if isinstance(paths, (str, os.PathLike)) else paths or ()):
            r = Path(p).resolve()
            if o == r or r.is_relative_to(o) or o.is_relative_to(r):
                return flag, Path(p)
    return None


def check_apart(out, inputs: dict, out_name: str | None = None) -> None:
    """Refuse an output (file or folder, ``out_name`` its flag) that is, holds or lies inside one of
    ``inputs`` (``{flag: path or paths}``): writing it, or replacing it as a whole, would change
    or delete that input."""
    hit = overlapping_input(out, inputs)
    if hit is not None:
        flag, p = hit
        name = f"{out_name} {out}" if out_name else str(out)
        raise UcsError(f"{name}: overlaps the input {flag} {p} (the same path, inside it, or holding it); "
                       "inputs are never written over: choose an output apart from every input")


#: What a file browser leaves in a folder it shows (Finder, Explorer), lower case: not the user's
#: work, so it does not keep a previous output from being replaced.
BROWSER_LITTER = frozenset({".ds_store", "thumbs.db", "desktop.ini"})


def _is_litter(p: Path) -> bool:
    return (p.name.lower() in BROWSER_LITTER or p.name.startswith("._")) and p.is_file() and not p.is_symlink()


#: The list of what :func:`atomic_directory` published, inside the folder it published: a later
#: replacement checks every entry below the top against it, not only the names at the top.
CONTENTS_NAME = ".ucs-contents.json"


def _tree(root: Path) -> list[str]:
    """Every entry under ``root`` (links not followed) as a relative POSIX path, folders with a
    trailing ``/``, sorted; :data:`CONTENTS_NAME` at the top left out."""
    found = []
    for base, dirs, files in os.walk(root):
        rel = Path(base).relative_to(root)
        found += [f"{(rel / d).as_posix()}/" for d in dirs]
        found += [(rel / f).as_posix() for f in files if not (rel == Path(".") and f == CONTENTS_NAME)]
    return sorted(found)


def _listed(path: Path) -> set[str] | None:
    """The entries :data:`CONTENTS_NAME` lists, or None without a readable one (an output older
    than the listing: only its top is checked)."""
    try:
        listed = json.loads((path / CONTENTS_NAME).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return set(listed) if isinstance(listed, list) and all(isinstance(e, str) for e in listed) else None


def foreign_entries(path, own_entries) -> list[str]:
    """What the folder ``path`` holds that the caller did not write, sorted: the names at its top
    that are not the caller's own (``own_entries``: the names it writes, or a test of an entry, a
    :class:`Path`, that says so), and, below those, each entry the listing of the publishing
    :func:`atomic_directory` (:data:`CONTENTS_NAME`) lacks, as a relative path (a folder not
    listed is named, not its contents). Where there is no listing (an output older than it, or
    copied without its hidden files) and ``own_entries`` is a dict, each of its values that is a
    pattern names the files a flat folder of that name may hold: any other entry in it is
    foreign. A file browser's litter (:data:`BROWSER_LITTER`, macOS ``._*`` files) is not
    counted, at any depth."""
    path = Path(path)
    own = own_entries if callable(own_entries) else (lambda p, names=frozenset(own_entries): p.name in names)
    foreign = [p.name for p in path.iterdir() if not own(p) and not _is_litter(p) and p.name != CONTENTS_NAME]
    listed = _listed(path)
    if listed is None and isinstance(own_entries, dict):  # no list: the flat folders' names are checked
        for name, pattern in own_entries.items():
            folder = path / name
            if pattern is None or not folder.is_dir() or folder.is_symlink():
                continue
            foreign += [f"{name}/{p.name}" + ("/" if p.is_dir() else "") for p in folder.iterdir()
                        if not _is_litter(p) and not (p.is_file() and re.fullmatch(pattern, p.name))]
    if listed is not None:
        unlisted_dirs = []
        for rel in _tree(path):
            top = rel.split("/", 1)[0]
            if "/" not in rel.rstrip("/") or top in foreign or rel in listed or _is_litter(path / rel):
                continue
            if any(rel.startswith(d) for d in unlisted_dirs):
                continue
            if rel.endswith("/"):
                unlisted_dirs.append(rel)
            foreign.append(rel)
    return sorted(foreign)


def missing_folders(path) -> list[Path]:
    """``path`` and its ancestors that do not exist yet, deepest first: what a ``mkdir(parents=True)``
    of it makes, for :func:`remove_empty_folders` to take back where nothing was put in them
    (``..`` collapsed as a shell reads it)."""
    path = Path(os.path.abspath(path))
    return [p for p in (path, *path.parents) if not p.exists() and not p.is_symlink()]


def remove_empty_folders(folders) -> None:
    """Remove ``folders`` (deepest first, as :func:`missing_folders` lists them) while they are
    empty: stop at the first that is not (something was written there) or is gone."""
    for folder in folders:
        try:
            os.rmdir(folder)
        except OSError:
            return


def shown_names(names, most: int = 5) -> str:
    """Entry names for a message: the first ``most``, unprintable ones as ``ascii()`` writes them."""
    names = [n if n.isprintable() else ascii(n) for n in names]
    return ", ".join(names[:most]) + (f" and {len(names) - most} more" if len(names) > most else "")


def check_replaceable(path, is_replaceable=lambda p: True, own_entries=None) -> None:
    """Refuse, before any work, the folder ``path`` that :func:`atomic_directory` would refuse to
    replace: a file, or a non-empty folder that ``is_replaceable`` does not take for a previous
    output or that holds names beyond ``own_entries`` (the user's notes, files another tool put
    there: replacing the folder would delete them)."""
    path = Path(os.path.abspath(path))  # 'out/..' is the folder above out, as a shell reads it
    if path.is_symlink():  # replacing it would put a folder where the link was, and leave its target
        raise UcsError(f"{path}: a link (to {os.readlink(path)}); give the folder itself, not a link to it")
    if path.exists() and not path.is_dir():
        raise UcsError(f"{path}: exists and is not a directory")
    try:
        here = Path.cwd().resolve()
    except OSError:  # the working folder was removed: nothing to keep it from
        here = None
    if here is not None and path.exists() and (here == path.resolve() or path.resolve() in here.parents):
        what = "is the current folder" if here == path.resolve() else f"holds the current folder ({here})"
        raise UcsError(f"{path}: {what}; the output is written as a new folder that replaces it as a whole, which "
                       "would leave this shell in a deleted folder; give a folder's name in it (e.g. ./out) or "
                       "run from elsewhere")
    if not path.exists() or all(_is_litter(p) for p in path.iterdir()):
        return
    if not is_replaceable(path):
        shown = shown_names(sorted(p.name for p in path.iterdir() if not _is_litter(p)))
        raise UcsError(f"{path}: exists, is not empty ({shown}) and is not a previous output; refusing to replace "
                       "it (choose a new folder, or empty this one)")
    foreign = foreign_entries(path, own_entries) if own_entries is not None else []
    if foreign:
        shown = shown_names(foreign)
        raise UcsError(f"{path}: holds {shown}, which this tool does not write, so it is not a previous output "
                       "to replace; refusing to replace it (move those out, or choose another folder)")


@contextlib.contextmanager
def atomic_directory(path, is_replaceable=lambda p: True, inputs: dict | None = None, own_entries=None):
    """Yield a fresh temporary directory; on success it replaces ``path`` as a whole.

    A failure (or interruption) at any point leaves either the previous ``path`` untouched or,
    where there was none, nothing. ``is_replaceable(path)`` guards against replacing a
    directory that is not ours to replace. The directory published has mode
    ``0o777 & ~umask``; what the caller creates inside it keeps the modes it was created with.
    ``inputs`` (``{flag: path or paths}``): what the caller reads; refused when ``path`` is, holds or
    lies inside one of them (see :func:`check_apart`), since replacing ``path`` would delete it.
    ``own_entries``: the names the caller writes at the top of ``path``; a previous output holding
    anything else is refused, naming it (:func:`check_replaceable`, which a tool also calls before
    its work). With ``own_entries``, a folder published with subfolders lists what it holds
    (:data:`CONTENTS_NAME`), so that what is added below the top is found too.
    """
    if inputs:
        check_apart(path, inputs)
    path = Path(os.path.abspath(path))
    check_replaceable(path, is_replaceable, own_entries)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        clean_stale_directories(path)
        # The writer's pid in the name tells a later run which leftovers belong to a dead process.
        tmp = Path(tempfile.mkdtemp(prefix=f".{path.name}.{os.getpid()}.", suffix=".partial", dir=path.parent))
    except OSError as exc:
        raise cannot_write_in(path.parent, exc) from None
    try:
        yield tmp
        try:
            tree = _tree(tmp) if own_entries is not None else []  # a tool's output, which it may replace
            if any(rel.endswith("/") for rel in tree):  # only a folder with subfolders needs the list
                (tmp / CONTENTS_NAME).write_text(json.dumps(tree, indent=0) + "\n", encoding="utf-8")
        except OSError as exc:
            raise UcsError(f"{path}: cannot be written ({exc.strerror or exc})") from None
        _chmod_as_created(tmp, 0o777)
        _sync_tree(tmp)
        # Again at the swap: what was added to the previous output while this one was made (the
        # user's notes) would go with it.
        check_replaceable(path, is_replaceable, own_entries)
        old = None
        if path.exists():
            old = Path(tempfile.mkdtemp(prefix=f".{path.name}.{os.getpid()}.", suffix=".old", dir=path.parent))
            os.rmdir(old)
            os.replace(path, old)
        os.replace(tmp, path)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


#: The random part ``tempfile`` puts in the names it makes: eight of ``[a-z0-9_]``.
TEMPFILE_RANDOM = r"[a-z0-9_]{8}"


def staged_file_name(name: str) -> re.Pattern:
    """The names :func:`atomic_path` stages a file ``name`` under: ``.<name>.<random>.tmp``."""
    return re.compile(rf"\.{re.escape(name)}\.{TEMPFILE_RANDOM}\.tmp")


#: Any file :func:`atomic_path` staged, whatever its name.
STAGED_FILE = re.compile(rf"\..+\.{TEMPFILE_RANDOM}\.tmp")


def _staged_directory(name: str) -> re.Pattern:
    """The names :func:`atomic_directory` stages (and moves aside) a folder ``name`` under:
    ``.<name>.<pid>.<random>.partial`` and ``.old``; nothing else (a user's ``.name.2024.old``)."""
    return re.compile(rf"\.{re.escape(name)}\.(\d+)\.{TEMPFILE_RANDOM}\.(partial|old)")


def clean_stale_directories(path) -> list[Path]:
    """Remove what a killed :func:`atomic_directory` of ``path`` left beside it: ``.partial``
    folders of dead writers; a ``.old`` folder (the previous ``path``, moved aside just before the
    new one took its place) is put back where the new one never arrived, else removed. Only names
    in the form it stages under are touched."""
    path = Path(path)
    done = []
    staged = _staged_directory(path.name)
    for entry in path.parent.glob(f".{glob.escape(path.name)}.*"):
        m = staged.fullmatch(entry.name)
        if m is None or not entry.is_dir() or entry.is_symlink():
            continue
        pid, kind = int(m.group(1)), m.group(2)
        if _pid_alive(pid) and pid != os.getpid():
            continue
        if kind == "old" and not path.exists():
            os.replace(entry, path)
        else:
            shutil.rmtree(entry, ignore_errors=True)
        done.append(entry)
    return done


def clean_dead_workdirs(parent, prefix: str) -> list[Path]:
    """Remove the folders ``<prefix><pid>-<random>`` in ``parent`` (what ``tempfile`` makes with
    that prefix and a pid) whose process is gone: a killed run's scratch. Nothing else."""
    pattern = re.compile(rf"{re.escape(prefix)}(\d+)-{TEMPFILE_RANDOM}")
    done = []
    try:
        entries = list(Path(parent).iterdir())
    except OSError:
        return done
    for entry in entries:
        m = pattern.fullmatch(entry.name)
        if m is None or entry.is_symlink() or not entry.is_dir():
            continue
        pid = int(m.group(1))
        if pid == os.getpid() or _pid_alive(pid):
            continue
        shutil.rmtree(entry, ignore_errors=True)
        done.append(entry)
    return done


def sha256_file(path, chunk: int = 1 << 20) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(chunk), b""):
            h.update(block)
    return h.hexdigest()
