"""The similarity that best maps one set of points onto another (Umeyama, 1991), and the pose
errors of a reconstruction after it: how COLMAP's arbitrary frame and unit are compared with a
known rig.

Convention: extrinsics (V, 4, 4) map world to camera; a similarity ``(s, R, t)`` maps ``x`` to
``s * R @ x + t``.
"""

from __future__ import annotations

import numpy as np


def umeyama(src: np.ndarray, dst: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
    """``(s, R, t)`` minimising ``sum |dst_i - (s R src_i + t)|^2`` over (N, 3) point sets,
    ``R`` a proper rotation (Umeyama, "Least-squares estimation of transformation parameters
    between two point patterns", PAMI 1991, eqs. 38-42)."""
    src, dst = np.asarray(src, np.float64), np.asarray(dst, np.float64)
    mu_s, mu_d = src.mean(0), dst.mean(0)
    a, b = src - mu_s, dst - mu_d
    var_s = (a * a).sum() / len(src)
    cov = b.T @ a / len(src)
    U, D, Vt = np.linalg.svd(cov)
    S = np.eye(3)
    if np.linalg.det(U) * np.linalg.det(Vt) < 0:
        S[2, 2] = -1
    R = U @ S @ Vt
    s = float(np.trace(np.diag(D) @ S) / var_s)
    return s, R, mu_d - s * R @ mu_s


def centres(extrinsics: np.ndarray) -> np.ndarray:
    """(V, 3) camera centres ``-R^T t``."""
    E = np.asarray(extrinsics)
    return -np.einsum("vji,vj->vi", E[:, :3, :3], E[:, :3, 3])


def pose_errors(estimated: np.ndarray, truth: np.ndarray):
    """After the similarity that maps the estimated centres onto the true ones: ``(scale,
    centre_errors (V,), rotation_errors_deg (V,))``, centre errors in the true unit."""
    c_est, c_true = centres(estimated), centres(truth)
    s, R, t = umeyama(c_est, c_true)
    centre_err = np.linalg.norm((s * c_est @ R.T + t) - c_true, axis=1)
    return s, centre_err, rotation_errors_deg(estimated, truth, R)


def rotation_errors_deg(estimated: np.ndarray, truth: np.ndarray, R: np.ndarray) -> np.ndarray:
    """(V,) angles in degrees between each estimated camera's rotation, its world turned by ``R``
    (the similarity's rotation from the estimated frame to the true one), and the true camera's."""
    # A world rotation R turns each camera's world-to-camera rotation into R_cam @ R^T.
    rel = np.einsum("vij,kj->vik", np.asarray(estimated)[:, :3, :3], R) @ np.transpose(
        np.asarray(truth)[:, :3, :3], (0, 2, 1))
    cos = (np.trace(rel, axis1=1, axis2=2) - 1) / 2
    return np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))
