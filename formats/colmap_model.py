"""COLMAP sparse models: ``cameras``, ``images`` and ``points3D``, binary (``.bin``) or text (``.txt``).

Written from COLMAP's "Output Format" documentation. A model folder holds the three files in
one of the two encodings (COLMAP >= 3.12 also writes ``rigs`` and ``frames``; they add nothing a
single-sensor scan needs, are not read, and a model without them is what older versions write
and what every version reads). Every problem a user can cause is a :class:`ScanError` naming
the file and the 1-based line (text) or the byte offset (binary), and what was expected. The
binary files carry no version number: a file of another version shows as an unknown camera
model, a truncated record or trailing bytes, and is refused as such.

Convention: ``qvec`` ``(w, x, y, z)`` and ``tvec`` map world to camera
(``x_cam = R(qvec) @ X + tvec``), OpenCV axes (x right, y down, z forward). Pixel coordinates
(camera parameters ``cx``, ``cy`` and 2D points) are COLMAP's: ``(0, 0)`` is the top-left
*corner* of the top-left pixel, whose centre is ``(0.5, 0.5)`` -- half a pixel from this
toolkit's convention (:mod:`.base`), a shift made once, where a camera becomes a
:class:`~.base.Camera` (:func:`ucsnet_deploy.colmap.cameras.intrinsic_matrix`).
Binary data is little-endian.
"""

from __future__ import annotations

import posixpath
import struct
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ucsnet_deploy.common.errors import ScanError, where
from ucsnet_deploy.common.fsutil import write_bytes_atomic, write_text_atomic
from ucsnet_deploy.common.numeric import stable_norm

from .base import MAX_SCENE_COORDINATE
from .textfile import parse_float, parse_int, read_bytes, read_lines


@dataclass(frozen=True)
class CameraModel:
    """One of COLMAP's camera models: its id in ``cameras.bin``, its name in ``cameras.txt``
    and the names of its parameters, in order."""

    model_id: int
    name: str
    params: tuple[str, ...]


#: Every camera model COLMAP 4.2 defines, by id. Parameter names as COLMAP lists them.
CAMERA_MODELS = {m.model_id: m for m in (
    CameraModel(0, "SIMPLE_PINHOLE", ("f", "cx", "cy")),
    CameraModel(1, "PINHOLE", ("fx", "fy", "cx", "cy")),
    CameraModel(2, "SIMPLE_RADIAL", ("f", "cx", "cy", "k")),
    CameraModel(3, "RADIAL", ("f", "cx", "cy", "k1", "k2")),
    CameraModel(4, "OPENCV", ("fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2")),
    CameraModel(5, "OPENCV_FISHEYE", ("fx", "fy", "cx", "cy", "k1", "k2", "k3", "k4")),
    CameraModel(6, "FULL_OPENCV", ("fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3", "k4", "k5", "k6")),
    CameraModel(7, "FOV", ("fx", "fy", "cx", "cy", "omega")),
    CameraModel(8, "SIMPLE_RADIAL_FISHEYE", ("f", "cx", "cy", "k")),
    CameraModel(9, "RADIAL_FISHEYE", ("f", "cx", "cy", "k1", "k2")),
    CameraModel(10, "THIN_PRISM_FISHEYE", ("fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3", "k4",
                                          "sx1", "sy1")),
    CameraModel(11, "RAD_TAN_THIN_PRISM_FISHEYE", ("fx", "fy", "cx", "cy", "k0", "k1", "k2", "k3", "k4",
                                                  "k5", "p0", "p1", "s0", "s1", "s2", "s3")),
    CameraModel(12, "SIMPLE_DIVISION", ("f", "cx", "cy", "k")),
    CameraModel(13, "DIVISION", ("fx", "fy", "cx", "cy", "k")),
    CameraModel(14, "SIMPLE_FISHEYE", ("f", "cx", "cy")),
    CameraModel(15, "FISHEYE", ("fx", "fy", "cx", "cy")),
    CameraModel(16, "EUCM", ("fx", "fy", "cx", "cy", "alpha", "beta")),
    CameraModel(17, "EQUIRECTANGULAR", ("w", "h")),
)}
MODELS_BY_NAME = {m.name: m for m in CAMERA_MODELS.values()}

#: ``POINT3D_ID`` of a 2D point that observes no 3D point (-1 in text, 2**64 - 1 in binary).
NO_POINT = -1
_NO_POINT_U64 = (1 << 64) - 1
MODEL_FILES = ("cameras", "images", "points3D")
#: The largest camera id, image id and 2D point index COLMAP holds (its ``camera_t``, ``image_t``
#: and ``point2D_t`` are uint32).
MAX_UINT32 = (1 << 32) - 1
#: The largest 3D point id read. COLMAP's ``point3D_t`` is uint64 (2**64 - 1 meaning "none");
#: ids are held here in int64 (-1: none), which holds every id COLMAP gives (it numbers its
#: points from 1, one at a time), so a larger one is a corrupt file.
MAX_POINT_ID = (1 << 63) - 1


@dataclass(eq=False)
class ColmapCamera:
    camera_id: int
    model: str
    width: int
    height: int
    params: np.ndarray  # float64, as many as the model names

    @property
    def model_info(self) -> CameraModel:
        return MODELS_BY_NAME[self.model]


@dataclass(eq=False)
class ColmapImage:
    image_id: int
    qvec: np.ndarray  # (4,) w, x, y, z
    tvec: np.ndarray  # (3,)
    camera_id: int
    name: str
    xys: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))  # (N, 2) COLMAP pixels
    point3D_ids: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))  # (N,), -1: none

    @property
    def rotation(self) -> np.ndarray:
        return qvec_to_rotation(self.qvec)

    @property
    def extrinsic(self) -> np.ndarray:
        """(4, 4) world to camera."""
        E = np.eye(4)
        E[:3, :3] = self.rotation
        E[:3, 3] = self.tvec
        return E

    @property
    def centre(self) -> np.ndarray:
        return -self.rotation.T @ self.tvec


@dataclass(eq=False)
class ColmapPoint:
    point3D_id: int
    xyz: np.ndarray  # (3,)
    rgb: np.ndarray  # (3,) uint8
    error: float
    image_ids: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    point2D_idxs: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))


@dataclass(eq=False)
class SparseModel:
    cameras: dict[int, ColmapCamera]
    images: dict[int, ColmapImage]
    points: dict[int, ColmapPoint]
    #: The folder it was read from (named in messages), if any.
    path: Path | None = None


# --------------------------------------------------------------------------------------------
# Rotations


def qvec_to_rotation(q) -> np.ndarray:
    """The rotation of the unit quaternion ``(w, x, y, z)`` (normalised first, safely: see
    :func:`ucsnet_deploy.common.numeric.stable_norm`)."""
    q = np.asarray(q, np.float64)
    w, x, y, z = q / stable_norm(q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def rotation_to_qvec(R) -> np.ndarray:
    """``(w, x, y, z)``, ``w >= 0``, of a rotation matrix: the eigenvector of the largest
    eigenvalue of the symmetric 4x4 matrix whose quadratic form is ``trace(R^T R(q))``
    (stable for every angle, and the nearest rotation's quaternion for a slightly
    non-orthogonal ``R``)."""
    R = np.asarray(R, np.float64)
    (r11, r12, r13), (r21, r22, r23), (r31, r32, r33) = R
    M = np.array([
        [r11 + r22 + r33, r32 - r23, r13 - r31, r21 - r12],
        [r32 - r23, r11 - r22 - r33, r21 + r12, r13 + r31],
        [r13 - r31, r21 + r12, r22 - r11 - r33, r32 + r23],
        [r21 - r12, r13 + r31, r32 + r23, r33 - r11 - r22],
    ]) / 3.0
    vals, vecs = np.linalg.eigh(M)
    q = vecs[:, np.argmax(vals)]
    return -q if q[0] < 0 else q


# --------------------------------------------------------------------------------------------
# Finding a model


def model_encoding(folder) -> str | None:
    """``"bin"`` or ``"txt"`` where ``folder`` holds a model (``cameras`` and ``images`` in that
    encoding; binary preferred where both are), else None."""
    folder = Path(folder)
    for ext in ("bin", "txt"):
        if (folder / f"cameras.{ext}").is_file() and (folder / f"images.{ext}").is_file():
            return ext
    return None


def find_models(path) -> list[Path]:
    """The model folders of ``path``: itself where it is one; else each numbered ``sparse/N``
    that holds one (COLMAP's mapper writes one per reconstruction, numbered in the order it made
    them), in number order, then ``sparse`` itself (an undistorted workspace's)."""
    path = Path(path)
    if model_encoding(path) is not None:
        return [path]
    sparse = path / "sparse"
    if not sparse.is_dir():
        return []
    numbered = sorted((p for p in sparse.iterdir() if p.name.isascii() and p.name.isdigit() and p.is_dir()),
                      key=lambda p: int(p.name))
    return [p for p in numbered if model_encoding(p) is not None] + ([sparse] if model_encoding(sparse) else [])


def choose_model(path) -> tuple[Path | None, list[str]]:
    """The model folder of ``path`` (None: none) and notes on the choice, to be said to the user.

    Where :func:`find_models` finds several, the one with the most registered images is read (the
    first of them on a tie): COLMAP numbers its models in the order it made them, not by size, so
    ``sparse/0`` may be a fragment. The note names every other model and how to read another.
    Where the folder holds both encodings, the binary one is read, as COLMAP reads it, and the
    note says so (the text files are not compared with it).
    """
    models = find_models(path)
    if not models:
        return None, []
    notes = []
    chosen = models[0]
    if len(models) > 1:
        counts = [_image_count(m) for m in models]
        best = int(np.argmax(counts))
        chosen = models[best]
        others = ", ".join(f"{m} ({n} images)" for m, n in zip(models, counts) if m != chosen)
        notes.append(f"{Path(path) / 'sparse'} holds {len(models)} models: {chosen} is read, the one with the most "
                     f"registered images ({counts[best]}); not read: {others}. To convert another, give its folder "
                     f"as SOURCE with --images {Path(path) / 'images'}")
    if model_encoding(chosen) == "bin" and all((chosen / f"{stem}.txt").is_file() for stem in ("cameras", "images")):
        notes.append(f"{chosen} holds the model in both encodings: the .bin files are read (as COLMAP reads them), "
                     "the .txt files are not")
    return chosen, notes


def find_model_dir(path) -> Path | None:
    """The model folder of ``path`` that :func:`choose_model` chooses."""
    return choose_model(path)[0]


@dataclass(frozen=True)
class _Entries:
    """Where a record's entries (2D points, track elements) are, for messages: one text line, or
    the byte offset of entry 0 and each entry's size."""

    path: Path
    line: int | None = None
    offset: int = 0
    size: int = 0

    def at(self, k: int) -> str:
        if self.line is not None:
            return where(self.path, self.line)
        return f"{self.path} (byte {self.offset + self.size * k})"


def _image_count(folder) -> int:
    """How many images the model in ``folder`` registers: a binary model's images.bin says it in
    its first 8 bytes (a file too short for them counts 0, and is refused where it is read); a
    text model's is counted by reading it."""
    folder = Path(folder)
    if model_encoding(folder) == "bin":
        with open(folder / "images.bin", "rb") as f:
            head = f.read(8)
        return int.from_bytes(head, "little") if len(head) == 8 else 0
    return len(_read_images(folder)[0])


def _read_images(folder):
    folder = Path(folder)
    if model_encoding(folder) == "bin":
        return read_images_binary(folder / "images.bin")
    return read_images_text(folder / "images.txt")


def read_model(folder) -> SparseModel:
    """The model in ``folder`` (binary where both encodings are there), checked: every image's
    camera exists, no two images name one file, and images and points agree on every
    observation (:func:`_check_observations`)."""
    folder = Path(folder)
    ext = model_encoding(folder)
    if ext is None:
        raise ScanError(f"{folder}: not a COLMAP sparse model: expected cameras.bin and images.bin "
                        "(or cameras.txt and images.txt), with points3D beside them")
    points_path = folder / f"points3D.{ext}"
    if not points_path.is_file():
        other = folder / f"points3D.{'txt' if ext == 'bin' else 'bin'}"
        also = (f"; {other.name} is there, but a model is in one encoding: convert it to .{ext} (colmap "
                "model_converter)" if other.is_file() else "")
        raise ScanError(f"{points_path}: no such file (a sparse model has cameras, images and points3D){also}")
    read = _read_files(folder, ext)
    _check_model(folder, ext, *read)
    cameras, (images, _, _), (points, _, _) = read
    return SparseModel(cameras, images, points, folder)


def _read_files(folder: Path, ext: str):
    """``(cameras, (images, image_at, obs_at), (points, point_at, track_at))`` of the model's
    three files in encoding ``ext``, each file checked on its own (not yet against the others)."""
    if ext == "bin":
        return (read_cameras_binary(folder / "cameras.bin"), read_images_binary(folder / "images.bin"),
                read_points_binary(folder / "points3D.bin"))
    return (read_cameras_text(folder / "cameras.txt"), read_images_text(folder / "images.txt"),
            read_points_text(folder / "points3D.txt"))


def _check_model(folder: Path, ext: str, cameras, read_images, read_points) -> None:
    """The checks of :func:`read_model` across the files of :func:`_read_files`."""
    (images, image_at, obs_at), (points, point_at, track_at) = read_images, read_points
    points_path = folder / f"points3D.{ext}"
    named = {}
    for img in images.values():
        # One file, however spelled: "./a.jpg", "a.jpg" and "sub//a.jpg", "sub/a.jpg" are one each.
        key = posixpath.normpath(img.name)
        if key in named:
            first = images[named[key]]
            same = ("as image" if first.name == img.name
                    else f"which names the same file as {first.name!r}, the name of image")
            raise ScanError(f"{image_at[img.image_id]}: image {img.image_id} is named {img.name!r}, {same} "
                            f"{first.image_id}; expected one image per name")
        named[key] = img.image_id
        if img.camera_id not in cameras:
            raise ScanError(f"{image_at[img.image_id]}: image {img.image_id} ({img.name}) names camera "
                            f"{img.camera_id}, which {folder / f'cameras.{ext}'} does not define")
    tracks = _flat_tracks(points)
    pids, iids = tracks[:2]
    unknown = np.flatnonzero(~np.isin(iids, np.fromiter(images, np.int64, len(images))))
    if unknown.size:  # the first point, in the file's order, whose track names an unknown image
        e = int(unknown[0])
        raise ScanError(f"{point_at[int(pids[e])]}: point {pids[e]}'s track names image "
                        f"{iids[e]}, which {folder / f'images.{ext}'} does not define")
    _check_observations(images, points, obs_at, track_at, folder / f"images.{ext}", points_path, tracks)


def _flat_tracks(points) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(point ids, image ids, 2D point indices, positions in the track)``, int64, of every track
    element of ``points`` in their order."""
    pts = points.values()
    lengths = np.fromiter((len(p.image_ids) for p in pts), np.int64, len(points))
    if not points or not lengths.sum():
        return (np.zeros(0, np.int64),) * 4
    pids = np.repeat(np.fromiter(points, np.int64, len(points)), lengths)
    iids = np.concatenate([p.image_ids for p in pts]).astype(np.int64)
    idxs = np.concatenate([p.point2D_idxs for p in pts]).astype(np.int64)
    ks = np.arange(lengths.sum()) - np.repeat(np.cumsum(lengths) - lengths, lengths)
    return pids, iids, idxs, ks


def _check_observations(images, points, obs_at, track_at, images_path, points_path, tracks=None) -> None:
    """Refuse a model whose two halves of an observation disagree, as COLMAP cannot read it: a
    track element ``(IMAGE_ID, POINT2D_IDX)`` must name a 2D point the image has, whose
    ``POINT3D_ID`` is the track's point, each once; an image's 2D point with a ``POINT3D_ID``
    must name a point whose track names that 2D point. ``tracks``: :func:`_flat_tracks` of
    ``points``, where the caller has it."""
    pids, iids, idxs, ks = _flat_tracks(points) if tracks is None else tracks
    known = np.sort(np.fromiter(points, np.int64, len(points)))
    named = np.unique(np.concatenate([im.point3D_ids[im.point3D_ids >= 0] for im in images.values()]
                                     + [np.zeros(0, np.int64)]))
    absent = np.setdiff1d(named, known)
    if absent.size and absent.size >= known.size:  # most of them: not a slip, the file lacks its points
        raise ScanError(f"{points_path}: defines {known.size} point(s), but the 2D points of {images_path} name "
                        f"{named.size} (point {absent[0]}, say): the points are missing (an empty or truncated "
                        "points3D, or one of another model)")
    order = np.argsort(iids, kind="stable")
    starts = np.searchsorted(iids[order], [im.image_id for im in images.values()])
    ends = np.searchsorted(iids[order], [im.image_id for im in images.values()], side="right")
    for im, a, b in zip(images.values(), starts, ends):
        sel = order[a:b]
        n = len(im.xys)
        bad = np.flatnonzero(idxs[sel] >= n)
        if bad.size:
            e = sel[bad[0]]
            raise ScanError(f"{track_at[int(pids[e])].at(int(ks[e]))}: point {pids[e]}'s track names 2D point "
                            f"{idxs[e]} of image {im.image_id} ({im.name}), which has {n} 2D points (POINT2D_IDX 0 "
                            f"to {n - 1}) in {images_path}")
        claimed = im.point3D_ids[idxs[sel]] if sel.size else np.zeros(0, np.int64)
        bad = np.flatnonzero(claimed != pids[sel])
        if bad.size:
            e = sel[bad[0]]
            got = int(claimed[bad[0]])
            raise ScanError(f"{track_at[int(pids[e])].at(int(ks[e]))}: point {pids[e]}'s track names 2D point "
                            f"{idxs[e]} of image {im.image_id} ({im.name}), whose POINT3D_ID in {images_path} is "
                            f"{got if got >= 0 else '-1 (none)'}: expected {pids[e]} (images and points3D must "
                            "agree on every observation)")
        counts = np.bincount(idxs[sel], minlength=n) if n else np.zeros(0, np.int64)
        twice = np.flatnonzero(counts > 1)
        if twice.size:
            e = sel[np.flatnonzero(idxs[sel] == twice[0])[1]]
            raise ScanError(f"{track_at[int(pids[e])].at(int(ks[e]))}: point {pids[e]}'s track names 2D point "
                            f"{idxs[e]} of image {im.image_id} ({im.name}) twice: expected each observation once")
        observed = np.flatnonzero((im.point3D_ids >= 0) & (counts == 0))
        if observed.size:
            j = int(observed[0])
            pid = int(im.point3D_ids[j])
            if known.size == 0 or not np.isin(pid, known):
                raise ScanError(f"{obs_at[im.image_id].at(j)}: image {im.image_id} ({im.name})'s 2D point {j} names "
                                f"point {pid}, which {points_path} does not define (expected -1 for a 2D point "
                                "that observes no point)")
            raise ScanError(f"{obs_at[im.image_id].at(j)}: image {im.image_id} ({im.name})'s 2D point {j} names point "
                            f"{pid}, whose track in {points_path} does not name it (expected the track to hold "
                            f"'{im.image_id} {j}', or this POINT3D_ID to be -1)")


def write_model(folder, model: SparseModel, binary: bool = True) -> Path:
    """Write ``model`` into ``folder`` (created), each file atomically."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    if binary:
        write_bytes_atomic(folder / "cameras.bin", _cameras_bytes(model.cameras))
        write_bytes_atomic(folder / "images.bin", _images_bytes(model.images))
        write_bytes_atomic(folder / "points3D.bin", _points_bytes(model.points))
    else:
        write_text_atomic(folder / "cameras.txt", _cameras_text(model.cameras))
        write_text_atomic(folder / "images.txt", _images_text(model.images))
        write_text_atomic(folder / "points3D.txt", _points_text(model.points))
    return folder


def _check_params(path_line: str, model: CameraModel, n: int) -> None:
    if n != len(model.params):
        raise ScanError(f"{path_line}: camera model {model.name} takes {len(model.params)} parameters "
                        f"({', '.join(model.params)}), got {n}")


def _check_size(path_line: str, width: int, height: int) -> None:
    if width < 1 or height < 1:
        raise ScanError(f"{path_line}: camera size {width}x{height}: expected positive WIDTH and HEIGHT")


def _check_id(at: str, what: str, value: int, limit: int = MAX_UINT32) -> int:
    """``value``, an id or index read as a non-negative integer, within COLMAP's type for it."""
    if value > limit:
        kind = "uint32" if limit == MAX_UINT32 else "the range of COLMAP's point ids"
        raise ScanError(f"{at}: {what} {value} is out of range: expected 0 to {limit} ({kind})")
    return value


def _parse_id(token, path, line, what: str, limit: int = MAX_UINT32) -> int:
    return _check_id(where(path, line), what, parse_int(token, path, line, what), limit)


def _check_pose(at: str, iid: int, q, t) -> None:
    """A quaternion that is not zero (any other is normalised) and a translation within a scene."""
    if not stable_norm(q) >= 1e-12:
        raise ScanError(f"{at}: image {iid}: QW QX QY QZ is zero, not a rotation")
    if not np.all(np.abs(np.asarray(t, np.float64)) < MAX_SCENE_COORDINATE):
        raise ScanError(f"{at}: image {iid}: translation TX TY TZ {' '.join(f'{v:g}' for v in t)} is beyond any "
                        f"scene's size (expected coordinates under {MAX_SCENE_COORDINATE:g})")


def _check_xyz(at: str, pid: int, xyz) -> None:
    if not np.all(np.abs(np.asarray(xyz, np.float64)) < MAX_SCENE_COORDINATE):
        raise ScanError(f"{at}: point {pid}: X Y Z {' '.join(f'{v:g}' for v in xyz)}: expected finite coordinates "
                        f"under {MAX_SCENE_COORDINATE:g}, as any scene's are")


# --------------------------------------------------------------------------------------------
# Binary


class _Bytes:
    """A cursor over a binary file whose errors name the file and the byte offset."""

    def __init__(self, path):
        self.path = Path(path)
        self.data = read_bytes(self.path)
        self.pos = 0

    def at(self, offset=None) -> str:
        return f"{self.path} (byte {self.pos if offset is None else offset})"

    def unpack(self, fmt: str, what: str):
        size = struct.calcsize(fmt)
        if self.pos + size > len(self.data):
            raise ScanError(f"{self.at()}: truncated: expected {what} ({size} bytes), the file has "
                            f"{len(self.data) - self.pos} more")
        values = struct.unpack_from(fmt, self.data, self.pos)
        self.pos += size
        return values

    def array(self, dtype, count: int, what: str) -> np.ndarray:
        dtype = np.dtype(dtype)
        size = dtype.itemsize * count
        if self.pos + size > len(self.data):
            raise ScanError(f"{self.at()}: truncated: expected {what} ({size} bytes), the file has "
                            f"{len(self.data) - self.pos} more")
        out = np.frombuffer(self.data, dtype, count, self.pos).copy()
        self.pos += size
        return out

    def string(self, what: str) -> str:
        end = self.data.find(b"\0", self.pos)
        if end < 0:
            raise ScanError(f"{self.at()}: truncated: expected {what} ending in a NUL byte, found none")
        raw = self.data[self.pos:end]
        try:
            text = raw.decode("utf-8")
        except UnicodeDecodeError:
            raise ScanError(f"{self.at()}: {what} is not UTF-8 text: {raw[:40]!r}") from None
        self.pos = end + 1
        return text

    def count(self, what: str, min_record: int) -> int:
        (n,) = self.unpack("<Q", f"the number of {what}")
        if n * min_record > len(self.data) - self.pos:
            raise ScanError(f"{self.at(self.pos - 8)}: {n} {what} announced, but the {len(self.data) - self.pos} "
                            f"bytes after it cannot hold them (at least {min_record} bytes each): a "
                            "corrupt file, or not a COLMAP model of a version this reader knows")
        return n

    def finish(self, what: str) -> None:
        if self.pos != len(self.data):
            raise ScanError(f"{self.at()}: trailing data: expected the end of the file after {what}, "
                            f"{len(self.data) - self.pos} bytes follow (a corrupt file, or another "
                            "version's layout)")


def read_cameras_binary(path) -> dict[int, ColmapCamera]:
    """``cameras.bin``: uint64 count; per camera uint32 id, int32 model id, uint64 width and height,
    float64 parameters (as many as the model has)."""
    f = _Bytes(path)
    cameras = {}
    for k in range(f.count("cameras", 24)):
        start = f.pos
        cid, model_id, width, height = f.unpack("<IiQQ", f"camera #{k + 1}'s id, model, width, height")
        model = CAMERA_MODELS.get(model_id)
        if model is None:
            raise ScanError(f"{f.at(start + 4)}: camera {cid}: unknown camera model id {model_id} (this reader "
                            f"knows 0-{max(CAMERA_MODELS)}, COLMAP's up to 4.2): a corrupt file or a newer COLMAP")
        _check_size(f.at(start + 8), width, height)
        params = f.array("<f8", len(model.params), f"camera {cid}'s {len(model.params)} parameters")
        if cid in cameras:
            raise ScanError(f"{f.at(start)}: camera {cid} is defined twice")
        cameras[cid] = ColmapCamera(cid, model.name, int(width), int(height), params)
    f.finish(f"{len(cameras)} cameras")
    return cameras


def read_images_binary(path):
    """``images.bin``: uint64 count; per image uint32 id, float64 qvec (w, x, y, z) and tvec,
    uint32 camera id, the NUL-terminated name, uint64 point count, then per 2D point float64
    x, y and uint64 3D point id (2**64 - 1: none). Returns the images, where each is, and where
    each one's 2D points are."""
    f = _Bytes(path)
    images, at, obs_at = {}, {}, {}
    for k in range(f.count("images", 4 + 56 + 4 + 1 + 8)):
        start = f.pos
        (iid,) = f.unpack("<I", f"image #{k + 1}'s id")
        pose = f.unpack("<7d", f"image {iid}'s pose (qvec, tvec)")
        (cid,) = f.unpack("<I", f"image {iid}'s camera id")
        name = check_image_name(f.string(f"image {iid}'s name"), f.at(start))
        (n,) = f.unpack("<Q", f"image {iid}'s number of 2D points")
        first = f.pos
        rec = f.array(np.dtype([("x", "<f8"), ("y", "<f8"), ("id", "<u8")]), n, f"image {iid}'s {n} 2D points")
        q = np.array(pose[:4])
        if not np.all(np.isfinite(pose)) or not stable_norm(q) >= 1e-12:
            raise ScanError(f"{f.at(start + 4)}: image {iid} ({name}): pose is not a finite rotation and "
                            f"translation: {pose}")
        _check_pose(f.at(start + 4), iid, q, pose[4:])
        if iid in images:
            raise ScanError(f"{f.at(start)}: image {iid} is defined twice")
        xys = np.stack([rec["x"], rec["y"]], 1)
        bad = np.flatnonzero(~np.isfinite(xys).all(1))
        if bad.size:
            raise ScanError(f"{f.at(first + 24 * int(bad[0]))}: image {iid} ({name})'s 2D point {bad[0]}: X Y "
                            f"{xys[bad[0], 0]} {xys[bad[0], 1]}: expected finite numbers")
        bad = np.flatnonzero((rec["id"] != _NO_POINT_U64) & (rec["id"] > MAX_POINT_ID))
        if bad.size:
            _check_id(f.at(first + 24 * int(bad[0]) + 16), f"image {iid}'s 2D point {bad[0]}: POINT3D_ID",
                      int(rec["id"][bad[0]]), MAX_POINT_ID)
        ids = rec["id"].astype(np.int64)  # 2**64 - 1 wraps to -1, the text format's "none"
        images[iid] = ColmapImage(iid, q, np.array(pose[4:]), int(cid), name, xys, ids)
        at[iid] = f.at(start)
        obs_at[iid] = _Entries(f.path, offset=first, size=24)
    f.finish(f"{len(images)} images")
    return images, at, obs_at


#: One record of ``points3D.bin`` before its track (packed: 51 bytes).
_POINT_HEAD = np.dtype([("id", "<u8"), ("xyz", "<f8", 3), ("rgb", "u1", 3), ("error", "<f8"), ("n", "<u8")])


def read_points_binary(path):
    """``points3D.bin``: uint64 count; per point uint64 id, float64 xyz, uint8 rgb, float64 error,
    uint64 track length, then per element uint32 image id and uint32 2D point index.

    The file is read whole by :func:`_points_binary_fast`; a file it does not take (any error) is
    read again by :func:`read_points_binary_reference`, the specification, which names the
    first problem (the tests hold the two together)."""
    f = _Bytes(path)
    read = _points_binary_fast(f)
    if read is None:
        f.pos = 0
        return read_points_binary_reference(f)
    return read


def _points_binary_fast(f: "_Bytes"):
    """:func:`read_points_binary_reference`'s result, or None where it would raise (other than
    on the count, raised here as there): the records found by one walk over their track
    lengths, then parsed and checked as arrays. 200k points: 0.3 s against 6 s record by record."""
    count = f.count("points", _POINT_HEAD.itemsize)
    data, size = f.data, len(f.data)
    length_at = struct.Struct("<Q").unpack_from
    starts, pos = [], f.pos
    for _ in range(count):
        if pos + _POINT_HEAD.itemsize > size:
            return None
        starts.append(pos)
        pos += _POINT_HEAD.itemsize + 8 * length_at(data, pos + _POINT_HEAD.itemsize - 8)[0]
        if pos > size:
            return None
    if pos != size:
        return None
    starts = np.array(starts, np.int64)
    raw = np.frombuffer(data, np.uint8)
    head = np.zeros(size + 1, np.int8)
    np.add.at(head, starts, 1)
    np.add.at(head, starts + _POINT_HEAD.itemsize, -1)
    head = np.cumsum(head[:size], dtype=np.int8).view(bool)
    rec = raw[head].view(_POINT_HEAD)
    body = ~head
    body[:f.pos] = False  # the count
    track = raw[body].view("<u4").reshape(-1, 2).astype(np.int64)
    ids = rec["id"]
    xyz = np.ascontiguousarray(rec["xyz"], np.float64)
    if (ids > MAX_POINT_ID).any() or not (np.abs(xyz) < MAX_SCENE_COORDINATE).all() \
            or np.unique(ids).size != ids.size:
        return None
    lengths = rec["n"].astype(np.int64)
    ends = np.cumsum(lengths)
    rgb = np.ascontiguousarray(rec["rgb"])
    image_ids, point2D_idxs = np.ascontiguousarray(track[:, 0]), np.ascontiguousarray(track[:, 1])
    points = {}
    for k, (pid, err, a, b) in enumerate(zip(ids.tolist(), rec["error"].tolist(), (ends - lengths).tolist(),
                                             ends.tolist())):
        points[pid] = ColmapPoint(pid, xyz[k], rgb[k], err, image_ids[a:b], point2D_idxs[a:b])
    return (points, _Places(f.path, ids, starts, lambda path, o: f"{path} (byte {o})"),
            _Places(f.path, ids, starts + _POINT_HEAD.itemsize, lambda path, o: _Entries(path, offset=o, size=8)))


class _Places:
    """``id -> place`` (for messages) of records of a binary file at ``offsets``, made on lookup:
    a place for each of 200k points up front cost more than reading them."""

    def __init__(self, path: Path, ids: np.ndarray, offsets: np.ndarray, make):
        self.path, self.make = path, make
        order = np.argsort(ids, kind="stable")
        self.ids, self.offsets = ids[order].astype(np.int64), offsets[order]

    def __getitem__(self, key):
        i = int(np.searchsorted(self.ids, key))
        if i == self.ids.size or self.ids[i] != key:
            raise KeyError(key)
        return self.make(self.path, int(self.offsets[i]))


def read_points_binary_reference(f):
    """:func:`read_points_binary` record by record (``f``: a path, or a :class:`_Bytes` at 0)."""
    f = f if isinstance(f, _Bytes) else _Bytes(f)
    points, at, track_at = {}, {}, {}
    for k in range(f.count("points", 8 + 24 + 3 + 8 + 8)):
        start = f.pos
        pid, x, y, z, r, g, b, err, n = f.unpack("<Q3d3BdQ", f"point #{k + 1}")
        _check_id(f.at(start), "POINT3D_ID", pid, MAX_POINT_ID)
        _check_xyz(f.at(start + 8), pid, (x, y, z))
        first = f.pos
        track = f.array("<u4", 2 * n, f"point {pid}'s track of {n} elements").reshape(n, 2).astype(np.int64)
        if pid in points:
            raise ScanError(f"{f.at(start)}: point {pid} is defined twice")
        points[pid] = ColmapPoint(int(pid), np.array([x, y, z]), np.array([r, g, b], np.uint8), float(err),
                                  track[:, 0], track[:, 1])
        at[pid] = f.at(start)
        track_at[pid] = _Entries(f.path, offset=first, size=8)
    f.finish(f"{len(points)} points")
    return points, at, track_at


def _cameras_bytes(cameras) -> bytes:
    out = [struct.pack("<Q", len(cameras))]
    for c in cameras.values():
        model = MODELS_BY_NAME[c.model]
        params = np.asarray(c.params, "<f8")
        if params.size != len(model.params):
            raise ValueError(f"camera {c.camera_id}: {c.model} takes {len(model.params)} parameters, "
                             f"got {params.size}")
        out += [struct.pack("<IiQQ", c.camera_id, model.model_id, c.width, c.height), params.tobytes()]
    return b"".join(out)


def _images_bytes(images) -> bytes:
    out = [struct.pack("<Q", len(images))]
    for im in images.values():
        out.append(struct.pack("<I7dI", im.image_id, *map(float, im.qvec), *map(float, im.tvec), im.camera_id))
        out.append(im.name.encode("utf-8") + b"\0")
        rec = np.empty(len(im.xys), np.dtype([("x", "<f8"), ("y", "<f8"), ("id", "<u8")]))
        rec["x"], rec["y"] = im.xys[:, 0], im.xys[:, 1]
        rec["id"] = np.where(im.point3D_ids < 0, _NO_POINT_U64, im.point3D_ids).astype(np.uint64)
        out += [struct.pack("<Q", len(rec)), rec.tobytes()]
    return b"".join(out)


def _points_bytes(points) -> bytes:
    """``points3D.bin``'s bytes, assembled as arrays; points whose values do not fit the fields
    (a negative id, a colour beyond 0-255, an id or index beyond uint32) are written by
    :func:`_points_bytes_reference`, the specification, which raises or wraps them as it does."""
    P = len(points)
    pts = list(points.values())
    lengths = np.fromiter((len(p.image_ids) for p in pts), np.int64, P)
    if P == 0 or lengths.size != P or any(len(p.point2D_idxs) != n for p, n in zip(pts, lengths.tolist())):
        return _points_bytes_reference(points)
    ids = np.array([p.point3D_id for p in pts])
    rgb = np.array([p.rgb for p in pts]).reshape(P, -1)
    track = np.stack([np.concatenate([p.image_ids for p in pts]), np.concatenate([p.point2D_idxs for p in pts])], 1)
    if (ids.dtype.kind not in "iu" or rgb.dtype.kind not in "iu" or rgb.shape[1] != 3 or track.dtype.kind not in "iu"
            or ids.min() < 0 or ids.max() > (1 << 64) - 1 or rgb.min() < 0 or rgb.max() > 255
            or (track.size and (track.min() < 0 or track.max() > MAX_UINT32))):
        return _points_bytes_reference(points)
    head = np.empty(P, _POINT_HEAD)
    head["id"], head["rgb"], head["n"] = ids, rgb, lengths
    head["xyz"] = np.array([np.asarray(p.xyz, np.float64) for p in pts]).reshape(P, 3)
    head["error"] = np.array([float(p.error) for p in pts])
    out = np.empty(8 + P * _POINT_HEAD.itemsize + 8 * int(lengths.sum()), np.uint8)
    out[:8] = np.frombuffer(struct.pack("<Q", P), np.uint8)
    starts = 8 + np.arange(P) * _POINT_HEAD.itemsize + 8 * (np.cumsum(lengths) - lengths)
    is_head = np.zeros(out.size + 1, np.int8)
    np.add.at(is_head, starts, 1)
    np.add.at(is_head, starts + _POINT_HEAD.itemsize, -1)
    is_head = np.cumsum(is_head[:out.size], dtype=np.int8).view(bool)
    out[is_head] = head.view(np.uint8)
    is_head[:8] = True
    out[~is_head] = track.astype("<u4").view(np.uint8).ravel()
    return out.tobytes()


def _points_bytes_reference(points) -> bytes:
    out = [struct.pack("<Q", len(points))]
    for p in points.values():
        out.append(struct.pack("<Q3d3BdQ", p.point3D_id, *map(float, p.xyz), *map(int, p.rgb), float(p.error),
                               len(p.image_ids)))
        out.append(np.stack([p.image_ids, p.point2D_idxs], 1).astype("<u4").tobytes())
    return b"".join(out)


# --------------------------------------------------------------------------------------------
# Text


def _data_lines(path, keep_blank: bool = False):
    """``(line_number, text)`` of the lines that are not comments (``#``); blank lines only with
    ``keep_blank`` (in ``images.txt`` an image without 2D points has an empty second line)."""
    return [(i + 1, s) for i, s in enumerate(read_lines(path))
            if not s.lstrip().startswith("#") and (keep_blank or s.strip())]


def read_cameras_text(path) -> dict[int, ColmapCamera]:
    """``cameras.txt``: ``CAMERA_ID MODEL WIDTH HEIGHT PARAMS...`` per line."""
    cameras = {}
    for line, text in _data_lines(path):
        tok = text.split()
        here = where(path, line)
        if len(tok) < 4:
            raise ScanError(f"{here}: expected 'CAMERA_ID MODEL WIDTH HEIGHT PARAMS...', got {text.strip()!r}")
        cid = _parse_id(tok[0], path, line, "CAMERA_ID")
        model = MODELS_BY_NAME.get(tok[1])
        if model is None:
            raise ScanError(f"{here}: unknown camera model {tok[1]!r}; expected one of "
                            f"{', '.join(MODELS_BY_NAME)}")
        width = parse_int(tok[2], path, line, "WIDTH")
        height = parse_int(tok[3], path, line, "HEIGHT")
        _check_size(here, width, height)
        _check_params(here, model, len(tok) - 4)
        params = np.array([parse_float(t, path, line, f"parameter {n}") for t, n in zip(tok[4:], model.params)])
        if cid in cameras:
            raise ScanError(f"{here}: camera {cid} is defined twice")
        cameras[cid] = ColmapCamera(cid, model.name, width, height, params)
    return cameras


def read_images_text(path):
    """``images.txt``: two lines per image, ``IMAGE_ID QW QX QY QZ TX TY TZ CAMERA_ID NAME`` and
    ``X Y POINT3D_ID ...`` (empty for an image without 2D points)."""
    lines = _data_lines(path, keep_blank=True)
    images, at, obs_at = {}, {}, {}
    k = 0
    while k < len(lines):
        line, text = lines[k]
        if not text.strip():
            k += 1  # blank lines between entries
            continue
        tok = text.split()
        here = where(path, line)
        if len(tok) < 10:
            raise ScanError(f"{here}: expected 'IMAGE_ID QW QX QY QZ TX TY TZ CAMERA_ID NAME', got "
                            f"{len(tok)} fields")
        iid = _parse_id(tok[0], path, line, "IMAGE_ID")
        names = ("QW", "QX", "QY", "QZ", "TX", "TY", "TZ")
        pose = [parse_float(t, path, line, n) for t, n in zip(tok[1:8], names)]
        cid = _parse_id(tok[8], path, line, "CAMERA_ID")
        # Names cannot hold spaces in this format; anything after the name is an error.
        if len(tok) > 10:
            raise ScanError(f"{here}: expected the NAME to be the last field, got {len(tok) - 10} more "
                            f"after {tok[9]!r}")
        q = np.array(pose[:4])
        _check_pose(here, iid, q, pose[4:])
        if k + 1 < len(lines):
            pline, ptext = lines[k + 1]
        else:  # an editor often drops the last image's empty POINTS2D line
            pline, ptext = line + 1, ""
        ptok = ptext.split()
        if len(ptok) % 3:
            raise ScanError(f"{where(path, pline)}: expected 'X Y POINT3D_ID' triples for image {iid}, "
                            f"got {len(ptok)} values")
        xys = np.array([[parse_float(ptok[j], path, pline, "X"), parse_float(ptok[j + 1], path, pline, "Y")]
                        for j in range(0, len(ptok), 3)]).reshape(-1, 2)
        ids = np.array([_parse_point_id(ptok[j + 2], path, pline) for j in range(0, len(ptok), 3)], np.int64)
        if iid in images:
            raise ScanError(f"{here}: image {iid} is defined twice")
        images[iid] = ColmapImage(iid, q, np.array(pose[4:]), cid, check_image_name(tok[9], here), xys, ids)
        at[iid] = here
        obs_at[iid] = _Entries(Path(path), line=pline)
        k += 2
    return images, at, obs_at


def check_image_name(name: str, here: str) -> str:
    """``name``, an image's name in a model (``here``: where it was read): a path relative to the
    images folder, as COLMAP writes it. Refused: an empty name, an absolute one (``/``, ``\\``, a
    drive letter), one with a ``..`` part or a NUL: images are read and written under that name,
    and such a name would reach outside the folder; a name ending in ``/`` (or ``/.``), which
    names a folder, not a file; a backslash, which COLMAP reads as a folder separator on Windows
    and as a character elsewhere, so that the name means two files (as photos with one are
    refused: :func:`ucsnet_deploy.colmap.sfm.list_photos`)."""
    parts = name.replace("\\", "/").split("/")
    drive = len(parts[0]) == 2 and parts[0][1] == ":" and parts[0][0].isascii() and parts[0][0].isalpha()
    if not name or name.startswith(("/", "\\")) or drive or "\0" in name or ".." in parts:
        raise ScanError(f"{here}: image name {name!r}: expected a path inside the images folder (relative, "
                        "without '..')")
    if parts[-1] in ("", "."):
        raise ScanError(f"{here}: image name {name!r} ends in '/{parts[-1]}': expected a file's name (that is a "
                        "folder's)")
    if "\\" in name:
        raise ScanError(f"{here}: image name {name!r} holds a backslash, which COLMAP reads as a folder separator "
                        "on Windows and as a character elsewhere: expected '/' between folders (rename the image "
                        "and its entry)")
    return name


def _parse_point_id(token, path, line) -> int:
    if token == "-1":
        return NO_POINT
    return _parse_id(token, path, line, "POINT3D_ID", MAX_POINT_ID)


def read_points_text(path):
    """``points3D.txt``: ``POINT3D_ID X Y Z R G B ERROR (IMAGE_ID POINT2D_IDX)...`` per line."""
    points, at, track_at = {}, {}, {}
    for line, text in _data_lines(path):
        tok = text.split()
        here = where(path, line)
        if len(tok) < 8 or (len(tok) - 8) % 2:
            raise ScanError(f"{here}: expected 'POINT3D_ID X Y Z R G B ERROR' and (IMAGE_ID POINT2D_IDX) "
                            f"pairs, got {len(tok)} fields")
        pid = _parse_id(tok[0], path, line, "POINT3D_ID", MAX_POINT_ID)
        xyz = np.array([parse_float(t, path, line, n) for t, n in zip(tok[1:4], "XYZ")])
        _check_xyz(here, pid, xyz)
        rgb = [parse_int(t, path, line, n) for t, n in zip(tok[4:7], "RGB")]
        if max(rgb) > 255:
            raise ScanError(f"{here}: R G B must be 0-255, got {' '.join(tok[4:7])}")
        err = parse_float(tok[7], path, line, "ERROR")
        track = np.array([_parse_id(t, path, line, ("track IMAGE_ID", "track POINT2D_IDX")[j % 2])
                          for j, t in enumerate(tok[8:])], np.int64).reshape(-1, 2)
        if pid in points:
            raise ScanError(f"{here}: point {pid} is defined twice")
        points[pid] = ColmapPoint(pid, xyz, np.array(rgb, np.uint8), err, track[:, 0], track[:, 1])
        at[pid] = here
        track_at[pid] = _Entries(Path(path), line=line)
    return points, at, track_at


def _num(v) -> str:
    return repr(float(v))


def _cameras_text(cameras) -> str:
    out = ["# Camera list with one line of data per camera:",
           "#   CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]", f"# Number of cameras: {len(cameras)}"]
    for c in cameras.values():
        out.append(" ".join([str(c.camera_id), c.model, str(c.width), str(c.height), *map(_num, c.params)]))
    return "\n".join(out) + "\n"


def _images_text(images) -> str:
    out = ["# Image list with two lines of data per image:",
           "#   IMAGE_ID, QW, QX, QY, QZ, TX, TY, TZ, CAMERA_ID, NAME",
           "#   POINTS2D[] as (X, Y, POINT3D_ID)", f"# Number of images: {len(images)}"]
    for im in images.values():
        if any(ch.isspace() for ch in im.name):
            raise ValueError(f"image {im.image_id}: {im.name!r}: the text format cannot hold a name with spaces")
        out.append(" ".join([str(im.image_id), *map(_num, im.qvec), *map(_num, im.tvec), str(im.camera_id),
                             im.name]))
        out.append(" ".join(f"{_num(x)} {_num(y)} {int(i)}" for (x, y), i in zip(im.xys, im.point3D_ids)))
    return "\n".join(out) + "\n"


def _points_text(points) -> str:
    out = ["# 3D point list with one line of data per point:",
           "#   POINT3D_ID, X, Y, Z, R, G, B, ERROR, TRACK[] as (IMAGE_ID, POINT2D_IDX)",
           f"# Number of points: {len(points)}"]
    for p in points.values():
        track = " ".join(f"{int(i)} {int(j)}" for i, j in zip(p.image_ids, p.point2D_idxs))
        out.append(" ".join([str(p.point3D_id), *map(_num, p.xyz), *map(str, map(int, p.rgb)), _num(p.error)])
                   + (" " + track if track else ""))
    return "\n".join(out) + "\n"
