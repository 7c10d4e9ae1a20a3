"""Scans in the published (MVSNet) layout, read strictly.

A scan directory holds ``images/{id:08d}.jpg`` (or ``.png``), ``cams/{id:08d}_cam.txt`` and
``pair.txt``. Every problem a user can cause is a :class:`ScanError` naming the file, the
1-based line for text formats, and what was expected.

Convention: extrinsics (4, 4) map world to camera; intrinsics (3, 3) belong to the image they
come with, pixel (0, 0) the centre of the top-left pixel; images are RGB float32 in [0, 1],
(H, W, 3), channels last.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ucsnet_deploy.common.config import UCSNetConfig
from ucsnet_deploy.common.errors import ScanError, where
from ucsnet_deploy.common.fsutil import write_bytes_atomic, write_text_atomic

_DEFAULTS = UCSNetConfig()
IMAGE_EXTENSIONS = (".jpg", ".png")


def published_depth_max(depth_min: float, depth_interval: float) -> float:
    """``d_max`` as the published evaluation sets it: ``d_min + 1.06 * 191.5 * interval``."""
    return depth_min + _DEFAULTS.depth_interval_factor * depth_interval


# --------------------------------------------------------------------------------------------
# Text helpers


def _read_lines(path) -> list[str]:
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ScanError(f"{path}: no such file") from None
    except UnicodeDecodeError:
        raise ScanError(f"{path}: not a text file") from None
    except OSError as exc:
        raise ScanError(f"{path}: cannot read ({exc.strerror})") from None
    return text.splitlines()


def _int(token: str, path, line: int, what: str) -> int:
    try:
        value = int(token)
    except ValueError:
        raise ScanError(f"{where(path, line)}: {what}: expected an integer, got {token!r}") from None
    if value < 0:
        raise ScanError(f"{where(path, line)}: {what}: expected a non-negative integer, got {value}")
    return value


def _float(token: str, path, line: int, what: str) -> float:
    try:
        value = float(token)
    except ValueError:
        raise ScanError(f"{where(path, line)}: {what}: expected a number, got {token!r}") from None
    if not math.isfinite(value):
        raise ScanError(f"{where(path, line)}: {what}: expected a finite number, got {token!r}")
    return value


# --------------------------------------------------------------------------------------------
# pair.txt


def _parse_pair(path):
    """Entries of ``pair.txt`` and, per entry, the 1-based lines of its reference and sources."""
    lines = _read_lines(path)
    # Blank lines carry no entry but keep their number, so messages point at the real line.
    content = [(i + 1, s.split()) for i, s in enumerate(lines) if s.strip()]
    if not content:
        raise ScanError(f"{path}: empty; expected the number of reference views on line 1")
    first_line, tokens = content[0]
    if len(tokens) != 1:
        raise ScanError(f"{where(path, first_line)}: expected the number of reference views alone "
                        f"on the line, got {' '.join(tokens)!r}")
    count = _int(tokens[0], path, first_line, "number of reference views")
    body = content[1:]
    if len(body) < 2 * count:
        found = len(body) // 2
        last = body[-1][0] if body else first_line
        raise ScanError(f"{where(path, last)}: truncated: line {first_line} announces {count} "
                        f"reference view(s), the file ends after {found} complete "
                        f"entr{'y' if found == 1 else 'ies'} (each is an id line and a sources line)")
    if len(body) > 2 * count:
        extra = body[2 * count][0]
        raise ScanError(f"{where(path, extra)}: line {first_line} announces {count} reference "
                        f"view(s), but more entries follow")
    entries, lines_of = [], []
    seen = {}
    for k in range(count):
        (ref_line, ref_tokens), (src_line, src_tokens) = body[2 * k], body[2 * k + 1]
        if len(ref_tokens) != 1:
            raise ScanError(f"{where(path, ref_line)}: expected one reference view id, "
                            f"got {' '.join(ref_tokens)!r}")
        ref = _int(ref_tokens[0], path, ref_line, "reference view id")
        if ref in seen:
            raise ScanError(f"{where(path, ref_line)}: view {ref} is already a reference view "
                            f"on line {seen[ref]}")
        seen[ref] = ref_line
        m = _int(src_tokens[0], path, src_line, "number of source views")
        rest = src_tokens[1:]
        if len(rest) != 2 * m:
            raise ScanError(f"{where(path, src_line)}: announces {m} source views, expected "
                            f"{2 * m} values (id score pairs) after it, got {len(rest)}")
        sources = []
        for j in range(m):
            sid = _int(rest[2 * j], path, src_line, f"source view id #{j + 1}")
            score = _float(rest[2 * j + 1], path, src_line, f"score of source view {sid}")
            sources.append((sid, score))
        entries.append((ref, sources))
        lines_of.append((ref_line, src_line))
    return entries, lines_of


def read_pair(path) -> list[tuple[int, list[tuple[int, float]]]]:
    """``[(ref_id, [(source_id, score), ...]), ...]`` from a ``pair.txt``, in file order."""
    return _parse_pair(path)[0]


def write_pair(path, pairs) -> None:
    """Write ``pairs`` (as :func:`read_pair` returns them) as a ``pair.txt``, atomically."""
    out = [f"{len(pairs)}"]
    for ref, sources in pairs:
        out.append(f"{int(ref)}")
        out.append(" ".join([f"{len(sources)}"] + [f"{int(s)} {float(c):.6g}" for s, c in sources]))
    write_text_atomic(path, "\n".join(out) + "\n")


def select_sources(pairs_entry, n_views: int) -> tuple[int, list[int]]:
    """``(ref_id, source_ids)``: the first ``n_views - 1`` sources of one ``pair.txt`` entry.

    Where fewer are listed, all of them (the caller decides whether to report that).
    """
    if n_views < 1:
        raise ValueError(f"n_views must be >= 1, got {n_views}")
    ref, sources = pairs_entry
    return ref, [sid for sid, _ in sources[: n_views - 1]]


# --------------------------------------------------------------------------------------------
# Cameras


@dataclass(eq=False)
class Camera:
    """One ``*_cam.txt``.

    Convention: ``extrinsic`` (4, 4) maps world to camera; ``intrinsic`` (3, 3) of the image
    the file comes with. ``depth_num`` and ``depth_max`` are present only where the file gives
    them (line 12 as ``DEPTH_MIN DEPTH_INTERVAL DEPTH_NUM DEPTH_MAX``); the published
    evaluation ignores them (see :meth:`published_depth_max`).
    """

    extrinsic: np.ndarray
    intrinsic: np.ndarray
    depth_min: float
    depth_interval: float
    depth_num: int | None = None
    depth_max: float | None = None

    @property
    def published_depth_max(self) -> float:
        return published_depth_max(self.depth_min, self.depth_interval)

    def __eq__(self, other):
        if not isinstance(other, Camera):
            return NotImplemented
        return (np.array_equal(self.extrinsic, other.extrinsic)
                and np.array_equal(self.intrinsic, other.intrinsic)
                and (self.depth_min, self.depth_interval, self.depth_num, self.depth_max)
                == (other.depth_min, other.depth_interval, other.depth_num, other.depth_max))


def _matrix(lines, path, first: int, rows: int, cols: int, what: str) -> np.ndarray:
    m = np.empty((rows, cols), np.float64)
    for r in range(rows):
        i = first + r
        if i >= len(lines):
            raise ScanError(f"{where(path, i + 1)}: missing: expected row {r + 1} of the {what} "
                            f"({cols} numbers); the file has {len(lines)} lines")
        tokens = lines[i].split()
        if len(tokens) != cols:
            raise ScanError(f"{where(path, i + 1)}: expected {cols} numbers (row {r + 1} of the "
                            f"{what}), got {len(tokens)}")
        for c, t in enumerate(tokens):
            m[r, c] = _float(t, path, i + 1, f"{what} row {r + 1}")
    return m


def _keyword(lines, path, i: int, keyword: str) -> None:
    got = lines[i].strip() if i < len(lines) else None
    if got != keyword:
        shown = "end of file" if got is None else repr(got)
        raise ScanError(f"{where(path, i + 1)}: expected {keyword!r}, got {shown}")


def read_cam(path) -> Camera:
    """Parse a ``*_cam.txt``: line 1 ``extrinsic``, lines 2-5 the 4x4 world-to-camera matrix,
    line 7 ``intrinsic``, lines 8-10 the 3x3 matrix, line 12 ``DEPTH_MIN DEPTH_INTERVAL``
    optionally followed by ``DEPTH_NUM`` and ``DEPTH_MAX`` (1-based, as in messages)."""
    lines = _read_lines(path)
    _keyword(lines, path, 0, "extrinsic")
    E = _matrix(lines, path, 1, 4, 4, "extrinsic")
    if not np.array_equal(E[3], [0.0, 0.0, 0.0, 1.0]):
        raise ScanError(f"{where(path, 5)}: the extrinsic is not rigid: expected its last row to be "
                        f"'0 0 0 1', got {' '.join(f'{v:g}' for v in E[3])}")
    if abs(np.linalg.det(E[:3, :3])) < 1e-9:
        raise ScanError(f"{where(path, 2)}: the extrinsic's rotation (lines 2-4) is singular")
    _keyword(lines, path, 6, "intrinsic")
    K = _matrix(lines, path, 7, 3, 3, "intrinsic")
    if not np.array_equal(K[2], [0.0, 0.0, 1.0]):
        raise ScanError(f"{where(path, 10)}: expected the intrinsic's last row to be '0 0 1', "
                        f"got {' '.join(f'{v:g}' for v in K[2])}")
    if abs(np.linalg.det(K)) < 1e-12:
        raise ScanError(f"{where(path, 8)}: the intrinsic (lines 8-10) is singular")
    n = 12
    if len(lines) < n or not lines[n - 1].split():
        raise ScanError(f"{where(path, n)}: missing: expected 'DEPTH_MIN DEPTH_INTERVAL "
                        f"[DEPTH_NUM DEPTH_MAX]'")
    tokens = lines[n - 1].split()
    if len(tokens) > 4:
        raise ScanError(f"{where(path, n)}: expected 2 to 4 depth values (DEPTH_MIN DEPTH_INTERVAL "
                        f"[DEPTH_NUM DEPTH_MAX]), got {len(tokens)}")
    if len(tokens) < 2:
        raise ScanError(f"{where(path, n)}: expected DEPTH_MIN and DEPTH_INTERVAL, got one value")
    dmin = _float(tokens[0], path, n, "DEPTH_MIN")
    dint = _float(tokens[1], path, n, "DEPTH_INTERVAL")
    if dmin <= 0:
        raise ScanError(f"{where(path, n)}: DEPTH_MIN must be > 0, got {tokens[0]}")
    if dint <= 0:
        raise ScanError(f"{where(path, n)}: DEPTH_INTERVAL must be > 0, got {tokens[1]}")
    num = dmax = None
    if len(tokens) >= 3:
        num_f = _float(tokens[2], path, n, "DEPTH_NUM")
        if num_f != int(num_f) or num_f < 1:
            raise ScanError(f"{where(path, n)}: DEPTH_NUM must be a positive integer, got {tokens[2]}")
        num = int(num_f)
    if len(tokens) == 4:
        dmax = _float(tokens[3], path, n, "DEPTH_MAX")
        if dmax <= dmin:
            raise ScanError(f"{where(path, n)}: DEPTH_MAX ({tokens[3]}) must be greater than "
                            f"DEPTH_MIN ({tokens[0]})")
    return Camera(E, K, dmin, dint, num, dmax)


def write_cam(path, camera: Camera) -> None:
    """Write ``camera`` in the layout :func:`read_cam` reads, atomically.

    Numbers are written with ``repr`` precision, so reading the file back gives ``camera``
    exactly.
    """
    if camera.depth_max is not None and camera.depth_num is None:
        raise ValueError("a camera with depth_max needs depth_num too (the file's 4-value form)")
    E = np.asarray(camera.extrinsic, np.float64).reshape(4, 4)
    K = np.asarray(camera.intrinsic, np.float64).reshape(3, 3)
    row = lambda r: " ".join(repr(float(v)) for v in r)  # noqa: E731
    depth = [repr(float(camera.depth_min)), repr(float(camera.depth_interval))]
    if camera.depth_num is not None:
        depth.append(str(int(camera.depth_num)))
    if camera.depth_max is not None:
        depth.append(repr(float(camera.depth_max)))
    text = "\n".join(["extrinsic", *map(row, E), "", "intrinsic", *map(row, K), "", " ".join(depth)])
    write_text_atomic(path, text + "\n")


# --------------------------------------------------------------------------------------------
# PFM

_PFM_HEADER = re.compile(rb"(P[Ff])\s+(\d+)\s+(\d+)\s+(\S+)\s")


def read_pfm(path) -> np.ndarray:
    """A PFM file as float32 (h, w) (``Pf``) or (h, w, 3) (``PF``), top row first.

    Convention: the file stores rows bottom to top; a negative scale means little-endian data,
    a positive one big-endian.
    """
    path = Path(path)
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise ScanError(f"{path}: no such file") from None
    except OSError as exc:
        raise ScanError(f"{path}: cannot read ({exc.strerror})") from None
    m = _PFM_HEADER.match(data[:256])
    if m is None:
        raise ScanError(f"{path}: bad PFM header: expected 'Pf' or 'PF', then width and height, "
                        f"then a scale, got {data[:40]!r}")
    kind, w, h, scale_text = m.group(1), int(m.group(2)), int(m.group(3)), m.group(4)
    try:
        scale = float(scale_text)
    except ValueError:
        scale = 0.0
    if scale == 0.0 or not math.isfinite(scale):
        raise ScanError(f"{path}: bad PFM header: expected a non-zero scale, got {scale_text!r}")
    if w == 0 or h == 0:
        raise ScanError(f"{path}: bad PFM header: size {w}x{h}")
    channels = 3 if kind == b"PF" else 1
    expected = w * h * channels * 4
    payload = data[m.end():]
    if len(payload) != expected:
        what = "truncated" if len(payload) < expected else "trailing data"
        raise ScanError(f"{path}: {what}: expected {expected} bytes of float data for "
                        f"{w}x{h}x{channels}, got {len(payload)}")
    arr = np.frombuffer(payload, "<f4" if scale < 0 else ">f4").reshape(h, w, channels)
    arr = np.flipud(arr).astype(np.float32)  # native byte order, top row first
    return arr[..., 0] if channels == 1 else arr


def write_pfm(path, array) -> None:
    """Write float32 (h, w) as ``Pf`` or (h, w, 3) as ``PF``, little-endian (scale -1), rows
    bottom to top, atomically."""
    a = np.asarray(array)
    if not (a.ndim == 2 or (a.ndim == 3 and a.shape[2] == 3)):
        raise ValueError(f"write_pfm: expected an (h, w) or (h, w, 3) array, got shape {a.shape}")
    kind = "Pf" if a.ndim == 2 else "PF"
    header = f"{kind}\n{a.shape[1]} {a.shape[0]}\n-1\n".encode("ascii")
    write_bytes_atomic(path, header + np.ascontiguousarray(np.flipud(a), "<f4").tobytes())


# --------------------------------------------------------------------------------------------
# Images


def image_candidates(scan_dir, view_id: int) -> list[Path]:
    base = Path(scan_dir) / "images" / f"{int(view_id):08d}"
    return [base.with_suffix(ext) for ext in IMAGE_EXTENSIONS]


def find_image(scan_dir, view_id: int) -> Path:
    """``images/{id:08d}.jpg``, else ``.png``; a :class:`ScanError` when neither exists."""
    candidates = image_candidates(scan_dir, view_id)
    for p in candidates:
        if p.is_file():
            return p
    raise ScanError(f"{candidates[0]}: no such file (nor {candidates[1].name})")


def load_image(path) -> np.ndarray:
    """RGB float32 (H, W, 3) in [0, 1]: the 8-bit image divided by 255."""
    import cv2

    path = Path(path)
    try:
        raw = np.fromfile(path, np.uint8)
    except FileNotFoundError:
        raise ScanError(f"{path}: no such file") from None
    except OSError as exc:
        raise ScanError(f"{path}: cannot read ({exc.strerror})") from None
    bgr = cv2.imdecode(raw, cv2.IMREAD_COLOR) if raw.size else None
    if bgr is None:
        raise ScanError(f"{path}: not a readable image (corrupt, empty or an unsupported format)")
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB).astype(np.float32) / np.float32(255.0)


# --------------------------------------------------------------------------------------------
# Resizing as the published evaluation does


def network_size(width: int, height: int, max_width: int, max_height: int,
                 multiple: int = _DEFAULTS.size_multiple, source=None) -> tuple[int, int]:
    """``(new_w, new_h)`` the published evaluation resizes a ``width`` x ``height`` image to.

    An image exceeding the maximum (either side) is scaled by ``max_height / height``, or by
    ``max_width / width`` where that still leaves it too wide; every image then has each side
    floored to a multiple of ``multiple``. ``source`` (a path) only names the image in errors.
    """
    if width > max_width or height > max_height:
        scale = max_height / height
        if scale * width > max_width:
            scale = max_width / width
    else:
        scale = 1.0
    # The published code's float arithmetic (``scale * w // base * base``), kept as it is.
    new_w = int(scale * width // multiple) * multiple
    new_h = int(scale * height // multiple) * multiple
    if new_w < multiple or new_h < multiple:
        name = f"{source}: " if source is not None else ""
        raise ScanError(f"{name}image {width}x{height} is too small for the network after resizing "
                        f"(max {max_width}x{max_height}): {new_w}x{new_h}, each side must be at "
                        f"least {multiple}")
    return new_w, new_h


def resize_for_network(image: np.ndarray, intrinsic: np.ndarray, max_width: int, max_height: int,
                       multiple: int = _DEFAULTS.size_multiple, source=None):
    """``(image, intrinsic)`` resized to :func:`network_size`.

    Convention: ``image`` float32 (H, W, 3) already divided by 255 (resizing 8-bit data would
    round); bilinear ``cv2.resize``; row 0 of ``K`` scaled by ``new_w / W``, row 1 by
    ``new_h / H``. Always resized, never cropped, even when only flooring.
    """
    import cv2

    h, w = image.shape[:2]
    new_w, new_h = network_size(w, h, max_width, max_height, multiple, source)
    K = np.array(intrinsic, np.float64)
    K[0] *= new_w / w
    K[1] *= new_h / h
    return cv2.resize(image, (new_w, new_h)), K


# --------------------------------------------------------------------------------------------
# Scans


def cam_path(scan_dir, view_id: int) -> Path:
    return Path(scan_dir) / "cams" / f"{int(view_id):08d}_cam.txt"


@dataclass
class Scan:
    """A validated scan directory: every view ``pair.txt`` names has an image and a cam file."""

    root: Path
    name: str
    pairs: list
    view_ids: list[int]
    #: views whose image or cam file is missing (only with ``open_scan(strict=False)``)
    missing: dict = field(default_factory=dict, repr=False, compare=False)
    _cameras: dict = field(default_factory=dict, repr=False, compare=False)

    @property
    def pair_path(self) -> Path:
        return self.root / "pair.txt"

    def camera(self, view_id: int) -> Camera:
        """The parsed ``cams/{id:08d}_cam.txt`` (parsed once, then cached)."""
        if view_id in self.missing:
            raise self.missing[view_id]
        cam = self._cameras.get(view_id)
        if cam is None:
            cam = self._cameras[view_id] = read_cam(cam_path(self.root, view_id))
        return cam

    def image_path(self, view_id: int) -> Path:
        return find_image(self.root, view_id)


def open_scan(path, strict: bool = True) -> Scan:
    """A :class:`Scan` of directory ``path``, checked: ``pair.txt`` parses and every view it
    names has an image and a cam file (a missing one is reported with the ``pair.txt`` line).

    With ``strict=False`` a view with a missing file is recorded in ``Scan.missing`` instead,
    so that the other views can still be processed."""
    root = Path(path)
    if not root.is_dir():
        raise ScanError(f"{root}: no such directory")
    pair_path = root / "pair.txt"
    if not pair_path.is_file():
        raise ScanError(f"{pair_path}: no such file; a scan directory needs pair.txt, images/ and cams/")
    entries, lines_of = _parse_pair(pair_path)
    first_line = {}
    for (ref, sources), (ref_line, src_line) in zip(entries, lines_of):
        first_line.setdefault(ref, ref_line)
        for sid, _ in sources:
            first_line.setdefault(sid, src_line)
    missing = {}
    for vid, line in sorted(first_line.items(), key=lambda kv: kv[1]):
        named = f"(view {vid}, named on {where(pair_path, line)})"
        candidates = image_candidates(root, vid)
        cam = cam_path(root, vid)
        if not any(p.is_file() for p in candidates):
            missing[vid] = ScanError(f"{candidates[0]}: no such file (nor {candidates[1].name}) {named}")
        elif not cam.is_file():
            missing[vid] = ScanError(f"{cam}: no such file {named}")
        if strict and vid in missing:
            raise missing[vid]
    return Scan(root=root, name=root.name, pairs=entries, view_ids=sorted(first_line), missing=missing)


def find_scans(path, strict: bool = True, failed: list | None = None) -> list[Scan]:
    """``[scan]`` where ``path`` is a scan (has ``pair.txt``), else the scans among its immediate
    subdirectories, sorted by name. ``failed``: where given, a scan of a root that cannot be
    opened is appended to it as ``(path, ScanError)`` instead of stopping the others."""
    root = Path(path)
    if not root.is_dir():
        raise ScanError(f"{root}: no such directory")
    if (root / "pair.txt").exists():
        return [open_scan(root, strict)]
    # Hidden directories are skipped: a ``.name.*.partial`` is an interrupted write, not a scan.
    subdirs = sorted((p for p in root.iterdir()
                      if p.is_dir() and not p.name.startswith(".") and (p / "pair.txt").exists()),
                     key=lambda p: p.name)
    if not subdirs:
        raise ScanError(f"{root}: neither a scan (no pair.txt) nor a folder of scans "
                        f"(no subdirectory has a pair.txt)")
    scans = []
    for p in subdirs:
        try:
            scans.append(open_scan(p, strict))
        except ScanError as exc:
            if failed is None:
                raise
            failed.append((p, exc))
    return scans
