"""Versions of this package, of the libraries it runs on, and of the machine: for reports and manifests."""

from __future__ import annotations

import os
import platform
from importlib import metadata

RUNTIME_PACKAGES = ("ucsnet-deploy", "onnxruntime", "onnx", "numpy", "numba", "opencv-python-headless", "openvino")


def package_version(package: str) -> str | None:
    try:
        return metadata.version(package)
    except metadata.PackageNotFoundError:
        return None


def package_versions(packages=RUNTIME_PACKAGES) -> dict:
    """Python's and each package's version (None where it is not installed)."""
    return {"python": platform.python_version(), **{p: package_version(p) for p in packages}}


def usable_cores() -> int:
    """The cores this process may run on (its affinity, not the machine's count)."""
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


def cpu_description() -> dict:
    """The processor's model name, core count and the instruction-set extensions that decide speed."""
    model, flags = platform.processor() or None, set()
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                key, _, value = line.partition(":")
                if key.strip() == "model name" and model in (None, "", platform.machine()):
                    model = value.strip()
                elif key.strip() == "flags" and not flags:
                    flags = set(value.split())
    except OSError:
        pass
    wanted = ("avx2", "avx512f", "avx512_bf16", "amx_bf16", "amx_tile", "fma")
    return {"model": model, "machine": platform.machine(), "cores": os.cpu_count(),
            "extensions": [f for f in wanted if f in flags]}
