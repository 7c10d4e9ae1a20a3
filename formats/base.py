"""What a scan must provide, whatever its format: the contract the runtime reads.

A scan format is a module of this package with a :class:`Scan` subclass and a ``detect(path)``
function, named by one line of the registry in ``formats/__init__.py``. The runtime never reads a
file of a scan itself; it asks the scan.

Convention: ``Camera.extrinsic`` (4, 4) maps world to camera; ``Camera.intrinsic`` (3, 3) belongs
to the image :meth:`Scan.image_path` names, pixel (0, 0) the centre of the top-left pixel, no
distortion (a format with distorted cameras undistorts first). Depth is the camera z-coordinate,
in the cameras' unit.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ucsnet_deploy.common.errors import ScanError
from ucsnet_deploy.common.options import Option


@dataclass(eq=False)
class Camera:
    """One view's camera and depth bounds.

    ``depth_min`` and ``depth_interval`` as the MVSNet cam files give them (the published rule
    turns them into a depth range: :meth:`UCSNetConfig.depth_range`); ``depth_num`` and
    ``depth_max`` only where the source states them.
    """

    extrinsic: np.ndarray
    intrinsic: np.ndarray
    depth_min: float
    depth_interval: float
    depth_num: int | None = None
    depth_max: float | None = None
    #: Where the depth bounds were read (``file:line``), for messages; not part of the camera's value.
    depth_source: str | None = None
    #: How many depth values the source gave (an MVSNet line has 2 or 4): 2 is ambiguous, see
    #: :func:`check_depth_range`.
    depth_values: int | None = None

    def __eq__(self, other):
        if not isinstance(other, Camera):
            return NotImplemented
        return (np.array_equal(self.extrinsic, other.extrinsic)
                and np.array_equal(self.intrinsic, other.intrinsic)
                and (self.depth_min, self.depth_interval, self.depth_num, self.depth_max)
                == (other.depth_min, other.depth_interval, other.depth_num, other.depth_max))


@dataclass
class Scan:
    """A scan: its views, their images and cameras, and per reference view its ranked sources.

    ``pairs``: ``[(ref_id, [(source_id, score), ...]), ...]``, one entry per reference view, the
    sources best first. ``view_ids``: every view some entry names. ``missing``: views whose image
    or camera cannot be had, with the error to report (only where the scan was opened leniently).
    Subclasses implement :meth:`camera` and :meth:`image_path`.
    """

    root: Path
    name: str
    pairs: list
    view_ids: list[int]
    missing: dict = field(default_factory=dict, repr=False, compare=False)
    #: Where the reference views and their sources are listed (named in messages).
    pairs_source: Path | None = field(default=None, repr=False, compare=False)

    def camera(self, view_id: int) -> Camera:
        raise NotImplementedError

    def image_path(self, view_id: int) -> Path:
        raise NotImplementedError

    def camera_file(self, view_id: int) -> Path | None:
        """The file view ``view_id``'s camera is read from (named in messages), where it has one."""
        return None

    def camera_image_size(self, view_id: int) -> tuple[int, int] | None:
        """``(width, height)`` of the image view ``view_id``'s camera is for, where the scan states
        it (:func:`check_camera_fits_image` then compares it with the image instead of judging
        the principal point); None where it does not."""
        return None

    def check_camera_fits(self, view_id: int, intrinsic, size, image) -> None:
        """:func:`check_camera_fits_image` for view ``view_id`` with what the scan says of it."""
        check_camera_fits_image(intrinsic, size, image, self.camera_file(view_id), self.camera_image_size(view_id),
                                self.root / CONVERTED_SCAN[0])

    def materialize(self, out_dir: Path) -> "Scan":
        """The scan as the runtime reads it. A format whose images must first be converted
        (undistorted, say) writes them under ``out_dir`` (a folder of the run's output that
        belongs to this scan) and returns the scan there; most formats return themselves."""
        return self

    def check_view(self, view_id: int) -> None:
        """Raise the recorded error of a view that cannot be read."""
        if view_id in self.missing:
            raise self.missing[view_id]


#: ``views.json`` of a scan ucs-colmap wrote (colmap/convert.py's SCAN_FORMAT): each view's record
#: states the size of the image its camera is for (scans written since session 32).
CONVERTED_SCAN = ("views.json", "ucsnet-deploy/colmap-scan")
#: A rotation whose rows are farther than this from orthonormal is refused (cam files print six
#: to nine digits: their rounding stays below 1e-5).
ORTHONORMAL_TOLERANCE = 1e-3
#: Depth ranges wider than this ratio (d_max / d_min) cannot be one MVS scene's.
MAX_DEPTH_RATIO = 1e3
#: Cameras farther apart than this many d_max see no point in common.
MAX_BASELINE_OVER_DEPTH = 1e3
#: Coordinates (a camera's translation, a model's points) beyond this are beyond any scene's size.
MAX_SCENE_COORDINATE = 1e15
#: The depths float32 (the depth maps', the network's) holds as normal numbers: from its smallest
#: normal number to a little under its largest (3.4e38), so that a step beyond the bound stays finite.
FLOAT32_DEPTHS = (float(np.finfo(np.float32).tiny), 3e38)


def check_geometry(extrinsic, intrinsic, rotation_at: str, intrinsic_at: str) -> None:
    """Refuse a camera no real capture has: entries that are not finite, a rotation that is not
    orthonormal, a non-positive focal length, an intrinsic whose last row is not (0, 0, 1), a
    translation beyond float range. ``rotation_at`` and ``intrinsic_at`` name where each was read
    (``file:line``)."""
    E, K = np.asarray(extrinsic, np.float64), np.asarray(intrinsic, np.float64)
    if not np.isfinite(E).all():
        raise ScanError(f"{rotation_at}: the extrinsic has entries that are not finite numbers")
    if not np.isfinite(K).all():
        raise ScanError(f"{intrinsic_at}: the intrinsic has entries that are not finite numbers")
    R = E[:3, :3]
    if abs(np.linalg.det(R)) < 1e-9:
        raise ScanError(f"{rotation_at}: the extrinsic's rotation is singular: expected a world-to-camera rotation")
    err = float(np.abs(R @ R.T - np.eye(3)).max())
    if not err <= ORTHONORMAL_TOLERANCE:
        scale = float(np.sqrt(abs(np.linalg.det(R)))) if np.isfinite(err) else float("nan")
        raise ScanError(f"{rotation_at}: the extrinsic's rotation is not orthonormal (R R^T differs from the "
                        f"identity by {err:.3g}; its scale is about {scale:.3g}): expected a world-to-camera "
                        "rotation")
    t = E[:3, 3]
    if not np.all(np.abs(t) < MAX_SCENE_COORDINATE):
        raise ScanError(f"{rotation_at}: the extrinsic's translation {t.tolist()} is beyond any scene's size")
    if not (K[0, 0] > 0 and K[1, 1] > 0):
        raise ScanError(f"{intrinsic_at}: the focal lengths (fx {K[0, 0]:g}, fy {K[1, 1]:g}) must be positive")
    if K[1, 0] != 0 or K[2, 0] != 0 or K[2, 1] != 0:
        raise ScanError(f"{intrinsic_at}: expected an upper-triangular intrinsic (0 below the diagonal)")
    if not abs(K[2, 2] - 1) <= 1e-6:
        raise ScanError(f"{intrinsic_at}: the intrinsic's last entry is {K[2, 2]:g}: expected 1 (a pinhole camera)")


#: A principal point farther than this fraction of the image's width (or height) from its centre
#: is taken for an intrinsic of another image size: real cameras (and their crops and resizes
#: with the intrinsic changed to match) keep it within a few percent of the centre (ucs-synth's
#: rigs within 6 %, the Middlebury pair's 8 %), and an image resized by s without its intrinsic
#: moves it to 1 / (2 s) of the side: halved, the far corner; doubled, 25 % of the side off. A
#: resize between about 0.71 and 1.67 stays inside and is not caught.
MAX_PRINCIPAL_POINT_OFFSET = 0.2


def check_principal_point(intrinsic, size, image, camera_file=None) -> None:
    """Refuse an intrinsic whose principal point lies more than :data:`MAX_PRINCIPAL_POINT_OFFSET`
    of a side from the centre of the ``size`` ``(width, height)`` image it is for (``image``, its
    file; ``camera_file``, where the intrinsic was read): the camera of an image of another size
    (a resize or crop without its intrinsic), which would be read as a camera looking far off
    the image's centre."""
    K = np.asarray(intrinsic, np.float64)
    w, h = int(size[0]), int(size[1])
    off = ((K[0, 2] - (w - 1) / 2) / w, (K[1, 2] - (h - 1) / 2) / h)
    if max(abs(off[0]), abs(off[1])) <= MAX_PRINCIPAL_POINT_OFFSET:
        return
    where = f"{camera_file}: the intrinsic of {image}" if camera_file is not None else f"{image}: its intrinsic"
    hint = ""
    if K[0, 2] > -0.5 and K[1, 2] > -0.5:
        # Both axes off by one factor: the image resized by it, the intrinsic left as it was
        # (in the pixel-corner frame a resize scales: the centre w / 2 against cx + 0.5).
        r = (w / 2 / (K[0, 2] + 0.5), h / 2 / (K[1, 2] + 0.5))
        if abs(r[0] / r[1] - 1) < 0.05:
            hint = f" (as though the image were resized by about {(r[0] + r[1]) / 2:.3g} without its intrinsic)"
    raise ScanError(f"{where} puts the principal point at ({K[0, 2]:g}, {K[1, 2]:g}), {abs(off[0]) * 100:.1f} % of "
                    f"the width and {abs(off[1]) * 100:.1f} % of the height from the centre of the {w}x{h} image, "
                    f"({(w - 1) / 2:g}, {(h - 1) / 2:g}); expected at most {MAX_PRINCIPAL_POINT_OFFSET * 100:g} % of "
                    f"each side: the intrinsic of an image of another size{hint}: scale the intrinsic's first two "
                    "rows by a resize, shift cx and cy by a crop")


def check_camera_fits_image(intrinsic, size, image, camera_file=None, stated=None, stated_by=None) -> None:
    """The camera (``intrinsic``, read from ``camera_file``) is for its ``size`` image (``image``,
    its file): the size its scan states for it (``stated``, said by the file ``stated_by``:
    :meth:`Scan.camera_image_size`) where one is stated, else the principal point's place
    (:func:`check_principal_point`)."""
    if stated is None:
        check_principal_point(intrinsic, size, image, camera_file)
    elif tuple(stated) != tuple(size):
        raise ScanError(f"{image}: image is {size[0]}x{size[1]}, but its camera ({camera_file}) is of a "
                        f"{stated[0]}x{stated[1]} image, as {stated_by} says: the image was replaced or resized "
                        "after the conversion; convert the photos or the model again (or, where its cam file was "
                        "changed to match, remove the view's 'size' from views.json)")


def check_depth_range(camera: Camera, depth_range, rule: str) -> None:
    """Refuse a depth range that cannot be right: not finite, empty, negative, or spanning more
    than :data:`MAX_DEPTH_RATIO`; and the ambiguous two-value line read as published that makes
    one (``DEPTH_MIN DEPTH_MAX`` written where ``DEPTH_MIN DEPTH_INTERVAL`` is expected).
    ``rule`` says how ``depth_range`` was made from the camera, for the message."""
    at = camera.depth_source or "camera"
    d_min, d_max = (float(v) for v in depth_range)
    if camera.depth_values == 2 and camera.depth_interval >= camera.depth_min:
        raise ScanError(
            f"{at}: ambiguous depth line '{camera.depth_min:g} {camera.depth_interval:g}': read as DEPTH_MIN "
            f"DEPTH_INTERVAL (the MVSNet convention, the reading taken) it gives d_max {d_max:.6g}, "
            f"{d_max / d_min:.0f} x d_min, which no scene spans; if the second value is DEPTH_MAX, write the "
            f"four-value form 'DEPTH_MIN DEPTH_INTERVAL DEPTH_NUM DEPTH_MAX' and run with ", Option("use_depth_max", True))
    if not (np.isfinite(d_min) and np.isfinite(d_max) and 0 < d_min and d_max < FLOAT32_DEPTHS[1]):
        raise ScanError(f"{at}: depth range [{d_min:.6g}, {d_max:.6g}] ({rule}) is not finite and positive in float32")
    if not d_max > d_min * (1 + 1e-6):
        raise ScanError(f"{at}: depth range [{d_min:.6g}, {d_max:.6g}] ({rule}) is empty or reversed: the planes "
                        "would coincide; expected d_max above d_min, apart by more than 1e-6 x d_min (a positive "
                        "DEPTH_INTERVAL of a plane step)")
    if d_max / d_min > MAX_DEPTH_RATIO:
        raise ScanError(f"{at}: depth range [{d_min:.6g}, {d_max:.6g}] ({rule}) spans {d_max / d_min:.3g} x d_min, "
                        f"more than the {MAX_DEPTH_RATIO:g} x any scene spans")


def camera_centre(extrinsic) -> np.ndarray:
    E = np.asarray(extrinsic, np.float64)
    return -E[:3, :3].T @ E[:3, 3]


def check_baseline(reference: Camera, source: Camera, depth_max: float, ref_id: int, source_id: int, where) -> None:
    """Refuse a source that cannot help: at the reference's centre (no parallax) or farther away
    than :data:`MAX_BASELINE_OVER_DEPTH` x the depth range (no common point)."""
    b = float(np.linalg.norm(camera_centre(source.extrinsic) - camera_centre(reference.extrinsic)))
    if not b > 1e-9 * depth_max:
        raise ScanError(f"{where}: source view {source_id} has the same camera centre as reference view {ref_id}: "
                        "no parallax, no depth")
    if not b <= MAX_BASELINE_OVER_DEPTH * depth_max:
        raise ScanError(f"{where}: source view {source_id} is {b:.3g} from reference view {ref_id}, "
                        f"{b / depth_max:.3g} x the largest depth {depth_max:.6g}: the cameras cannot see the same "
                        "points (a translation in the wrong unit?)")


def check_view(reference: Camera, ref_id: int, sources, depth_range, rule: str, where) -> None:
    """What ``ucs-run`` refuses of a reference view before it runs it: its depth range
    (:func:`check_depth_range`, ``rule`` saying how the range was made) and each source's baseline
    (:func:`check_baseline`). ``sources``: ``(source_id, Camera)`` pairs; ``where`` names where the
    poses were read, a string or a function of the source's id. Converters apply it before they
    write, so that a scan they write is one ``ucs-run`` takes."""
    check_depth_range(reference, depth_range, rule)
    for source_id, source in sources:
        at = where(source_id) if callable(where) else where
        check_baseline(reference, source, float(depth_range[1]), ref_id, source_id, at)


def select_sources(pairs_entry, n_views: int) -> tuple[int, list[int]]:
    """``(ref_id, source_ids)``: the first ``n_views - 1`` sources of one entry of ``Scan.pairs``.

    Where fewer are listed, all of them (the caller decides whether to report that).
    """
    if n_views < 1:
        raise ValueError(f"n_views must be >= 1, got {n_views}")
    ref, sources = pairs_entry
    return ref, [sid for sid, _ in sources[: n_views - 1]]

