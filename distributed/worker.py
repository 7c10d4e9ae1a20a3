"""The Ray worker of ``ucs-run --ray``: one opened backend per process, a view per task.

A :class:`ViewWorker` opens the export once per process, at its first task (and again in the new
process when Ray restarts the actor after a crash), and then runs two kinds of task: a view's
features (:meth:`ViewWorker.features`, once per view and scan, kept in Ray's object store for
every worker that needs them) and a reference view's three stages (:meth:`ViewWorker.run_view`).

*Convention*: what a worker returns is what the driver's bookkeeping reads
(:mod:`ucsnet_deploy.runtime.run`): per stage a dict of (h_s, w_s) float32 maps ``depth``,
``confidence``, ``interval`` at the processed size, or nothing where the worker wrote the view's
files itself (it does where it sees the driver's marker file in ``--out``: a shared filesystem).
A view's record is never written here: the driver writes it last, once the files exist.
"""

from __future__ import annotations

import dataclasses
import os
import tempfile
import time
from pathlib import Path

import numpy as np

from ucsnet_deploy.backends import BackendOptions, open_backend
from ucsnet_deploy.common.errors import ExportDirError
from ucsnet_deploy.common.fsutil import atomic_directory, sha256_file, write_text_atomic
from ucsnet_deploy.common.manifest import MANIFEST_NAME
from ucsnet_deploy.common.names import MAPS
from ucsnet_deploy.runtime.pipeline import ScanFeatures, Timer, Workspace, get_ops, prepare_for_size
from ucsnet_deploy.runtime.report import RssSampler, peak_rss_mb
from ucsnet_deploy.runtime.run import _guarded_view, write_view
from ucsnet_deploy.runtime.turns import turned_size

MARKER_PREFIX = ".ucs-ray-"


# --------------------------------------------------------------------------------------------
# Is --out shared? The driver leaves a marker with a random token; a worker that reads the same
# token there (and can write beside it) is on the same filesystem.


def write_marker(out_root: Path) -> tuple[str, str]:
    """The driver's marker in ``out_root``: ``(path, token)``; remove it with :func:`remove_marker`."""
    token = os.urandom(16).hex()
    path = Path(out_root) / f"{MARKER_PREFIX}{token}.marker"
    write_text_atomic(path, token)
    return str(path), token


def remove_marker(marker) -> None:
    if marker is not None:
        Path(marker[0]).unlink(missing_ok=True)


def sees_marker(path, token: str) -> bool:
    """Whether this process reads ``token`` at ``path`` and can create a file beside it."""
    path = Path(path)
    try:
        if path.read_text() != token:
            return False
        with tempfile.NamedTemporaryFile(dir=path.parent, prefix=".write-test-"):
            pass
    except OSError:
        return False
    return True


# --------------------------------------------------------------------------------------------
# The export, shipped to workers that cannot read it at the driver's path (no shared filesystem).


def pack_export(export_dir) -> dict:
    """Every file of the export directory, by relative path (a few MB: graphs and manifest)."""
    root = Path(export_dir)
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*"))
            if p.is_file() and not p.name.startswith(".")}


def local_export(export_dir, manifest_sha256: str, pack_ref) -> Path:
    """The export as this node can open it: the driver's path where it holds the same manifest,
    else the shipped files, unpacked once per node under the temporary folder (by manifest hash)."""
    def same(folder: Path) -> bool:
        try:
            return sha256_file(folder / MANIFEST_NAME) == manifest_sha256
        except OSError:
            return False

    if same(Path(export_dir)):
        return Path(export_dir)
    local = Path(tempfile.gettempdir()) / f"ucsnet-export-{manifest_sha256[:16]}"
    if not same(local):
        import ray

        files = ray.get(pack_ref[0])
        with atomic_directory(local) as tmp:
            for rel, data in files.items():
                (tmp / rel).parent.mkdir(parents=True, exist_ok=True)
                (tmp / rel).write_bytes(data)
        if not same(local):
            raise ExportDirError(f"{local}: the export unpacked here does not match the driver's manifest")
    return local


# --------------------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class WorkerSetup:
    """What every worker is constructed with (and reconstructed with after a crash). The export's
    files come with each task instead (see :meth:`ViewWorker.about`): an actor whose constructor
    arguments live in the object store may not be restartable once they are gone."""

    backend: str
    export_dir: str
    manifest_sha256: str
    options: BackendOptions
    ops: str
    #: The driver's marker ``(path, token)``; None: the driver writes every view.
    marker: tuple | None


@dataclasses.dataclass
class ViewJob:
    """One reference view: ``ids`` (reference first), their cameras of the processed images, the
    depth range; ``features``: ``[ObjectRef]`` per id of its maps at the turns it runs at
    (:meth:`ViewWorker.features`); ``image``: ``[ObjectRef]`` of the reference's uint8 image (for
    the files); ``out``: OUT/<scan>; ``turns``: per id, reference first, the quarter turns it runs
    at; ``sizes``: per id its processed (height, width), as stored."""

    scan: str
    ids: list
    cameras: dict
    depth_range: tuple
    features: list
    image: list
    out: str
    turns: list
    sizes: dict


def _maps_bytes(maps) -> int:
    return int(sum(m.nbytes for m in maps))


class ViewWorker:
    """A Ray actor's body (made remote by the driver, so that this module needs no Ray to import)."""

    def __init__(self, setup: WorkerSetup):
        import ray

        self.setup, self.backend = setup, None
        self.ops = get_ops(setup.ops)
        self.workspace = Workspace()
        self.writes = setup.marker is not None and sees_marker(*setup.marker)
        self.node, self.pid = ray.util.get_node_ip_address(), os.getpid()
        self.restarted = bool(ray.get_runtime_context().was_current_actor_reconstructed)
        self.views = 0

    def _open(self, export_pack):
        """The backend, opened at this process's first task. ``export_pack``: ``[ObjectRef]`` of
        :func:`pack_export`, fetched only where the export is not at the driver's path."""
        if self.backend is None:
            setup = self.setup
            export_dir = local_export(setup.export_dir, setup.manifest_sha256, export_pack)
            self.backend = open_backend(setup.backend, export_dir, setup.options)
            if setup.ops == "fast":
                from ucsnet_deploy.custom_ops.fast import set_threads

                set_threads(self.backend.threads)
        return self.backend

    def about(self, export_pack) -> dict:
        """Who this worker is and what it runs: the facts the driver's report and records need."""
        b = self._open(export_pack)
        return {"node": self.node, "pid": self.pid, "writes": self.writes, "restarted": self.restarted,
                "name": b.name, "providers": list(b.providers), "precision": b.precision,
                "manifest_sha256": b.manifest_sha256, "end_to_end": b.end_to_end, "describe": b.describe()}

    def _stamp(self, t0: float) -> dict:
        return {"node": self.node, "pid": self.pid, "seconds": time.perf_counter() - t0,
                "process_peak_rss_mb": peak_rss_mb()}

    def features(self, export_pack, view_id: int, image: np.ndarray, turns=(0,)):
        """One view's features from its (H, W, 3) float32 image at each of ``turns`` (sorted, as
        the driver asks), in the form the backend reads: ``(info, maps, ...)``, one return per
        turn after ``info`` (the maps stay in the object store, each turn's apart, so that a view
        run fetches only the turn it runs each view at; ``info`` is small)."""
        t0 = time.perf_counter()
        self._open(export_pack)
        turns = sorted(set(turns))
        for k in turns:
            prepare_for_size(self.backend, self.ops, self.workspace, turned_size(image.shape[:2], k))
        with ScanFeatures(self.backend, self.ops, budget_bytes=1 << 62) as holder:
            ms = holder.add(view_id, image, turns)
            maps = [holder.maps[(view_id, k)] for k in turns]
        moved = sum(_maps_bytes(m) for m in maps) + int(image.nbytes)
        return ({**self._stamp(t0), "features_ms": ms, "bytes": moved}, *maps)

    def run_view(self, export_pack, job: ViewJob) -> dict:
        """The three stages of ``job``'s reference view; its files written here where --out is
        shared (then no maps come back)."""
        import ray

        t0 = time.perf_counter()
        self._open(export_pack)
        features = ScanFeatures(self.backend, self.ops)
        features.maps = dict(zip(zip(job.ids, job.turns), ray.get(job.features)))
        features.sizes = dict(job.sizes)
        fetch_ms = (time.perf_counter() - t0) * 1e3
        moved = sum(_maps_bytes(m) for m in features.maps.values())
        timer = Timer()
        with RssSampler() as rss:
            stages = _guarded_view(self.backend, self.ops, features, job.ids, job.cameras, job.depth_range, timer,
                                   self.workspace, job.turns)
        maps = [{k: np.asarray(s[k]) for k in MAPS} for s in stages]
        if self.writes:
            image = ray.get(job.image[0])
            moved += int(image.nbytes)
            write_view(Path(job.out), job.ids[0], maps, job.cameras[job.ids[0]], image)
            maps = None
        else:
            moved += sum(int(a.nbytes) for s in maps for a in s.values())
        warm_up = self.backend.warm_up  # its first view at this size
        self.views += 1
        return {"id": job.ids[0], "stages": maps, "written": maps is None, "steps_ms": dict(timer.ms),
                "peak_rss_mb": rss.peak_mb, "warm_up": warm_up, "fetch_ms": fetch_ms, "bytes": int(moved),
                **self._stamp(t0)}
