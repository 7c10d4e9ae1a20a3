"""``run_scans``: depth, confidence, interval, previews, a fused cloud and a report per scan.

Everything a configuration value decides is read from the export's manifest. Each view's
features are computed once per scan; every file is written atomically, and a view counts as
done only when its record (written last) matches this model and these options, so a rerun after
an interruption redoes exactly the views that were not finished. Nothing of another run is left
mixed in: a view to be redone loses its files before, a view the scan no longer has loses them,
and the scan's products go wherever what they describe (the views, the fusion's options) changes.

This module is the bookkeeping around :func:`~.pipeline.run_view` (the per-view step, which the
bench and the API call too): which views to do, their inputs, their files, the scan's products.
"""

from __future__ import annotations

import dataclasses
import hashlib
import datetime
import json
import os
import re
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from ucsnet_deploy.backends import BackendOptions, open_backend
from ucsnet_deploy.common.errors import ScanError, UcsError
from ucsnet_deploy.common.options import Option
from ucsnet_deploy.common.fsutil import sha256_file, write_text_atomic
from ucsnet_deploy.common.names import MAPS, STAGE_SUFFIXES
from ucsnet_deploy.common.versions import cpu_description, package_versions
from ucsnet_deploy.formats import find_scans, select_sources
from ucsnet_deploy.formats.base import check_view
from ucsnet_deploy.formats.images import DEFAULT_MAX_PIXELS, DEFAULT_MAX_SIZE, load_image, max_size_refusal
from ucsnet_deploy.formats.mvsnet import find_image, read_cam, write_cam
from ucsnet_deploy.formats.pfm import read_pfm, write_pfm
from ucsnet_deploy.formats.ply import write_ply

from .confidence import joint_confidence
from .fusion import FusionSettings, ViewMaps, fuse_views
from .pipeline import (ScanFeatures, Timer, Workspace, check_one_batch, get_ops, load_view_input, prepare_for_size,
                       resized_as_turned, run_view)
from .preview import preview_image, preview_scale, render_scan_previews, write_jpg, write_png
from .outdir import (PRODUCTS, PRODUCTS_OF, WRITE_TEST_PREFIX, OutputLock, check_no_overlap, check_output,
                     claim_output, clean_leftovers, remove_products)
from .report import REPORT_WRITERS, RssSampler, format_summary, peak_rss_mb, summarize, write_reports
from .turns import TURN_RULE, check_turn_sources, fitting_box, turned_size, turns_needed


@dataclasses.dataclass
class RunOptions:
    views: int = 5
    max_width: int = DEFAULT_MAX_SIZE[0]
    max_height: int = DEFAULT_MAX_SIZE[1]
    use_depth_max: bool = False  # the cam file's DEPTH_MAX instead of the published rule
    overwrite: bool = False
    keep_going: bool = False
    fuse: bool = False
    fusion: FusionSettings = dataclasses.field(default_factory=FusionSettings)
    ops: str = "fast"
    progress: bool = True
    max_pixels: int | None = DEFAULT_MAX_PIXELS
    colmap_output: bool = False  # also OUT/<scan>/colmap/: a COLMAP dense workspace of the maps
    turn_sources: str = "auto"  # runtime.turns.TURN_SOURCES: sources turned to the reference's roll

    def __post_init__(self):
        # Refused when made, not when the first view with a rolled source meets it.
        check_turn_sources(self.turn_sources)

    @property
    def max_size(self) -> tuple[int, int]:
        return self.max_width, self.max_height

    def record_key(self) -> dict:
        """The options a view's outputs depend on (a rerun with others redoes the view); ``--ops``
        is among them too, in :func:`run_identity` (the portable graph runs none of ours)."""
        return {"views": self.views, "max_size": [self.max_width, self.max_height],
                "use_depth_max": self.use_depth_max, "turn_sources": self.turn_sources,
                "turn_rule": TURN_RULE if self.turn_sources == "auto" else None}


def view_files(out: Path, vid: int) -> list[Path]:
    name = f"{vid:08d}"
    files = [out / kind / f"{name}{suffix}.pfm" for kind in MAPS for suffix in STAGE_SUFFIXES]
    return files + [out / "cams" / f"{name}_cam.txt", out / "images" / f"{name}.jpg", out / "preview" / f"{name}.png"]


def _record_path(out: Path, vid: int) -> Path:
    return out / "records" / f"{vid:08d}.json"


def _view_name_patterns() -> list[tuple[str, re.Pattern]]:
    """Per folder, the names the layout gives a view's files and its record, for any view id."""
    return [(p.parent.name, re.compile(re.escape(p.name).replace("00000000", r"(\d{8,})")))
            for p in [*view_files(Path(), 0), _record_path(Path(), 0)]]


def output_view_ids(out: Path) -> set[int]:
    """The view ids that files of the output layout in ``out`` are named after: a view's files
    and records, as a run writes them (files of other names, a user's, are not looked at)."""
    ids = set()
    for folder, pattern in _view_name_patterns():
        d = out / folder
        if not d.is_dir() or d.is_symlink():
            continue
        for p in d.iterdir():
            m = pattern.fullmatch(p.name)
            if m and f"{int(m[1]):08d}" == m[1] and (p.is_file() or p.is_symlink()):
                ids.add(int(m[1]))
    return ids


def remove_view(out: Path, vid: int) -> None:
    """View ``vid``'s outputs removed: its record first (a view caught half-removed is never
    "done"), then its files."""
    for p in (_record_path(out, vid), *view_files(out, vid)):
        try:
            p.unlink()
        except (FileNotFoundError, NotADirectoryError):  # nothing of it there (its folder may be a file)
            pass


def _completed_record(out: Path, vid: int, identity: dict, sources=None, inputs=None):
    """The view's record if its outputs are complete and were made with ``identity`` (and, where
    given, all of ``sources``: a view that had to do without a bad source view is not done; and
    from ``inputs``, the fingerprints of the views it read: a view whose image or camera, or one
    of its sources', has changed since is not done)."""
    path = _record_path(out, vid)
    try:
        rec = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(rec, dict) or rec.get("identity") != identity \
            or not all(p.is_file() for p in view_files(out, vid)):
        return None
    if sources is not None and rec.get("view", {}).get("sources") != list(sources):
        return None
    if inputs is not None and (None in inputs.values() or rec.get("inputs") != inputs):
        return None
    return rec


def view_fingerprint(scan, vid: int) -> str | None:
    """What view ``vid`` brings to any view's outputs, as a SHA-256: its image file's bytes and
    its camera as read (poses, intrinsics, depth bounds). None where either cannot be read (the
    run then reads the view, and says what is wrong with it)."""
    try:
        cam = scan.camera(vid)
        h = hashlib.sha256(sha256_file(scan.image_path(vid)).encode())
    except (ScanError, OSError):
        return None
    for a in (cam.extrinsic, cam.intrinsic):
        h.update(np.ascontiguousarray(a, np.float64).tobytes())
    h.update(repr((float(cam.depth_min), float(cam.depth_interval), cam.depth_num,
                   None if cam.depth_max is None else float(cam.depth_max))).encode())
    return h.hexdigest()


def _read_marker(scan, vid: int):
    """What changes when view ``vid``'s image or camera is replaced or rewritten, cheaply (the
    image's inode, size and times; the camera as read); None where either cannot be read."""
    try:
        st = os.stat(scan.image_path(vid))
        cam = scan.camera(vid)
    except (ScanError, OSError):
        return None
    return ((st.st_ino, st.st_size, st.st_mtime_ns, st.st_ctime_ns),
            np.ascontiguousarray(cam.extrinsic, np.float64).tobytes(),
            np.ascontiguousarray(cam.intrinsic, np.float64).tobytes(),
            (cam.depth_min, cam.depth_interval, cam.depth_num, cam.depth_max))


def _check_writable(out: Path):
    try:
        out.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=out, prefix=WRITE_TEST_PREFIX):
            pass
    except OSError as exc:
        raise UcsError(f"{out}: output directory cannot be written ({exc.strerror})") from None


def _progress(total, desc, enabled):
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit="view", disable=None if enabled else True, file=sys.stderr)


def run_identity(backend, options: RunOptions) -> dict:
    """What a view's outputs depend on: the export, the backend as it runs, the operators it runs
    (``--ops``; the portable graph computes warp, variance and hypotheses itself), the options."""
    return {"manifest_sha256": backend.manifest_sha256, "backend": backend.name,
            "providers": list(backend.providers), "precision": backend.precision,
            "ops": "graph" if backend.end_to_end else options.ops, **options.record_key()}


def products_identity(scan, options: RunOptions) -> dict:
    """What the scan's products depend on beyond its views' outputs: the fusion's settings and the
    ranked sources it checks a point against (``fused.ply``, and ``eval.json`` and ``report.html``
    describing it), the COLMAP workspace's threshold; None for a product the run does not make.
    A run whose products would differ removes the earlier ones first."""
    pairs = {f"{entry[0]:08d}": [s for s, _ in entry[1]] for entry in scan.pairs}
    return {"fusion": {**dataclasses.asdict(options.fusion), "pairs": pairs} if options.fuse else None,
            "colmap_output": {"min_confidence": options.fusion.min_confidence, "pairs": pairs}
            if options.colmap_output else None}


class _ScanRun:
    """The state of one scan's run: the views to do, their inputs, what failed, what was noted."""

    def __init__(self, scan, backend, out: Path, options: RunOptions):
        self.scan, self.backend, self.out, self.options = scan, backend, out, options
        self.ops = get_ops(options.ops)
        self.identity = run_identity(backend, options)
        self.notes, self.failed, self.bad_views = [], [], {}
        self.plan = [select_sources(entry, options.views) for entry in scan.pairs]
        # Fingerprints of the views' inputs: as found when planning (to compare with the records),
        # and as they were read (what the records say, so that an input replaced meanwhile is not
        # taken for what the outputs were made from).
        self._fingerprints, self.read_fingerprints = {}, {}
        # Inputs are hashed only for views with a record to compare them with (not on a first run).
        self.todo = [(r, s) for r, s in self.plan
                     if options.overwrite or not _record_path(out, r).is_file()
                     or _completed_record(out, r, self.identity, s, self.inputs_of(r, s)) is None]
        done = {r for r, _ in self.todo}
        self.skipped = [r for r, _ in self.plan if r not in done]
        self.cams, self.images, self.feature_ms = {}, {}, {}
        self.turns = {}  # per reference {source: quarter turns}, planned by load_inputs

    def inputs_of(self, ref, srcs) -> dict:
        """``{view id (str): fingerprint}`` of the views view ``ref``'s outputs are made from."""
        for v in (ref, *srcs):
            if v not in self._fingerprints:
                self._fingerprints[v] = view_fingerprint(self.scan, v)
        return {str(v): self._fingerprints[v] for v in (ref, *srcs)}

    def fail(self, vid, exc):
        if not self.options.keep_going:
            raise exc
        # The run goes on and reports the view failed: nothing of an earlier run's is left of it.
        remove_view(self.out, vid)
        self.bad_views[vid] = str(exc)
        self.failed.append({"id": vid, "error": str(exc)})
        print(f"warning: view {vid:08d} skipped: {exc}", file=sys.stderr)

    def load_inputs(self, features: ScanFeatures, workspace: Workspace | None = None):
        """Read, resize and featurise every view the planned views need, once. This is also where
        bad inputs show. Where this process runs the views (a ``workspace`` is given: not the Ray
        driver), the backend is prepared for each processed size as it first shows and the
        workspace made resident, so that the first view of a size costs what a later one does.

        Views may be of several sizes (photos of two cameras; portrait and landscape files): each
        view is processed at its own size, features are computed per view, and the warp samples
        each source at its own size. Only the portable graph, which takes a reference's views as
        one batch, needs one processed size.

        Views rolled against their reference (or a reference against most of its sources) are
        featurised turned, once per view and turn (:mod:`~ucsnet_deploy.runtime.turns`), planned
        from the cameras before any image is read; a view that runs turned a quarter wherever it
        is used fits ``--max-size`` turned, and one that runs at one turn wherever it is used is
        resized as that turn (:func:`~.pipeline.resized_as_turned`), so that it is processed as its
        upright self. Where
        the backend runs one batch of one size the turns are planned again from the processed
        sizes, each reference's batch checked turned."""
        needed = sorted({v for r, s in self.todo for v in [r, *s]})
        mode = self.options.turn_sources
        self.turns, uses = turns_needed(self.todo, self._extrinsic_or_none, mode)
        one_batch = self.backend.end_to_end
        loaded = {}
        for vid in needed:
            box = fitting_box(self.options.max_size, uses.get(vid, {0}))
            try:
                # Its image's stat and its camera before and after it is read: the same, the
                # fingerprint (hashed once) is what was read; not, the view changed meanwhile, and
                # what was read is unknown (None: never "done").
                before = _read_marker(self.scan, vid)
                fingerprint = self._fingerprints.get(vid) or view_fingerprint(self.scan, vid)
                view = load_view_input(self.scan, vid, box, self.backend.config, self.options.max_pixels)
                changed = before is None or _read_marker(self.scan, vid) != before
                self.read_fingerprints[vid] = None if changed else fingerprint
                if changed and before is not None:
                    self.notes.append(f"view {vid:08d}: its image or camera changed while it was read; "
                                      "the views made from it are redone by the next run")
            except ScanError as exc:
                self.fail(vid, exc)
                continue
            if len(uses.get(vid, {0})) == 1:  # run at one turn wherever it is used: its camera as that turn's
                view = resized_as_turned(view, next(iter(uses[vid])))
            self.cams[vid] = view.camera
            self.images[vid] = np.clip(np.rint(view.image * 255), 0, 255).astype(np.uint8)
            if one_batch:
                loaded[vid] = view
            else:
                self._featurise(features, workspace, vid, view.image, uses.get(vid, {0}))
        if one_batch:
            size_of = lambda v: loaded[v].image.shape[:2] if v in loaded else None  # noqa: E731
            self.turns, uses = turns_needed(self.todo, self._extrinsic_or_none, mode, size_of)
            for ref, srcs in self.todo:
                for src in sorted(srcs):  # one that fits its reference's batch at no turn is a bad input
                    if ref in loaded and src in loaded and src not in self.bad_views:
                        try:
                            check_one_batch([loaded[ref], loaded[src]], turns=[self.turns[ref][ref],
                                                                               self.turns[ref][src]])
                        except ScanError as exc:
                            self.fail(src, exc)
            for vid, view in loaded.items():
                if vid not in self.bad_views:
                    self._featurise(features, workspace, vid, view.image, uses.get(vid, {0}))

    def _featurise(self, features, workspace, vid, image, turns):
        turns = sorted(turns)
        if workspace is not None:  # once per size (prepare_for_size returns at once after)
            for k in turns:
                prepare_for_size(self.backend, self.ops, workspace, turned_size(image.shape[:2], k))
        self.feature_ms[vid] = features.add(vid, image, turns)

    def _extrinsic_or_none(self, vid):
        try:
            return self.scan.camera(vid).extrinsic
        except UcsError:  # said where the view is loaded
            return None

    def view_turns(self, ref, usable) -> list[int]:
        """The quarter turns view ``ref`` and each of its sources ``usable`` run at (as
        :meth:`load_inputs` planned them)."""
        return [self.turns.get(ref, {}).get(v, 0) for v in (ref, *usable)]

    def usable_sources(self, ref, srcs):
        """The sources of ``ref`` that could be read (noted where some could not); None: skip ``ref``."""
        if ref in self.bad_views:
            return None
        usable = [s for s in srcs if s not in self.bad_views]
        if len(usable) < len(srcs):
            self.notes.append(f"view {ref:08d}: sources {[s for s in srcs if s in self.bad_views]} skipped (bad input)")
        if len(usable) < self.options.views - 1:
            self.notes.append(f"view {ref:08d}: {len(usable)} sources used, fewer than --views {self.options.views} asks")
        if not usable:
            where = self.scan.pairs_source or self.scan.root
            self.fail(ref, ScanError(f"{where}: view {ref:08d} has no usable source view"))
            return None
        return usable

    def depth_range(self, ref, usable):
        """The view's depth range by the export's rule, checked with its sources' baselines; None
        (and the failure recorded) where it cannot be right."""
        cam, cfg = self.cams[ref], self.backend.config
        rule = cfg.depth_rule(cam, self.options.use_depth_max)
        depth_range = cfg.depth_range(cam, self.options.use_depth_max)
        try:
            check_view(cam, ref, [(s, self.cams[s]) for s in usable], depth_range, rule,
                       self.scan.pairs_source or self.scan.root)
        except ScanError as exc:
            self.fail(ref, exc)
            return None
        return depth_range

    def write_view(self, ref, stages):
        write_view(self.out, ref, stages, self.cams[ref], self.images[ref])

    def record(self, ref, usable, depth_range, timer: Timer, warm_up: bool, peak_mb: float,
               extra: dict | None = None) -> dict:
        """Write view ``ref``'s record (last, after its files); ``extra``: more facts for its entry
        (who computed it, for a distributed run)."""
        # The portable graph runs features and stages as one: no time of their own exists
        # (None, not 0); its total is the graph's.
        whole = self.backend.end_to_end
        lat = {f"stage{s}": None if whole else
               sum(v for k, v in timer.ms.items() if k.startswith(f"stage{s}.")) for s in (1, 2, 3)}
        lat["features"] = None if whole else self.feature_ms[ref]
        lat["total"] = (lat["features"] or 0.0) + sum(timer.ms.values())
        img = self.images[ref]
        ref_turns, *turns = self.view_turns(ref, usable)
        entry = {"id": ref, "sources": usable, "source_turns": turns, "reference_turns": ref_turns,
                 "size": [int(img.shape[1]), int(img.shape[0])],
                 "depth_range": [float(depth_range[0]), float(depth_range[1])], "latency_ms": lat,
                 "steps_ms": dict(timer.ms), "peak_rss_mb": peak_mb,
                 # The first view a process runs pays lazy compilation (graphs, kernels): a warm-up.
                 "warm_up": warm_up, **(extra or {})}
        # The inputs as they were read (load_inputs), not as they are now.
        inputs = {str(v): self.read_fingerprints.get(v) for v in (ref, *usable)}
        write_text_atomic(_record_path(self.out, ref), json.dumps({"identity": self.identity, "view": entry,
                                                                   "inputs": inputs}))
        return entry


def write_view(out: Path, ref: int, stages, camera, image) -> None:
    """View ``ref``'s files under the output scan folder ``out``: its maps (``stages``: per stage a
    dict of depth, confidence, interval), its cam file, its image (uint8 RGB) and a preview. The
    record is not among them: it is written last, by :meth:`_ScanRun.record`."""
    name = f"{ref:08d}"
    # The record goes first and comes back last: a view caught half-rewritten is never "done".
    _record_path(out, ref).unlink(missing_ok=True)
    for kind in MAPS:
        for s, suffix in enumerate(STAGE_SUFFIXES):
            write_pfm(out / kind / f"{name}{suffix}.pfm", stages[s][kind])
    write_cam(out / "cams" / f"{name}_cam.txt", camera)
    write_jpg(out / "images" / f"{name}.jpg", image)
    # Until the scan is done, a preview on the view's own scale (redrawn on the scan's at the end),
    # with the confidence of all three stages together (runtime/confidence.py).
    depth = stages[2]["depth"]
    confidence = joint_confidence([st["confidence"] for st in stages])
    write_png(out / "preview" / f"{name}.png",
              preview_image(image, depth, confidence, preview_scale([depth], [confidence])))


def _previous_report(out: Path) -> dict:
    """The report of the run before, ``{}`` where there is none to read."""
    try:
        report = json.loads((out / "report.json").read_text())
    except (OSError, ValueError):
        return {}
    return report if isinstance(report, dict) else {}


def _guarded_view(backend, ops, features, ids, cams, depth_range, timer, workspace, turns=None):
    """:func:`run_view`, with a failure inside the backend said in one line naming the export."""
    try:
        return run_view(backend, ops, features, ids, cams, depth_range, timer, workspace=workspace, turns=turns)
    except (UcsError, MemoryError, KeyboardInterrupt):
        raise
    except Exception as exc:  # the backends' runtimes raise their own untyped errors
        first = (str(exc).strip().splitlines() or [type(exc).__name__])[0][:200]
        raise UcsError(f"{backend.export.export_dir}: the {backend.name} backend failed on view {ids[0]:08d} "
                       f"({type(exc).__name__}: {first}); check that the export is complete (ucs-export again) "
                       "and that the machine has the memory for this size (", Option("max_size"), ")") from None


def scan_output(scan, out_root: Path, export_dir=None) -> Path:
    """``OUT/<scan>``, checked: apart from the scan and the export, writable."""
    out = Path(out_root).resolve() / scan.name
    check_no_overlap(scan.root, out, export_dir)
    _check_writable(out)
    return out


def run_scan(scan, backend, out_root: Path, options: RunOptions, command_line=None, log=print) -> dict:
    """Process every reference view of one scan; returns its report (also written as JSON)."""
    out = scan_output(scan, out_root, backend.export.export_dir)
    with OutputLock(out):
        claim_output(out, options.colmap_output)
        clean_leftovers(out)
        return _run_locked(scan, backend, out, options, command_line)


def start_scan(scan, backend, out: Path, options: RunOptions) -> _ScanRun:
    """A scan's run planned, its stale products removed; call it holding the scan's
    :class:`OutputLock`. ``backend``: an opened backend, or what :func:`run_identity` and the
    plan read of one."""
    t_start = time.perf_counter()
    started = datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")
    run = _ScanRun(scan.materialize(out / "input"), backend, out, options)
    run.started, run.t_start = started, t_start
    run.products = products_identity(run.scan, options)
    # Views the scan no longer has: their files would be taken for the scan's (by ucs-eval, say).
    gone = sorted(output_view_ids(out) - {r for r, _ in run.plan})
    # The scan's products describe the views as they were and the options they were made with: a
    # run that changes any view, or runs another model or options, takes them away first (and
    # rebuilds those it is asked for). First of all: a colmap/ it may not remove refuses the run
    # before anything is removed.
    previous = _previous_report(out)
    if run.todo or gone or previous.get("identity") != run.identity or not isinstance(previous.get("products"), dict):
        remove_products(out)
    else:  # the same maps: only the products whose own options changed go (--colmap-output keeps eval.json)
        changed = {k for k in {*previous["products"], *run.products}
                   if previous["products"].get(k) != run.products.get(k)}
        remove_products(out, sorted({name for k in changed for name in PRODUCTS_OF.get(k, PRODUCTS)}))
    for vid in gone:
        remove_view(out, vid)
    if gone:
        note = f"view{'s' * (len(gone) > 1)} {', '.join(f'{v:08d}' for v in gone)}: no longer in the scan, " \
               "outputs removed"
        print(f"note: {out}: {note}", file=sys.stderr)
        run.notes.append(note)
    return run


def _run_locked(scan, backend, out: Path, options: RunOptions, command_line) -> dict:
    run = start_scan(scan, backend, out, options)
    scan = run.scan
    views_report = []
    workspace = Workspace()
    with ScanFeatures(backend, run.ops) as features:
        run.load_inputs(features, workspace)
        bar = _progress(len(run.todo), scan.name, options.progress)
        for ref, srcs in run.todo:
            # Its earlier outputs go before it is redone (the record first): a view that then fails
            # leaves nothing of them; one not reached (the run stopped) keeps them, never "done".
            remove_view(out, ref)
            usable = run.usable_sources(ref, srcs)
            if usable is None:
                bar.update(1)
                continue
            depth_range = run.depth_range(ref, usable)
            if depth_range is None:
                bar.update(1)
                continue
            timer = Timer()
            with RssSampler() as rss:
                stages = _guarded_view(backend, run.ops, features, [ref, *usable], run.cams, depth_range, timer,
                                       workspace, run.view_turns(ref, usable))
            run.write_view(ref, stages)
            # A warm-up: the backend's first view at its size, which compiles for its shapes.
            views_report.append(run.record(ref, usable, depth_range, timer, backend.warm_up, rss.peak_mb))
            bar.update(1)
        bar.close()
    return finish_scan(run, views_report, command_line)


def finish_scan(run: _ScanRun, views_report: list, command_line=None, extra: dict | None = None) -> dict:
    """The end of a scan's run, once its views are done: previews on one scale, the report (the
    views run, ``views_report``, and those of earlier runs), fusion; the reports written.
    ``extra``: more keys for the report."""
    scan, backend, out, options = run.scan, run.backend, run.out, run.options
    # The products rewritten below go first, the page first of all (and it is written last): a run
    # killed on the way never leaves a page or a report beside a cloud they do not describe, nor a
    # cloud of an earlier run's settings beside a run that does not fuse.
    for name in [*reversed(list(REPORT_WRITERS)), "fused.ply"]:
        (out / name).unlink(missing_ok=True)
    # One depth scale for the whole scan's previews, so that a colour is one depth in all of them.
    done = [r for r, _ in run.plan if r not in run.bad_views and _record_path(out, r).is_file()]
    preview_range = render_scan_previews(out, done) if done else None

    # Views done by an earlier run keep their figures in the report.
    for r in run.skipped:
        rec = _completed_record(out, r, run.identity)
        if rec:
            views_report.append({**rec["view"], "from_earlier_run": True})
    views_report.sort(key=lambda v: v["id"])
    turn_note = turns_note([v for v in views_report if not v.get("from_earlier_run")])
    if turn_note:
        run.notes.append(turn_note)
    cfg = backend.config
    report = {
        "scan": scan.name, "path": str(scan.root), "output": str(out), "started": run.started, "identity": run.identity,
        "views": views_report,
        "summary": summarize([v for v in views_report if not v.get("from_earlier_run")]),
        "skipped": run.skipped, "failed": run.failed, "notes": run.notes,
        **backend.describe(),
        # The portable graph computes warp, variance and hypotheses itself: no ops of ours ran.
        "ops": "graph" if backend.end_to_end else run.ops.name, "versions": package_versions(),
        "cpu": cpu_description(),
        "command_line": command_line or sys.argv,
        "export": str(backend.export.export_dir), "manifest_sha256": backend.manifest_sha256,
        "model": {"planes": list(cfg.planes), "interval_scale": cfg.interval_scale, "sampling": cfg.sampling},
        "options": options.record_key(), "products": run.products,
        "preview_depth_range": None if preview_range is None else [float(v) for v in preview_range],
    }
    report["summary"]["peak_rss_mb_process"] = peak_rss_mb()
    if options.fuse:
        report["fusion"] = _fuse(scan, out, run.plan, run.bad_views, options.fusion)
    if options.colmap_output and done:
        from ucsnet_deploy.colmap.dense_output import write_colmap_workspace

        report["colmap_output"] = str(write_colmap_workspace(out, scan, done,
                                                             min_confidence=options.fusion.min_confidence,
                                                             settings=options.fusion))
    report.update(extra or {})
    report["wall_seconds"] = time.perf_counter() - run.t_start
    write_reports(out, report)
    return report


def turns_note(views: list) -> str | None:
    """The report's note on the turns the views run now (``views``: their report entries) ran
    at; None where none was turned."""
    turned = [k for v in views for k in v.get("source_turns", []) if k]
    references = sum(1 for v in views if v.get("reference_turns"))
    if not turned and not references:
        return None
    n = sum(1 for v in views if v.get("reference_turns") or any(v.get("source_turns", [])))
    counts = ", ".join(f"{c} by {what}" for c, what in ((turned.count(k), what) for k, what in
                       ((1, "a quarter turn"), (2, "a half turn"), (3, "three quarters"))) if c)
    their = "their" if references > 1 else "its"
    parts = ([f"sources turned back to their reference's roll: {counts}"] if turned else []) + (
        [f"{references} reference{'s' * (references > 1)} turned to the roll of most of {their} views, "
         f"{their} maps turned back"] if references else [])
    return (f"{n} view{'s' * (n > 1)} ran views rolled against each other turned to one roll ({'; '.join(parts)}; "
            "each record's source_turns and reference_turns say which; --turn-sources off runs every view as stored)")


def _fuse(scan, out: Path, plan, bad_views, settings: FusionSettings) -> dict:
    t = time.perf_counter()
    maps, sources = {}, {}
    for ref, srcs in plan:
        if ref in bad_views or not _record_path(out, ref).is_file():
            continue
        name = f"{ref:08d}"
        cam = read_cam(out / "cams" / f"{name}_cam.txt")
        # The output folder's own image (.jpg from ucs-run, .png from the Node runner).
        # Decoded from its bytes: cv2.imread crashes on a path that is not UTF-8 (OpenCV 5.1).
        img = np.rint(load_image(find_image(out, ref), max_pixels=None) * 255).astype(np.uint8)
        maps[ref] = ViewMaps(read_pfm(out / "depth" / f"{name}.pfm"), read_pfm(out / "confidence" / f"{name}.pfm"),
                             cam.intrinsic, cam.extrinsic, img)
    # Consistency is checked against the scan's ranked sources, more of them than the network used.
    full = {entry[0]: [s for s, _ in entry[1]] for entry in scan.pairs}
    for ref in maps:
        sources[ref] = full.get(ref, [])
    fusion = fuse_views(maps, sources, settings)
    cloud = fusion.cloud
    write_ply(out / "fused.ply", cloud.points, cloud.colours, cloud.normals, cloud.confidence)
    return {"points": len(cloud), "kept_per_view": {f"{k:08d}": v for k, v in fusion.kept.items()},
            "settings": dataclasses.asdict(settings), "seconds": time.perf_counter() - t}


def open_scans(path, options: RunOptions, out_root=None, export_dir=None):
    """``(scans, unopened)``: the scans under ``path``; under --keep-going also those that cannot be
    opened, as ``(path, ScanError)`` (otherwise the first of them raises). With ``out_root``, an
    output that would overlap a scan or the export ``export_dir``, or that is not a run's to write
    (:func:`~.outdir.check_output`), is refused here, before anything is created."""
    unopened, skipped = [], []
    scans = find_scans(path, strict=not options.keep_going, failed=unopened if options.keep_going else None,
                       skipped=skipped)
    for folder in skipped:  # said, so that a scan in the wrong layout is not missed in silence
        print(f"note: {folder}: not a scan (no pair.txt, nor a COLMAP workspace), skipped", file=sys.stderr)
    if out_root is not None:
        for scan in scans:
            check_no_overlap(scan.root, Path(out_root).resolve() / scan.name, export_dir)
            check_output(Path(out_root).resolve() / scan.name, options.colmap_output)
    if options.colmap_output:  # the workspace names its files after views.json's names: checked now
        from ucsnet_deploy.colmap.convert import read_views

        for scan in scans:
            read_views(scan.root)
    if options.fuse:
        for scan in scans:
            check_fusion_sources(scan, options.fusion.min_consistent)
    return scans, unopened


def check_max_size(options: RunOptions, multiple: int) -> None:
    """Refuse a ``max_size`` with a side below the export's size ``multiple``
    (:func:`~ucsnet_deploy.formats.images.max_size_refusal`), before any image is read."""
    why = max_size_refusal(options.max_width, options.max_height, multiple)
    if why:
        raise UcsError(Option("max_size", options.max_size), f": {why}")


def check_fusion_sources(scan, min_consistent: int) -> None:
    """Refuse ``--fuse-min-views`` above the most sources any view of ``scan`` has (its pair.txt
    ranks them; fusion checks a point against all of them): no point could be kept, and the run
    would end in an empty ``fused.ply``."""
    most = max((len(entry[1]) for entry in scan.pairs), default=0)
    if min_consistent > most:
        raise ScanError(Option("fusion.min_consistent", min_consistent), ": a point is kept where that many of its "
                        "view's sources "
                        f"agree, but no view of {scan.root} has more than {most} sources (its pair.txt): expected "
                        f"at most {most}")


def skipped_scan_report(root, exc) -> dict:
    """A scan skipped whole under --keep-going: said, and counted as a failure (its report entry)."""
    print(f"warning: scan {root} skipped: {exc}", file=sys.stderr)
    return {"scan": Path(root).name, "path": str(root), "views": [], "skipped_scan": True,
            "failed": [{"scan": str(root), "error": str(exc)}]}


def run_scans(path, export_dir, out_root, options: RunOptions, backend: str = "auto",
              backend_options: BackendOptions = BackendOptions(), command_line=None, log=print) -> list[dict]:
    """Every scan under ``path`` (one scan, or a root of scans) through the export ``export_dir``
    in backend ``backend`` (a name of the registry in :mod:`ucsnet_deploy.backends`)."""
    scans, unopened = open_scans(path, options, out_root, export_dir)
    opened = open_backend(backend, export_dir, backend_options)
    return run_opened(scans, unopened, opened, out_root, options, command_line, log)


def run_opened(scans, unopened, opened, out_root, options: RunOptions, command_line=None, log=print) -> list[dict]:
    """:func:`run_scans` for scans :func:`open_scans` opened, in a backend already open
    (``opened``; the Python API's model)."""
    check_max_size(options, opened.config.size_multiple)
    if options.ops == "fast":
        from ucsnet_deploy.custom_ops.fast import set_threads

        set_threads(opened.threads)
    out_root = Path(out_root)
    _check_writable(out_root)
    reports = []

    def scan_failed(root, exc):
        reports.append(skipped_scan_report(root, exc))

    for root, exc in unopened:
        scan_failed(root, exc)
    for scan in scans:
        try:
            rep = run_scan(scan, opened, out_root, options, command_line, log)
        except ScanError as exc:
            if not options.keep_going or (len(scans) == 1 and not unopened):
                raise
            scan_failed(scan.root, exc)
            continue
        reports.append(rep)
        log(format_summary(rep))
    return reports
