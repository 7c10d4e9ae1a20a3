"""Per-view camera effects: exposure, white balance, tone curve, vignetting, blur, sensor noise
and JPEG artefacts.

They change the images only, never the geometry: a view's depth ground truth is the same with
or without them. Each view draws its own effects, so matching has to survive brightness and
colour differences between views as in real captures.

Convention: images (H, W, 3) float32 RGB in [0, 1] (linear in the renderer's light) in, uint8
RGB out; pixel (0, 0) the centre of the top-left pixel, the optical centre at ``K``'s principal
point.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np


@dataclass(frozen=True)
class ViewEffects:
    exposure: float = 1.0  # gain
    white_balance: tuple = (1.0, 1.0, 1.0)  # per-channel gains
    gamma: float = 1.0  # tone curve x ** (1 / gamma)
    vignetting: float = 0.0  # fall-off at the image corner: 1 - vignetting
    blur_sigma: float = 0.0  # Gaussian defocus, pixels
    shot_noise: float = 0.0  # variance per unit signal
    read_noise: float = 0.0  # standard deviation
    jpeg_quality: int | None = None

    @staticmethod
    def draw(rng, strength: float = 1.0) -> "ViewEffects":
        """Random effects; ``strength`` 0 gives none, 1 the training distribution."""
        s = strength
        return ViewEffects(
            exposure=float(np.exp(rng.normal(0, 0.25 * s))),
            white_balance=tuple(float(g) for g in np.exp(rng.normal(0, 0.06 * s, 3))),
            gamma=float(np.exp(rng.normal(0, 0.12 * s))),
            vignetting=float(rng.uniform(0, 0.45 * s)) if rng.random() < 0.6 else 0.0,
            blur_sigma=float(rng.uniform(0.2, 1.1) * s) if rng.random() < 0.35 else 0.0,
            shot_noise=float(rng.uniform(0, 3e-3) * s),
            read_noise=float(rng.uniform(0, 0.012) * s),
            jpeg_quality=int(rng.integers(45, 96)) if rng.random() < 0.5 * s else None,
        )


def apply_effects(image: np.ndarray, K: np.ndarray, fx: ViewEffects, rng) -> np.ndarray:
    """``image`` (H, W, 3) float32 in [0, 1] as the camera of ``fx`` records it, uint8."""
    h, w = image.shape[:2]
    img = image * np.float32(fx.exposure) * np.asarray(fx.white_balance, np.float32)
    if fx.vignetting > 0:
        ys, xs = np.mgrid[0:h, 0:w].astype(np.float32)
        r2 = ((xs - K[0, 2]) / (w / 2)) ** 2 + ((ys - K[1, 2]) / (h / 2)) ** 2
        img *= (1 - fx.vignetting * np.clip(r2 / 2, 0, 1))[..., None]
    if fx.blur_sigma > 0:
        img = cv2.GaussianBlur(img, (0, 0), fx.blur_sigma)
    img = np.clip(img, 0, 1)
    if fx.shot_noise > 0 or fx.read_noise > 0:
        std = np.sqrt(fx.shot_noise * img + fx.read_noise**2)
        img = img + std * rng.standard_normal(img.shape).astype(np.float32)
    img = np.clip(img, 0, 1) ** np.float32(1 / fx.gamma)
    out = np.round(img * 255).astype(np.uint8)
    if fx.jpeg_quality is not None:
        ok, buf = cv2.imencode(".jpg", out[..., ::-1], [cv2.IMWRITE_JPEG_QUALITY, fx.jpeg_quality])
        out = cv2.imdecode(buf, cv2.IMREAD_COLOR)[..., ::-1].copy()
    return out
