"""Sources turned by quarter turns to the reference's roll.

The network's features are not invariant to a rotation of the image: a source whose camera is
rolled a quarter turn against the reference (a photo stored sideways, as a phone held upright
writes it with an EXIF orientation; a top-down orbit whose roll turns with it) is matched far
worse than the same source upright. A quarter turn of an image is a permutation of its pixels, and
for a pinhole camera it has an exact camera of its own (the same rays, the image axes swapped and
one flipped), so turning such a source back before its features are computed loses nothing and
gives the network the view it was trained on. Only sources are turned: a reference's maps stay in
its own frame, as the outputs' layout says.

Conventions: a turn is clockwise as the image is seen (rows down); ``k`` turns, ``k`` in 0-3.
Pixel coordinates are the warp's (``UCSNET_SPEC.md``: pixel 0 at 0), so pixel ``(u, v)`` of an
image ``W`` wide and ``H`` high is pixel ``(H - 1 - v, u)`` of the image turned once.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

#: ``ucs-run --turn-sources``: ``auto`` turns each source by the quarter turns that best align it
#: with its reference's roll; ``off`` runs every source as stored (the published evaluation).
TURN_SOURCES = ("auto", "off")

#: A source is turned where its roll against the reference is more than this (degrees): the turns
#: that leave it nearest upright. The network loses accuracy steadily with the roll (measured with
#: the bundled weights, sources of two rendered 320x256 scenes rolled alike: 91.3/89.4 % within 2 %
#: upright, 90.9/88.6 at 10 degrees, 88.4/85.5 at 20, 83.4/83.0 at 30, 79.6/78.8 at 40, 77.8/76.4
#: at 45), so the nearest turn is the better one on either side of 45.
MIN_ROLL_DEG = 45.0

#: Below this (the norm of the fitted rotation, 2 for views that differ only by a roll), the
#: reference's image axes hardly show in the source (one looks across the other): no roll is read.
MIN_ROLL_FIT = 0.5

#: A quarter turn of the camera's axes: x' = -y, y' = x (the image turned clockwise, rows down).
_ROT = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])


def turn_image(image: np.ndarray, k: int) -> np.ndarray:
    """``image`` (H, W, ...) turned ``k`` quarter turns clockwise (a new contiguous array; the
    image itself where ``k`` is a whole turn)."""
    k %= 4
    return np.ascontiguousarray(np.rot90(image, -k, axes=(0, 1))) if k else image


def turned_size(size, k: int) -> tuple[int, int]:
    """``(height, width)`` of an image of ``size`` (height, width) turned ``k`` times."""
    h, w = (int(x) for x in size)
    return (w, h) if k % 2 else (h, w)


def turn_matrices(intrinsic, extrinsic, k: int, size):
    """The intrinsic (3, 3) and extrinsic (4, 4, world to camera) of an image of ``size`` (height,
    width) turned ``k`` times: each pixel of the turned image sees the ray its pixel of the image
    saw. Exact: each turn moves entries, flips signs and subtracts a principal point from the
    side's last pixel."""
    K = np.array(intrinsic, dtype=np.float64)
    E = np.array(extrinsic, dtype=np.float64)
    if E.shape == (3, 4):
        E = np.vstack([E, [0.0, 0.0, 0.0, 1.0]])
    h, _w = (int(x) for x in size)
    for _ in range(k % 4):
        # Pixel (u, v) goes to (h - 1 - v, u); camera axes (x, y, z) to (-y, x, z).
        to_turned = np.array([[0.0, -1.0, h - 1.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
        K = to_turned @ K @ _ROT.T
        E[:3] = _ROT @ E[:3]
        h, _w = _w, h
    return K, E


def turn_camera(camera, k: int, size):
    """``camera`` (:class:`~ucsnet_deploy.formats.base.Camera` of an image of ``size``, (height,
    width)) for the image turned ``k`` times: the same depth bounds, its matrices turned
    (:func:`turn_matrices`)."""
    if k % 4 == 0:
        return camera
    K, E = turn_matrices(camera.intrinsic, camera.extrinsic, k, size)
    return dataclasses.replace(camera, intrinsic=K.astype(np.asarray(camera.intrinsic).dtype, copy=False),
                               extrinsic=E.astype(np.asarray(camera.extrinsic).dtype, copy=False))


def relative_roll(reference_extrinsic, source_extrinsic) -> float | None:
    """The angle (degrees, -180 to 180) by which the reference's image axes appear turned in the
    source: the rotation that best fits (least squares) the image-plane part of the rotation from
    the reference's camera to the source's. None where that part is too small to say
    (:data:`MIN_ROLL_FIT`)."""
    R_ref = np.asarray(reference_extrinsic, np.float64)[:3, :3]
    R_src = np.asarray(source_extrinsic, np.float64)[:3, :3]
    M = (R_src @ R_ref.T)[:2, :2]  # the reference's x and y axes, in the source's image plane
    c, s = M[0, 0] + M[1, 1], M[1, 0] - M[0, 1]
    if not math.hypot(c, s) >= MIN_ROLL_FIT:  # NaN too
        return None
    return math.degrees(math.atan2(s, c))


def roll_turns(reference_extrinsic, source_extrinsic) -> int:
    """The quarter turns (0-3) that bring the source nearest the reference's roll; 0 within
    :data:`MIN_ROLL_DEG` of it (a tie stays as stored) or where no roll can be read."""
    roll = relative_roll(reference_extrinsic, source_extrinsic)
    if roll is None or abs(roll) <= MIN_ROLL_DEG:
        return 0
    # One turn adds 90 degrees to the roll (the axes turn with the image): undo it.
    return int(round(-roll / 90.0)) % 4


def source_turns(extrinsics, mode: str = "auto", odd_turns: bool = True) -> list[int]:
    """Per source of ``extrinsics`` (reference first, world to camera) its turns by ``mode``
    (:data:`TURN_SOURCES`); ``odd_turns`` False (a backend that runs a reference's views as one
    batch of one size) keeps only half turns, which keep an image's shape."""
    if mode not in TURN_SOURCES:
        raise ValueError(f"turn_sources: expected one of {', '.join(TURN_SOURCES)}, got {mode!r}")
    ref, *sources = extrinsics
    if mode == "off":
        return [0] * len(sources)
    turns = [roll_turns(ref, src) for src in sources]
    return [k if odd_turns or k % 2 == 0 else 0 for k in turns]


def turns_needed(plan, extrinsic_of, mode: str = "auto", odd_turns: bool = True):
    """For a scan's ``plan`` (``[(ref, sources)]``): ``(per_reference, per_view)``: per reference
    ``{source: turns}``, and per view the set of turns its features are needed at (0 always).
    ``extrinsic_of(view id)``: its extrinsic, or None where it cannot be read (then nothing of
    that view is turned: its failure shows where it is loaded)."""
    per_reference, per_view = {}, {}
    for ref, sources in plan:
        ref_mat = extrinsic_of(ref)
        per_view.setdefault(ref, {0})
        per_reference[ref] = {}
        for s in sources:
            mat = None if ref_mat is None else extrinsic_of(s)
            k = 0 if mat is None else source_turns([ref_mat, mat], mode, odd_turns)[0]
            per_reference[ref][s] = k
            per_view.setdefault(s, {0}).add(k)
    return per_reference, per_view
