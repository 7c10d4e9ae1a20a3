"""Images as the network reads them: decoding, and resizing by the published evaluation's rule.

Convention: images are RGB float32 in [0, 1], (H, W, 3), channels last; intrinsics (3, 3)
belong to the image they come with, pixel (0, 0) the centre of the top-left pixel.
"""

from __future__ import annotations

import contextlib
import struct
import threading
from pathlib import Path

import numpy as np

from ucsnet_deploy.common.errors import ScanError
from ucsnet_deploy.common.options import Option

from .textfile import read_bytes

_quiet_lock = threading.Lock()
_quiet_depth = [0, None]  # decoders inside quiet_opencv, and the log level before the first


@contextlib.contextmanager
def quiet_opencv():
    """OpenCV's own log lines (``[ WARN:0@...] ... grfmt_png.cpp`` on a corrupt PNG) silenced while
    a file is decoded: the error that names the file is ours, one line. Nested and threaded uses
    restore the level the first one found when the last one ends."""
    import cv2

    with _quiet_lock:
        if _quiet_depth[0] == 0:
            _quiet_depth[1] = cv2.utils.logging.getLogLevel()
            cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_SILENT)
        _quiet_depth[0] += 1
    try:
        yield
    finally:
        with _quiet_lock:
            _quiet_depth[0] -= 1
            if _quiet_depth[0] == 0:
                cv2.utils.logging.setLogLevel(_quiet_depth[1])


def decode_image(raw: np.ndarray, flags: int, path) -> np.ndarray:
    """``cv2.imdecode`` of the file ``path``'s bytes ``raw`` with OpenCV's log quiet; a
    :class:`ScanError` names a file that is empty, does not decode or is refused by OpenCV."""
    import cv2

    try:
        with quiet_opencv():
            img = cv2.imdecode(raw, flags) if raw.size else None
    except cv2.error as exc:  # a header announcing more pixels than OpenCV decodes, say
        raise ScanError(f"{path}: cannot be decoded ({str(exc).strip().splitlines()[-1][:160]})") from None
    if img is None:
        raise ScanError(f"{path}: not a readable image (corrupt, empty or an unsupported format)")
    return img

#: ``ucs-run --max-size``'s default (WIDTH, HEIGHT): larger views are resized to fit.
DEFAULT_MAX_SIZE = (1600, 1184)
#: The suffixes (any case) of the photos the tools take: what ucs-colmap reads from a folder.
PHOTO_SUFFIXES = (".jpg", ".jpeg", ".png", ".tif", ".tiff", ".bmp")
#: Images above this many pixels are refused before decoding (``--max-pixels``): a crafted header
#: would otherwise make the decoder allocate gigabytes.
DEFAULT_MAX_PIXELS = 250_000_000


def image_size(path) -> tuple[int, int] | None:
    """``(width, height)`` from the file's header without decoding it (PNG, JPEG, BMP); None for
    another format (its size is known only once decoded)."""
    try:
        with open(path, "rb") as f:
            head = f.read(32)
            if head[:8] == b"\x89PNG\r\n\x1a\n" and head[12:16] == b"IHDR":
                return struct.unpack(">II", head[16:24])
            if head[:2] == b"BM" and len(head) >= 26:
                w, h = struct.unpack("<ii", head[18:26])
                return abs(w), abs(h)
            if head[:2] == b"\xff\xd8":
                return _jpeg_size(f)
    except OSError as exc:
        raise ScanError(f"{path}: cannot read ({exc.strerror})") from None
    return None


def _jpeg_size(f) -> tuple[int, int] | None:
    """Walk the JPEG markers to the first start-of-frame (SOF0-SOF15 but DHT, JPG, DAC)."""
    f.seek(2)
    while True:
        b = f.read(1)
        while b and b != b"\xff":
            b = f.read(1)
        while b == b"\xff":
            b = f.read(1)
        if not b:
            return None
        marker = b[0]
        if marker in (0xD8, 0x01) or 0xD0 <= marker <= 0xD7:
            continue
        seg = f.read(2)
        if len(seg) < 2:
            return None
        length = struct.unpack(">H", seg)[0]
        if 0xC0 <= marker <= 0xCF and marker not in (0xC4, 0xC8, 0xCC):
            data = f.read(5)
            if len(data) < 5:
                return None
            h, w = struct.unpack(">HH", data[1:5])
            return w, h
        f.seek(length - 2, 1)


def check_pixels(path, size, max_pixels: int | None) -> None:
    if max_pixels and size is not None and size[0] * size[1] > max_pixels:
        raise ScanError(f"{path}: image is {size[0]}x{size[1]} ({size[0] * size[1]} pixels, "
                        f"{size[0] * size[1] / 1e6:.3g} megapixels), above the limit of {max_pixels} pixels "
                        "(", Option("max_pixels"), "): refused before decoding")


def load_image(path, max_pixels: int | None = DEFAULT_MAX_PIXELS, reduce: int = 1) -> np.ndarray:
    """RGB float32 (H, W, 3) in [0, 1]: the 8-bit image divided by 255, in its stored pixel grid:
    an EXIF orientation is not applied, since cameras (COLMAP's, MVSNet cam files) describe the
    stored pixels, as their width and height do.

    ``reduce`` (1, 2, 4 or 8): decode at that fraction of the size (JPEG scales in its DCT, so
    the full-size image is never held); ``max_pixels``: refuse larger images before decoding.
    """
    import cv2

    path = Path(path)
    check_pixels(path, image_size(path), max_pixels)
    raw = np.frombuffer(read_bytes(path), np.uint8)
    flag = {1: cv2.IMREAD_COLOR, 2: cv2.IMREAD_REDUCED_COLOR_2, 4: cv2.IMREAD_REDUCED_COLOR_4,
            8: cv2.IMREAD_REDUCED_COLOR_8}[reduce] | cv2.IMREAD_IGNORE_ORIENTATION
    rgb = cv2.cvtColor(decode_image(raw, flag, path), cv2.COLOR_BGR2RGB)
    out = np.empty(rgb.shape, np.float32)
    np.divide(rgb, np.float32(255.0), out=out, dtype=np.float32)
    return out


def reduction_for(size, target) -> int:
    """The largest decode reduction (8, 4, 2) that still leaves the image at least twice the
    ``target`` size on both sides, else 1: reduced decoding is for images far above the target."""
    for r in (8, 4, 2):
        if size[0] // r >= 2 * target[0] and size[1] // r >= 2 * target[1]:
            return r
    return 1


def max_size_refusal(max_width: int, max_height: int, multiple: int) -> str | None:
    """Why ``max_width`` x ``max_height`` cannot be the largest processed size (None where it
    can): the one rule of ``ucs-run --max-size`` and the API's ``max_size``. Each side must be at
    least the export's size ``multiple`` (``model.size_multiple`` of its manifest): :func:`network_size`
    floors every side to a multiple of it, so a smaller one leaves no image a pixel, and each image
    would be refused in turn."""
    for side, value in (("width", max_width), ("height", max_height)):
        if value < multiple:
            return (f"a {side} of {value} leaves no image a side of {multiple} pixels after resizing ({multiple}: "
                    "the export's size multiple, model.size_multiple in its manifest.json)")
    return None


def network_size(width: int, height: int, max_width: int, max_height: int,
                 multiple: int, source=None) -> tuple[int, int]:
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
                       multiple: int, source=None, original_size=None):
    """``(image, intrinsic)`` resized to :func:`network_size`.

    Convention: ``image`` float32 (H, W, 3) already divided by 255 (resizing 8-bit data would
    round); bilinear ``cv2.resize``; row 0 of ``K`` scaled by ``new_w / W``, row 1 by
    ``new_h / H``. Always resized, never cropped, even when only flooring. ``original_size``
    ``(W, H)``: the size ``intrinsic`` belongs to where ``image`` was decoded reduced.
    """
    import cv2

    w, h = original_size if original_size is not None else (image.shape[1], image.shape[0])
    new_w, new_h = network_size(w, h, max_width, max_height, multiple, source)
    K = np.array(intrinsic, np.float64)
    K[0] *= new_w / w
    K[1] *= new_h / h
    return cv2.resize(image, (new_w, new_h)), K


