"""COLMAP cameras as this toolkit's pinhole cameras: the projection of every model, and the
undistortion of an image to the model's own pinhole part.

Each model maps a point on the normalised image plane ``(x, y) = (X / Z, Y / Z)`` of the camera
frame to a pixel; the formulas are those of COLMAP's camera-model documentation (perspective
models distort ``(x, y)`` radially and tangentially; fisheye models use the angle
``theta = atan(r)`` from the axis; ``FOV``, the division models and ``EUCM`` as named). The
tests hold every one of them to pycolmap's ``Camera.img_from_cam``.

An image is undistorted to the pinhole camera of the same size with the model's focal lengths
and principal point (``f`` for both axes where the model has one). Each output pixel samples
the input where the distorting model projects its ray (bilinear); rays that land outside the
input are black. With barrel distortion and fisheye lenses this keeps the centre's scale and
crops the periphery, with pincushion distortion the corners go black -- a stated choice that
makes the undistorted camera exactly predictable from the model.

An image resized after the reconstruction (COLMAP's ``images_2``: every side halved) has the
camera of :func:`rescaled`; the 2D points of a model move to its undistorted image through
:func:`normalised_points` (the inverse of :func:`project`).

Convention: COLMAP pixels put ``(0.5, 0.5)`` at the centre of the top-left pixel; this toolkit
(:mod:`ucsnet_deploy.formats.base`) puts ``(0, 0)`` there. :func:`intrinsic_matrix` makes that
half-pixel shift, once, for every camera that becomes a :class:`~ucsnet_deploy.formats.base.Camera`.
Everything else here is in COLMAP pixels, whose origin (the top-left *corner*) a resize keeps in
place: resized by ``s``, a pixel coordinate ``u`` becomes ``s * u`` (``(c + 0.5) * s - 0.5`` in
the toolkit's convention).
"""

from __future__ import annotations

import numpy as np

from ucsnet_deploy.common.errors import ScanError
from ucsnet_deploy.formats.colmap_model import MODELS_BY_NAME, ColmapCamera

#: Models whose projection is a pinhole: their images are used as they are.
PINHOLE_MODELS = ("SIMPLE_PINHOLE", "PINHOLE")


def focal_and_centre(camera: ColmapCamera) -> tuple[float, float, float, float]:
    """``(fx, fy, cx, cy)`` in COLMAP pixels: the model's own (``f`` for both where it has one)."""
    names = MODELS_BY_NAME[camera.model].params
    p = [float(v) for v in camera.params]
    if names[0] == "f":
        return p[0], p[0], p[1], p[2]
    if names[:4] == ("fx", "fy", "cx", "cy"):
        return p[0], p[1], p[2], p[3]
    raise ScanError(f"camera {camera.camera_id}: model {camera.model} has no pinhole equivalent "
                    "(an equirectangular panorama cannot be undistorted to one); use perspective photos")


def field_of_view(camera: ColmapCamera) -> tuple[float, float]:
    """``(horizontal, vertical)`` field of view in degrees of the camera's undistorted image (the
    pinhole of :func:`intrinsic_matrix`, of the camera's size): ``2 atan(W / 2 fx)`` and
    ``2 atan(H / 2 fy)``, whatever the principal point."""
    fx, fy = focal_and_centre(camera)[:2]
    return (float(np.degrees(2 * np.arctan2(camera.width / 2, fx))),
            float(np.degrees(2 * np.arctan2(camera.height / 2, fy))))


def distortion(camera: ColmapCamera) -> np.ndarray:
    """The model's parameters after its focal lengths and principal point."""
    names = MODELS_BY_NAME[camera.model].params
    return np.asarray(camera.params[3 if names[0] == "f" else 4:], np.float64)


def needs_undistortion(camera: ColmapCamera) -> bool:
    """Whether the model projects other than its pinhole part (every distortion parameter zero
    is a pinhole; the fisheye models never are)."""
    if camera.model in PINHOLE_MODELS:
        return False
    if camera.model in _PERSPECTIVE_WITH_ZERO_IDENTITY:
        return bool(np.any(distortion(camera) != 0))
    return True


def intrinsic_matrix(camera: ColmapCamera) -> np.ndarray:
    """(3, 3) K of the undistorted image, in this toolkit's convention (pixel centres at integers)."""
    fx, fy, cx, cy = focal_and_centre(camera)
    return np.array([[fx, 0.0, cx - 0.5], [0.0, fy, cy - 0.5], [0.0, 0.0, 1.0]])


def pinhole(camera: ColmapCamera) -> ColmapCamera:
    """The ``PINHOLE`` camera of ``camera``'s undistorted image (same id and size, its focal
    lengths and principal point): what :func:`undistort_image` gives an image of."""
    return ColmapCamera(camera.camera_id, "PINHOLE", camera.width, camera.height,
                        np.array(focal_and_centre(camera), np.float64))


#: The least change of size a resize is taken for: an image a few percent smaller than its camera
#: (4000x3000 of a 4032x3024 camera) is more likely cropped than resized, and a crop's camera is
#: not the rescaled one (its principal point moves by the crop's offset).
MIN_RESIZE_CHANGE = 0.1


def is_uniform_resize(camera_size, image_size) -> bool:
    """Whether ``image_size`` ``(w, h)`` is ``camera_size`` times one factor ``s`` within rounding
    (some ``s`` with ``|W s - w| <= 0.5`` and ``|H s - h| <= 0.5``) that changes the size by at
    least :data:`MIN_RESIZE_CHANGE` (``|s - 1| >= 0.1``: COLMAP's ``images_2``, not a crop)."""
    (W, H), (w, h) = camera_size, image_size
    if (W, H) == (w, h) or min(W, H, w, h) < 1:
        return False
    low, high = max((w - 0.5) / W, (h - 0.5) / H), min((w + 0.5) / W, (h + 0.5) / H)
    return low <= high and (low <= 1 - MIN_RESIZE_CHANGE or high >= 1 + MIN_RESIZE_CHANGE)


#: The model with two focal lengths and the same distortion as each with one, and how many zero
#: parameters its distortion takes beyond the single-focal one's (``OPENCV``'s k2, p1, p2 for
#: ``SIMPLE_RADIAL``'s k): what a resize by other factors across and down makes of the camera.
TWO_FOCAL_TWIN = {"SIMPLE_PINHOLE": ("PINHOLE", 0), "SIMPLE_RADIAL": ("OPENCV", 3), "RADIAL": ("OPENCV", 2),
                  "SIMPLE_RADIAL_FISHEYE": ("OPENCV_FISHEYE", 3), "RADIAL_FISHEYE": ("OPENCV_FISHEYE", 2),
                  "SIMPLE_DIVISION": ("DIVISION", 0), "SIMPLE_FISHEYE": ("FISHEYE", 0)}


def rescaled(camera: ColmapCamera, width: int, height: int) -> ColmapCamera:
    """``camera`` for its image resized to ``width`` x ``height``: with ``sx = width / W`` and
    ``sy = height / H``, ``fx`` and ``cx`` times ``sx``, ``fy`` and ``cy`` times ``sy`` (COLMAP
    pixels: the corner stays at 0), the distortion, a function of the normalised plane, unchanged;
    as COLMAP's ``Camera::Rescale`` makes it (pycolmap's ``Camera.rescale``; the tests hold the two
    together), except for a model with a single ``f`` resized by other factors across and down
    (an odd size halved: 161x121 to 80x60), which COLMAP gives the mean factor (0.04 px off at that
    image's corners, 0.19 px on a 4000x2667 photo halved): it becomes its two-focal twin
    (:data:`TWO_FOCAL_TWIN`: ``SIMPLE_RADIAL`` an ``OPENCV`` with k2 = p1 = p2 = 0) with
    ``fx = f sx``, ``fy = f sy``, exactly the resized image's camera."""
    names = MODELS_BY_NAME[camera.model].params
    focal_and_centre(camera)  # names the models without a focal length and a principal point
    sx, sy = width / camera.width, height / camera.height
    p = np.array(camera.params, np.float64)
    if names[0] != "f":
        p[:4] *= [sx, sy, sx, sy]
        return ColmapCamera(camera.camera_id, camera.model, int(width), int(height), p)
    if sx == sy:
        p[:3] *= sx
        return ColmapCamera(camera.camera_id, camera.model, int(width), int(height), p)
    twin, zeros = TWO_FOCAL_TWIN[camera.model]
    f, cx, cy = p[:3]
    params = np.concatenate([[f * sx, f * sy, cx * sx, cy * sy], p[3:], np.zeros(zeros)])
    return ColmapCamera(camera.camera_id, twin, int(width), int(height), params)


def normalised_points(camera: ColmapCamera, u, v, iterations: int = 20):
    """``(x, y, ok)``: the normalised camera-plane points that :func:`project` takes to the COLMAP
    pixels ``(u, v)`` (arrays), and where that inverse was found (to 1e-6 px).

    Newton's method on ``project(x, y) = (u, v)`` from the undistorted guess, with a central
    difference Jacobian (the models' own derivatives are not written out here); a pinhole is
    inverted directly.
    """
    fx, fy, cx, cy = focal_and_centre(camera)
    xd = (np.asarray(u, np.float64) - cx) / fx
    yd = (np.asarray(v, np.float64) - cy) / fy
    fn = _DISTORT.get(camera.model)
    if fn is None:
        project(camera, xd, yd)  # names a model without a projection
    if not needs_undistortion(camera):
        return xd, yd, np.isfinite(xd) & np.isfinite(yd)
    k = distortion(camera)
    x, y = xd.copy(), yd.copy()
    h = 1e-7
    with np.errstate(all="ignore"):
        for _ in range(iterations):
            px, py = fn(x, y, *k)
            rx, ry = px - xd, py - yd
            ax, ay = fn(x + h, y, *k)
            bx, by = fn(x - h, y, *k)
            cx_, cy_ = fn(x, y + h, *k)
            dx, dy = fn(x, y - h, *k)
            j11, j21 = (ax - bx) / (2 * h), (ay - by) / (2 * h)
            j12, j22 = (cx_ - dx) / (2 * h), (cy_ - dy) / (2 * h)
            det = j11 * j22 - j12 * j21
            x = x - (j22 * rx - j12 * ry) / det
            y = y - (j11 * ry - j21 * rx) / det
        px, py = fn(x, y, *k)
        ok = np.isfinite(x) & np.isfinite(y) & (np.hypot((px - xd) * fx, (py - yd) * fy) < 1e-6)
    return x, y, ok


def _radial_tangential(x, y, k1, k2, p1, p2, k3=0.0, k4=0.0, k5=0.0, k6=0.0):
    r2 = x * x + y * y
    radial = (1 + r2 * (k1 + r2 * (k2 + r2 * k3))) / (1 + r2 * (k4 + r2 * (k5 + r2 * k6)))
    xy = x * y
    return (x * radial + 2 * p1 * xy + p2 * (r2 + 2 * x * x),
            y * radial + 2 * p2 * xy + p1 * (r2 + 2 * y * y))


def _theta_over_r(x, y):
    """``(theta / r, r)`` of normalised points: ``theta = atan(r)`` (1 at the axis)."""
    r = np.hypot(x, y)
    with np.errstate(invalid="ignore", divide="ignore"):
        ratio = np.where(r > 1e-12, np.arctan(r) / np.where(r > 1e-12, r, 1.0), 1.0)
    return ratio, r


def _fisheye_poly(x, y, ks):
    """Equidistant fisheye with ``theta_d = theta * (1 + k1 theta^2 + k2 theta^4 + ...)``."""
    ratio, r = _theta_over_r(x, y)
    theta2 = (ratio * r) ** 2
    poly = np.ones_like(theta2)
    power = np.ones_like(theta2)
    for k in ks:
        power = power * theta2
        poly = poly + k * power
    return x * ratio * poly, y * ratio * poly


def _fov(x, y, omega):
    if abs(omega) < 1e-8:
        return x, y
    r = np.hypot(x, y)
    t = 2 * np.tan(omega / 2)
    with np.errstate(invalid="ignore", divide="ignore"):
        factor = np.where(r > 1e-12, np.arctan(r * t) / (omega * np.where(r > 1e-12, r, 1.0)), t / omega)
    return x * factor, y * factor


def _division(x, y, k):
    """The division model ``undistorted = distorted / (1 + k r_d^2)`` solved for the distorted
    radius: ``k r_u r_d^2 - r_d + r_u = 0``, the root nearest ``r_u``."""
    ru = np.hypot(x, y)
    if abs(k) < 1e-12:
        return x, y
    disc = 1 - 4 * k * ru * ru
    with np.errstate(invalid="ignore", divide="ignore"):
        rd = np.where(ru > 1e-12, (1 - np.sqrt(np.maximum(disc, 0))) / (2 * k * np.where(ru > 1e-12, ru, 1.0)), 0.0)
        scale = np.where(ru > 1e-12, rd / np.where(ru > 1e-12, ru, 1.0), 1.0)
    scale = np.where(disc >= 0, scale, np.nan)
    return x * scale, y * scale


def _thin_prism_fisheye(x, y, k1, k2, p1, p2, k3, k4, sx1, sy1):
    ratio, _ = _theta_over_r(x, y)
    u, v = x * ratio, y * ratio
    r2 = u * u + v * v
    radial = 1 + r2 * (k1 + r2 * (k2 + r2 * (k3 + r2 * k4)))
    uv = u * v
    return (u * radial + 2 * p1 * uv + p2 * (r2 + 2 * u * u) + sx1 * r2,
            v * radial + 2 * p2 * uv + p1 * (r2 + 2 * v * v) + sy1 * r2)


def _rad_tan_thin_prism_fisheye(x, y, k0, k1, k2, k3, k4, k5, p0, p1, s0, s1, s2, s3):
    u, v = _fisheye_poly(x, y, (k0, k1, k2, k3, k4, k5))
    r2 = u * u + v * v
    r4 = r2 * r2
    uv = u * v
    return (u + 2 * p1 * uv + p0 * (r2 + 2 * u * u) + s0 * r2 + s1 * r4,
            v + 2 * p0 * uv + p1 * (r2 + 2 * v * v) + s2 * r2 + s3 * r4)


def _eucm(x, y, alpha, beta):
    d = np.sqrt(beta * (x * x + y * y) + 1)
    denom = alpha * d + (1 - alpha)
    return x / denom, y / denom


# Each model's distortion of the normalised plane, given its parameters after f / cx / cy.
_DISTORT = {
    "SIMPLE_PINHOLE": lambda x, y: (x, y),
    "PINHOLE": lambda x, y: (x, y),
    "SIMPLE_RADIAL": lambda x, y, k: _radial_tangential(x, y, k, 0.0, 0.0, 0.0),
    "RADIAL": lambda x, y, k1, k2: _radial_tangential(x, y, k1, k2, 0.0, 0.0),
    "OPENCV": lambda x, y, k1, k2, p1, p2: _radial_tangential(x, y, k1, k2, p1, p2),
    "FULL_OPENCV": _radial_tangential,
    "OPENCV_FISHEYE": lambda x, y, *ks: _fisheye_poly(x, y, ks),
    "SIMPLE_RADIAL_FISHEYE": lambda x, y, *ks: _fisheye_poly(x, y, ks),
    "RADIAL_FISHEYE": lambda x, y, *ks: _fisheye_poly(x, y, ks),
    "SIMPLE_FISHEYE": lambda x, y: _fisheye_poly(x, y, ()),
    "FISHEYE": lambda x, y: _fisheye_poly(x, y, ()),
    "FOV": _fov,
    "THIN_PRISM_FISHEYE": _thin_prism_fisheye,
    "RAD_TAN_THIN_PRISM_FISHEYE": _rad_tan_thin_prism_fisheye,
    "SIMPLE_DIVISION": _division,
    "DIVISION": _division,
    "EUCM": _eucm,
}
#: Perspective models that are exactly a pinhole when their distortion parameters are all zero.
_PERSPECTIVE_WITH_ZERO_IDENTITY = ("SIMPLE_RADIAL", "RADIAL", "OPENCV", "FULL_OPENCV", "FOV",
                                   "SIMPLE_DIVISION", "DIVISION")


def project(camera: ColmapCamera, x, y):
    """COLMAP pixel coordinates ``(u, v)`` of normalised camera-plane points ``(x, y)`` (arrays)."""
    fn = _DISTORT.get(camera.model)
    if fn is None:
        focal_and_centre(camera)  # names the models without a pinhole equivalent
        raise ScanError(f"camera {camera.camera_id}: model {camera.model}: no projection known")
    fx, fy, cx, cy = focal_and_centre(camera)
    xd, yd = fn(np.asarray(x, np.float64), np.asarray(y, np.float64), *distortion(camera))
    return fx * xd + cx, fy * yd + cy


def undistortion_maps(camera: ColmapCamera):
    """``(map_x, map_y)`` float32 (H, W) for ``cv2.remap``: where in the distorted image (pixel
    centres at integers, OpenCV's convention) each pixel of the undistorted one samples."""
    fx, fy, cx, cy = focal_and_centre(camera)
    u, v = np.meshgrid(np.arange(camera.width, dtype=np.float64) + 0.5,
                       np.arange(camera.height, dtype=np.float64) + 0.5)
    us, vs = project(camera, (u - cx) / fx, (v - cy) / fy)
    bad = ~(np.isfinite(us) & np.isfinite(vs))
    us[bad], vs[bad] = -1e6, -1e6  # outside: black
    return (us - 0.5).astype(np.float32), (vs - 0.5).astype(np.float32)


def undistort_image(image: np.ndarray, camera: ColmapCamera) -> np.ndarray:
    """``image`` (H, W[, C]) of ``camera`` seen through :func:`intrinsic_matrix`'s pinhole."""
    import cv2

    if image.shape[:2] != (camera.height, camera.width):
        raise ValueError(f"image is {image.shape[1]}x{image.shape[0]}, camera {camera.camera_id} "
                         f"{camera.width}x{camera.height}")
    if not needs_undistortion(camera):
        return image
    map_x, map_y = undistortion_maps(camera)
    return cv2.remap(image, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
