"""PLY point clouds (binary little-endian), as COLMAP and Open3D read them."""

from __future__ import annotations

import numpy as np

from ucsnet_deploy.common.fsutil import atomic_path


def write_ply(path, points: np.ndarray, colours: np.ndarray) -> None:
    """Binary little-endian PLY with float x, y, z and uchar red, green, blue (atomic)."""
    n = len(points)
    header = ("ply\nformat binary_little_endian 1.0\ncomment written by ucsnet-deploy\n"
              f"element vertex {n}\nproperty float x\nproperty float y\nproperty float z\n"
              "property uchar red\nproperty uchar green\nproperty uchar blue\nend_header\n")
    rec = np.empty(n, dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4"),
                             ("r", "u1"), ("g", "u1"), ("b", "u1")])
    rec["x"], rec["y"], rec["z"] = points[:, 0], points[:, 1], points[:, 2]
    rec["r"], rec["g"], rec["b"] = colours[:, 0], colours[:, 1], colours[:, 2]
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as f:
            f.write(header.encode("ascii"))
            f.write(rec.tobytes())


def read_ply(path):
    """Read what :func:`write_ply` writes: points (P, 3) float32, colours (P, 3) uint8."""
    with open(path, "rb") as f:
        data = f.read()
    end = data.index(b"end_header\n") + len(b"end_header\n")
    header = data[:end].decode("ascii").splitlines()
    n = int(next(line.split()[2] for line in header if line.startswith("element vertex")))
    rec = np.frombuffer(data[end:], dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4"),
                                           ("r", "u1"), ("g", "u1"), ("b", "u1")], count=n)
    return (np.stack([rec["x"], rec["y"], rec["z"]], 1),
            np.stack([rec["r"], rec["g"], rec["b"]], 1))
