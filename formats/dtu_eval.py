"""The DTU MVS benchmark's evaluation files: reference clouds, observation masks, ground planes.

Layout of a DTU evaluation folder ``DIR`` (the benchmark's ``Points`` and ``SampleSet/MVS Data``
archives unpacked into one folder), for scan number ``N``::

    DIR/Points/stl/stl{N:03d}_total.ply   the structured-light reference cloud
    DIR/ObsMask/ObsMask{N}_10.mat          ObsMask (nx, ny, nz) logical, BB (2, 3), Res (scalar)
    DIR/ObsMask/Plane{N}.mat               P, the ground plane (4 values)

Convention: DTU world coordinates, millimetres. Voxel ``(i, j, k)`` of ``ObsMask`` is the cube
with corner ``BB[0] + Res * (i, j, k)``: a point ``p`` falls in voxel ``floor((p - BB[0]) / Res)``,
which counts only inside the grid. A point ``p`` is above the ground plane when
``[p, 1] . P > 0``. The arrays keep MATLAB's axis order (``ObsMask[i, j, k]``, i along x).
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ucsnet_deploy.common.errors import UcsError

#: The official evaluation's outlier threshold (mm): distances at or above it are not averaged.
MAX_DIST = 20.0
UNITS = "mm"


@dataclass(frozen=True)
class DtuFiles:
    reference_cloud: Path
    obs_mask: Path
    plane: Path


def dtu_files(dtu_dir, scan_id: int) -> DtuFiles:
    """The evaluation files of scan ``scan_id`` in ``dtu_dir`` (not checked for existence)."""
    d = Path(dtu_dir)
    return DtuFiles(d / "Points" / "stl" / f"stl{scan_id:03d}_total.ply",
                    d / "ObsMask" / f"ObsMask{scan_id}_10.mat", d / "ObsMask" / f"Plane{scan_id}.mat")


def scan_id_from_name(name: str) -> int | None:
    """``24`` for a run or scan folder named like DTU's ``scan24``; None otherwise."""
    m = re.fullmatch(r"scan0*(\d+)(?:_.*)?", name)
    return int(m.group(1)) if m else None


def _loadmat(path: Path, keys: tuple[str, ...]) -> dict:
    from scipy.io import loadmat  # the optional 'eval' extra; ucs-eval checks for it first

    if not path.is_file():
        raise UcsError(f"{path}: no such file")
    try:
        data = loadmat(path)
    except NotImplementedError:
        raise UcsError(f"{path}: a MATLAB v7.3 (HDF5) file, which scipy cannot read; expected the "
                       f"benchmark's original .mat") from None
    except (OSError, ValueError, TypeError) as exc:
        raise UcsError(f"{path}: not a readable MATLAB file ({exc})") from None
    missing = [k for k in keys if k not in data]
    if missing:
        found = sorted(k for k in data if not k.startswith("__"))
        raise UcsError(f"{path}: missing variable {', '.join(missing)} (found {', '.join(found) or 'none'})")
    return data


@dataclass(frozen=True)
class ObservationMask:
    """Which voxels of the bounding box the benchmark's scanner observed."""

    mask: np.ndarray  # (nx, ny, nz) bool
    origin: np.ndarray  # (3,) BB[0]
    voxel: float  # Res

    def contains(self, points: np.ndarray) -> np.ndarray:
        """Per point (N, 3): whether it lies in an observed voxel."""
        idx = np.floor((np.asarray(points, np.float64) - self.origin) / self.voxel)
        inside = np.all((idx >= 0) & (idx < np.array(self.mask.shape)), axis=1)
        out = np.zeros(len(idx), bool)
        i = idx[inside].astype(np.int64)
        out[inside] = self.mask[i[:, 0], i[:, 1], i[:, 2]]
        return out


def read_obs_mask(path) -> ObservationMask:
    path = Path(path)
    data = _loadmat(path, ("ObsMask", "BB", "Res"))
    mask, bb, res = np.asarray(data["ObsMask"]), np.asarray(data["BB"], np.float64), np.asarray(data["Res"])
    if mask.ndim != 3:
        raise UcsError(f"{path}: ObsMask: expected a 3D grid, got shape {mask.shape}")
    if bb.shape != (2, 3):
        raise UcsError(f"{path}: BB: expected a 2x3 bounding box (min row, max row), got shape {bb.shape}")
    if res.size != 1 or not np.isfinite(res).all() or float(res.ravel()[0]) <= 0:
        raise UcsError(f"{path}: Res: expected one positive voxel size, got {res.ravel()[:4].tolist()}")
    return ObservationMask(mask.astype(bool), bb[0].copy(), float(res.ravel()[0]))


def read_ground_plane(path) -> np.ndarray:
    """The plane ``P`` (4,): a point ``p`` is above it when ``[p, 1] . P > 0``."""
    path = Path(path)
    plane = np.asarray(_loadmat(path, ("P",))["P"], np.float64).ravel()
    if plane.shape != (4,) or not np.isfinite(plane).all():
        raise UcsError(f"{path}: P: expected 4 finite plane coefficients, got {plane[:8].tolist()}")
    return plane


def above_plane(points: np.ndarray, plane: np.ndarray) -> np.ndarray:
    """Per point (N, 3): ``[p, 1] . P > 0``."""
    return np.asarray(points, np.float64) @ plane[:3] + plane[3] > 0
