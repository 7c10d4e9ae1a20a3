"""PLY point clouds, as COLMAP, Open3D and the Poisson meshers read them.

``write_ply`` writes binary little-endian vertices with, in this order, ``float x y z``, then
(when given) ``float nx ny nz``, ``uchar red green blue``, then (when given) ``float
confidence``: COLMAP's ``fused.ply`` order first, our extra property last, so a reader that
knows only COLMAP's properties still finds them where it expects.

``read_ply`` reads the vertex element of any PLY whose vertex properties are scalars (binary
either endianness, or ascii), by property name, in whatever order the file has them.

Convention: points and normals in the frame the writer used (ours: world, the frame the
extrinsics map from); a normal is a unit vector, or zero where no normal was estimated (a unit
vector is never zero, so the mark is unambiguous; drop such points before a mesher that needs
every normal); colours RGB uint8.
"""

from __future__ import annotations

from dataclasses import dataclass
import numpy as np

from ucsnet_deploy.common.errors import UcsError
from ucsnet_deploy.common.fsutil import atomic_path

from .ply_reader import read_ply_vertices

_GROUPS = {"points": ("x", "y", "z"), "normals": ("nx", "ny", "nz"),
           "colours": ("red", "green", "blue"), "confidence": ("confidence",)}


@dataclass
class PointCloud:
    """``points`` (P, 3) float32; ``colours`` (P, 3) uint8 RGB or None; ``normals`` (P, 3)
    float32 unit or zero, or None; ``confidence`` (P,) float32 or None. None: not in the file."""

    points: np.ndarray
    colours: np.ndarray | None = None
    normals: np.ndarray | None = None
    confidence: np.ndarray | None = None

    def __iter__(self):
        # Callers written for the earlier ``points, colours = read_ply(path)`` keep working.
        return iter((self.points, self.colours))

    def __len__(self) -> int:
        return len(self.points)


#: Coordinates are written as double where float32 would move a point by more than this share of
#: the cloud's extent (clouds far from their frame's origin: a georeferenced model in metres).
DOUBLE_BEYOND = 1e-6


def needs_double(points) -> bool:
    """Whether float32 cannot hold ``points`` (P, 3): rounding moves one by more than
    :data:`DOUBLE_BEYOND` of the cloud's largest extent (float64 input only)."""
    p = np.asarray(points)
    if p.dtype != np.float64 or p.size == 0:
        return False
    finite = p[np.isfinite(p).all(axis=1)]
    if not finite.size:
        return False
    extent = float(np.ptp(finite, axis=0).max())
    moved = float(np.abs(finite - finite.astype(np.float32).astype(np.float64)).max())
    return moved > DOUBLE_BEYOND * extent


def write_ply(path, points: np.ndarray, colours: np.ndarray, normals: np.ndarray | None = None,
              confidence: np.ndarray | None = None) -> None:
    """Binary little-endian PLY of ``points`` (P, 3) with ``colours`` (P, 3) uint8 RGB and,
    optionally, ``normals`` (P, 3) and ``confidence`` (P,) (atomic). Coordinates are ``float``,
    or ``double`` where float32 cannot hold float64 ``points`` (:func:`needs_double`).

    Example: ``write_ply(out / "fused.ply", cloud.points, cloud.colours, cloud.normals,
    cloud.confidence)`` for a :class:`PointCloud` ``cloud``.
    """
    n = len(points)
    columns = {"points": points, "normals": normals, "colours": colours, "confidence": confidence}
    fields = []
    for group, names in _GROUPS.items():
        data = columns[group]
        if data is None:
            continue
        shape = (n,) if len(names) == 1 else (n, len(names))
        if np.shape(data) != shape:
            raise ValueError(f"write_ply: {group} has shape {np.shape(data)}, expected {shape}")
        code = "u1" if group == "colours" else "f8" if group == "points" and needs_double(data) else "f4"
        fields += [(name, code, data if len(names) == 1 else data[:, k]) for k, name in enumerate(names)]
    rec = np.empty(n, dtype=[(name, "<" + code) for name, code, _ in fields])
    for name, _, values in fields:
        rec[name] = values
    ply_type = {"f4": "float", "f8": "double", "u1": "uchar"}
    header = ("ply\nformat binary_little_endian 1.0\ncomment written by ucsnet-deploy\n"
              f"element vertex {n}\n"
              + "".join(f"property {ply_type[code]} {name}\n" for name, code, _ in fields)
              + "end_header\n")
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as f:
            f.write(header.encode("ascii"))
            f.write(rec.tobytes())


def read_ply(path) -> PointCloud:
    """The vertices of a PLY file: what :func:`write_ply` writes, or COLMAP's ``fused.ply``.

    Properties are found by name (``x y z``, ``nx ny nz``, ``red green blue``, ``confidence``);
    others are ignored; a group the file lacks is None in the result. Parsed by
    :func:`.ply_reader.read_ply_vertices` (ascii and binary, either byte order).
    """
    rec = read_ply_vertices(path)
    missing = [name for name in _GROUPS["points"] if name not in rec]
    if missing:
        raise UcsError(f"{path}: vertex has no property {missing[0]!r}; expected x, y and z")

    def group(key, code):
        cols = _GROUPS[key]
        if not all(c in rec for c in cols):
            return None
        stacked = np.stack([np.asarray(rec[c]) for c in cols], 1).astype(code)
        return stacked[:, 0] if len(cols) == 1 else stacked

    double = any(np.asarray(rec[c]).dtype == np.float64 for c in _GROUPS["points"])  # kept as written
    return PointCloud(group("points", np.float64 if double else np.float32), group("colours", np.uint8),
                      group("normals", np.float32), group("confidence", np.float32))
