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
from pathlib import Path

import numpy as np

from ucsnet_deploy.common.errors import UcsError
from ucsnet_deploy.common.fsutil import atomic_path

#: PLY scalar type names (both spellings of the standard) to NumPy type codes, without byte order.
_PLY_TYPES = {
    "char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1",
    "short": "i2", "int16": "i2", "ushort": "u2", "uint16": "u2",
    "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
    "float": "f4", "float32": "f4", "double": "f8", "float64": "f8",
}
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


def write_ply(path, points: np.ndarray, colours: np.ndarray, normals: np.ndarray | None = None,
              confidence: np.ndarray | None = None) -> None:
    """Binary little-endian PLY of ``points`` (P, 3) with ``colours`` (P, 3) uint8 RGB and,
    optionally, ``normals`` (P, 3) and ``confidence`` (P,) (atomic).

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
        code = "u1" if group == "colours" else "f4"
        fields += [(name, code, data if len(names) == 1 else data[:, k]) for k, name in enumerate(names)]
    rec = np.empty(n, dtype=[(name, "<" + code) for name, code, _ in fields])
    for name, _, values in fields:
        rec[name] = values
    ply_type = {"f4": "float", "u1": "uchar"}
    header = ("ply\nformat binary_little_endian 1.0\ncomment written by ucsnet-deploy\n"
              f"element vertex {n}\n"
              + "".join(f"property {ply_type[code]} {name}\n" for name, code, _ in fields)
              + "end_header\n")
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as f:
            f.write(header.encode("ascii"))
            f.write(rec.tobytes())


def _parse_header(path: Path, data: bytes):
    """(format, vertex count, [(name, type code)], payload offset, elements before the vertices)."""
    if not data.startswith(b"ply\n") and not data.startswith(b"ply\r\n"):
        raise UcsError(f"{path}: not a PLY file: expected 'ply' on line 1, got {data[:20]!r}")
    end = data.find(b"\nend_header")
    if end < 0:
        raise UcsError(f"{path}: PLY header has no 'end_header' line")
    newline = data.find(b"\n", end + 1)
    payload = len(data) if newline < 0 else newline + 1
    fmt, count, props, element, before = None, None, [], None, []
    for lineno, raw in enumerate(data[:end].decode("ascii", "replace").splitlines(), 1):
        words = raw.split()
        if not words or words[0] in ("ply", "comment", "obj_info"):
            continue
        if words[0] == "format" and len(words) >= 2:
            fmt = words[1]
        elif words[0] == "element":
            if len(words) != 3 or not words[2].isdigit():
                raise UcsError(f"{path}:{lineno}: {raw.strip()!r}: expected 'element NAME COUNT'")
            element = words[1]
            if element == "vertex":
                count = int(words[2])
            elif count is None:
                before.append(element)
        elif words[0] == "property" and element == "vertex":
            if len(words) != 3 or words[1] not in _PLY_TYPES:
                raise UcsError(f"{path}:{lineno}: vertex property {raw.strip()!r}: expected "
                               f"'property TYPE NAME' with a scalar TYPE ({', '.join(sorted(_PLY_TYPES))})")
            props.append((words[2], _PLY_TYPES[words[1]]))
        elif words[0] != "property":
            raise UcsError(f"{path}:{lineno}: unexpected PLY header line {raw.strip()!r}")
    if fmt not in ("binary_little_endian", "binary_big_endian", "ascii"):
        raise UcsError(f"{path}: PLY format {fmt!r}: expected binary_little_endian, "
                       "binary_big_endian or ascii")
    if count is None:
        raise UcsError(f"{path}: PLY header has no 'element vertex N' line")
    return fmt, count, props, payload, before


def read_ply(path) -> PointCloud:
    """The vertices of a PLY file: what :func:`write_ply` writes, or COLMAP's ``fused.ply``.

    Properties are found by name (``x y z``, ``nx ny nz``, ``red green blue``, ``confidence``);
    others are ignored; a group the file lacks is None in the result.
    """
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as exc:  # a missing file included: "cannot read (No such file or directory)"
        raise UcsError(f"{path}: cannot read ({exc.strerror})") from None
    fmt, n, props, offset, before = _parse_header(path, data)
    if before:
        raise UcsError(f"{path}: element {before[0]!r} comes before 'vertex'; "
                       "expected the vertices first")
    if fmt == "ascii":
        rows = data[offset:].split(b"\n")
        try:
            table = np.array([row.split() for row in rows[:n]], np.float64)
        except ValueError:
            table = None
        if table is None or table.shape != (n, len(props)):
            raise UcsError(f"{path}: expected {n} vertex lines of {len(props)} numbers each")
        rec = {name: table[:, k].astype(code) for k, (name, code) in enumerate(props)}
    else:
        order = "<" if fmt == "binary_little_endian" else ">"
        dtype = np.dtype([(name, order + code) for name, code in props])
        if len(data) - offset < n * dtype.itemsize:
            raise UcsError(f"{path}: truncated: {n} vertices need {n * dtype.itemsize} bytes, "
                           f"the file has {len(data) - offset} after its header")
        rec = np.frombuffer(data, dtype, count=n, offset=offset)
    names = {name for name, _ in props}
    missing = [name for name in _GROUPS["points"] if name not in names]
    if missing:
        raise UcsError(f"{path}: vertex has no property {missing[0]!r}; expected x, y and z")

    def group(key, code):
        cols = _GROUPS[key]
        if not all(c in names for c in cols):
            return None
        stacked = np.stack([np.asarray(rec[c]) for c in cols], 1).astype(code)
        return stacked[:, 0] if len(cols) == 1 else stacked

    return PointCloud(group("points", np.float32), group("colours", np.uint8),
                      group("normals", np.float32), group("confidence", np.float32))
