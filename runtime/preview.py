"""Previews for a person to look at: colour-mapped depth beside confidence."""

from __future__ import annotations

import cv2
import numpy as np

from ucsnet_deploy.common.fsutil import atomic_path


def preview_image(depth: np.ndarray, confidence: np.ndarray) -> np.ndarray:
    """(h, 2w, 3) BGR uint8: depth (near warm, far cool, robust 2-98 % range) | confidence."""
    d = depth[np.isfinite(depth)]
    lo, hi = (np.percentile(d, [2, 98]) if d.size else (0.0, 1.0))
    scaled = np.clip((depth - lo) / max(hi - lo, 1e-9), 0, 1)
    depth_rgb = cv2.applyColorMap(((1 - np.nan_to_num(scaled)) * 255).astype(np.uint8), cv2.COLORMAP_TURBO)
    conf = cv2.applyColorMap((np.clip(np.nan_to_num(confidence), 0, 1) * 255).astype(np.uint8),
                             cv2.COLORMAP_VIRIDIS)
    return np.concatenate([depth_rgb, conf], axis=1)


def write_png(path, bgr: np.ndarray) -> None:
    ok, buf = cv2.imencode(".png", bgr)
    if not ok:
        raise RuntimeError("PNG encoding failed")
    with atomic_path(path) as tmp:
        tmp.write_bytes(buf.tobytes())


def write_jpg(path, rgb: np.ndarray, quality: int = 95) -> None:
    ok, buf = cv2.imencode(".jpg", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, quality])
    if not ok:
        raise RuntimeError("JPEG encoding failed")
    with atomic_path(path) as tmp:
        tmp.write_bytes(buf.tobytes())
