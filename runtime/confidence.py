"""How far a view's final depth can be trusted: the confidence of all three stages together.

Each stage's ``confidence`` (the spec's probability mass around the estimate) says how sure that
stage is *among its own hypotheses*. Stages 2 and 3 only search the thin volume the stage before
them left, so their confidence is conditional on that volume holding the surface: on a
textureless wall stage 1 spreads its probability over the whole depth range, stage 3 then finds
a sharp, confident minimum inside a wrong thin volume. The chance that the final depth is right
is the product of the stages' confidences, each stage's map brought to the final size by the
bilinear, half-pixel-centred upsampling that the adaptive thin volume itself uses.

The previews draw this joint confidence (``ucs-run`` writes each stage's own map in
``confidence/``, stage 3's as the published ``confidence``).
"""

from __future__ import annotations

import cv2
import numpy as np


def joint_confidence(confidences) -> np.ndarray:
    """(H, W) float32: the product of the per-stage ``confidences`` (coarse to fine, the last at
    the final size), each upsampled bilinearly to the last one's size; NaN where any stage has
    no value."""
    maps = [np.asarray(c, np.float32) for c in confidences]
    if not maps or any(m.ndim != 2 for m in maps):
        raise ValueError(f"joint_confidence: expected (h, w) maps, got {[m.shape for m in maps]}")
    h, w = maps[-1].shape
    joint = np.ones((h, w), np.float32)
    for m in maps:
        if m.shape != (h, w):
            m = cv2.resize(m, (w, h), interpolation=cv2.INTER_LINEAR)
        joint *= np.clip(m, 0.0, 1.0)
    return joint
