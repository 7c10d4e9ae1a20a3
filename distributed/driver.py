"""``run_scans_ray``: :func:`~ucsnet_deploy.runtime.run.run_scans` with the views on Ray workers.

The driver (this process) keeps all the bookkeeping of a local run, from the same functions of
:mod:`ucsnet_deploy.runtime.run`: it locks every output scan, plans which views to do from their
records, reads and checks the inputs, computes the depth ranges, writes each view's record last
(after its files), renders the previews, fuses and writes the reports. The workers
(:class:`~.worker.ViewWorker`) compute: each view's features once per scan (kept in Ray's object
store, read from there by every worker that needs them), then each reference view's stages,
handed out one task at a time to whichever worker is free. A worker that sees ``--out`` writes
its views' files itself; the others send the maps back and the driver writes them.

*Convention*: a failure a worker raises, or a worker that died more than ``--ray-retries``
times on a view, fails that view's whole scan: named, and under ``--keep-going`` the other scans
go on (its finished views keep their records, so a rerun does only the rest).
"""

from __future__ import annotations

import collections
import concurrent.futures
import contextlib
import dataclasses
from pathlib import Path

import numpy as np

from ucsnet_deploy.backends import BackendOptions, backend_class
from ucsnet_deploy.backends.export_dir import ExportInfo, read_export
from ucsnet_deploy.common.errors import ScanError, UcsError
from ucsnet_deploy.common.tables import format_table
from ucsnet_deploy.runtime.outdir import OutputLock, claim_output, clean_leftovers
from ucsnet_deploy.runtime.pipeline import Timer
from ucsnet_deploy.runtime.report import format_summary
from ucsnet_deploy.runtime.run import (RunOptions, _check_writable, _progress, check_max_size, finish_scan, open_scans,
                                       remove_view, scan_output, skipped_scan_report, start_scan)

from ucsnet_deploy.common.versions import usable_cores

from .cluster import DEFAULT_THREADS, WORKER_START_TIMEOUT_S, RayOptions, ray_session, require_ray, worker_slots, worker_threads
from .worker import ViewJob, ViewWorker, WorkerSetup, pack_export, remove_marker, write_marker


@dataclasses.dataclass
class BackendFacts:
    """What the bookkeeping reads of a backend, as the workers opened it: the driver opens none."""

    export: ExportInfo
    config: object  # UCSNetConfig, the export's
    manifest_sha256: str
    name: str
    providers: list
    precision: str
    end_to_end: bool
    description: dict

    def describe(self) -> dict:
        return dict(self.description)


def backend_facts(export: ExportInfo, abouts: list[dict]) -> BackendFacts:
    """The workers' backend, which must be one: a view's record names what ran it."""
    first = abouts[0]
    key = ("name", "providers", "precision", "manifest_sha256")
    for other in abouts[1:]:
        if any(other[k] != first[k] for k in key):
            raise UcsError(f"--ray: the workers on {first['node']} and {other['node']} run the export differently "
                           f"({', '.join(f'{k}={first[k]}' for k in key[:3])} against "
                           f"{', '.join(f'{k}={other[k]}' for k in key[:3])}); give the nodes the same runtimes")
    if first["manifest_sha256"] != export.manifest_sha256:
        raise UcsError(f"{export.export_dir}: the workers opened another export (manifest sha256 "
                       f"{first['manifest_sha256']}, here {export.manifest_sha256})")
    return BackendFacts(export, export.config, export.manifest_sha256, first["name"], first["providers"], first["precision"], first["end_to_end"],
                        first["describe"])


def worker_error(exc: BaseException) -> str:
    """One line for what went wrong on a worker: the worker's own error where Ray carries it."""
    cause = getattr(exc, "cause", None)
    if isinstance(cause, BaseException) and not isinstance(cause, type(exc)):
        exc = cause
    if isinstance(exc, UcsError):
        return str(exc)
    text = str(exc).strip()
    lines = [ln for ln in text.splitlines() if ln.strip() and not ln.startswith((" ", "Traceback"))]
    return f"{type(exc).__name__}: {(lines[-1] if lines else text)[:300]}"


class _Collector:
    """What :meth:`_ScanRun.load_inputs` takes as the scan's features: here each view's image,
    put in the object store for a worker to featurise (with the turns it is needed at).
    Milliseconds come later, from the worker."""

    def __init__(self, ray):
        self.ray, self.images = ray, {}

    def add(self, view_id, image, turns=(0,)):
        self.images[view_id] = (self.ray.put(np.ascontiguousarray(image, np.float32)), tuple(turns))
        return None


class _WorkerStats:
    """Per worker (node, process): views, feature maps, busy seconds, peak memory."""

    def __init__(self):
        self.rows = {}

    def add(self, info: dict, kind: str) -> None:
        key = (info["node"], info["pid"])
        row = self.rows.setdefault(key, {"node": info["node"], "pid": info["pid"], "views": 0, "feature_maps": 0,
                                         "seconds": 0.0, "peak_rss_mb": 0.0})
        row["views" if kind == "view" else "feature_maps"] += 1
        row["seconds"] += info["seconds"]
        row["peak_rss_mb"] = max(row["peak_rss_mb"], info["process_peak_rss_mb"])

    def table(self) -> list[dict]:
        return [dict(r, seconds=round(r["seconds"], 3)) for r in self.rows.values()]


class _ScanJob:
    """One scan on the driver: its run's bookkeeping and what of it is handed out or back."""

    def __init__(self, run, lock):
        self.run, self.lock = run, lock
        self.loaded, self.failed = False, None  # failed: the scan's report entry, once given up
        self.images, self.to_featurise, self.feature_refs = {}, [], {}
        self.features_out = 0  # feature tasks handed out, not back
        self.views = collections.deque()  # (ref, usable, depth_range) not handed out yet
        self.in_flight, self.views_report, self.workers = 0, [], _WorkerStats()

    @property
    def name(self):
        return self.run.scan.name

    def load(self, ray, bar):
        """Read and check the inputs (on the driver, as a local run does), plan the views."""
        run = self.run
        collector = _Collector(ray)
        run.load_inputs(collector)
        self.images = collector.images
        self.to_featurise = sorted(self.images)
        for ref, srcs in run.todo:
            usable = run.usable_sources(ref, srcs)
            depth_range = None if usable is None else run.depth_range(ref, usable)
            if depth_range is None:  # failed (run.fail removed what an earlier run left of it)
                bar.update(1)
                continue
            self.views.append((ref, usable, depth_range))
        self.loaded = True

    def has_work(self) -> bool:
        return self.failed is None and bool(self.to_featurise or self.views)

    def next_task(self):
        if self.failed is not None:
            return None
        if self.to_featurise:
            return "features", self.to_featurise.pop(0)
        if self.views and self.features_out == 0:
            return "view", self.views.popleft()
        return None

    def done(self) -> bool:
        return self.loaded and self.in_flight == 0 and not self.has_work()


def run_scans_ray(path, export_dir, out_root, options: RunOptions, backend: str = "onnxruntime",
                  backend_options: BackendOptions = BackendOptions(), ray_options: RayOptions = RayOptions(),
                  command_line=None, log=print) -> list[dict]:
    """:func:`~ucsnet_deploy.runtime.run.run_scans` on Ray: every scan under ``path`` through the
    export ``export_dir``, its views computed by Ray workers (see the module docstring). Returns the
    reports, one per scan, in the order a local run gives them."""
    require_ray()
    scans, unopened = open_scans(path, options, out_root, export_dir)
    export = read_export(export_dir)
    check_max_size(options, export.config.size_multiple)
    backend_class(backend).check_options(backend_options)
    out_root = Path(out_root).resolve()
    _check_writable(out_root)
    local = ray_options.address == "local"
    threads = worker_threads(ray_options, usable_cores()) if local else int(ray_options.threads or DEFAULT_THREADS)
    skipped = [skipped_scan_report(root, exc) for root, exc in unopened]

    with contextlib.ExitStack() as stack:
        ray = stack.enter_context(ray_session(ray_options, threads))
        slots = worker_slots(ray, threads)
        count = min(ray_options.workers or slots, slots)
        marker = write_marker(out_root) if ray_options.writes == "auto" else None
        stack.callback(remove_marker, marker)
        setup = WorkerSetup(backend, str(Path(export_dir).resolve()), export.manifest_sha256,
                            dataclasses.replace(backend_options, threads=threads), options.ops, marker)
        export_pack = [ray.put(pack_export(export.export_dir))]
        # A worker killed in the middle of a task comes back (a new process, on any node with the
        # cores) and Ray runs the task again there; max_restarts=-1 since a run outlives any count.
        actor_class = ray.remote(ViewWorker).options(num_cpus=threads, max_restarts=-1,
                                                      max_task_retries=ray_options.retries,
                                                      scheduling_strategy="SPREAD")
        actors = [actor_class.remote(setup) for _ in range(count)]
        try:
            abouts = ray.get([a.about.remote(export_pack) for a in actors], timeout=WORKER_START_TIMEOUT_S)
        except ray.exceptions.GetTimeoutError:
            raise UcsError(f"--ray {ray_options.address}: {count} workers of {threads} CPUs did not start within "
                           f"{WORKER_START_TIMEOUT_S:g} s (are the cluster's CPUs taken by other jobs? try fewer "
                           "--workers)") from None
        except ray.exceptions.RayError as exc:  # the workers could not open the export or the backend
            raise UcsError(f"--ray: the workers could not open the export: {worker_error(exc)}") from None
        facts = backend_facts(export, abouts)
        writes = sorted({"workers" if a["writes"] else "driver" for a in abouts})
        ray_report = {"address": ray_options.address, "workers": count, "threads_per_worker": threads,
                      "views_written_by": writes, "retries": ray_options.retries}

        jobs, reports = [], {}
        for scan in scans:
            try:
                out = scan_output(scan, out_root, export_dir)
                lock = stack.enter_context(OutputLock(out))
                claim_output(out, options.colmap_output)
                clean_leftovers(out)
                jobs.append(_ScanJob(start_scan(scan, facts, out, options), lock))
            except ScanError as exc:
                if not options.keep_going:
                    raise
                reports[scan.name] = skipped_scan_report(scan.root, exc)
        # Unwound before the locks are: no worker writes into an output scan no longer locked.
        stack.callback(lambda: [ray.kill(a) for a in actors])
        bar = stack.enter_context(_progress(sum(len(j.run.todo) for j in jobs), "views", options.progress))
        finisher = stack.enter_context(concurrent.futures.ThreadPoolExecutor(max_workers=1))
        loop = _Loop(ray, actors, export_pack, jobs, bar, options, finisher, ray_report, command_line)
        loop.run()
        bar.close()
        for job, fut in loop.finished:
            report = fut.result()
            reports[job.name] = report if job.failed is None else job.failed
            if job.failed is None:
                log(format_summary(report))
        log(format_workers(loop.stats.table(), ray_report))
    return skipped + [reports[s.name] for s in scans if s.name in reports]


class _Loop:
    """Hands the scans' tasks to free workers and takes their results, until all are back."""

    def __init__(self, ray, actors, export_pack, jobs, bar, options, finisher, ray_report, command_line):
        self.ray, self.idle, self.export_pack, self.bar, self.options = ray, list(actors), export_pack, bar, options
        self.pending, self.active = collections.deque(jobs), []
        self.in_flight, self.finished, self.stats = {}, [], _WorkerStats()
        self.finisher, self.ray_report, self.command_line = finisher, ray_report, command_line

    def run(self):
        while True:
            # The next scan's inputs are read once the scans under way have nothing left to hand
            # out: the workers never wait for them, and at most two scans' features are kept.
            while self.pending and not any(j.has_work() for j in self.active):
                job = self.pending.popleft()
                job.load(self.ray, self.bar)  # under --keep-going, bad inputs skip their views, as locally
                self.active.append(job)
            self._hand_out()
            for job in [j for j in self.active if j.done()]:
                self.active.remove(job)
                self._finish(job)
            if not self.in_flight:
                if not self.pending and not self.active:
                    return
                continue
            ready, _ = self.ray.wait(list(self.in_flight), num_returns=1)
            self._take(ready[0])

    def _hand_out(self):
        while self.idle:
            for job in self.active:
                task = job.next_task()
                if task is not None:
                    break
            else:
                return
            actor = self.idle.pop(0)
            kind, what = task
            job.in_flight += 1
            if kind == "features":
                image, turns = job.images.pop(what)
                turns = sorted(set(turns))
                info, *maps = actor.features.options(num_returns=1 + len(turns)).remote(
                    self.export_pack, what, image, turns)
                job.features_out += 1
                self.in_flight[info] = (kind, job, actor, (what, dict(zip(turns, maps))))
            else:
                ref, usable, depth_range = what
                remove_view(job.run.out, ref)  # its earlier files go before it is redone, as in a local run
                ids = [ref, *usable]
                turns = job.run.view_turns(ref, usable)
                view = ViewJob(job.name, ids, {v: job.run.cams[v] for v in ids}, depth_range,
                               [job.feature_refs[v][k] for v, k in zip(ids, turns)],
                               [self.ray.put(job.run.images[ref])], str(job.run.out), turns,
                               {v: job.run.images[v].shape[:2] for v in ids})
                self.in_flight[actor.run_view.remote(self.export_pack, view)] = (kind, job, actor, what)

    def _take(self, ref):
        kind, job, actor, what = self.in_flight.pop(ref)
        self.idle.append(actor)
        job.in_flight -= 1
        vid = what[0]
        if kind == "features":
            job.features_out -= 1
        try:
            result = self.ray.get(ref)
        except self.ray.exceptions.RayError as exc:  # raised on the worker, or the worker lost for good
            what_failed = f"the features of view {vid:08d}" if kind == "features" else f"view {vid:08d}"
            message = f"{what_failed} failed on a worker: {worker_error(exc)}"
            if not self.options.keep_going:
                raise UcsError(f"scan {job.name}: {message}") from None
            self._fail(job, message)
            return
        self.stats.add(result, kind)
        job.workers.add(result, kind)
        if job.failed is not None:
            return
        if kind == "features":
            job.feature_refs[vid] = what[1]
            job.run.feature_ms[vid] = result["features_ms"]
            return
        ref_id, usable, depth_range = what
        run = job.run
        if not result["written"]:
            run.write_view(ref_id, result["stages"])
        timer = Timer()
        timer.ms = dict(result["steps_ms"])
        worker = {"node": result["node"], "pid": result["pid"], "wrote_files": result["written"],
                  "fetch_ms": result["fetch_ms"], "object_store_bytes": result["bytes"]}
        job.views_report.append(run.record(ref_id, usable, depth_range, timer, result["warm_up"],
                                           result["peak_rss_mb"], extra={"worker": worker}))
        self.bar.update(1)

    def _fail(self, job, message):
        """``job``'s scan given up under --keep-going: said now, its remaining views dropped."""
        if job.failed is None:
            job.failed = skipped_scan_report(job.run.scan.root, UcsError(message))
            self.bar.update(len(job.views))
            job.views.clear()
            job.to_featurise.clear()

    def _finish(self, job):
        """A scan whose tasks are all back: its end (previews, report, fusion) in the background,
        so that the workers go on with the next scan; its lock released after."""
        run = job.run
        extra = {"ray": {**self.ray_report, "workers_of_scan": job.workers.table()}}

        def finish():
            try:
                clean_leftovers(run.out)  # what a worker killed in the middle of a write left
                return finish_scan(run, job.views_report, self.command_line, extra) if job.failed is None else None
            finally:
                job.lock.__exit__(None, None, None)
                job.feature_refs.clear()

        self.finished.append((job, self.finisher.submit(finish)))


def format_workers(rows: list[dict], ray_report: dict) -> str:
    """The run's workers as ``ucs-run --ray`` prints them: node, process, views, time, peak memory."""
    lines = [f"ray {ray_report['address']}: {ray_report['workers']} workers x {ray_report['threads_per_worker']} "
             f"threads; views written by the {' and the '.join(ray_report['views_written_by'])}"]
    if rows:
        lines.append(format_table(["node", "pid", "views", "feature maps", "seconds", "peak RSS MB"],
                                  [(f"worker {i}", [r["node"], str(r["pid"]), str(r["views"]), str(r["feature_maps"]),
                                                    f"{r['seconds']:.1f}", f"{r['peak_rss_mb']:.0f}"])
                                   for i, r in enumerate(rows)], indent="  "))
    return "\n".join(lines)
