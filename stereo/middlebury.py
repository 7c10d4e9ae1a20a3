"""A rectified stereo pair in the Middlebury layout (Middlebury 2014 and 2021, ETH3D two-view).

A pair folder holds ``im0.png`` (left) and ``im1.png`` (right), ``calib.txt`` and, where the
dataset gives it, the left view's ground-truth disparity ``disp0.pfm`` (Middlebury) or
``disp0GT.pfm`` (ETH3D), infinite where unknown. ``calib.txt`` is ``key=value`` lines::

    cam0=[f 0 cx0; 0 f cy; 0 0 1]
    cam1=[f 0 cx1; 0 f cy; 0 0 1]
    doffs=131.111          # cx1 - cx0, pixels
    baseline=193.001       # camera distance, the unit of the depths (mm in Middlebury)
    width=2964
    height=1988
    ndisp=280              # disparity search bound the dataset suggests
    vmin=31                # tight bounds of the true disparities (0 where not given)
    vmax=257

Depth (along the optical axis, in the baseline's unit) is ``Z = baseline * f / (d + doffs)``
for disparity ``d``: the right camera is the left one moved by ``baseline`` along its x axis,
with the same rotation and focal length.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ucsnet_deploy.common.errors import ScanError, where
from ucsnet_deploy.formats.textfile import parse_float, read_lines

CALIB = "calib.txt"
IMAGES = ("im0.png", "im1.png")
#: Ground-truth disparity of the left view, by dataset: Middlebury, then ETH3D.
GT_NAMES = ("disp0.pfm", "disp0GT.pfm")
REQUIRED = ("cam0", "cam1", "doffs", "baseline")
#: Every key read (lower case, as Middlebury and ETH3D write them); the others (isint, dyavg,
#: dymax) are ignored.
KEYS = (*REQUIRED, "width", "height", "ndisp", "vmin", "vmax")
#: Where the left view's pixels are also seen by the right one (255; 128 occluded, 0 unknown).
NONOCC_MASK = "mask0nocc.png"
_MATRIX = re.compile(r"^\[(.*)\]$")


@dataclass
class Calib:
    K0: np.ndarray
    K1: np.ndarray
    doffs: float
    baseline: float
    width: int | None
    height: int | None
    ndisp: float | None
    vmin: float | None
    vmax: float | None
    path: Path
    lines: dict  # key -> 1-based line, for messages

    def at(self, key: str) -> str:
        return where(self.path, self.lines.get(key))

    def depth(self, disparity):
        """Depth of ``disparity`` (array or number; same unit as the baseline)."""
        return self.baseline * self.K0[0, 0] / (np.asarray(disparity, np.float64) + self.doffs)


def _matrix(value: str, path, line: int, key: str) -> np.ndarray:
    m = _MATRIX.match(value.strip())
    rows = [r.split() for r in m.group(1).split(";")] if m else []
    if len(rows) != 3 or any(len(r) != 3 for r in rows):
        raise ScanError(f"{where(path, line)}: {key}: expected a 3x3 matrix written [f 0 cx; 0 f cy; 0 0 1], "
                        f"got {value.strip()[:80]!r}")
    K = np.array([[parse_float(t, path, line, key) for t in r] for r in rows])
    if not (K[0, 0] > 0 and K[1, 1] > 0):
        raise ScanError(f"{where(path, line)}: {key}: focal lengths must be positive, got {K[0, 0]:g} and {K[1, 1]:g}")
    if K[0, 1] != 0 or K[1, 0] != 0 or list(K[2]) != [0, 0, 1]:
        raise ScanError(f"{where(path, line)}: {key}: expected [f 0 cx; 0 f cy; 0 0 1] (no skew, last row 0 0 1)")
    return K


def read_calib(path) -> Calib:
    """``calib.txt``; a missing key, a malformed value or cameras that are not a rectified pair
    (different focal lengths or rows) is a :class:`ScanError` naming the file and line."""
    path = Path(path)
    values, lines = {}, {}
    for n, raw in enumerate(read_lines(path), 1):
        text = raw.split("#", 1)[0].strip()
        if not text:
            continue
        key, eq, value = text.partition("=")
        key = key.strip()
        if not eq or not key:
            raise ScanError(f"{where(path, n)}: expected key=value, got {raw.strip()[:80]!r}")
        if key not in KEYS and key.lower() in KEYS:
            # Strict, as the datasets write it: a near-miss is named, not ignored (a 'Vmin' would
            # silently give other bounds) nor reported as a missing key.
            raise ScanError(f"{where(path, n)}: found {key!r}; keys are lower case (expected {key.lower()}=)")
        if key in values:
            raise ScanError(f"{where(path, n)}: {key} is given twice (first on line {lines[key]})")
        values[key], lines[key] = value.strip(), n
    missing = [k for k in REQUIRED if k not in values]
    if missing:
        raise ScanError(f"{path}: missing {', '.join(missing)} (a Middlebury calib.txt has cam0, cam1, doffs, "
                        "baseline, width, height, ndisp, vmin, vmax)")
    K0 = _matrix(values["cam0"], path, lines["cam0"], "cam0")
    K1 = _matrix(values["cam1"], path, lines["cam1"], "cam1")
    if not (np.isclose(K0[0, 0], K1[0, 0], rtol=1e-6) and np.isclose(K0[1, 1], K1[1, 1], rtol=1e-6)
            and np.isclose(K0[1, 2], K1[1, 2], rtol=1e-6, atol=1e-6)):
        raise ScanError(f"{where(path, lines['cam1'])}: cam1: a rectified pair has cam0's focal lengths and "
                        f"principal row; got f {K1[0, 0]:g}, {K1[1, 1]:g}, cy {K1[1, 2]:g} against cam0's "
                        f"{K0[0, 0]:g}, {K0[1, 1]:g}, {K0[1, 2]:g}")
    num = {k: parse_float(values[k], path, lines[k], k) for k in ("doffs", "baseline", "width", "height", "ndisp",
                                                                  "vmin", "vmax") if k in values}
    if not num["baseline"] > 0:
        raise ScanError(f"{where(path, lines['baseline'])}: baseline: expected a positive distance, got {values['baseline']}")
    if not num["baseline"] * K0[0, 0] < 1e30:
        raise ScanError(f"{where(path, lines['baseline'])}: baseline: {values['baseline']} times the focal length "
                        "overflows every depth; expected the camera distance (mm in Middlebury)")
    if not np.isclose(num["doffs"], K1[0, 2] - K0[0, 2], rtol=1e-4, atol=1e-3):
        raise ScanError(f"{where(path, lines['doffs'])}: doffs: expected cam1's cx minus cam0's "
                        f"({K1[0, 2] - K0[0, 2]:g}), got {values['doffs']}")
    for k in ("width", "height"):
        if k in num and (num[k] != int(num[k]) or num[k] < 1):
            raise ScanError(f"{where(path, lines[k])}: {k}: expected a positive whole number of pixels, got {values[k]}")
    return Calib(K0, K1, num["doffs"], num["baseline"],
                 int(num["width"]) if "width" in num else None, int(num["height"]) if "height" in num else None,
                 num.get("ndisp"), num.get("vmin"), num.get("vmax"), path, lines)


def ground_truth_file(folder) -> Path | None:
    """The pair's ground-truth disparity file (the first of :data:`GT_NAMES` there), None where
    it has none; a name that is there but not a file (a folder) is refused, not taken for none."""
    for n in GT_NAMES:
        path = Path(folder) / n
        if path.is_file():
            return path
        if path.exists() or path.is_symlink():
            what = "a folder" if path.is_dir() else "a link to nothing" if not path.exists() else "not a file"
            raise ScanError(f"{path}: {what}; expected the left view's ground-truth disparity (a PFM file), "
                            f"or no {n} where the pair has none")
    return None
