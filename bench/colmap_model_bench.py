"""Phase timings of a large COLMAP project through ``ucs-colmap MODEL_DIR`` and ``ucs-run WORKSPACE``.

    python -m ucsnet_deploy.bench.colmap_model_bench [--images 300] [--points 200000]
        [--size 1600x1200] [--camera-model SIMPLE_RADIAL] [--encoding bin] [--reps 3] [--json OUT.json]

A project is generated deterministically (:func:`synthetic_project`): ``--images`` cameras on a
ring around a ball of ``--points`` sparse points, all looking at its centre, one distorting
camera (``SIMPLE_RADIAL`` or ``OPENCV``, so that the undistortion paths run), each point
observed by 3 to 10 neighbouring cameras (about 6.5 ``--points`` observations) at its
projection plus 0.3 px of noise, and as many 2D points observing nothing, shuffled in among
them, as COLMAP keeps its unmatched keypoints. Point ids have gaps and the files list images
and points out of id order, as COLMAP's do. The images are one solid PNG of the camera's size,
linked under every name: the plan reads only their headers, and writing the scan's images
(decoding, undistorting, encoding) is not timed here.

Each repetition times, on fresh objects:

- ``read``: parsing ``cameras``, ``images`` and ``points3D`` (each file checked on its own);
- ``checks``: :func:`read_model`'s checks across the files (names, cameras, every observation
  named back by its point and every track element by its image);
- ``plan``: :func:`~ucsnet_deploy.colmap.convert.plan_scan` end to end, and three of its parts
  again on their own: ``reprojection`` (each view's camera held to its observations),
  ``depth ranges`` and ``view scores`` (MVSNet's view selection over shared points; ``sources``
  ranks them);
- ``scan_model``: the scan's own sparse model (undistorted 2D points, tracks rebuilt);
- ``write``: that model written (binary, or text with ``--encoding txt``);
- ``colmap-output``: ``ucs-run --colmap-output``'s sparse model of the scan's one (tracks among
  the views, a 2D point at each projection), without its depth maps.

Printed: the median of each phase over ``--reps`` and the digest of what the project becomes
(``pair.txt``, the cams, the scan's ``sparse/`` and the colmap-output model), which two versions
of the code must agree on.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

from ucsnet_deploy.colmap import convert
from ucsnet_deploy.colmap.cameras import project
from ucsnet_deploy.colmap.dense_output import _sparse_model, model_tracks
from ucsnet_deploy.common.cliargs import size_type
from ucsnet_deploy.common.errors import cli_entry
from ucsnet_deploy.common.fsutil import write_text_atomic
from ucsnet_deploy.formats.colmap_model import (ColmapCamera, ColmapImage, ColmapPoint, SparseModel,
                                                _check_model, _read_files, rotation_to_qvec, write_model)
from ucsnet_deploy.formats.mvsnet import write_cam, write_pair

#: Distortion of the generated camera: mild barrel, as a phone's or a DSLR's zoom at its wide end.
CAMERA_MODELS = {"SIMPLE_RADIAL": [-0.04], "OPENCV": [-0.04, 0.01, 2e-4, -1e-4]}
RING_RADIUS = 6.0
BALL_RADIUS = 1.5
TRACK_LENGTHS = (3, 10)
NOISE_PX = 0.3
PHASES = ("read", "checks", "plan", "reprojection", "depth ranges", "view scores", "sources", "scan_model",
          "write", "colmap-output")


def _look_at(centre: np.ndarray) -> np.ndarray:
    """World-to-camera rotation of a camera at ``centre`` looking at the origin, world z up
    (OpenCV axes: rows right, down, forward)."""
    forward = -centre / np.linalg.norm(centre)
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    return np.stack([right, np.cross(forward, right), forward])


def synthetic_model(images: int = 300, points: int = 200_000, size=(1600, 1200), camera_model="SIMPLE_RADIAL",
                    seed: int = 0) -> SparseModel:
    """The generated model of :mod:`this bench <ucsnet_deploy.bench.colmap_model_bench>`."""
    rng = np.random.default_rng(seed)
    w, h = size
    f = 0.875 * w  # 85 degrees across at 1600x1200
    lead = [f, w / 2, h / 2] if camera_model.startswith("SIMPLE") else [f, f, w / 2, h / 2]
    camera = ColmapCamera(1, camera_model, w, h, np.array(lead + CAMERA_MODELS[camera_model], np.float64))
    angle = 2 * np.pi * np.arange(images) / images
    centres = np.stack([RING_RADIUS * np.cos(angle), RING_RADIUS * np.sin(angle), 0.6 * np.sin(3 * angle)], 1)
    rotations = np.stack([_look_at(c) for c in centres])
    tvecs = -np.einsum("nij,nj->ni", rotations, centres)
    image_ids = rng.permutation(images) + 1  # names in ring order, ids not

    direction = rng.normal(size=(points, 3))
    xyz = direction / np.linalg.norm(direction, axis=1, keepdims=True) * (BALL_RADIUS * rng.random((points, 1)) ** (1 / 3))
    point_ids = np.cumsum(rng.integers(1, 4, points))  # gaps, as COLMAP leaves where it merged or dropped points
    lengths = rng.integers(TRACK_LENGTHS[0], TRACK_LENGTHS[1] + 1, points)
    first = rng.integers(0, images, points)
    owner = np.repeat(np.arange(points), lengths)
    step = np.arange(lengths.sum()) - np.repeat(np.cumsum(lengths) - lengths, lengths)
    view = (first[owner] + step) % images  # a run of neighbouring cameras

    xc = np.einsum("nij,nj->ni", rotations[view], xyz[owner]) + tvecs[view]
    u, v = project(camera, xc[:, 0] / xc[:, 2], xc[:, 1] / xc[:, 2])
    uv = np.stack([u, v], 1) + rng.normal(0.0, NOISE_PX, (len(view), 2))
    # As many 2D points that observe nothing, spread over the image, then each image's shuffled.
    spare_view = np.repeat(np.arange(images), np.bincount(view, minlength=images))
    spare_uv = rng.random((len(spare_view), 2)) * [w, h]
    all_view = np.concatenate([view, spare_view])
    all_uv = np.concatenate([uv, spare_uv])
    all_pid = np.concatenate([point_ids[owner], np.full(len(spare_view), -1)])
    order = np.lexsort((rng.random(len(all_view)), all_view))
    bounds = np.searchsorted(all_view[order], np.arange(images + 1))
    idx_of = np.empty(len(all_view), np.int64)
    idx_of[order] = np.arange(len(order)) - bounds[all_view[order]]

    model_images = {}
    for k in rng.permutation(images):
        rows = order[bounds[k]:bounds[k + 1]]
        iid = int(image_ids[k])
        model_images[iid] = ColmapImage(iid, rotation_to_qvec(rotations[k]), tvecs[k].copy(), 1, f"IMG_{k:04d}.png",
                                        all_uv[rows].copy(), all_pid[rows].astype(np.int64))
    track_view = image_ids[view]
    track_idx = idx_of[:len(view)]
    starts = np.cumsum(lengths) - lengths
    colours = rng.integers(0, 256, (points, 3)).astype(np.uint8)
    errors = rng.random(points) * 0.8
    model_points = {}
    for k in rng.permutation(points):
        s, e = starts[k], starts[k] + lengths[k]
        pid = int(point_ids[k])
        model_points[pid] = ColmapPoint(pid, xyz[k].copy(), colours[k].copy(), float(errors[k]),
                                        track_view[s:e].astype(np.int64), track_idx[s:e].astype(np.int64))
    return SparseModel({1: camera}, model_images, model_points)


def synthetic_project(root, images: int = 300, points: int = 200_000, size=(1600, 1200),
                      camera_model: str = "SIMPLE_RADIAL", encoding: str = "bin", seed: int = 0) -> Path:
    """A COLMAP workspace at ``root`` (``sparse/0`` and ``images/``) of :func:`synthetic_model`;
    returns ``root``."""
    import cv2

    root = Path(root)
    model = synthetic_model(images, points, size, camera_model, seed)
    write_model(root / "sparse" / "0", model, binary=encoding == "bin")
    (root / "images").mkdir(parents=True)
    ok, png = cv2.imencode(".png", np.full((size[1], size[0], 3), 128, np.uint8))
    solid = root / "solid.png"
    solid.write_bytes(png.tobytes())
    for im in model.images.values():
        try:
            os.link(solid, root / "images" / im.name)
        except OSError:  # a file system without hard links
            (root / "images" / im.name).write_bytes(png.tobytes())
    return root


def _written(plan) -> list:
    return [(v.image.image_id, f"{v.view_id:08d}.png", v.camera) for v in plan.views]


def _colmap_output_inputs(plan, model: SparseModel):
    """``_sparse_model``'s inputs for every view as ``ucs-run --colmap-output`` makes them."""
    image_ids = {v.view_id: v.image.image_id for v in plan.views}
    cameras, images, views = {}, {}, {}
    for v in plan.views:
        cam = v.scan_camera()
        K, E = cam.intrinsic, cam.extrinsic
        iid = image_ids[v.view_id]
        cameras[iid] = ColmapCamera(iid, "PINHOLE", v.camera.width, v.camera.height,
                                    np.array([K[0, 0], K[1, 1], K[0, 2] + 0.5, K[1, 2] + 0.5]))
        images[iid] = ColmapImage(iid, rotation_to_qvec(E[:3, :3]), E[:3, 3].copy(), iid, v.image.name)
        views[v.view_id] = (None, K, E, None)
    return cameras, images, views, image_ids


def _timed(times: dict, name: str, fn, *args):
    t0 = time.perf_counter()
    out = fn(*args)
    times.setdefault(name, []).append(time.perf_counter() - t0)
    return out


def run_once(root: Path, work: Path, encoding: str, times: dict) -> dict:
    """One repetition: every phase timed into ``times`` (name -> list of seconds); returns the
    digests of what was made."""
    folder = root / "sparse" / "0"
    read = _timed(times, "read", _read_files, folder, encoding)
    _timed(times, "checks", _check_model, folder, encoding, *read)
    cameras, (images, _, _), (points, _, _) = read
    model = SparseModel(cameras, images, points, folder)
    images_dir = root / "images"
    plan = _timed(times, "plan", convert.plan_scan, model, images_dir)

    ordered = [v.image for v in plan.views]
    images_file = convert._model_file(model, "images")
    t0 = time.perf_counter()
    pts = convert.points_in_id_order(model)
    convert._check_views(model, ordered, images_file, pts)
    times.setdefault("reprojection", []).append(time.perf_counter() - t0)
    t0 = time.perf_counter()
    seen_by_image = convert.observed_points(model)
    seen = [seen_by_image[im.image_id] for im in ordered]
    centres = np.array([im.centre for im in ordered])
    t1 = time.perf_counter()
    views, _ = convert._views_with_ranges(ordered, [v.camera for v in plan.views],
                                          [v.resized_from for v in plan.views], images_dir, seen, pts[1], images_file)
    t2 = time.perf_counter()
    scores = convert.view_scores(centres, seen, pts[1])
    t3 = time.perf_counter()
    convert.rank_sources(scores, centres, refuse=convert._baseline_rule(views, images_file))
    t4 = time.perf_counter()
    times.setdefault("depth ranges", []).append(t2 - t1)
    times.setdefault("view scores", []).append(t1 - t0 + t3 - t2)
    times.setdefault("sources", []).append(t4 - t3)

    scan = _timed(times, "scan_model", convert.scan_model, model, _written(plan))
    out = work / "sparse"
    _timed(times, "write", write_model, out, scan, encoding == "bin")
    t0 = time.perf_counter()
    cameras, images, views, image_ids = _colmap_output_inputs(plan, scan)
    dense = _sparse_model(cameras, images, views, image_ids, *model_tracks(scan, image_ids))
    times.setdefault("colmap-output", []).append(time.perf_counter() - t0)
    write_model(work / "colmap-output", dense)

    write_pair(work / "pair.txt", plan.pairs)
    cams = hashlib.sha256()
    for v in plan.views:
        write_cam(work / "cam.txt", v.scan_camera())
        cams.update((work / "cam.txt").read_bytes())
    digest = lambda *paths: hashlib.sha256(b"".join(p.read_bytes() for p in paths)).hexdigest()[:16]  # noqa: E731
    return {"observations": sum(int((im.point3D_ids >= 0).sum()) for im in model.images.values()),
            "pair.txt": digest(work / "pair.txt"), "cams": cams.hexdigest()[:16],
            "sparse": digest(*sorted(out.iterdir())),
            "colmap-output": digest(*sorted((work / "colmap-output").iterdir())),
            "notes": len(plan.notes), "warnings": len(plan.warnings)}


def build_parser():
    p = argparse.ArgumentParser(prog="python -m ucsnet_deploy.bench.colmap_model_bench",
                                description=__doc__.split("\n\n")[0])
    p.add_argument("--images", type=int, default=300, help="registered images (default %(default)s)")
    p.add_argument("--points", type=int, default=200_000, help="sparse points (default %(default)s)")
    p.add_argument("--size", type=size_type(), default=(1600, 1200), help="camera size (default 1600x1200)")
    p.add_argument("--camera-model", choices=sorted(CAMERA_MODELS), default="SIMPLE_RADIAL")
    p.add_argument("--encoding", choices=("bin", "txt"), default="bin", help="the model's files (default bin)")
    p.add_argument("--reps", type=int, default=3, help="repetitions; medians are printed (default 3)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--json", help="write the timings and digests here")
    return p


@cli_entry
def main(argv=None):
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.images < 3 or args.points < 10 or args.reps < 1:
        parser.error("expected --images >= 3, --points >= 10 and --reps >= 1")
    times: dict[str, list[float]] = {}
    with tempfile.TemporaryDirectory(prefix="ucs-colmap-model-bench-") as tmp:
        t0 = time.perf_counter()
        root = synthetic_project(Path(tmp) / "project", args.images, args.points, args.size, args.camera_model,
                                 args.encoding, args.seed)
        made = time.perf_counter() - t0
        digests = None
        for rep in range(args.reps):
            work = Path(tmp) / f"rep{rep}"
            work.mkdir()
            got = run_once(root, work, args.encoding, times)
            if digests is not None and got != digests:
                raise RuntimeError(f"repetition {rep} made other files than the first: {got} != {digests}")
            digests = got
    medians = {k: statistics.median(times[k]) for k in PHASES}
    print(f"{args.images} images {args.size[0]}x{args.size[1]} ({args.camera_model}), {args.points} points, "
          f"{digests['observations']} observations, {args.encoding} model (generated in {made:.1f} s); medians of "
          f"{args.reps} repetition(s):")
    width = max(map(len, PHASES))
    for k in PHASES:
        part = "  (part of plan)" if k in ("reprojection", "depth ranges", "view scores", "sources") else ""
        print(f"  {k:<{width}}  {medians[k]:8.3f} s{part}")
    print("digests: " + ", ".join(f"{k} {v}" for k, v in digests.items()))
    if args.json:
        write_text_atomic(args.json, json.dumps({
            "images": args.images, "points": args.points, "size": list(args.size), "camera_model": args.camera_model,
            "encoding": args.encoding, "reps": args.reps,
            "seconds_median": medians, "seconds": times, "digests": digests}, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
