"""Latency and memory accounting, the run report and its printed table."""

from __future__ import annotations

import os
import resource
import threading

import numpy as np

from ucsnet_deploy.common.tables import format_table


def peak_rss_mb() -> float:
    """Peak resident memory of this process since it started (the kernel's high-water mark), in MB."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


class RssSampler:
    """The largest resident memory seen while it runs, sampled by a thread every ``interval`` s.

    Per-view peaks used to come from resetting the kernel's high-water mark before each view,
    which also erased the process's true peak (an 8000x6400 scan peaked at 1089 MB while the
    report said 498); the mark is left alone now and each view's peak is sampled instead.
    """

    def __init__(self, interval: float = 0.005):
        self.interval, self.peak_bytes = interval, 0
        self._stop = threading.Event()
        self._page = os.sysconf("SC_PAGE_SIZE") if hasattr(os, "sysconf") else 4096

    def _rss(self) -> int:
        try:
            with open("/proc/self/statm") as f:
                return int(f.read().split()[1]) * self._page
        except OSError:
            return 0

    def _loop(self):
        while not self._stop.is_set():
            self.peak_bytes = max(self.peak_bytes, self._rss())
            self._stop.wait(self.interval)

    def __enter__(self):
        self.peak_bytes = self._rss()
        self._thread = threading.Thread(target=self._loop, daemon=True)
        self._thread.start()
        return self

    def __exit__(self, *exc):
        self._stop.set()
        self._thread.join()
        self.peak_bytes = max(self.peak_bytes, self._rss())

    @property
    def peak_mb(self) -> float:
        return self.peak_bytes / 2**20


LATENCY_KEYS = ("features", "stage1", "stage2", "stage3", "total")


def summarize(views: list[dict]) -> dict:
    """Totals and means over the views that ran."""
    done = [v for v in views if "latency_ms" in v]
    if not done:
        return {"views": 0}
    # A step a backend does not time on its own (None: the portable graph's stages) stays None.
    lat = {k: [v["latency_ms"][k] for v in done if v["latency_ms"].get(k) is not None] for k in LATENCY_KEYS}

    def over(f):
        return {k: float(f(x)) if x else None for k, x in lat.items()}

    return {
        "views": len(done),
        "latency_ms_mean": over(np.mean),
        "latency_ms_median": over(np.median),
        "latency_ms_total": over(np.sum),
        "peak_rss_mb": float(max(v["peak_rss_mb"] for v in done)),
    }


def _ms(x) -> str | None:
    return None if x is None else f"{x:.1f}"


def format_summary(report: dict) -> str:
    """What ``ucs-run`` prints for a scan: counts, latency per step, peak memory, where the outputs are."""
    s = report["summary"]
    lines = [f"scan {report['scan']}: {s.get('views', 0)} views run, {len(report.get('skipped', []))} skipped "
             f"as complete, {len(report.get('failed', []))} failed"]
    if s.get("views"):
        lines.append(format_table([f"{k} ms" for k in LATENCY_KEYS],
                                  [("mean", [_ms(s["latency_ms_mean"][k]) for k in LATENCY_KEYS]),
                                   ("median", [_ms(s["latency_ms_median"][k]) for k in LATENCY_KEYS])],
                                  indent="  "))
        lines.append(f"  peak RSS {s['peak_rss_mb']:.0f} MB")
    if report.get("notes"):
        lines.append("  notes: " + "; ".join(report["notes"]))
    if report.get("output"):
        lines.append(f"  outputs: {report['output']} (depth/, confidence/, interval/, preview/, report.json)")
    if report.get("fusion"):
        lines.append(f"  fused.ply: {report['fusion']['points']} points")
    return "\n".join(lines)


def write_json_report(out_scan_dir, report: dict) -> None:
    """``OUT/<scan>/report.json``."""
    import json

    from ucsnet_deploy.common.fsutil import write_text_atomic

    write_text_atomic(out_scan_dir / "report.json", json.dumps(report, indent=2) + "\n")


#: The reports written beside a scan's outputs at the end of its run, each a function
#: ``(out_scan_dir, report)`` given as ``module:function``. A new report is a new module plus one line here.
REPORT_WRITERS = {
    "report.json": "ucsnet_deploy.runtime.report:write_json_report",
    "report.html": "ucsnet_deploy.web.html_report:write_html_report",
}


def write_reports(out_scan_dir, report: dict) -> None:
    import importlib

    for target in REPORT_WRITERS.values():
        module, _, func = target.partition(":")
        getattr(importlib.import_module(module), func)(out_scan_dir, report)
