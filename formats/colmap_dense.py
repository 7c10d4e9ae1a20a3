"""COLMAP's dense workspace files: depth and normal maps (``stereo/depth_maps/NAME.geometric.bin``,
``stereo/normal_maps/NAME.geometric.bin``) and the view lists ``fusion.cfg`` and ``patch-match.cfg``.

Written from COLMAP's "Output Format" documentation. An array file is the ASCII header
``WIDTH&HEIGHT&CHANNELS&`` followed by ``WIDTH * HEIGHT * CHANNELS`` little-endian float32 in
column-major order of ``(CHANNELS, WIDTH, HEIGHT)``: the channel fastest, then x, then y (rows
top to bottom, each pixel's channels together). That is the order COLMAP's own ``Mat`` writes
and reads, checked against pycolmap 4.2.1 (``NormalMap.write``/``read``); a reader that takes
the data as planes, one per channel, agrees for depth maps (one channel) but scrambles
normal maps.

Convention: arrays in memory are ``(H, W)`` (one channel) or ``(H, W, C)``, top row first.
A depth map holds camera z in the sparse model's unit, 0 where there is no depth; a normal
map holds unit normals in the camera frame (x right, y down, z forward), 0 where none.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from ucsnet_deploy.common.errors import ScanError, where
from ucsnet_deploy.common.fsutil import write_bytes_atomic, write_text_atomic

from .textfile import read_bytes, read_lines

_HEADER = re.compile(rb"(\d+)&(\d+)&(\d+)&")
#: ``patch-match.cfg``'s source lines that name no views but ask COLMAP to choose them.
AUTO_SOURCES = ("__auto__", "__all__")


def read_array(path) -> np.ndarray:
    """A dense array file as float32 ``(H, W)`` (one channel) or ``(H, W, C)``."""
    path = Path(path)
    data = read_bytes(path)
    m = _HEADER.match(data[:64])
    if m is None:
        raise ScanError(f"{path} (byte 0): bad header: expected 'WIDTH&HEIGHT&CHANNELS&', got {data[:24]!r}")
    w, h, c = (int(g) for g in m.groups())
    if w == 0 or h == 0 or c == 0:
        raise ScanError(f"{path} (byte 0): bad header: size {w}x{h}x{c}")
    expected = 4 * w * h * c
    payload = len(data) - m.end()
    if payload != expected:
        what = "truncated" if payload < expected else "trailing data"
        raise ScanError(f"{path} (byte {m.end()}): {what}: expected {expected} bytes of float32 for "
                        f"{w}x{h}x{c}, got {payload}")
    out = np.frombuffer(data, "<f4", w * h * c, m.end()).reshape(h, w, c).astype(np.float32)
    return out[..., 0] if c == 1 else out


def write_array(path, array) -> None:
    """Write ``(H, W)`` or ``(H, W, C)`` as a dense array file, atomically."""
    a = np.asarray(array, np.float32)
    if a.ndim == 2:
        a = a[..., None]
    if a.ndim != 3:
        raise ValueError(f"write_array: expected (H, W) or (H, W, C), got shape {a.shape}")
    h, w, c = a.shape
    header = f"{w}&{h}&{c}&".encode("ascii")
    write_bytes_atomic(path, header + np.ascontiguousarray(a, "<f4").tobytes())


def depth_map_path(workspace, name: str, kind: str = "geometric") -> Path:
    return Path(workspace) / "stereo" / "depth_maps" / f"{name}.{kind}.bin"


def normal_map_path(workspace, name: str, kind: str = "geometric") -> Path:
    return Path(workspace) / "stereo" / "normal_maps" / f"{name}.{kind}.bin"


def read_fusion_cfg(path) -> list[str]:
    """``fusion.cfg``: the image names to fuse, one per line."""
    return [s.strip() for s in read_lines(path) if s.strip()]


def write_fusion_cfg(path, names) -> None:
    write_text_atomic(path, "".join(f"{n}\n" for n in names))


def read_patch_match_cfg(path) -> list[tuple[str, list[str] | str]]:
    """``patch-match.cfg``: pairs of lines, an image name and its source images (comma-separated
    names, or ``__auto__`` / ``__all__`` kept as the string)."""
    lines = [(i + 1, s.strip()) for i, s in enumerate(read_lines(path)) if s.strip()]
    if len(lines) % 2:
        raise ScanError(f"{where(path, lines[-1][0])}: image {lines[-1][1]!r} has no line of source images "
                        "after it (the file holds pairs of lines)")
    out = []
    for (_, name), (_, src) in zip(lines[0::2], lines[1::2]):
        out.append((name, src if src.split()[0] in AUTO_SOURCES else [s.strip() for s in src.split(",")]))
    return out


def write_patch_match_cfg(path, entries) -> None:
    """``entries``: ``[(name, [source names] or "__auto__"), ...]``."""
    out = []
    for name, sources in entries:
        out += [name, sources if isinstance(sources, str) else ", ".join(sources)]
    write_text_atomic(path, "\n".join(out) + "\n")
