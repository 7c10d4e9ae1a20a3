"""The DTU MVS benchmark's evaluation files: reference clouds, observation masks, ground planes.

Layout of a DTU evaluation folder ``DIR`` (the benchmark's ``Points`` and ``SampleSet/MVS Data``
archives unpacked into one folder), for scan number ``N``::

    DIR/Points/stl/stl{N:03d}_total.ply   the structured-light reference cloud (Points archive)
    DIR/ObsMask/ObsMask{N}_10.mat          ObsMask (nx, ny, nz) logical, BB (2, 3), Res (scalar)
    DIR/ObsMask/Plane{N}.mat               P, the ground plane (4 values)

Convention: DTU world coordinates, millimetres. As the official evaluation (PointCompareMain.m)
indexes it, a point ``p`` falls in voxel ``round((p - BB[0]) / Res)`` of ``ObsMask`` (0-based;
MATLAB's round, half away from zero, so voxel ``(i, j, k)`` is the cube of side ``Res`` centred
on ``BB[0] + Res * (i, j, k)``), which counts only inside the grid. The distances are measured
(MaxDistCP.m) only for points in a grid of 60 mm blocks from ``BB[0]``: per axis from ``BB[0]``
to ``BB[0] + 60 * (floor((BB[1] - BB[0]) / 60) + 1)``, upper end open; a point outside gets the
distance 60, an outlier. A point ``p`` is above the ground plane when ``[p, 1] . P > 0``. The
arrays keep MATLAB's axis order (``ObsMask[i, j, k]``, i along x).
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ucsnet_deploy.common.errors import UcsError

#: The official evaluation's outlier threshold (mm): distances at or above it are not averaged.
MAX_DIST = 20.0
#: The side of MaxDistCP's blocks (mm, PointCompareMain's ``MaxDist = 60``): the grid of blocks
#: from ``BB[0]`` bounds the points whose distances are measured.
BLOCK = 60.0
#: The official reduction of the fused cloud (reducePts_haa, ``dst`` in BaseEvalMain_web.m, mm).
REDUCE_DST = 0.2
#: The seed of the reduction's visiting order (the official one draws it with MATLAB's randperm,
#: unseeded; a fixed seed makes a result reproducible).
REDUCE_SEED = 0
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


LAYOUT = ("the benchmark's Points and SampleSet/MVS Data archives unpacked into one folder, holding "
          "ObsMask/ and Points/stl/")


def check_dtu_dir(dtu_dir) -> None:
    """Refuse a ``--dtu`` folder without ``ObsMask/``, pointing to the level that has it where
    the folder is one above (the SampleSet archive unpacks to ``SampleSet/MVS Data/``)."""
    d = Path(dtu_dir)
    if not d.is_dir():
        raise UcsError(f"{d}: no such folder; expected the DTU evaluation folder ({LAYOUT})")
    if (d / "ObsMask").is_dir():
        return
    for sub in (d / "MVS Data", d / "SampleSet" / "MVS Data"):
        if sub.is_dir():
            raise UcsError(f"{d}: no ObsMask/ folder here, but a subfolder {sub.relative_to(d)}: give "
                           f"--dtu '{sub}' (the SampleSet archive's evaluation files are there)")
    raise UcsError(f"{d}: no ObsMask/ folder; expected the DTU evaluation folder ({LAYOUT})")


def missing_reference_cloud(path: Path, scan_id: int) -> str:
    """The message for a scan whose structured-light cloud is not there."""
    return (f"{path}: no such file; expected scan {scan_id}'s reference cloud "
            f"Points/stl/stl{scan_id:03d}_total.ply, from the DTU benchmark's Points archive "
            f"(unpacked into the --dtu folder)")


def scan_id_from_name(name: str) -> int | None:
    """``24`` for a run or scan folder named like DTU's ``scan24``; None otherwise."""
    m = re.fullmatch(r"scan0*(\d+)(?:_.*)?", name)
    return int(m.group(1)) if m else None


#: A MATLAB v5 (or v7, compressed) .mat file starts with a 128-byte header.
_MAT_HEADER = 128


def _loadmat(path: Path, keys: tuple[str, ...], what: str) -> dict:
    """The variables of ``path``, refused unless it is a readable MATLAB file holding ``keys``.

    ``what``: the file's role, for messages (e.g. "observation mask")."""
    from scipy.io import loadmat  # the optional 'eval' extra; ucs-eval checks for it first

    expected = f"expected the DTU {what}: a MATLAB v5 .mat (as DTU ships it; v4 is read too) holding {', '.join(keys)}"
    if not path.is_file():
        raise UcsError(f"{path}: no such file; {expected}")
    try:
        size = path.stat().st_size
    except OSError as exc:
        raise UcsError(f"{path}: cannot be read ({exc.strerror or exc}); {expected}") from None
    if size == 0:
        raise UcsError(f"{path}: empty (0 bytes); {expected}")
    try:
        # A v4 file (no 128-byte header: a small one may be shorter) is read too, as MATLAB does.
        data = loadmat(path)
    except MemoryError:
        raise
    except NotImplementedError:
        raise UcsError(f"{path}: a MATLAB v7.3 (HDF5) file, which scipy cannot read; {expected} "
                       f"(the benchmark's original file)") from None
    except Exception as exc:  # noqa: BLE001 - scipy's parser fails on damaged files in many ways
        # A truncated or damaged file gives MatReadError, OSError, ValueError, IndexError,
        # TypeError or zlib.error, depending on where it breaks.
        reason = str(exc).strip() or type(exc).__name__
        if size < _MAT_HEADER:
            raise UcsError(f"{path}: truncated or damaged ({size} bytes: shorter than a v5 .mat file's "
                           f"{_MAT_HEADER}-byte header, and not a whole v4 one: {reason}); {expected}") from None
        raise UcsError(f"{path}: not a readable MATLAB file, damaged or truncated ({reason}); "
                       f"{expected}") from None
    missing = [k for k in keys if k not in data]
    if missing:
        found = sorted(k for k in data if not k.startswith("__"))
        raise UcsError(f"{path}: missing variable {', '.join(missing)} (found {', '.join(found) or 'none'}; "
                       f"truncated?); {expected}")
    return data


def matlab_round(x: np.ndarray) -> np.ndarray:
    """MATLAB's ``round``: to the nearest integer, halves away from zero (exact: the fraction
    ``x - trunc(x)`` of a double is computed without rounding)."""
    t = np.trunc(x)
    return np.where(np.abs(x - t) >= 0.5, t + np.sign(x), t)


@dataclass(frozen=True)
class ObservationMask:
    """Which voxels of the bounding box the benchmark's scanner observed."""

    mask: np.ndarray  # (nx, ny, nz) bool
    origin: np.ndarray  # (3,) BB[0]
    voxel: float  # Res
    upper: np.ndarray | None = None  # (3,) BB[1]; None: BB[0] + Res * shape

    def voxel_index(self, points: np.ndarray) -> np.ndarray:
        """Per point (N, 3), its 0-based voxel index (N, 3) as float (PointCompareMain's
        ``round((p - BB(1,:)) / Res + 1)``, less one); inside the grid where ``0 <= idx < shape``."""
        return matlab_round((np.asarray(points, np.float64) - self.origin) / self.voxel + 1.0) - 1.0

    def contains(self, points: np.ndarray) -> np.ndarray:
        """Per point (N, 3): whether it lies in an observed voxel."""
        idx = self.voxel_index(points)
        inside = np.all((idx >= 0) & (idx < np.array(self.mask.shape)), axis=1)
        out = np.zeros(len(idx), bool)
        i = idx[inside].astype(np.int64)
        out[inside] = self.mask[i[:, 0], i[:, 1], i[:, 2]]
        return out

    def block_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """:func:`block_grid` of the bounding box."""
        upper = self.origin + self.voxel * np.array(self.mask.shape) if self.upper is None else self.upper
        return block_grid(self.origin, upper)

    def in_block_grid(self, points: np.ndarray) -> np.ndarray:
        """Per point (N, 3): whether it lies in MaxDistCP's grid of :data:`BLOCK` mm blocks from
        ``BB[0]``, where the official evaluation measures distances (outside: distance 60)."""
        lo, hi = self.block_bounds()
        p = np.asarray(points, np.float64)
        return np.all((p >= lo) & (p < hi), axis=1)


def block_grid(bb_min: np.ndarray, bb_max: np.ndarray, block: float = BLOCK) -> tuple[np.ndarray, np.ndarray]:
    """``(lo, hi)`` (3,) each: the box MaxDistCP's blocks of side ``block`` cover, ``lo <= p < hi``
    (``floor((BB(2,:) - BB(1,:)) / block) + 1`` blocks per axis from ``BB(1,:)``)."""
    lo = np.asarray(bb_min, np.float64)
    count = np.floor((np.asarray(bb_max, np.float64) - lo) / block) + 1
    return lo, lo + count * block


def read_obs_mask(path) -> ObservationMask:
    path = Path(path)
    what = "observation mask"
    data = _loadmat(path, ("ObsMask", "BB", "Res"), what)
    mask, bb, res = np.asarray(data["ObsMask"]), np.asarray(data["BB"]), np.asarray(data["Res"])
    if mask.ndim != 3 or mask.dtype.kind not in "biuf":
        raise UcsError(f"{path}: ObsMask: expected a 3D logical grid, got a {mask.dtype} array of shape "
                       f"{mask.shape}")
    if bb.shape != (2, 3) or bb.dtype.kind not in "iuf" or not np.isfinite(bb).all():
        raise UcsError(f"{path}: BB: expected a 2x3 bounding box of finite numbers (min row, max row), got "
                       f"shape {bb.shape}")
    if res.size != 1 or res.dtype.kind not in "iuf" or not np.isfinite(res).all() or float(res.ravel()[0]) <= 0:
        raise UcsError(f"{path}: Res: expected one positive voxel size, got {res.ravel()[:4].tolist()}")
    bb = bb.astype(np.float64)
    if not (bb[1] > bb[0]).all():
        raise UcsError(f"{path}: BB: expected its second row (max) above its first (min) on every axis, got "
                       f"min {bb[0].tolist()} max {bb[1].tolist()}")
    if mask.size == 0:
        raise UcsError(f"{path}: ObsMask: an empty grid (shape {mask.shape}); expected the scan's observed voxels")
    if mask.dtype.kind == "f" and not np.isfinite(mask).all():
        raise UcsError(f"{path}: ObsMask: {int((~np.isfinite(mask)).sum())} voxels are NaN or infinite; expected a "
                       "logical grid (0: not observed, 1: observed), which MATLAB cannot make of NaN")
    return ObservationMask(mask.astype(bool), bb[0].copy(), float(res.ravel()[0]), bb[1].copy())


def read_ground_plane(path) -> np.ndarray:
    """The plane ``P`` (4,): a point ``p`` is above it when ``[p, 1] . P > 0``."""
    path = Path(path)
    raw = np.asarray(_loadmat(path, ("P",), "ground plane")["P"])
    if raw.dtype.kind not in "iuf":
        raise UcsError(f"{path}: P: expected 4 finite plane coefficients, got a {raw.dtype} array")
    plane = raw.astype(np.float64).ravel()
    if plane.shape != (4,) or not np.isfinite(plane).all():
        raise UcsError(f"{path}: P: expected 4 finite plane coefficients, got {plane[:8].tolist()}")
    return plane


def above_plane(points: np.ndarray, plane: np.ndarray) -> np.ndarray:
    """Per point (N, 3): ``[p, 1] . P > 0``."""
    return np.asarray(points, np.float64) @ plane[:3] + plane[3] > 0
