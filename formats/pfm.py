"""PFM: the depth-map format of the MVSNet family (and of Middlebury's ground truth).

Convention: the file stores rows bottom to top; a negative scale means little-endian data, a
positive one big-endian. Arrays in memory are top row first.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np

from ucsnet_deploy.common.errors import ScanError
from ucsnet_deploy.common.fsutil import write_bytes_atomic

from .textfile import read_bytes


_PFM_HEADER = re.compile(rb"(P[Ff])\s+(\d+)\s+(\d+)\s+(\S+)\s")


def read_pfm(path) -> np.ndarray:
    """A PFM file as float32 (h, w) (``Pf``) or (h, w, 3) (``PF``), top row first.

    Convention: the file stores rows bottom to top; a negative scale means little-endian data,
    a positive one big-endian.
    """
    path = Path(path)
    data = read_bytes(path)
    m = _PFM_HEADER.match(data[:256])
    if m is None:
        raise ScanError(f"{path}: bad PFM header: expected 'Pf' or 'PF', then width and height, "
                        f"then a scale, got {data[:40]!r}")
    kind, w, h, scale_text = m.group(1), int(m.group(2)), int(m.group(3)), m.group(4)
    try:
        scale = float(scale_text)
    except ValueError:
        scale = 0.0
    if scale == 0.0 or not math.isfinite(scale):
        raise ScanError(f"{path}: bad PFM header: expected a non-zero scale, got {scale_text!r}")
    if w == 0 or h == 0:
        raise ScanError(f"{path}: bad PFM header: size {w}x{h}")
    channels = 3 if kind == b"PF" else 1
    expected = w * h * channels * 4
    payload = data[m.end():]
    if len(payload) == expected + 1 and m.group(0).endswith(b"\r") and payload[:1] == b"\n":
        raise ScanError(f"{path}: bad PFM header: its lines end in CR LF (a Windows text file); PFM's header "
                        "lines end in LF alone, the float data starting right after the scale's LF")
    if len(payload) != expected:
        what = "truncated" if len(payload) < expected else "trailing data"
        raise ScanError(f"{path}: {what}: expected {expected} bytes of float data for "
                        f"{w}x{h}x{channels}, got {len(payload)}")
    arr = np.frombuffer(payload, "<f4" if scale < 0 else ">f4").reshape(h, w, channels)
    arr = np.flipud(arr).astype(np.float32)  # native byte order, top row first
    return arr[..., 0] if channels == 1 else arr


def write_pfm(path, array) -> None:
    """Write float32 (h, w) as ``Pf`` or (h, w, 3) as ``PF``, little-endian (scale -1), rows
    bottom to top, atomically."""
    a = np.asarray(array)
    if not (a.ndim == 2 or (a.ndim == 3 and a.shape[2] == 3)):
        raise ValueError(f"write_pfm: expected an (h, w) or (h, w, 3) array, got shape {a.shape}")
    kind = "Pf" if a.ndim == 2 else "PF"
    header = f"{kind}\n{a.shape[1]} {a.shape[0]}\n-1\n".encode("ascii")
    write_bytes_atomic(path, header + np.ascontiguousarray(np.flipud(a), "<f4").tobytes())


