"""The real Middlebury 2014 *Motorcycle* pair that scikit-image ships, written as a pair folder in
the Middlebury layout that ``ucs-stereo`` reads: the pair the README's real-pair figures are of.

    python -m ucsnet_deploy.stereo.motorcycle PAIR      # im0.png, im1.png, calib.txt, disp0.pfm
    ucs-stereo PAIR --out SCAN --sgbm

Convention: the calibration scikit-image documents for its quarter-size images (f = 994.978 px,
principal point (311.193, 254.877), the right camera's ``doffs`` = 31.086 px further right,
baseline 193.001 mm), so depth ``z = f * baseline / (disparity + doffs)`` in mm; the disparity
bounds are Middlebury's for the full-size pair (32 and 256) at a quarter of the size. The ground
truth is scikit-image's disparity, infinite where unknown (as Middlebury writes it).
"""

from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path

import numpy as np

from ucsnet_deploy.common.cliargs import make_parser
from ucsnet_deploy.common.errors import UcsError, cli_entry

#: scikit-image's calibration of its quarter-size pair (pixels; baseline in mm).
MOTORCYCLE = {"f": 994.978, "cx": 311.193, "cy": 254.877, "doffs": 31.086, "baseline": 193.001}
#: ``vmin``, ``vmax`` written into calib.txt: Middlebury's bounds (32, 256) at a quarter of the size.
DISPARITY_BOUNDS = (8, 64)
#: The files of the folder written (the Middlebury layout's names).
FILES = ("im0.png", "im1.png", "calib.txt", "disp0.pfm")


def motorcycle_cameras(x0: float = 0.0, y0: float = 0.0):
    """``(K0, K1)``: the left and right intrinsics of the pair's images, or of a crop of them
    whose top-left pixel is ``(x0, y0)`` (only the principal points move); the right camera's
    principal point is ``doffs`` further right, both cameras a baseline apart along x."""
    c = MOTORCYCLE
    K0 = np.array([[c["f"], 0, c["cx"] - x0], [0, c["f"], c["cy"] - y0], [0, 0, 1]])
    K1 = K0.copy()
    K1[0, 2] += c["doffs"]
    return K0, K1


def _matrix(K) -> str:
    return "[" + "; ".join(" ".join(repr(float(v)) for v in row) for row in K) + "]"


def write_motorcycle(out) -> Path:
    """Write the pair folder at ``out`` (a new or empty folder, or one this wrote: replaced whole)."""
    import cv2

    from ucsnet_deploy.common.fsutil import atomic_directory
    from ucsnet_deploy.formats.pfm import write_pfm

    try:
        import skimage.data
    except ImportError:
        raise UcsError("the Motorcycle pair comes with scikit-image: pip install 'ucsnet-deploy[synth]'") from None
    left, right, disp = skimage.data.stereo_motorcycle()
    c = MOTORCYCLE
    K0, K1 = motorcycle_cameras()
    calib = (f"cam0={_matrix(K0)}\ncam1={_matrix(K1)}\ndoffs={c['doffs']!r}\nbaseline={c['baseline']!r}\n"
             f"width={left.shape[1]}\nheight={left.shape[0]}\nndisp={DISPARITY_BOUNDS[1]}\nisint=0\n"
             f"vmin={DISPARITY_BOUNDS[0]}\nvmax={DISPARITY_BOUNDS[1]}\n")
    out = Path(out)
    with atomic_directory(out, is_replaceable=lambda p: all((p / name).is_file() for name in FILES),
                          own_entries=FILES) as tmp:
        for name, img in (("im0.png", left), ("im1.png", right)):
            if not cv2.imwrite(str(tmp / name), cv2.cvtColor(img, cv2.COLOR_RGB2BGR)):
                raise UcsError(f"{out / name}: cannot be written")
        (tmp / "calib.txt").write_text(calib, encoding="utf-8")
        write_pfm(tmp / "disp0.pfm", np.where(np.isfinite(disp), disp, np.inf).astype(np.float32))
    return out


def build_parser() -> argparse.ArgumentParser:
    p = make_parser("python -m ucsnet_deploy.stereo.motorcycle",
                    "Write scikit-image's real Motorcycle pair (with ground truth) as a Middlebury pair folder "
                    "for ucs-stereo.")
    p.add_argument("out", help="the pair folder to write (new, empty, or an earlier one of this: replaced whole)")
    return p


@cli_entry
def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    out = write_motorcycle(args.out)
    print(f"wrote {out} ({', '.join(FILES)})")
    print(f"next: ucs-stereo {shlex.quote(str(out))} --out SCAN --sgbm", file=sys.stderr)  # pasteable
    return 0


if __name__ == "__main__":
    sys.exit(main())
