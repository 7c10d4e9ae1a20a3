"""``run_scans``: depth, confidence, interval, previews, a fused cloud and a report per scan.

Everything a configuration value decides is read from the export's manifest. Each view's
features are computed once per scan; every file is written atomically, and a view counts as
done only when its record (written last) matches this model and these options, so a rerun after
an interruption redoes exactly the views that were not finished.
"""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

from ucsnet_deploy.common.errors import ScanError, UcsError
from ucsnet_deploy.common.fsutil import write_text_atomic

from ucsnet_deploy.formats import find_scans, select_sources
from ucsnet_deploy.formats.images import load_image, resize_for_network
from ucsnet_deploy.formats.mvsnet import read_cam, write_cam
from ucsnet_deploy.formats.pfm import read_pfm, write_pfm
from ucsnet_deploy.formats.ply import write_ply

from .fusion import FusionSettings, ViewMaps, fuse_views
from .pipeline import Timer, Workspace, get_ops, infer_view
from .preview import preview_image, write_jpg, write_png
from .report import format_table, package_versions, peak_rss_mb, reset_peak_rss, summarize

MAPS = ("depth", "confidence", "interval")


@dataclasses.dataclass
class RunOptions:
    views: int = 5
    max_width: int = 1600
    max_height: int = 1184
    use_depth_max: bool = False  # the cam file's DEPTH_MAX instead of the published rule
    overwrite: bool = False
    keep_going: bool = False
    fuse: bool = False
    fusion: FusionSettings = dataclasses.field(default_factory=FusionSettings)
    ops: str = "fast"
    progress: bool = True

    def record_key(self) -> dict:
        """The options a view's outputs depend on (a rerun with others redoes the view)."""
        return {"views": self.views, "max_size": [self.max_width, self.max_height],
                "use_depth_max": self.use_depth_max}


def view_files(out: Path, vid: int) -> list[Path]:
    name = f"{vid:08d}"
    files = []
    for kind in MAPS:
        files += [out / kind / f"{name}.pfm", out / kind / f"{name}_stage1.pfm", out / kind / f"{name}_stage2.pfm"]
    return files + [out / "cams" / f"{name}_cam.txt", out / "images" / f"{name}.jpg", out / "preview" / f"{name}.png"]


def _record_path(out: Path, vid: int) -> Path:
    return out / "records" / f"{vid:08d}.json"


def _completed_record(out: Path, vid: int, identity: dict, sources=None):
    """The view's record if its outputs are complete and were made with ``identity`` (and, where
    given, all of ``sources``: a view that had to do without a bad source view is not done)."""
    path = _record_path(out, vid)
    try:
        rec = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    if rec.get("identity") != identity or not all(p.is_file() for p in view_files(out, vid)):
        return None
    if sources is not None and rec.get("view", {}).get("sources") != list(sources):
        return None
    return rec


class _FeatureStore:
    """Each view's three feature maps, computed once per scan; spilled to disk past a budget."""

    def __init__(self, budget_bytes=2 << 30):
        self.budget, self.used, self.maps, self._dir = budget_bytes, 0, {}, None

    def put(self, vid, feats):
        size = sum(f.nbytes for f in feats)
        if self.used + size > self.budget:
            if self._dir is None:
                self._dir = tempfile.mkdtemp(prefix="ucs-features-")
            stored = []
            for s, f in enumerate(feats):
                # A map prepared by the ops (not an ndarray) keeps its array in ``data``.
                arr = f if isinstance(f, np.ndarray) else f.data
                mm = np.lib.format.open_memmap(os.path.join(self._dir, f"{vid}_{s}.npy"), "w+", arr.dtype, arr.shape)
                mm[...] = arr
                stored.append(mm if isinstance(f, np.ndarray) else type(f)(mm))
            feats = stored
        else:
            self.used += size
        self.maps[vid] = feats

    def stage(self, s, vids):
        return [self.maps[v][s] for v in vids]

    def close(self):
        self.maps.clear()
        if self._dir:
            shutil.rmtree(self._dir, ignore_errors=True)


def _check_writable(out: Path):
    try:
        out.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=out, prefix=".write-test-"):
            pass
    except OSError as exc:
        raise UcsError(f"{out}: output directory cannot be written ({exc.strerror})") from None


def _progress(total, desc, enabled):
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit="view", disable=None if enabled else True, file=sys.stderr)


def run_scan(scan, graphs, out_root: Path, options: RunOptions, command_line=None, log=print) -> dict:
    """Process every reference view of one scan; returns its report (also written as JSON)."""
    cfg = graphs.config
    ops = get_ops(options.ops)
    out = Path(out_root) / scan.name
    _check_writable(out)
    identity = {"manifest_sha256": graphs.manifest_sha256, "backend": graphs.backend,
                "providers": list(graphs.providers),
                "precision": graphs.precision, **options.record_key()}
    notes, failed = [], []
    bad_views = {}

    def fail(vid, exc):
        if not options.keep_going:
            raise exc
        bad_views[vid] = str(exc)
        failed.append({"id": vid, "error": str(exc)})
        print(f"warning: view {vid:08d} skipped: {exc}", file=sys.stderr)

    plan = [select_sources(entry, options.views) for entry in scan.pairs]
    todo = [(r, s) for r, s in plan if options.overwrite or _completed_record(out, r, identity, s) is None]
    todo_ids = {r for r, _ in todo}
    skipped = [r for r, _ in plan if r not in todo_ids]
    needed = sorted({v for r, s in todo for v in [r, *s]})

    # Read, resize and featurise every needed view once. This is also where bad inputs show.
    cams, images, feature_ms = {}, {}, {}
    store = _FeatureStore()
    workspace = Workspace()
    first_size = None
    try:
        for vid in needed:
            try:
                cam = scan.camera(vid)
                path = scan.image_path(vid)
                img = load_image(path)
                size = (img.shape[1], img.shape[0])
                if first_size is None:
                    first_size = (size, path)
                elif size != first_size[0]:
                    raise ScanError(f"{path}: image is {size[0]}x{size[1]}, but {first_size[1]} is "
                                    f"{first_size[0][0]}x{first_size[0][1]}; all views of a scan must be the same size")
                img, K = resize_for_network(img, cam.intrinsic, options.max_width, options.max_height,
                                                    cfg.size_multiple, source=path)
            except ScanError as exc:
                fail(vid, exc)
                continue
            t = time.perf_counter()
            feats = graphs.features(np.ascontiguousarray(img.transpose(2, 0, 1)[None]))
            feature_ms[vid] = (time.perf_counter() - t) * 1e3
            prepare = (lambda f: f) if getattr(graphs, "end_to_end", False) else ops.prepare_features
            store.put(vid, [prepare(f[0]) for f in feats])
            cams[vid] = dataclasses.replace(cam, intrinsic=K)
            images[vid] = np.clip(np.rint(img * 255), 0, 255).astype(np.uint8)

        views_report = []
        bar = _progress(len(todo), scan.name, options.progress)
        for ref, srcs in todo:
            if ref in bad_views:
                bar.update(1)
                continue
            usable = [s for s in srcs if s not in bad_views]
            if len(usable) < len(srcs):
                notes.append(f"view {ref:08d}: sources {[s for s in srcs if s in bad_views]} skipped (bad input)")
            if len(usable) < options.views - 1:
                notes.append(f"view {ref:08d}: {len(usable)} sources used, fewer than --views {options.views} asks")
            if not usable:
                fail(ref, ScanError(f"{scan.root / 'pair.txt'}: view {ref:08d} has no usable source view"))
                bar.update(1)
                continue
            vids = [ref, *usable]
            cam = cams[ref]
            dmin = cam.depth_min
            if options.use_depth_max and cam.depth_max is not None:
                dmax = cam.depth_max
            else:
                dmax = cam.depth_min + cfg.depth_interval_factor * cam.depth_interval
            reset_peak_rss()
            timer = Timer()
            K = np.stack([cams[v].intrinsic for v in vids])
            E = np.stack([cams[v].extrinsic for v in vids])
            if getattr(graphs, "end_to_end", False):  # the portable graph: features inside, per view
                stages = graphs.infer_view(store.stage(0, vids), K, E, dmin, dmax, timer)
            else:
                feats = [store.stage(s, vids) for s in range(3)]  # views, not copies
                stages = infer_view(graphs, ops, feats, range(len(vids)), K, E, dmin, dmax, timer,
                                    workspace=workspace)
                del feats
            name = f"{ref:08d}"
            for kind in MAPS:
                write_pfm(out / kind / f"{name}.pfm", stages[2][kind])
                for s in (0, 1):
                    write_pfm(out / kind / f"{name}_stage{s + 1}.pfm", stages[s][kind])
            write_cam(out / "cams" / f"{name}_cam.txt", cam)
            write_jpg(out / "images" / f"{name}.jpg", images[ref])
            write_png(out / "preview" / f"{name}.png", preview_image(stages[2]["depth"], stages[2]["confidence"]))
            # The portable graph runs features and stages as one: no time of their own exists
            # (None, not 0); its total is the graph's.
            whole = getattr(graphs, "end_to_end", False)
            lat = {f"stage{s}": None if whole else
                   sum(v for k, v in timer.ms.items() if k.startswith(f"stage{s}.")) for s in (1, 2, 3)}
            lat["features"] = None if whole else feature_ms[ref]
            lat["total"] = (lat["features"] or 0.0) + sum(timer.ms.values())
            entry = {"id": ref, "sources": usable, "size": [int(images[ref].shape[1]), int(images[ref].shape[0])],
                     "depth_range": [float(dmin), float(dmax)], "latency_ms": lat,
                     "steps_ms": dict(timer.ms), "peak_rss_mb": peak_rss_mb()}
            write_text_atomic(_record_path(out, ref), json.dumps({"identity": identity, "view": entry}))
            views_report.append(entry)
            bar.update(1)
        bar.close()
    finally:
        store.close()

    # Views done by an earlier run keep their figures in the report.
    for r in skipped:
        rec = _completed_record(out, r, identity)
        if rec:
            views_report.append({**rec["view"], "from_earlier_run": True})
    views_report.sort(key=lambda v: v["id"])
    report = {
        "scan": scan.name, "path": str(scan.root), "views": views_report,
        "summary": summarize([v for v in views_report if not v.get("from_earlier_run")]),
        "skipped": skipped, "failed": failed, "notes": notes,
        "backend": graphs.backend, "providers": list(graphs.providers), "threads": graphs.threads,
        "precision": graphs.precision, "keep_buffers": getattr(graphs, "keep_buffers", None),
        "ops": ops.name, "versions": package_versions(), "command_line": command_line or sys.argv,
        "export": str(graphs.export_dir), "manifest_sha256": graphs.manifest_sha256,
        "model": {"planes": list(cfg.planes), "interval_scale": cfg.interval_scale, "sampling": cfg.sampling},
        "options": options.record_key(),
    }
    report["summary"]["peak_rss_mb_process"] = peak_rss_mb()
    if options.fuse:
        report["fusion"] = _fuse(scan, out, plan, bad_views, options.fusion)
    write_text_atomic(out / "report.json", json.dumps(report, indent=2) + "\n")
    return report


def _fuse(scan, out: Path, plan, bad_views, settings: FusionSettings) -> dict:
    t = time.perf_counter()
    maps, sources = {}, {}
    for ref, srcs in plan:
        if ref in bad_views or not _record_path(out, ref).is_file():
            continue
        name = f"{ref:08d}"
        cam = read_cam(out / "cams" / f"{name}_cam.txt")
        img = cv2.cvtColor(cv2.imread(str(out / "images" / f"{name}.jpg")), cv2.COLOR_BGR2RGB)
        maps[ref] = ViewMaps(read_pfm(out / "depth" / f"{name}.pfm"),
                             read_pfm(out / "confidence" / f"{name}.pfm"),
                             cam.intrinsic, cam.extrinsic, img)
    # Consistency is checked against pair.txt's sources, more of them than the network used.
    full = {entry[0]: [s for s, _ in entry[1]] for entry in scan.pairs}
    for ref in maps:
        sources[ref] = full.get(ref, [])
    points, colours, kept = fuse_views(maps, sources, settings)
    write_ply(out / "fused.ply", points, colours)
    return {"points": int(len(points)), "kept_per_view": {f"{k:08d}": v for k, v in kept.items()},
            "settings": dataclasses.asdict(settings), "seconds": time.perf_counter() - t}


def run_scans(path, export_dir, out_root, options: RunOptions, threads=None, providers=None,
              backend="onnxruntime", precision="fp32", command_line=None, log=print,
              portable: bool = False, keep_buffers: bool = False) -> list[dict]:
    """Every scan under ``path`` (one scan, or a root of scans) through the export ``export_dir``.

    ``portable``: run the export's ``ucsnet.onnx`` (``ucs-export --portable``) end to end per
    reference view instead of the split graphs and custom operators (onnxruntime, fp32).
    """
    unopened = []
    scans = find_scans(path, strict=not options.keep_going, failed=unopened if options.keep_going else None)
    from .graphs import open_graphs

    if portable:
        from .portable import open_portable

        if keep_buffers:
            raise UcsError("--keep-buffers: applies to the split graphs on the openvino backend, not --portable")

        graphs = open_portable(export_dir, backend, providers=providers, threads=threads, precision=precision)
    else:
        graphs = open_graphs(export_dir, backend, providers=providers, threads=threads, precision=precision,
                             keep_buffers=keep_buffers)
    if options.ops == "fast":
        from ucsnet_deploy.custom_ops.fast import set_threads

        set_threads(graphs.threads)
    out_root = Path(out_root)
    _check_writable(out_root)
    reports = []

    def scan_failed(root, exc):
        """A scan skipped whole under --keep-going: said, and counted as a failure."""
        print(f"warning: scan {root} skipped: {exc}", file=sys.stderr)
        reports.append({"scan": Path(root).name, "path": str(root), "views": [], "skipped_scan": True,
                        "failed": [{"scan": str(root), "error": str(exc)}]})

    for root, exc in unopened:
        scan_failed(root, exc)
    for scan in scans:
        try:
            rep = run_scan(scan, graphs, out_root, options, command_line, log)
        except ScanError as exc:
            if not options.keep_going or (len(scans) == 1 and not unopened):
                raise
            scan_failed(scan.root, exc)
            continue
        reports.append(rep)
        log(format_table(scan.name, rep))
        if rep.get("notes"):
            log("  notes: " + "; ".join(rep["notes"]))
        if rep.get("fusion"):
            log(f"  fused.ply: {rep['fusion']['points']} points")
    return reports
