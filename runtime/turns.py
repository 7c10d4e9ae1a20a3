"""Sources turned by quarter turns to the reference's roll.

The network's features are not invariant to a rotation of the image: a source whose camera is
rolled a quarter turn against the reference (a photo stored sideways, as a phone held upright
writes it with an EXIF orientation; a top-down orbit whose roll turns with it) is matched far
worse than the same source upright. A quarter turn of an image is a permutation of its pixels, and
for a pinhole camera it has an exact camera of its own (the same rays, the image axes swapped and
one flipped), so turning such a source back before its features are computed loses nothing and
gives the network the view it was trained on. A reference rolled against most of its views runs
turned to their roll too, and its maps are turned back (``runtime.pipeline.turned_back``): the
outputs stay in each view's frame as stored, as the outputs' layout says.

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

#: The version of the rule ``--turn-sources auto`` turns views by (part of a view's identity: a
#: view made under another rule is redone). 1: sources only, beyond 55 degrees (session 34's
#: first commit; recorded without a version); 2: beyond 45 degrees, and a reference turned where
#: most of its views are rolled against it.
TURN_RULE = 2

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
    h, _w = (int(x) for x in size)
    for _ in range(k % 4):
        # Pixel (u, v) goes to (h - 1 - v, u); camera axes (x, y, z) to (-y, x, z).
        to_turned = np.array([[0.0, -1.0, h - 1.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
        K = to_turned @ K @ _ROT.T
        h, _w = _w, h
    return K, turn_extrinsic(extrinsic, k)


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


def turn_extrinsic(extrinsic, k: int) -> np.ndarray:
    """The extrinsic (4, 4) of a camera whose image is turned ``k`` times (the rotation's rows
    turned: :func:`turn_matrices` without the intrinsic)."""
    E = np.array(extrinsic, dtype=np.float64)
    if E.shape == (3, 4):
        E = np.vstack([E, [0.0, 0.0, 0.0, 1.0]])
    for _ in range(k % 4):
        E[:3] = _ROT @ E[:3]
    return E


def fitting_box(max_size, turns):
    """The ``--max-size`` box (width, height) a view fits, given the ``turns`` it runs at wherever
    it is used: turned where every one is a quarter (so that, turned, it is processed as its
    upright self), as given otherwise."""
    turns = list(turns)
    return tuple(max_size)[::-1] if turns and all(k % 2 for k in turns) else tuple(max_size)


def _residual(roll: float, k: int) -> float:
    """How far (degrees, 0-180) a source rolled ``roll`` is from its reference's roll after ``k``
    turns (each adds 90 degrees to it)."""
    return abs((roll + 90.0 * k + 180.0) % 360.0 - 180.0)


def roll_turns(reference_extrinsic, source_extrinsic, allowed=None) -> int:
    """The quarter turns (0-3) that bring the source nearest the reference's roll; 0 within
    :data:`MIN_ROLL_DEG` of it (a tie stays as stored) or where no roll can be read.

    ``allowed``: the turns a backend can run it at (None: all), those that keep a batch of one
    size; the nearest of them, where a half turn or none is the nearest, and a quarter turn only
    where it leaves the source within MIN_ROLL_DEG of the reference's roll (a source of the other
    shape is not turned to fit a batch when its camera is not rolled that way)."""
    allowed = (0, 1, 2, 3) if allowed is None else tuple(sorted({int(k) % 4 for k in allowed}))
    roll = relative_roll(reference_extrinsic, source_extrinsic)
    if roll is None:
        return 0
    candidates = [k for k in allowed if k % 2 == 0 or _residual(roll, k) <= MIN_ROLL_DEG]
    if not candidates:
        return 0
    # The nearest; a tie goes to the source as stored, then to fewer turns.
    return min(candidates, key=lambda k: (_residual(roll, k), k != 0, k))


def _fits(sizes, ref_turn):
    """Per source (``sizes``: (height, width) per view, reference first; None: any size) the turns
    that give it the reference's size turned ``ref_turn`` times (None: all)."""
    if sizes is None:
        return lambda i: None
    target = turned_size(sizes[0], ref_turn)
    return lambda i: [k for k in range(4) if turned_size(sizes[i], k) == target]


def view_turns(extrinsics, mode: str = "auto", sizes=None) -> list[int]:
    """Per view of ``extrinsics`` (reference first, world to camera) the quarter turns it runs at by
    ``mode`` (:data:`TURN_SOURCES`).

    Each source is turned to the reference's roll (:func:`roll_turns`). The reference itself is
    turned where that lets more of its views run as stored, itself included (a photo stored
    sideways among upright ones: it runs in their frame, its maps turned back to its own; a tie
    keeps it as stored, so that a pair, or views rolled alike, run as they are).

    ``sizes``: (height, width) per view where the backend runs a reference's views as one batch of
    one size (then only turns that give every source the reference's turned size; a source that
    fits with none is left as stored for the batch's own refusal); None: any size."""
    candidates = [_with_reference_turned(extrinsics, mode, sizes, ref_turn) for ref_turn in range(4)]
    # Most views as stored; a tie keeps the reference as stored (max takes the first of equals).
    return max(candidates, key=lambda turns: turns.count(0))


def source_turns(extrinsics, mode: str = "auto", sizes=None) -> list[int]:
    """Per source of ``extrinsics`` (reference first) its turns with the reference kept as stored
    (:func:`view_turns` without the reference's turn)."""
    return _with_reference_turned(extrinsics, mode, sizes, 0)[1:]


def check_turn_sources(mode) -> None:
    """``mode`` is one of :data:`TURN_SOURCES`, else a ValueError naming it."""
    if mode not in TURN_SOURCES:
        raise ValueError(f"turn_sources: expected one of {', '.join(TURN_SOURCES)}, got {mode!r}")


def _with_reference_turned(extrinsics, mode, sizes, ref_turn) -> list[int]:
    """Per view the turns with the reference turned ``ref_turn`` times and each source turned to
    it (:func:`roll_turns`, among the turns :func:`_fits` allows)."""
    check_turn_sources(mode)
    if mode == "off":
        return [0] * len(extrinsics)
    fits = _fits(sizes, ref_turn)
    turned_ref = turn_extrinsic(extrinsics[0], ref_turn)
    return [ref_turn] + [roll_turns(turned_ref, src, fits(i)) for i, src in enumerate(extrinsics[1:], 1)]


def turns_needed(plan, extrinsic_of, mode: str = "auto", size_of=None):
    """For a scan's ``plan`` (``[(ref, sources)]``): ``(per_reference, per_view)``: per reference
    the turns of its views (:func:`view_turns`: ``{view: turns}``, the reference's own among
    them), and per view the set of turns its features are needed at. ``extrinsic_of(view id)``:
    its extrinsic, or None where it cannot be read (then that view runs as stored: its failure
    shows where it is loaded); ``size_of(view id)``: its processed (height, width), given where
    the backend runs a reference's views as one batch of one size (None where it is unknown)."""
    per_reference, per_view = {}, {}
    for ref, sources in plan:
        ids = [ref, *sources]
        mats = [extrinsic_of(v) for v in ids]
        sizes = None if size_of is None else [size_of(v) for v in ids]
        if any(m is None for m in mats) or (sizes is not None and any(z is None for z in sizes)):
            turns = [0] * len(ids)
        else:
            turns = view_turns(mats, mode, sizes)
        per_reference[ref] = dict(zip(ids, turns))
        for v, k in zip(ids, turns):
            per_view.setdefault(v, set()).add(k)
    return per_reference, per_view
