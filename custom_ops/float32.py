"""Float32 arithmetic as the published code's PyTorch computes it: the fused multiply-add.

The published evaluation runs in float32, and its depth is sensitive to the last bit of its
sampling geometry: measured on the bundled checkpoint at 640x480, moving each entry of the
relative projections by one float32 ulp moved the stage-3 depth by 1.5e-5 (p99 relative), eight
times the difference between the published code on one thread and on two. The operators here
therefore follow PyTorch's own operations where it fuses a multiply and an add (its vectorised
CPU kernels do; its element-wise tensor expressions do not), and :func:`fma` is that operation
for NumPy, which has none.

>>> import numpy as np
>>> a, c = np.float32(1 + 2 ** -12), np.float32(-1)
>>> float(fma(a, a, c)) - 2 ** -11, float(a * a + c) - 2 ** -11  # the fused form keeps the low bits
(5.960464477539063e-08, 0.0)
"""

from __future__ import annotations

import numpy as np

_F32 = np.float32


def fma(a, b, c) -> np.ndarray:
    """``a * b + c`` rounded once to float32 (element-wise; float32 operands).

    The product of two float32 is exact in float64; the float64 sum is then corrected so that
    the single rounding to float32 is the one a hardware fused multiply-add makes (rounding the
    float64 sum again would round twice where it lands on a float32 tie).
    """
    a, b, c = (np.asarray(x, _F32).astype(np.float64) for x in (a, b, c))
    p = a * b
    s = p + c
    # TwoSum: the rounding error of the float64 sum, exactly (p + c == s + err).
    bp = s - c
    err = (p - bp) + (c - (s - bp))
    out = s.astype(_F32)
    o64 = out.astype(np.float64)
    # Only a float64 sum exactly halfway between two float32 can round differently from the
    # exact one; then ``other`` is the second neighbour, and ``err`` says which side is right.
    other = 2 * s - o64
    tie = (o64 != s) & (other.astype(_F32).astype(np.float64) == other) & (err != 0)
    if np.any(tie):
        out = np.where(tie & ((err > 0) == (other > o64)), other.astype(_F32), out)
    return out
