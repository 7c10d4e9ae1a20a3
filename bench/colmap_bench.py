"""Phase timings of ``ucs-colmap`` on generated photo sets: ``python -m ucsnet_deploy.bench.colmap_bench``.

For each count of photos (default 5, 10 and 30 at 640x480) a scene is rendered
(:func:`ucsnet_deploy.synth.scene.synthesize`, PNG), its images alone go through
:func:`ucsnet_deploy.colmap.cli.convert_source` (SIFT, exhaustive matching, incremental
mapping, undistortion and the scan), and the time of each phase is reported with the registered
count and the pose error after one similarity (:func:`ucsnet_deploy.colmap.align.pose_errors`).
Rendering is not timed. A JSON of the rows goes to ``--json`` where given.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import tempfile
from pathlib import Path

import numpy as np

from ucsnet_deploy.colmap.align import centres, pose_errors
from ucsnet_deploy.colmap.cli import convert_source
from ucsnet_deploy.colmap.sfm import SfmOptions
from ucsnet_deploy.common.cliargs import size_type
from ucsnet_deploy.common.fsutil import write_text_atomic
from ucsnet_deploy.formats.mvsnet import read_cam
from ucsnet_deploy.synth.scene import synthesize

PHASES = ("features", "matching", "mapping", "plan", "scan")


def bench_one(root: Path, views: int, size, threads: int, seed: int = 3) -> dict:
    scene = root / f"scene{views}"
    synthesize(scene, seed=seed, views=views, width=size[0], height=size[1], image_format="png")
    info = convert_source(scene / "images", root / f"scan{views}", options=SfmOptions(threads=threads),
                          log=lambda msg: None)
    ids = range(info["views"])
    est = np.stack([read_cam(root / f"scan{views}" / "cams" / f"{i:08d}_cam.txt").extrinsic for i in ids])
    true = np.stack([read_cam(scene / "cams" / f"{i:08d}_cam.txt").extrinsic for i in ids])
    _, centre_err, rot_err = pose_errors(est, true)
    c = centres(true)
    extent = max(np.linalg.norm(a - b) for a in c for b in c)
    return {"photos": views, "size": list(size), "registered": info["registered"],
            "seconds": {k: round(info["seconds"].get(k, float("nan")), 2) for k in PHASES},
            "total_s": round(sum(info["seconds"].values()), 2),
            "max_centre_error_of_extent": float(centre_err.max() / extent),
            "max_rotation_error_deg": float(rot_err.max())}


def main(argv=None):
    p = argparse.ArgumentParser(prog="python -m ucsnet_deploy.bench.colmap_bench", description=__doc__.split("\n")[0])
    p.add_argument("--views", type=int, nargs="+", default=[5, 10, 30])
    p.add_argument("--size", type=size_type(), default=(640, 480))
    p.add_argument("--threads", type=int, default=os.cpu_count() or 1)
    p.add_argument("--json", help="write the rows here")
    args = p.parse_args(argv)
    rows = []
    with tempfile.TemporaryDirectory(prefix="ucs-colmap-bench-") as tmp:
        for n in args.views:
            row = bench_one(Path(tmp), n, args.size, args.threads)
            rows.append(row)
            s = row["seconds"]
            print(f"{n:3d} photos {args.size[0]}x{args.size[1]}: registered {row['registered']:3d}; "
                  + ", ".join(f"{k} {s[k]:.1f} s" for k in PHASES) + f"; total {row['total_s']:.1f} s; "
                  f"pose error {row['max_centre_error_of_extent']:.3%} of the rig, "
                  f"{row['max_rotation_error_deg']:.3f} deg", flush=True)
    if args.json:
        write_text_atomic(args.json, json.dumps({"machine": platform.processor() or platform.machine(),
                                                 "cpus": os.cpu_count(), "threads": args.threads,
                                                 "rows": rows}, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
