"""OpenCV semi-global block matching on a rectified pair, as depth: the baseline real-pair
figures are given beside (validation, ``ucs-stereo --sgbm``)."""

from __future__ import annotations

import math

import numpy as np

#: OpenCV's SGBM searches disparities in steps of this many (``numDisparities`` is a multiple).
STEP = 16


def search_width(max_disparity: float, width: int) -> tuple[int, bool]:
    """``(numDisparities, clamped)``: the search SGBM runs for disparities up to ``max_disparity``
    on an image ``width`` pixels wide. The search is ``max_disparity + 1`` rounded up to
    :data:`STEP`, but at most the largest multiple of STEP below ``width``: SGBM scores only the
    columns right of its search (a pixel ``d`` from the left edge has no match beyond ``d``), so a
    search as wide as the image leaves no pixel to score and OpenCV fails to allocate it.
    ``clamped``: whether that limit (or a ``max_disparity`` that is not a finite number) cut it."""
    widest = max((int(width) - 1) // STEP * STEP, STEP)
    wanted = max(float(max_disparity), 0.0) + 1 if math.isfinite(max_disparity) else math.inf
    if wanted > widest:
        return widest, True
    return int(math.ceil(wanted / STEP) * STEP), False


def search_range(min_disparity: float, max_disparity: float, width: int) -> tuple[int, int, bool]:
    """``(first, numDisparities, clamped)``: the search SGBM runs for disparities from
    ``min_disparity`` to ``max_disparity`` (the disparities of the far and near ends of the depths
    the caller's scene can have: ucs-stereo's bounds, the validation's depth range): from
    ``floor(min_disparity)`` (negative where a large ``doffs`` puts far points left of their
    match), :func:`search_width` of what remains, on the columns left to score beyond a positive
    start. A ``min_disparity`` that is not a finite
    number, or not below ``max_disparity``, starts at 0 (the search before bounds were used)."""
    lo = float(min_disparity)
    first = int(math.floor(lo)) if math.isfinite(lo) and lo < max_disparity else 0
    # A start as far as the image's width either way leaves nothing to score (and OpenCV fails to
    # allocate for it): the farthest start that leaves columns, said as clamped.
    edge = max(int(width) - 1 - 2 * STEP, 0)
    bounded = min(max(first, -edge), edge)
    num, clamped = search_width(float(max_disparity) - bounded, int(width) - max(bounded, 0))
    return bounded, num, clamped or bounded != first


def kept_from(min_disparity: float, max_disparity: float, width: int) -> int:
    """The smallest disparity :func:`sgbm_depth` keeps: the start of the search
    (:func:`search_range`) or, where the image's width pulled that start below the scene's far
    end (``floor(min_disparity)``), that far end: a disparity below it is one the scene does not
    have (a depth beyond the far end), found only because the search had to start lower."""
    first, _, _ = search_range(min_disparity, max_disparity, width)
    lo = float(min_disparity)
    wanted = int(math.floor(lo)) if math.isfinite(lo) and lo < max_disparity else first
    return max(first, wanted)


def sgbm_depth(left, right, f, baseline, doffs, max_disparity: float, min_disparity: float = 0.0) -> np.ndarray:
    """OpenCV SGBM (3-way, 5x5 blocks, the P1/P2 the OpenCV docs suggest) of the RGB uint8
    ``left`` and ``right`` images turned into depth ``f * baseline / (d + doffs)``; 0 where SGBM
    gives no disparity (or one no depth belongs to: ``d + doffs <= 0``, or one below the scene's
    far end that only a search the width clamped finds: :func:`kept_from`). Disparities from
    ``min_disparity`` to ``max_disparity`` are searched (:func:`search_range`: the start
    floored, the count rounded up to 16 and at most what the image's width allows)."""
    import cv2

    first, num, _ = search_range(min_disparity, max_disparity, left.shape[1])
    keep = kept_from(min_disparity, max_disparity, left.shape[1])
    block = 5
    sgbm = cv2.StereoSGBM_create(minDisparity=first, numDisparities=num, blockSize=block,
                                 P1=8 * 3 * block**2, P2=32 * 3 * block**2, disp12MaxDiff=1,
                                 uniquenessRatio=10, speckleWindowSize=100, speckleRange=2,
                                 mode=cv2.STEREO_SGBM_MODE_SGBM_3WAY)
    d = sgbm.compute(cv2.cvtColor(left, cv2.COLOR_RGB2GRAY), cv2.cvtColor(right, cv2.COLOR_RGB2GRAY))
    d = d.astype(np.float32) / 16.0
    found = (d >= keep) & (d + doffs > 0)  # OpenCV marks no match as first - 1 (keep >= first)
    with np.errstate(divide="ignore"):
        return np.where(found, f * baseline / np.where(found, d + doffs, 1.0), 0.0).astype(np.float32)
