"""``depth_regression``: plane logits to depth, confidence and uncertainty interval.

Reference implementation (the specification); :mod:`.fast` has the kernel. The stage graphs
compute the same thing inside; a backend that runs the network in reduced precision takes the
logits out and regresses here in fp32, where reduced precision would cost accuracy (a bf16
sum of probability x depth loses about 0.4 % at 900 mm).

Convention: logits and hypotheses are (D, h, w); ``P = softmax over D``;
``depth = sum_j P_j L_j``; ``interval = lambda * sqrt(sum_j P_j (L_j - depth)^2)``;
confidence = ``P_{k-1} + P_k + P_{k+1} + P_{k+2}`` with ``k = floor(sum_j P_j j)`` clamped to
``[0, D-1]`` and planes outside counting 0.

>>> import numpy as np
>>> logits = np.zeros((4, 1, 1), np.float32); logits[2] = 50
>>> hyp = np.arange(1, 5, dtype=np.float32)[:, None, None]
>>> [round(float(x[0, 0]), 3) for x in depth_regression(logits, hyp, 1.5)]
[3.0, 1.0, 0.0]
"""

from __future__ import annotations

import numpy as np


def depth_regression(logits: np.ndarray, hypotheses: np.ndarray, interval_scale: float):
    """Returns depth, confidence, interval, each (h, w) float32."""
    logits = logits.astype(np.float32)
    e = np.exp(logits - logits.max(axis=0, keepdims=True))
    prob = e / e.sum(axis=0, keepdims=True)
    depth = (prob * hypotheses).sum(0)
    interval = np.float32(interval_scale) * np.sqrt((prob * (hypotheses - depth) ** 2).sum(0))
    D = prob.shape[0]
    j = np.arange(D, dtype=np.float32)[:, None, None]
    k = np.clip(np.floor((prob * j).sum(0)), 0, D - 1).astype(np.int64)
    padded = np.concatenate([np.zeros_like(prob[:1]), prob, np.zeros_like(prob[:2])])
    conf = sum(np.take_along_axis(padded, (k + o)[None], 0)[0] for o in range(4))
    return depth.astype(np.float32), conf.astype(np.float32), interval.astype(np.float32)
