"""Small numeric helpers shared by the formats and the evaluation."""

from __future__ import annotations

import numpy as np


def stable_norm(v) -> float:
    """``|v|`` without overflow or underflow: the largest component is divided out first (the
    norm of ``(1e200, 1e200, 0, 0)`` squares past float range); ``inf`` or ``nan`` components
    give that largest magnitude."""
    v = np.asarray(v, np.float64)
    m = float(np.abs(v).max()) if v.size else 0.0
    if not (0 < m < np.inf):
        return m
    return m * float(np.linalg.norm(v / m))
