"""The per-user cache of compiled code (OpenVINO's compiled graphs, numba's kernels) and of checks passed.

A process that finds them there compiles nothing: at 640x480 with 5 views on two cores, the
first view of a process took 2.4-3.4 s against 1.36 s for a later one, compiling them; with the
cache the kernels load in the start-up (0.35-0.39 s) and the first view takes 1.28-1.43 times a
later one.

Where: ``$UCSNET_CACHE_DIR`` if set (set but empty: no cache, everything compiled in every
process), else ``$XDG_CACHE_HOME/ucsnet-deploy``, else ``~/.cache/ucsnet-deploy``; one
sub-folder per kind (``openvino``, ``numba``, and ``checked``: the manifests that passed
``backends.export_dir.check_graph_shapes``). What is cached is keyed by its producers (the
OpenVINO version, graph, shapes and properties; numba's source file and types; the manifest's
sha256 and the checking code), so a stale entry is never used, only left behind; deleting the
folder is always safe. OpenVINO's folder, which grows by a blob (about 1 MB) per graph and image
size, is kept under ``$UCSNET_CACHE_MAX_MB`` (default :data:`DEFAULT_MAX_MB`) by :func:`prune`:
the blobs used least recently go first, and are compiled again where needed.
"""

from __future__ import annotations

import os
from pathlib import Path

ENV_VAR = "UCSNET_CACHE_DIR"
#: The variable that bounds OpenVINO's cache folder, in megabytes (10^6 bytes).
MAX_ENV_VAR = "UCSNET_CACHE_MAX_MB"
#: Its default: two thousand blobs, a few hundred image sizes of four graphs at two precisions.
DEFAULT_MAX_MB = 2000


def cache_root() -> Path | None:
    """The cache's root folder (not created), or None where ``$UCSNET_CACHE_DIR`` is set empty."""
    env = os.environ.get(ENV_VAR)
    if env is not None:
        return Path(env).expanduser() if env.strip() else None
    xdg = os.environ.get("XDG_CACHE_HOME")
    # The XDG base-directory rule: a relative XDG_CACHE_HOME is invalid and ignored.
    base = Path(xdg) if xdg and os.path.isabs(xdg) else Path.home() / ".cache"
    return base / "ucsnet-deploy"


def cache_dir(kind: str) -> Path | None:
    """The folder for ``kind`` (``"openvino"``, ``"numba"``, ``"checked"``), created; None where caching is off
    or the folder cannot be made or named to the compilers (a path that is not UTF-8): then
    everything is compiled in each process, as without a cache."""
    root = cache_root()
    if root is None:
        return None
    path = root / kind
    try:
        str(path).encode("utf-8")  # OpenVINO takes no path that is not UTF-8: no cache, as if off
    except UnicodeEncodeError:
        return None
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError:
        return None
    return path if os.access(path, os.W_OK | os.X_OK) else None


def cached_njit(fn=None, **options):
    """``numba.njit(cache=True, **options)`` with numba's cache in the per-user cache folder
    (``cache_dir("numba")``; numba's own ``NUMBA_CACHE_DIR`` wins where it is set). numba picks
    a function's cache folder when it is decorated, so the folder is set only for that moment
    and no other numba user's cache moves. Use as ``@cached_njit(...)`` or ``cached_njit(fn)``."""
    import numba

    def decorate(f):
        path = None if os.environ.get("NUMBA_CACHE_DIR") else cache_dir("numba")
        before = numba.config.CACHE_DIR
        if path is not None:
            numba.config.CACHE_DIR = str(path)
        try:
            return numba.njit(cache=True, **options)(f)
        finally:
            numba.config.CACHE_DIR = before

    return decorate(fn) if fn is not None else decorate


def max_bytes() -> int:
    """The bound ``$UCSNET_CACHE_MAX_MB`` sets (default :data:`DEFAULT_MAX_MB`), in bytes; a value
    that is not a number of megabytes above 0 is refused, naming the variable."""
    import math

    from ucsnet_deploy.common.errors import UcsError

    raw = os.environ.get(MAX_ENV_VAR)
    if raw is None or not raw.strip():
        return DEFAULT_MAX_MB * 10**6
    try:
        value = float(raw)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value > 0):
        raise UcsError(f"{MAX_ENV_VAR}={raw!r}: expected the most megabytes the cache of compiled graphs may hold, "
                       f"a number above 0 (default {DEFAULT_MAX_MB}); unset it for the default, or set "
                       f"{ENV_VAR}= (empty) to turn the cache off")
    return int(value * 10**6)


def prune(folder: Path, limit: int) -> list[str]:
    """Remove the files of ``folder`` used least recently (the later of their access and
    modification times) until the rest hold at most ``limit`` bytes; the names removed. A file
    another process removes or is writing meanwhile is passed over: the cache is never needed for
    a right answer, only for speed."""
    entries = []
    try:
        with os.scandir(folder) as it:
            for e in it:
                try:
                    if e.is_file(follow_symlinks=False):
                        st = e.stat(follow_symlinks=False)
                        entries.append((max(st.st_atime_ns, st.st_mtime_ns), st.st_size, e.name))
                except OSError:
                    continue
    except OSError:
        return []
    total = sum(size for _, size, _ in entries)
    removed = []
    for _, size, name in sorted(entries):
        if total <= limit:
            break
        try:
            os.unlink(folder / name)
        except OSError:
            continue
        total -= size
        removed.append(name)
    return removed
