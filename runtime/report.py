"""Latency and memory accounting, the run report and its printed table."""

from __future__ import annotations

import platform
import resource
from importlib import metadata

import numpy as np


def peak_rss_mb() -> float:
    """Peak resident memory of this process since the last :func:`reset_peak_rss`, in MB."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def reset_peak_rss() -> bool:
    """Reset the kernel's peak-RSS mark (Linux); False where that is not possible."""
    try:
        with open("/proc/self/clear_refs", "w") as f:
            f.write("5")
        return True
    except OSError:
        return False


def package_versions(packages=("ucsnet-deploy", "onnxruntime", "onnx", "numpy", "numba",
                                "opencv-python-headless", "openvino")) -> dict:
    """Python's and each package's version (None where it is not installed)."""
    out = {"python": platform.python_version()}
    for pkg in packages:
        try:
            out[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            out[pkg] = None
    return out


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


def _cell(ms) -> str:
    return f"{'-':>10}" if ms is None else f"{ms:>10.1f}"


def format_table(scan_name: str, report: dict) -> str:
    s = report["summary"]
    lines = [f"scan {scan_name}: {s.get('views', 0)} views run, {len(report.get('skipped', []))} skipped "
             f"as complete, {len(report.get('failed', []))} failed"]
    if s.get("views"):
        head = f"  {'':8}" + "".join(f"{k:>10}" for k in LATENCY_KEYS)
        lines += [head,
                  f"  {'mean ms':8}" + "".join(_cell(s["latency_ms_mean"][k]) for k in LATENCY_KEYS),
                  f"  {'median':8}" + "".join(_cell(s["latency_ms_median"][k]) for k in LATENCY_KEYS),
                  f"  peak RSS {s['peak_rss_mb']:.0f} MB"]
    return "\n".join(lines)
