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

import struct
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ucsnet_deploy.common.errors import ScanError, where
from ucsnet_deploy.common.fsutil import write_bytes_atomic, write_text_atomic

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
    """The rotation of the unit quaternion ``(w, x, y, z)`` (normalised first)."""
    w, x, y, z = np.asarray(q, np.float64) / np.linalg.norm(q)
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


def find_model_dir(path) -> Path | None:
    """The model folder of ``path``: itself, ``sparse/0`` or ``sparse`` (in that order)."""
    path = Path(path)
    for candidate in (path, path / "sparse" / "0", path / "sparse"):
        if model_encoding(candidate) is not None:
            return candidate
    return None


def read_model(folder) -> SparseModel:
    """The model in ``folder`` (binary where both encodings are there), checked: every image's
    camera and every track's image exists."""
    folder = Path(folder)
    ext = model_encoding(folder)
    if ext is None:
        raise ScanError(f"{folder}: not a COLMAP sparse model: expected cameras.bin and images.bin "
                        "(or cameras.txt and images.txt), with points3D beside them")
    points_path = folder / f"points3D.{ext}"
    if not points_path.is_file():
        raise ScanError(f"{points_path}: no such file (a sparse model has cameras, images and points3D)")
    if ext == "bin":
        cameras = read_cameras_binary(folder / "cameras.bin")
        images, image_at = read_images_binary(folder / "images.bin")
        points, point_at = read_points_binary(points_path)
    else:
        cameras = read_cameras_text(folder / "cameras.txt")
        images, image_at = read_images_text(folder / "images.txt")
        points, point_at = read_points_text(points_path)
    named = {}
    for img in images.values():
        if img.name in named:
            raise ScanError(f"{image_at[img.image_id]}: image {img.image_id} is named {img.name!r}, as image "
                            f"{named[img.name]} is; expected one image per name")
        named[img.name] = img.image_id
        if img.camera_id not in cameras:
            raise ScanError(f"{image_at[img.image_id]}: image {img.image_id} ({img.name}) names camera "
                            f"{img.camera_id}, which {folder / f'cameras.{ext}'} does not define")
    for pt in points.values():
        unknown = [int(i) for i in pt.image_ids if int(i) not in images]
        if unknown:
            raise ScanError(f"{point_at[pt.point3D_id]}: point {pt.point3D_id}'s track names image "
                            f"{unknown[0]}, which {folder / f'images.{ext}'} does not define")
    return SparseModel(cameras, images, points, folder)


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
    x, y and uint64 3D point id (2**64 - 1: none). Returns the images and where each is."""
    f = _Bytes(path)
    images, at = {}, {}
    for k in range(f.count("images", 4 + 56 + 4 + 1 + 8)):
        start = f.pos
        (iid,) = f.unpack("<I", f"image #{k + 1}'s id")
        pose = f.unpack("<7d", f"image {iid}'s pose (qvec, tvec)")
        (cid,) = f.unpack("<I", f"image {iid}'s camera id")
        name = check_image_name(f.string(f"image {iid}'s name"), f.at(start))
        (n,) = f.unpack("<Q", f"image {iid}'s number of 2D points")
        rec = f.array(np.dtype([("x", "<f8"), ("y", "<f8"), ("id", "<u8")]), n, f"image {iid}'s {n} 2D points")
        q = np.array(pose[:4])
        if not np.all(np.isfinite(pose)) or np.linalg.norm(q) < 1e-12:
            raise ScanError(f"{f.at(start + 4)}: image {iid} ({name}): pose is not a finite rotation and "
                            f"translation: {pose}")
        if iid in images:
            raise ScanError(f"{f.at(start)}: image {iid} is defined twice")
        ids = rec["id"].astype(np.int64)  # 2**64 - 1 wraps to -1, the text format's "none"
        images[iid] = ColmapImage(iid, q, np.array(pose[4:]), int(cid), name,
                                  np.stack([rec["x"], rec["y"]], 1), ids)
        at[iid] = f.at(start)
    f.finish(f"{len(images)} images")
    return images, at


def read_points_binary(path):
    """``points3D.bin``: uint64 count; per point uint64 id, float64 xyz, uint8 rgb, float64 error,
    uint64 track length, then per element uint32 image id and uint32 2D point index."""
    f = _Bytes(path)
    points, at = {}, {}
    for k in range(f.count("points", 8 + 24 + 3 + 8 + 8)):
        start = f.pos
        pid, x, y, z, r, g, b, err, n = f.unpack("<Q3d3BdQ", f"point #{k + 1}")
        track = f.array("<u4", 2 * n, f"point {pid}'s track of {n} elements").reshape(n, 2).astype(np.int64)
        if pid in points:
            raise ScanError(f"{f.at(start)}: point {pid} is defined twice")
        points[pid] = ColmapPoint(int(pid), np.array([x, y, z]), np.array([r, g, b], np.uint8), float(err),
                                  track[:, 0], track[:, 1])
        at[pid] = f.at(start)
    f.finish(f"{len(points)} points")
    return points, at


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
        cid = parse_int(tok[0], path, line, "CAMERA_ID")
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
    images, at = {}, {}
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
        iid = parse_int(tok[0], path, line, "IMAGE_ID")
        names = ("QW", "QX", "QY", "QZ", "TX", "TY", "TZ")
        pose = [parse_float(t, path, line, n) for t, n in zip(tok[1:8], names)]
        cid = parse_int(tok[8], path, line, "CAMERA_ID")
        # Names cannot hold spaces in this format; anything after the name is an error.
        if len(tok) > 10:
            raise ScanError(f"{here}: expected the NAME to be the last field, got {len(tok) - 10} more "
                            f"after {tok[9]!r}")
        q = np.array(pose[:4])
        if np.linalg.norm(q) < 1e-12:
            raise ScanError(f"{here}: image {iid}: QW QX QY QZ is zero, not a rotation")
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
        k += 2
    return images, at


def check_image_name(name: str, here: str) -> str:
    """``name``, an image's name in a model (``here``: where it was read): a path relative to the
    images folder, as COLMAP writes it. Refused: an empty name, an absolute one (``/``, ``\\``, a
    drive letter), one with a ``..`` part or a NUL: images are read and written under that name,
    and such a name would reach outside the folder."""
    parts = name.replace("\\", "/").split("/")
    drive = len(parts[0]) == 2 and parts[0][1] == ":" and parts[0][0].isascii() and parts[0][0].isalpha()
    if not name or name.startswith(("/", "\\")) or drive or "\0" in name or ".." in parts:
        raise ScanError(f"{here}: image name {name!r}: expected a path inside the images folder (relative, "
                        "without '..')")
    return name


def _parse_point_id(token, path, line) -> int:
    if token == "-1":
        return NO_POINT
    return parse_int(token, path, line, "POINT3D_ID")


def read_points_text(path):
    """``points3D.txt``: ``POINT3D_ID X Y Z R G B ERROR (IMAGE_ID POINT2D_IDX)...`` per line."""
    points, at = {}, {}
    for line, text in _data_lines(path):
        tok = text.split()
        here = where(path, line)
        if len(tok) < 8 or (len(tok) - 8) % 2:
            raise ScanError(f"{here}: expected 'POINT3D_ID X Y Z R G B ERROR' and (IMAGE_ID POINT2D_IDX) "
                            f"pairs, got {len(tok)} fields")
        pid = parse_int(tok[0], path, line, "POINT3D_ID")
        xyz = np.array([parse_float(t, path, line, n) for t, n in zip(tok[1:4], "XYZ")])
        rgb = [parse_int(t, path, line, n) for t, n in zip(tok[4:7], "RGB")]
        if max(rgb) > 255:
            raise ScanError(f"{here}: R G B must be 0-255, got {' '.join(tok[4:7])}")
        err = parse_float(tok[7], path, line, "ERROR")
        track = np.array([parse_int(t, path, line, "track entry") for t in tok[8:]], np.int64).reshape(-1, 2)
        if pid in points:
            raise ScanError(f"{here}: point {pid} is defined twice")
        points[pid] = ColmapPoint(pid, xyz, np.array(rgb, np.uint8), err, track[:, 0], track[:, 1])
        at[pid] = here
    return points, at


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
