"""``adaptive_thin_volume``: the next stage's hypotheses from this stage's depth and interval.

Reference implementation (the specification); :mod:`.fast` has the kernel the runtime uses.

Convention: the previous stage's maps are upsampled bilinearly with half-pixel centres
(``F.interpolate(mode="bilinear", align_corners=False)``), then the ``D`` planes of each pixel
span ``[depth - min(depth, interval), depth + interval]`` evenly, so no hypothesis is negative:
``L_j = depth + low + j * step + 1e-12``.

Float32 arithmetic as the published code's PyTorch does it (see :mod:`.float32`): the
interpolation weights each row's two taps and then the two rows by fused multiply-adds,
``fma(a, 1 - l, b * l)``, as PyTorch's CPU kernel does: bit for bit where the previous stage's
maps are 48x64 or larger (images from 256x192 up); PyTorch rounds some smaller maps another way.

>>> import numpy as np
>>> d = np.full((2, 2), 10.0, np.float32); s = np.full((2, 2), 1.0, np.float32)
>>> adaptive_thin_volume(d, s, 3, 4, 4)[:, 0, 0].tolist()
[9.0, 10.0, 11.0]
"""

from __future__ import annotations

import numpy as np

from .float32 import fma


def _source_index(out_size: int, in_size: int):
    """Half-pixel source coordinates of PyTorch's bilinear resize (negative ones clamp to 0)."""
    scale = np.float32(in_size / out_size)
    src = (np.arange(out_size, dtype=np.float32) + np.float32(0.5)) * scale - np.float32(0.5)
    src = np.maximum(src, np.float32(0))
    i0 = src.astype(np.int64)
    i1 = np.minimum(i0 + 1, in_size - 1)
    return i0, i1, (src - i0).astype(np.float32)


def upsample_bilinear(x: np.ndarray, h: int, w: int) -> np.ndarray:
    """(h', w') to (h, w), bilinear, half-pixel centres, float32."""
    y0, y1, ly = _source_index(h, x.shape[0])
    x0, x1, lx = _source_index(w, x.shape[1])
    x = x.astype(np.float32)
    one = np.float32(1)
    top = fma(x[y0][:, x0], one - lx, x[y0][:, x1] * lx)
    bottom = fma(x[y1][:, x0], one - lx, x[y1][:, x1] * lx)
    return fma(top, (one - ly)[:, None], bottom * ly[:, None])


def thin_volume_hypotheses(depth: np.ndarray, interval: np.ndarray, planes: int) -> np.ndarray:
    """(D, h, w) planes from ``depth - min(depth, interval)`` to ``depth + interval``."""
    low = -np.minimum(depth, interval)
    step = (interval - low) / np.float32(planes - 1)
    j = np.arange(planes, dtype=np.float32)[:, None, None]
    return (depth + low + j * step + np.float32(1e-12)).astype(np.float32)


def adaptive_thin_volume(depth: np.ndarray, interval: np.ndarray, planes: int, h: int, w: int) -> np.ndarray:
    """Hypotheses (D, h, w) from the previous stage's ``depth`` and ``interval`` (h', w')."""
    return thin_volume_hypotheses(upsample_bilinear(depth, h, w), upsample_bilinear(interval, h, w), planes)
