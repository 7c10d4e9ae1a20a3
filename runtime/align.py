"""The similarity that takes a run's world frame to its ground truth's (``ucs-eval --align``).

A reconstruction from photos (structure from motion) has a world frame and scale of its own: its
depth maps and cloud cannot be compared with ground truth in another frame until they are brought
into it. The cameras of the two scans show the same views, so they fix the similarity
``X_gt = s R X_run + T``: a camera's frame is the same in both up to the scale, which gives
``R = R_gt_i^T R_run_i`` for every view (averaged over the views, projected back onto the
rotations), and the camera centres then give ``s`` and ``T`` by least squares (two views with a
baseline suffice). Depth in the run's unit times ``s`` is depth in the ground truth's.
"""

from __future__ import annotations

import numpy as np

from ucsnet_deploy.colmap.align import centres, rotation_errors_deg
from ucsnet_deploy.common.errors import UcsError

#: The most a view's rotation may differ from the fitted one, and the most the camera centres may
#: miss theirs (root mean square, relative to their spread about their mean), for the two sets of
#: cameras to count as the same views in two frames: SfM poses of a few views agree with the truth
#: far better than that; cameras of another scene, or of other views, do not.
MAX_ROTATION_DEG = 2.0
MAX_CENTRE_RESIDUAL = 0.05
#: The least spread of the ground truth's camera centres, as a fraction of the scene's depth, that
#: fixes the scale: cameras turned about one point (a panorama) have none, whatever noise moves them.
MIN_BASELINE = 1e-3


def camera_similarity(run_cams: dict, gt_cams: dict, where: str = "--gt", depth: float | None = None) -> dict:
    """``{"scale", "rotation", "translation", "views", "rotation_residual_deg", "centre_residual"}``
    of the similarity taking the world frame of ``run_cams`` (view id: 4x4 world-to-camera) to
    that of ``gt_cams``, fitted over the views both have. Refused, saying why, with fewer than two
    such views, centres all at one place, or cameras that no similarity takes onto the ground
    truth's (beyond :data:`MAX_ROTATION_DEG` or :data:`MAX_CENTRE_RESIDUAL`). ``depth``: the
    scene's depth in the ground truth's unit, where known (its cams' depth_min), against which a
    spread of the centres below :data:`MIN_BASELINE` counts as none."""
    ids = sorted(set(run_cams) & set(gt_cams))
    if len(ids) < 2:
        raise UcsError(f"--align: {where} has the cameras of {len(ids)} of the run's views; fitting the run's frame to "
                       "the ground truth's needs two or more views with cameras in both")
    run = np.array([run_cams[i] for i in ids], np.float64)
    gt = np.array([gt_cams[i] for i in ids], np.float64)
    # The camera frames agree up to the scale: R_gt_i R = R_run_i for each view.
    u, _, vt = np.linalg.svd(np.einsum("vji,vjk->ik", gt[:, :3, :3], run[:, :3, :3]))
    R = u @ np.diag([1.0, 1.0, float(np.sign(np.linalg.det(u @ vt)) or 1.0)]) @ vt
    turn = float(rotation_errors_deg(run, gt, R).max())
    c_run, c_gt = centres(run), centres(gt)
    a = (c_run - c_run.mean(0)) @ R.T
    b = c_gt - c_gt.mean(0)
    spread_run, spread_gt = float(np.sqrt((a * a).sum(1).mean())), float(np.sqrt((b * b).sum(1).mean()))
    least = MIN_BASELINE * depth if depth else 0.0
    if spread_run <= 1e-12 * max(1.0, float(np.abs(c_run).max())) or spread_gt <= least:
        said = f" (within {spread_gt:.3g}, under {MIN_BASELINE:g} of the scene's depth {depth:.4g})" if depth else ""
        raise UcsError(f"--align: the camera centres of views {_listed(ids)} are all at one place{said}, so the scale "
                       "between the frames is unknown (cameras turned about one point); give views with a baseline")
    s = float((a * b).sum() / (a * a).sum())
    residual = float(np.sqrt(((b - s * a) ** 2).sum(1).mean())) / spread_gt
    if not (s > 0) or turn > MAX_ROTATION_DEG or residual > MAX_CENTRE_RESIDUAL:
        raise UcsError(
            f"--align: no similarity takes the run's cameras onto those of {where} (views {_listed(ids)}: rotations "
            f"apart by up to {turn:.3g} degrees after the best one, at most {MAX_ROTATION_DEG:g} allowed; camera "
            f"centres off by {residual:.3g} of their spread, at most {MAX_CENTRE_RESIDUAL:g}; scale {s:.4g}): are they "
            "the cameras of the same views, in the same order of ids?")
    T = c_gt.mean(0) - s * R @ c_run.mean(0)
    return {"scale": s, "rotation": R.tolist(), "translation": T.tolist(), "views": ids,
            "rotation_residual_deg": turn, "centre_residual": residual}


def _listed(ids) -> str:
    return ", ".join(map(str, ids[:8])) + (f" and {len(ids) - 8} more" if len(ids) > 8 else "")


def apply(alignment: dict, points: np.ndarray) -> np.ndarray:
    """(N, 3) points of the run's frame in the ground truth's."""
    R, T = np.asarray(alignment["rotation"]), np.asarray(alignment["translation"])
    return alignment["scale"] * (np.asarray(points, np.float64) @ R.T) + T


def describe(alignment: dict) -> str:
    """One line for the printed tables."""
    return (f"aligned to the ground truth's frame: scale {alignment['scale']:.6g} (depth in the run's unit times it), "
            f"fitted over {len(alignment['views'])} views' cameras (rotations within "
            f"{alignment['rotation_residual_deg']:.2g} degrees, centres within {alignment['centre_residual']:.2g} of "
            "their spread)")
