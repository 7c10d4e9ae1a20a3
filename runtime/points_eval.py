"""Point-cloud accuracy and completeness as the DTU benchmark defines them, and a scan's
ground-truth cloud.

*Accuracy*: per fused point, the distance to the nearest ground-truth point. *Completeness*:
per ground-truth point, the distance to the nearest fused point. Each is summarised by the mean
(and median) of its distances below ``max_dist`` (outliers at or beyond it are not averaged;
the fraction below is reported beside), *overall* is the mean of the two means. Both clouds may
first be reduced to one point per voxel of size ``downsample``, or the fused cloud alone by
DTU's greedy reduction (:func:`reduce_points`).

With the DTU evaluation files (:mod:`ucsnet_deploy.formats.dtu_eval`), as the official
evaluation (BaseEvalMain_web.m, PointCompareMain.m) applies them: the fused cloud is first
reduced with ``dst`` = 0.2 mm (unless ``downsample`` is given, which replaces it; the reference
cloud is used as it is, already reduced); accuracy counts only the fused points in an observed
voxel of the observation mask, completeness only the reference points above the ground plane;
points outside MaxDistCP's grid of 60 mm blocks (:func:`.dtu_eval.block_grid`) get the official
distance 60, beyond ``max_dist``, and are left out of both (counted in ``dtu``). The other cloud
is used whole (accuracy is measured to the entire reference cloud, completeness to all fused
points).

Clouds of two scenes, or of one in two frames or units, give figures that mean nothing:
:func:`cloud_overlap` flags clouds whose bounding boxes do not meet or whose median accuracy
distance is large for the ground truth's extent (``warning``, which ucs-eval prints).

Convention: both clouds in one world frame and unit (the cameras'); distances are Euclidean in
that unit. Non-finite points are dropped. Voxel ``(i, j, k)`` of size ``v`` holds the points
with ``floor(p / v) == (i, j, k)``; a reduced cloud keeps the first point of each voxel in
input order (a real sample, so it stays on the surface it was measured on).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ucsnet_deploy.common.errors import UcsError
from ucsnet_deploy.common.numeric import stable_norm
from ucsnet_deploy.common.tables import format_table
from ucsnet_deploy.formats import dtu_eval
from ucsnet_deploy.formats.ply_reader import read_ply_points

from .evaluate import check_run_folder, finite_or_none, has_ground_truth, read_depth_gt, units_label

EXTRA = "eval"
REDUCE_SEED = dtu_eval.REDUCE_SEED


def require_scipy(what: str = "--points") -> None:
    """Raise a :class:`UcsError` naming the extra to install where scipy is missing."""
    try:
        import scipy.io  # noqa: F401
        import scipy.spatial  # noqa: F401
    except ImportError:
        raise UcsError(f"{what} needs scipy, which is not installed: pip install "
                       f"'ucsnet-deploy[{EXTRA}]'") from None


def voxel_downsample(points: np.ndarray, voxel: float, what: str = "--downsample") -> np.ndarray:
    """Ascending indices of one point per occupied voxel of size ``voxel`` (the first one);
    ``what`` names the voxel size in the refusal of one too small for the cloud's extent."""
    if len(points) == 0:
        return np.zeros(0, np.int64)
    points = np.asarray(points, np.float64)
    with np.errstate(over="ignore"):
        scaled = np.floor(points / voxel)
    # Voxel indices from 2^53 on would overflow the int64 arithmetic below (the shift to the
    # corner, the one-integer keys): the points so far out (outliers, a few at most) are told apart
    # by their float indices, whole numbers there, or where an index overflows float64 itself by
    # the coordinate; they share no voxel with the others.
    far = ~(np.abs(scaled).max(axis=1) < 2.0 ** 53)  # inf too
    if far.mean() > 0.5:  # most of the cloud: the voxel is no length in the scene
        raise UcsError(f"{what} {voxel:g}: {int(far.sum())} of the cloud's {len(far)} points lie over 2^53 voxels "
                       f"of that size from the origin; expected a voxel size that is a length in the scene")
    if far.any():
        near = np.flatnonzero(~far)
        index = scaled[far]
        overflow = ~np.isfinite(index)
        key = np.concatenate([np.where(overflow, points[far], index), overflow], axis=1)
        _, first_far = np.unique(key, axis=0, return_index=True)
        kept = near[voxel_downsample(points[near], voxel, what)]
        return np.sort(np.r_[kept, np.flatnonzero(far)[first_far]])
    cells = scaled.astype(np.int64)
    cells -= cells.min(axis=0)
    span = cells.max(axis=0) + 1
    if float(np.prod(span.astype(np.float64))) < 2.0 ** 62:
        # One integer per voxel: a 1D unique is several times faster than np.unique(axis=0).
        keys = (cells[:, 0] * span[1] + cells[:, 1]) * span[2] + cells[:, 2]
        _, first = np.unique(keys, return_index=True)
    else:
        _, first = np.unique(cells, axis=0, return_index=True)
    return np.sort(first)


# --------------------------------------------------------------------------------------------
# DTU's greedy reduction (reducePts_haa.m): no two kept points within dst of each other


def reduce_points(points: np.ndarray, dst: float, seed: int = REDUCE_SEED,
                  order: np.ndarray | None = None) -> np.ndarray:
    """Ascending indices of the points (N, 3) that DTU's reduction keeps.

    The points are visited in the order ``order`` (a permutation of ``range(N)``; default a
    random one, ``np.random.default_rng(seed).permutation(N)``); a visited point not yet removed
    is kept and removes every other point at a distance ``<= dst`` from it (MATLAB's
    ``rangesearch`` includes the radius). So no two kept points are within ``dst``, and every
    removed point is within ``dst`` of a kept point visited before it.

    A grid of cells of side ``dst`` (a hair wider, against rounding): the points within
    ``dst`` of a point lie in its cell's 27 neighbours. Cells are sorted lexicographically, so
    the three neighbours along z are adjacent: nine binary searches per kept point.
    """
    p = np.ascontiguousarray(np.asarray(points, np.float64).reshape(-1, 3))
    n = len(p)
    if not (np.isfinite(dst) and dst > 0):
        raise ValueError(f"reduce_points: dst must be a positive number, got {dst}")
    if n == 0:
        return np.zeros(0, np.int64)
    if not np.isfinite(p).all():
        raise ValueError("reduce_points: the points must be finite")
    if order is None:
        order = np.random.default_rng(seed).permutation(n)
    order = np.asarray(order, np.int64)
    if order.shape != (n,):
        raise ValueError(f"reduce_points: order must be a permutation of {n} indices, got shape {order.shape}")
    # Cell coordinates from the cloud's corner, clipped (monotonically, so neighbours stay
    # neighbours) where a far outlier would overflow int64.
    q = np.floor((p - p.min(axis=0)) / (dst * (1 + 1e-6)))
    cells = np.minimum(q, 2.0 ** 62).astype(np.int64)
    span = cells.max(axis=0) + 1
    if float(np.prod(span.astype(np.float64))) < 2.0 ** 62:
        # One integer per cell, in the same lexicographic order: a 1D sort is faster.
        by_cell = np.argsort((cells[:, 0] * span[1] + cells[:, 1]) * span[2] + cells[:, 2], kind="stable")
    else:
        by_cell = np.lexsort((cells[:, 2], cells[:, 1], cells[:, 0]))
    sorted_cells = cells[by_cell]
    new = np.r_[True, np.any(sorted_cells[1:] != sorted_cells[:-1], axis=1)]
    starts = np.r_[np.flatnonzero(new), n].astype(np.int64)
    cell_of = np.cumsum(new) - 1  # per sorted point, its cell among the unique ones
    rank = np.empty(n, np.int64)
    rank[by_cell] = np.arange(n)
    removed = _reduce_kernel()(p[by_cell], np.ascontiguousarray(sorted_cells[new]), starts,
                               cell_of.astype(np.int64), rank[order], float(dst) ** 2)
    keep = np.zeros(n, bool)
    keep[by_cell] = ~removed
    return np.flatnonzero(keep)


def _reduce_greedy(pts, ucells, starts, cell_of, visit, dst2):
    """The greedy pass over the points sorted by cell (``pts``): ``ucells`` (K, 3) the
    occupied cells in lexicographic order, ``starts`` (K + 1) where each one's points begin,
    ``cell_of`` each point's cell, ``visit`` the visiting order; whether each point was removed."""
    n, k = len(pts), len(ucells)
    removed = np.zeros(n, np.bool_)
    for t in range(n):
        i = visit[t]
        if removed[i]:
            continue
        c = cell_of[i]
        cx, cy, cz = ucells[c, 0], ucells[c, 1], ucells[c, 2]
        px, py, pz = pts[i, 0], pts[i, 1], pts[i, 2]
        for dx in range(-1, 2):
            for dy in range(-1, 2):
                x, y, z0 = cx + dx, cy + dy, cz - 1
                # The first cell >= (x, y, z0), lexicographically.
                lo, hi = 0, k
                while lo < hi:
                    mid = (lo + hi) >> 1
                    mx, my, mz = ucells[mid, 0], ucells[mid, 1], ucells[mid, 2]
                    if mx < x or (mx == x and (my < y or (my == y and mz < z0))):
                        lo = mid + 1
                    else:
                        hi = mid
                m = lo
                while m < k and ucells[m, 0] == x and ucells[m, 1] == y and ucells[m, 2] <= cz + 1:
                    for j in range(starts[m], starts[m + 1]):
                        if j != i and not removed[j]:
                            ex, ey, ez = pts[j, 0] - px, pts[j, 1] - py, pts[j, 2] - pz
                            if ex * ex + ey * ey + ez * ez <= dst2:
                                removed[j] = True
                    m += 1
    return removed


_COMPILED = {}


def _reduce_kernel():
    """:func:`_reduce_greedy` compiled by numba (once per process; cached on disk in the
    per-user cache, as the custom operators' kernels)."""
    if "reduce" not in _COMPILED:
        from ucsnet_deploy.backends.cache import cached_njit

        _COMPILED["reduce"] = cached_njit(_reduce_greedy, nogil=True)
    return _COMPILED["reduce"]


def _spread_bits(v: np.ndarray) -> np.ndarray:
    """Each of the low 21 bits of ``v`` (uint64) moved to every third bit position."""
    v = v & np.uint64(0x1FFFFF)
    for shift, mask in ((32, 0x1F00000000FFFF), (16, 0x1F0000FF0000FF), (8, 0x100F00F00F00F00F),
                        (4, 0x10C30C30C30C30C3), (2, 0x1249249249249249)):
        v = (v | (v << np.uint64(shift))) & np.uint64(mask)
    return v


def spatial_order(points: np.ndarray, bits: int = 10) -> np.ndarray:
    """A permutation that puts ``points`` (N, 3) in Morton (Z-curve) order on a 2^bits grid."""
    lo = points.min(axis=0)
    extent = float((points.max(axis=0) - lo).max()) or 1.0
    cells = ((points - lo) * ((2 ** bits - 1) / extent)).astype(np.uint64)
    key = _spread_bits(cells[:, 0]) | (_spread_bits(cells[:, 1]) << np.uint64(1)) \
        | (_spread_bits(cells[:, 2]) << np.uint64(2))
    return np.argsort(key)


def nearest_distances(query: np.ndarray, reference: np.ndarray, max_dist: float | None = None,
                      workers: int = 1) -> np.ndarray:
    """Per query point (N, 3), the distance to the nearest reference point (M, 3).

    With ``max_dist``, distances at or beyond it may come back as ``inf`` (the tree stops
    searching there, which makes outliers cheap); all distances below it are exact.
    """
    from scipy.spatial import cKDTree

    if len(query) == 0:
        return np.zeros(0)
    if len(reference) == 0:
        return np.full(len(query), np.inf)
    # The bound is widened a hair so that a distance just below max_dist is never cut off by
    # the tree's squared-distance rounding; callers compare against max_dist themselves.
    bound = np.inf if max_dist is None else max_dist * (1 + 1e-9)
    # Midpoint splits build in a third of the time of median splits (0.7 s against 2.0 s for
    # 1.5M points) and queried as fast here.
    tree = cKDTree(reference, balanced_tree=False, compact_nodes=False)
    # Neighbouring queries walk the same branches: in Morton order the 1M scattered queries of
    # bench/points_bench.py took 3.2 s instead of 9.7 s (shared 2-core machine, under load).
    order = spatial_order(query)
    d = np.empty(len(query))
    d[order], _ = tree.query(query[order], k=1, distance_upper_bound=bound, workers=workers)
    return d


def distance_summary(d: np.ndarray, max_dist: float | None) -> dict:
    """Mean and median over the distances below ``max_dist`` (the finite ones where None), with
    counts; a mean or median over no distance is None (undefined), never NaN or infinity.

    An infinite distance (a point with nothing to be near: the other cloud is empty) is an
    outlier whatever ``max_dist`` is."""
    below = d[d < max_dist] if max_dist is not None else d[np.isfinite(d)]
    return {"points": int(d.size), "within_max_dist": int(below.size),
            "fraction_within_max_dist": float(below.size / d.size) if d.size else None,
            "mean": finite_or_none(below.mean()) if below.size else None,
            "median": finite_or_none(np.median(below)) if below.size else None}


#: Clouds of one scene overlap: the median distance from a fused point to the ground truth stays
#: within this fraction of the ground-truth cloud's box diagonal (:func:`extent_diagonal`; measured on ucs-synth
#: scenes of every family: at most 1 % with the bundled model; 2 to 7 % with the tests' random-
#: weights model on planes and stereo scenes), or within :data:`OVERLAP_SPACINGS` times the
#: ground truth's own point spacing, whichever is larger (a sparse ground truth: tens of points).
OVERLAP_FRACTION = 0.10
OVERLAP_SPACINGS = 3.0
#: Ground-truth points whose nearest neighbours give its point spacing.
SPACING_SAMPLE = 10_000
#: The diagonal the overlap is measured against is that of the box which leaves out this share
#: of the ground truth's points at each end of each axis: a few stray points far away (a
#: scanner's outliers) would otherwise make any cloud near enough.
DIAGONAL_TRIM = 0.005


def extent_diagonal(points: np.ndarray) -> float:
    """The diagonal of ``points``' box without its :data:`DIAGONAL_TRIM` outliers on each side of
    each axis (quantiles, interpolated: a little inside the whole box even for a small cloud),
    its length taken without overflow (inf only where the box's sides themselves exceed float
    range)."""
    lo, hi = np.quantile(points, [DIAGONAL_TRIM, 1 - DIAGONAL_TRIM], axis=0)
    return stable_norm(hi - lo)


def _box(points: np.ndarray):
    return points.min(axis=0), points.max(axis=0)


def point_spacing(points: np.ndarray, workers: int = 1, sample: int = SPACING_SAMPLE, seed: int = 0) -> float:
    """The median distance from a point of ``points`` (N, 3) to its nearest other point, over at
    most ``sample`` of them chosen at random (fixed seed); 0 for a cloud of fewer than 2 points."""
    from scipy.spatial import cKDTree

    if len(points) < 2:
        return 0.0
    idx = np.random.default_rng(seed).choice(len(points), sample, replace=False) if len(points) > sample else \
        np.arange(len(points))
    d, _ = cKDTree(points, balanced_tree=False, compact_nodes=False).query(points[idx], k=2, workers=workers)
    return float(np.median(d[:, 1]))


def cloud_overlap(fused: np.ndarray, gt: np.ndarray, acc_from: np.ndarray, d_acc: np.ndarray,
                  max_dist: float | None, workers: int = 1) -> dict:
    """Whether the two (finite, non-empty) clouds overlap as two clouds of one scene do: their
    axis-aligned bounding boxes intersect, and the median accuracy distance (``d_acc``: those of
    the points ``acc_from`` to ``gt``, ``inf`` at or beyond ``max_dist``) is at most the
    ``limit``: :data:`OVERLAP_FRACTION` of the ground truth's (trimmed) box diagonal
    (:func:`extent_diagonal`) or, where
    the median exceeds that, :data:`OVERLAP_SPACINGS` times its point spacing if that is larger.

    ``median_accuracy_distance`` is None where it is undefined (no point measured) or lies beyond
    both ``max_dist`` and the limit (``median_beyond_limit`` says so); ``ground_truth_spacing``
    is None where it was not needed. ``warning`` is the sentence ucs-eval prints (after
    ``warning: ``), None where the clouds overlap."""
    (flo, fhi), (glo, ghi) = _box(fused), _box(gt)
    boxes = bool(np.all(flo <= ghi) and np.all(glo <= fhi))
    diagonal = extent_diagonal(gt)
    limit, spacing = OVERLAP_FRACTION * diagonal, None
    median, beyond = None, False
    if d_acc.size:
        d = d_acc
        if float(np.median(d)) > limit:  # a suspect: the spacing too (a second tree, only here)
            spacing = point_spacing(gt, workers)
            limit = max(limit, OVERLAP_SPACINGS * spacing)
            if max_dist is not None and max_dist < limit and not np.isfinite(np.median(d)):
                # Over half the points at or beyond max_dist, where the tree stopped: measure
                # those up to the limit (cheap for outliers beyond it).
                d = d.copy()
                far = ~np.isfinite(d)
                d[far] = nearest_distances(acc_from[far], gt, limit, workers)
        m = float(np.median(d))
        median, beyond = finite_or_none(m), bool(m > limit)
    out = {"boxes_intersect": boxes, "ground_truth_diagonal": finite_or_none(diagonal),
           "ground_truth_spacing": None if spacing is None else finite_or_none(spacing),
           "limit": finite_or_none(limit), "median_accuracy_distance": median, "median_beyond_limit": beyond,
           "warning": None}
    if not boxes:
        out["warning"] = (f"the fused cloud and the ground-truth cloud do not overlap: their bounding boxes "
                          f"({_box_text(flo, fhi)} and {_box_text(glo, ghi)}) do not intersect")
    elif beyond:
        # Undefined: over half the points lie beyond where the distances were measured (max_dist,
        # or the limit where it is the farther).
        measured = limit if max_dist is None or max_dist < limit else max_dist
        typical = f"{median:.4g}" if median is not None else f"beyond {measured:.4g}"
        spaced = f", and {OVERLAP_SPACINGS:g} times its point spacing ({spacing:.4g})" if spacing else ""
        out["warning"] = (f"the fused cloud barely overlaps the ground-truth cloud: the median distance from a "
                          f"fused point to the ground truth, {typical}, is over {OVERLAP_FRACTION:.0%} of the "
                          f"ground-truth cloud's box diagonal ({diagonal:.4g}, its {DIAGONAL_TRIM:.1%} outliers on "
                          f"each axis left out){spaced}")
    if out["warning"]:
        out["warning"] += "; are both clouds of the same scene, in the same frame and unit?"
    return out


def _box_text(lo, hi) -> str:
    return "[" + ", ".join(f"{a:.4g}..{b:.4g}" for a, b in zip(lo, hi)) + "]"


def _finite(points) -> np.ndarray:
    p = np.asarray(points, np.float64).reshape(-1, 3)
    return p[np.isfinite(p).all(axis=1)]


def compare_clouds(fused, ground_truth, max_dist: float | None = None, downsample: float | None = None,
                   fused_filter=None, ground_truth_filter=None, workers: int = 1,
                   reduce_dst: float | None = None, reduce_seed: int = REDUCE_SEED) -> dict:
    """Accuracy, completeness and overall of ``fused`` (N, 3) against ``ground_truth`` (M, 3).

    ``downsample``: first keep one point per voxel of that size in both clouds;
    ``reduce_dst``: first reduce the fused cloud alone with :func:`reduce_points` (DTU's rule;
    not with ``downsample``). ``result['reduction']`` says which was applied, with the counts.
    ``fused_filter`` / ``ground_truth_filter``: functions of the (reduced) points returning a
    bool per point; only the points they keep are measured for accuracy / completeness (DTU's
    observation mask and ground plane).
    ``result['overlap']``: what :func:`cloud_overlap` measured (where neither cloud is empty),
    ``result['warning']`` its warning, None where the clouds overlap as those of one scene.
    """
    require_scipy()
    if downsample and reduce_dst:
        raise ValueError("compare_clouds: give downsample or reduce_dst, not both")
    read = {"fused": len(fused), "ground_truth": len(ground_truth)}
    fused, gt = _finite(fused), _finite(ground_truth)
    out = {"max_dist": max_dist, "downsample": downsample,
           "fused_points": int(len(fused)), "ground_truth_points": int(len(gt)),
           # points with a NaN or infinite coordinate: left out of everything, counted here
           "fused_points_not_finite": int(read["fused"] - len(fused)),
           "ground_truth_points_not_finite": int(read["ground_truth"] - len(gt))}
    if downsample:
        fused, gt = fused[voxel_downsample(fused, downsample)], gt[voxel_downsample(gt, downsample)]
        out["fused_points_downsampled"], out["ground_truth_points_downsampled"] = int(len(fused)), int(len(gt))
        out["reduction"] = {"method": "voxel", "voxel": downsample, "clouds": "both",
                            "fused_points_before": out["fused_points"], "fused_points_after": int(len(fused)),
                            "ground_truth_points_before": out["ground_truth_points"],
                            "ground_truth_points_after": int(len(gt))}
    elif reduce_dst:
        before = len(fused)
        fused = fused[reduce_points(fused, reduce_dst, reduce_seed)]
        out["reduction"] = {"method": "dtu", "dst": reduce_dst, "seed": reduce_seed, "clouds": "fused",
                            "fused_points_before": int(before), "fused_points_after": int(len(fused))}
    else:
        out["reduction"] = {"method": "none"}
    acc_from = fused[fused_filter(fused)] if fused_filter is not None else fused
    comp_from = gt[ground_truth_filter(gt)] if ground_truth_filter is not None else gt
    d_acc = nearest_distances(acc_from, gt, max_dist, workers)
    out["accuracy"] = distance_summary(d_acc, max_dist)
    out["completeness"] = distance_summary(nearest_distances(comp_from, fused, max_dist, workers), max_dist)
    means = (out["accuracy"]["mean"], out["completeness"]["mean"])
    out["overall"] = None if None in means else finite_or_none(means[0] / 2 + means[1] / 2)
    out["warning"] = None  # the two clouds barely overlap: ucs-eval prints it
    if len(fused) and len(gt):
        out["overlap"] = cloud_overlap(fused, gt, acc_from, d_acc, max_dist, workers)
        out["warning"] = out["overlap"].pop("warning")
    return out


def _read_fused(path: Path) -> np.ndarray:
    """The fused cloud's points; refused unless it is a regular file (or a link to one) holding
    at least one finite point."""
    if not path.exists() and not path.is_symlink():
        check_run_folder(path.parent)  # a scan or ucs-run's --out folder: named for what it is
        raise UcsError(f"{path}: no such file; expected the fused cloud that ucs-run --fuse writes")
    try:
        points = read_ply_points(path)  # float64: coordinates far from the origin keep their digits
    except (ValueError, StopIteration) as exc:
        raise UcsError(f"{path}: not a point cloud as ucs-run writes it ({exc})") from None
    if not np.isfinite(points).all(axis=1).any():
        raise UcsError(f"{path}: no finite points ({len(points)} in all); expected the fused cloud of "
                       f"ucs-run --fuse with at least one point (a lower --fuse-confidence or "
                       f"--fuse-min-views keeps more)")
    return points


def evaluate_points(run_dir, points=None, dtu_dir=None, scan_id: int | None = None,
                    max_dist: float | None = None, downsample: float | None = None, workers: int = 1,
                    reduce_dst: float | None = None, alignment: dict | None = None) -> dict:
    """Accuracy and completeness of ``run_dir/fused.ply`` (for ``eval.json``'s ``points``).

    ``points``: the ground-truth cloud (any PLY with x, y, z). ``dtu_dir``: a DTU evaluation
    folder (layout in :mod:`ucsnet_deploy.formats.dtu_eval`); its observation mask and ground
    plane for scan ``scan_id`` (default: the number in a run folder named ``scanN``) restrict
    the measured points, its reference cloud is the ground truth unless ``points`` is given,
    ``max_dist`` defaults to the official threshold and ``reduce_dst`` to the official 0.2 mm
    unless ``downsample`` is given (which then replaces the official reduction). ``alignment``
    (:func:`.align.camera_similarity`): the fused points are first taken into the ground truth's
    frame by it.
    """
    require_scipy("--points" if dtu_dir is None else "--dtu")
    run_dir = Path(run_dir)
    if points is None and dtu_dir is None:
        raise ValueError("evaluate_points: give points, dtu_dir or both")
    fused_filter = gt_filter = None
    dtu = None
    max_dist_default = False  # True: DTU's official threshold, not given
    if dtu_dir is not None:
        if scan_id is None:
            scan_id = dtu_eval.scan_id_from_name(run_dir.name)
            if scan_id is None:
                raise UcsError(f"{run_dir}: the DTU scan number (--scan-id) is needed: the run folder "
                               f"is not named like DTU's scanN")
        dtu_eval.check_dtu_dir(dtu_dir)
        files = dtu_eval.dtu_files(dtu_dir, scan_id)
        if points is None and not files.reference_cloud.exists():
            raise UcsError(dtu_eval.missing_reference_cloud(files.reference_cloud, scan_id))
        mask, plane = dtu_eval.read_obs_mask(files.obs_mask), dtu_eval.read_ground_plane(files.plane)
        dtu = {"scan_id": scan_id, "obs_mask": str(files.obs_mask), "plane": str(files.plane),
               "block_grid": [a.tolist() for a in mask.block_bounds()]}

        def fused_filter(p):  # in the mask; outside the block grid: distance 60, left out
            observed = mask.contains(p)
            grid = mask.in_block_grid(p)
            dtu["fused_in_mask_outside_grid"] = int((observed & ~grid).sum())
            return observed & grid

        def gt_filter(p):
            above = dtu_eval.above_plane(p, plane)
            grid = mask.in_block_grid(p)
            dtu["reference_above_plane_outside_grid"] = int((above & ~grid).sum())
            return above & grid

        points = files.reference_cloud if points is None else points
        max_dist_default = max_dist is None
        max_dist = dtu_eval.MAX_DIST if max_dist is None else max_dist
        if reduce_dst is None and not downsample:
            reduce_dst = dtu_eval.REDUCE_DST
    fused_path = run_dir / "fused.ply"
    fused = _read_fused(fused_path)
    if alignment is not None:
        from .align import apply

        fused = apply(alignment, fused)
    gt_path = Path(points)
    gt = read_ply_points(gt_path)
    if not np.isfinite(gt).all(axis=1).any():
        raise UcsError(f"{gt_path}: no finite points; expected the ground-truth cloud")
    out = {"fused": str(fused_path), "ground_truth": str(gt_path), **compare_clouds(
        fused, gt, max_dist, downsample, fused_filter, gt_filter, workers, reduce_dst=reduce_dst)}
    out["max_dist_default"] = max_dist_default
    if dtu is not None:
        out["dtu"] = dtu
        empty = []
        if out["accuracy"]["points"] == 0:
            empty.append(f"no fused point lies in an observed voxel of {files.obs_mask} (inside its "
                         f"{dtu_eval.BLOCK:g} mm block grid), so accuracy is over no point")
        if out["completeness"]["points"] == 0:
            empty.append(f"no point of the reference cloud lies above the ground plane of {files.plane} inside the "
                         f"block grid of {files.obs_mask}, so completeness is over no point")
        if empty:
            said = "; ".join(empty) + (f": are the DTU files those of scan {scan_id}, and the clouds in DTU's "
                                       "frame and unit (mm)?")
            out["warning"] = said if not out["warning"] else f"{out['warning']} Also, {said}"
    return out


def format_points_table(result: dict) -> str:
    """The printed accuracy / completeness / overall table of ``result['points']``."""
    p, unit = result["points"], units_label(result.get("units"))
    within = p["max_dist"] is not None  # without one, no distance is left out: no column of it
    if not within:
        cut = "none (every distance averaged)"
    else:
        cut = f"{p['max_dist']:g} {unit}" + (" (DTU's default)" if p.get("max_dist_default") else "")
    r = p.get("reduction") or {"method": "none"}
    if r["method"] == "voxel":
        reduced = (f"voxel {r['voxel']:g} {unit}: fused {r['fused_points_after']}, ground truth "
                   f"{r['ground_truth_points_after']} points")
    elif r["method"] == "dtu":
        reduced = f"DTU reduction {r['dst']:g} {unit} (seed {r['seed']}): fused {r['fused_points_after']} points"
    else:
        reduced = "no reduction"
    def count(key):
        bad = p.get(f"{key}_not_finite") or 0
        return f"{p[key]} points" + (f"; {bad} with a NaN or infinite coordinate left out" if bad else "")

    lines = [f"points: {Path(p['fused']).name} ({count('fused_points')}) against "
             f"{p['ground_truth']} ({count('ground_truth_points')}); max dist {cut}; {reduced}"]
    if "dtu" in p:
        lines.append(f"  DTU scan {p['dtu']['scan_id']}: accuracy over the fused points in the observation "
                     f"mask, completeness over the reference points above the ground plane")
    show = lambda v, f, scale=1: "-" if v is None else f.format(scale * v)  # noqa: E731
    rows = []
    for name in ("accuracy", "completeness"):
        s = p[name]
        fraction = [show(s["fraction_within_max_dist"], "{:.1f}", 100)] if within else []
        rows.append((name, [show(s["mean"], "{:.4f}"), show(s["median"], "{:.4f}"), *fraction, f"{s['points']}"]))
    rows.append(("overall", [show(p["overall"], "{:.4f}"), "", *([""] if within else []), ""]))
    columns, units = ["mean", "median", "< max dist", "points"], [unit, unit, "[%]", ""]
    if not within:
        del columns[2], units[2]
    lines.append(format_table(columns, rows, label_width=12, units=units))
    return "\n".join(lines)


# --------------------------------------------------------------------------------------------
# The ground-truth cloud of a scan


def ground_truth_cloud(scan_dir, spacing: float | None = None):
    """``(points (P, 3) float32, colours (P, 3) uint8)``: every view's ``depth_gt/<id>.pfm``
    back-projected with the scan's cameras into one world cloud, one point per voxel of size
    ``spacing``.

    ``spacing`` None: the median over the views of one pixel's footprint at the view's median
    depth (``depth / focal length``), so that the cloud is about as dense as one view's samples.
    Views without a ``depth_gt`` file are left out; a scan with none is refused. Colours are the
    pixels' in the view's image.
    """
    from ucsnet_deploy.formats.images import load_image
    from ucsnet_deploy.formats.mvsnet import open_scan

    from .fusion import backproject

    scan = open_scan(scan_dir)
    points, colours, footprints = [], [], []
    for vid in scan.view_ids:
        gt_path = scan.root / "depth_gt" / f"{vid:08d}.pfm"
        if not gt_path.is_file():
            continue
        depth = read_depth_gt(gt_path)
        image_path = scan.image_path(vid)
        image = load_image(image_path)
        if image.shape[:2] != depth.shape:
            raise UcsError(f"{gt_path}: ground truth is {depth.shape[1]}x{depth.shape[0]}, its image "
                           f"{image_path} is {image.shape[1]}x{image.shape[0]}: expected depth_gt at the "
                           f"image's size (the cameras belong to the image)")
        cam = scan.camera(vid)
        valid = has_ground_truth(depth)
        if not valid.any():
            continue
        world = backproject(np.where(valid, depth, 0.0).astype(np.float64), cam.intrinsic, cam.extrinsic)
        points.append(world[:, valid.ravel()].T)
        colours.append(np.rint(image[valid] * 255).astype(np.uint8))
        K = cam.intrinsic
        footprints.append(float(np.median(depth[valid])) / (0.5 * (abs(K[0, 0]) + abs(K[1, 1]))))
    if not points:
        raise UcsError(f"{scan.root / 'depth_gt'}: no ground-truth depth for any view "
                       f"(expected depth_gt/<id>.pfm with positive depths)")
    all_points, all_colours = np.concatenate(points), np.concatenate(colours)
    spacing = float(np.median(footprints)) if spacing is None else float(spacing)
    if not spacing > 0:
        raise UcsError(f"spacing: expected a positive voxel size, got {spacing}")
    keep = voxel_downsample(all_points, spacing, "the ground-truth cloud's spacing")
    return all_points[keep].astype(np.float32), all_colours[keep]
