"""Images as the network reads them: decoding, and resizing by the published evaluation's rule.

Convention: images are RGB float32 in [0, 1], (H, W, 3), channels last; intrinsics (3, 3)
belong to the image they come with, pixel (0, 0) the centre of the top-left pixel.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ucsnet_deploy.common.errors import ScanError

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
                       multiple: int, source=None):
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


