"""Previews for a person to look at: the input image | colour-mapped depth with its colour bar |
confidence with its colour bar (the three stages' confidence together: a dark pixel is one whose
depth the network does not vouch for, see :mod:`.confidence`).

All views of a scan share one depth scale (:func:`preview_scale`), so a colour means the same
depth in every preview of the scan: near is warm (red), far is cool (blue), in turbo. Depth
outside the scale clips to its end colours; a pixel with no depth (not finite, or not positive:
the usual "no depth" mark of MVS ground truth) is black. Confidence is viridis over 0..1.

Convention: images RGB uint8 (H, W, 3) in memory, BGR in what is returned (OpenCV's order, for
:func:`write_png`); depth and confidence (H, W) at the image's size; a bar's top is its range's
high end.
"""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np

from ucsnet_deploy.common.errors import UcsError
from ucsnet_deploy.common.fsutil import atomic_path, write_bytes_atomic
from ucsnet_deploy.common.names import STAGE_SUFFIXES
from ucsnet_deploy.formats.images import load_image
from ucsnet_deploy.formats.pfm import read_pfm

from .confidence import joint_confidence

#: The scale's ends: percentiles of the scan's depths, robust to a few wild pixels.
PERCENTILES = (2.0, 98.0)
#: Pixels below this confidence (sky, textureless background) stay out of the scale where
#: enough confident ones exist: their depth is a guess and would stretch the range.
SCALE_MIN_CONFIDENCE = 0.5
#: Depth values the scale is computed from, at most, over the whole scan: percentiles of a
#: random sample this size are within a few hundredths of a percentile of the full set's.
SCALE_SAMPLES = 200_000
_BACKGROUND, _INK = (255, 255, 255), (0, 0, 0)


def _has_depth(depth: np.ndarray) -> np.ndarray:
    with np.errstate(invalid="ignore"):
        return np.isfinite(depth) & (depth > 0)


def _scale_samples(depth: np.ndarray, confidence: np.ndarray | None, budget: int):
    """A fixed-seed random sample of one map's pixels with depth: (depths, confident or not)."""
    flat = depth.reshape(-1)
    # Random, not strided: a stride can fall in step with the image's width and see few columns.
    idx = np.random.default_rng(0).integers(0, flat.size, budget) if flat.size > budget else np.arange(flat.size)
    values = flat[idx]
    ok = _has_depth(values)
    confident = np.ones(int(ok.sum()), bool) if confidence is None else \
        np.nan_to_num(confidence.reshape(-1)[idx][ok]) >= SCALE_MIN_CONFIDENCE
    return values[ok], confident


def _scale_from_samples(samples) -> tuple[float, float]:
    values = np.concatenate([v for v, _ in samples]) if samples else np.zeros(0)
    confident = np.concatenate([c for _, c in samples]) if samples else np.zeros(0, bool)
    # The confident pixels alone, unless they are too few (under 1 % of the sample) to trust.
    if confident.sum() >= max(100, 0.01 * len(values)):
        values = values[confident]
    if values.size == 0:
        return 0.0, 1.0
    lo, hi = (float(p) for p in np.percentile(values, PERCENTILES))
    if hi - lo <= 1e-6 * max(abs(lo), 1.0):  # one depth everywhere: a range around it
        pad = 0.01 * abs(lo) if lo else 0.5
        lo, hi = lo - pad, hi + pad
    return lo, hi


def preview_scale(depth_maps, confidence_maps=None) -> tuple[float, float]:
    """``(lo, hi)``: one depth range for all of a scan's stage-3 ``depth_maps`` (each (H, W)).

    The :data:`PERCENTILES` of the pixels with depth of all views together (a random sample of
    at most :data:`SCALE_SAMPLES`), of the confident ones only where ``confidence_maps`` are
    given and at least 1 % of the sample is confident. ``(0, 1)`` where no pixel has depth.
    """
    depth_maps = list(depth_maps)
    confs = [None] * len(depth_maps) if confidence_maps is None else list(confidence_maps)
    budget = SCALE_SAMPLES // max(len(depth_maps), 1)
    return _scale_from_samples([_scale_samples(d, c, budget) for d, c in zip(depth_maps, confs)])


def _colour_lut(colormap: int) -> np.ndarray:
    """(256, 3) BGR of an OpenCV colour map."""
    return cv2.applyColorMap(np.arange(256, dtype=np.uint8)[:, None], colormap)[:, 0]


_DEPTH_LUT = _colour_lut(cv2.COLORMAP_TURBO)[::-1]  # index 0 (near) red, 255 (far) blue
_CONFIDENCE_LUT = _colour_lut(cv2.COLORMAP_VIRIDIS)
#: Each map kind's colours, low end first: the previews and the HTML report draw with these.
LUTS = {"depth": _DEPTH_LUT, "confidence": _CONFIDENCE_LUT, "interval": _colour_lut(cv2.COLORMAP_PLASMA),
        "error": _colour_lut(cv2.COLORMAP_INFERNO)}


def _colourise(values: np.ndarray, lo: float, hi: float, lut: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """BGR uint8 of ``values`` over [lo, hi] (clipped), black where not ``valid``."""
    with np.errstate(invalid="ignore"):
        t = np.clip((np.asarray(values, np.float32) - np.float32(lo)) * np.float32(255 / (hi - lo)), 0, 255)
    idx = np.rint(np.where(valid, t, 0)).astype(np.uint8)
    bgr = lut[idx]
    bgr[~valid] = 0
    return bgr


def colourise(values: np.ndarray, lo: float, hi: float, kind: str) -> np.ndarray:
    """BGR uint8 of a map of ``kind`` (a key of :data:`LUTS`) over [lo, hi], clipped; black where
    it has no value (not finite, and for depth also not positive), as in the previews."""
    values = np.asarray(values)
    if kind == "depth":
        valid = _has_depth(values)
    else:
        valid = np.isfinite(values)
    return _colourise(values, lo, hi, LUTS[kind], valid)


class _Font:
    """Text sized to the preview's height: about 1/40 of it, never below OpenCV's legible least."""

    def __init__(self, height: int):
        self.face = cv2.FONT_HERSHEY_SIMPLEX
        self.scale = min(max(height / 720.0, 0.35), 3.0)
        self.thickness = max(1, round(self.scale * 1.4))
        self.height = cv2.getTextSize("0", self.face, self.scale, self.thickness)[0][1]

    def width(self, text: str) -> int:
        return cv2.getTextSize(text, self.face, self.scale, self.thickness)[0][0]

    def put(self, img, text: str, x: int, y_centre: int) -> None:
        cv2.putText(img, text, (x, int(y_centre + self.height // 2)), self.face, self.scale, _INK,
                    self.thickness, cv2.LINE_AA)


def _nice_step(span: float, intervals: int) -> float:
    """The smallest step of 1, 2, 2.5 or 5 times a power of ten that splits ``span`` into at
    most ``intervals`` parts."""
    raw = span / max(intervals, 1)
    mag = 10.0 ** math.floor(math.log10(raw))
    return next(m * mag for m in (1, 2, 2.5, 5, 10) if m * mag >= raw * (1 - 1e-9))


def _decimals(step: float) -> int:
    """Decimals that show multiples of ``step`` exactly (2.5 needs one more than 2)."""
    digits = -math.floor(math.log10(step) + 1e-9)
    mantissa = step / 10.0 ** -digits
    return max(0, digits + (1 if abs(mantissa - round(mantissa)) > 1e-6 else 0))


def _colour_bar(height: int, lo: float, hi: float, lut: np.ndarray, unit: str | None,
                font: _Font) -> np.ndarray:
    """(height, width, 3) BGR: a vertical bar from ``hi`` (top) to ``lo`` (bottom), coloured as
    :func:`_colourise` colours the map, with the ends and a few round values labelled."""
    margin = font.height  # room for the end labels, centred on the bar's ends
    top, bottom = margin, height - 1 - margin
    length = bottom - top
    bar_w, tick = max(6, round(0.03 * height)), max(2, round(0.01 * height))
    pad = max(2, font.height // 2)
    suffix = f" {unit}" if unit else ""
    end_decimals = max(0, 2 - math.floor(math.log10(hi - lo)))  # three significant digits of the span
    labels = [(top, f"{hi:.{end_decimals}f}{suffix}"), (bottom, f"{lo:.{end_decimals}f}{suffix}")]
    gap = 3 * font.height  # between the centres of two labels
    if length >= 2 * gap:
        step = _nice_step(hi - lo, max(1, length // gap))
        d = _decimals(step)
        for k in range(math.ceil(lo / step), math.floor(hi / step) + 1):
            y = round(bottom - (k * step - lo) / (hi - lo) * length)
            if abs(y - top) >= gap and abs(y - bottom) >= gap:
                labels.append((y, f"{k * step:.{d}f}"))
    width = pad + bar_w + tick + pad + max(font.width(text) for _, text in labels) + pad
    panel = np.full((height, width, 3), _BACKGROUND, np.uint8)
    if length < 1:
        return panel
    values = hi - (hi - lo) * np.arange(length + 1) / length  # exactly hi at the top, lo at the bottom
    column = _colourise(values, lo, hi, lut, np.ones(length + 1, bool))
    panel[top: bottom + 1, pad: pad + bar_w] = column[:, None]
    for y, text in labels:
        cv2.line(panel, (pad + bar_w, y), (pad + bar_w + tick - 1, y), _INK, max(1, font.thickness // 2))
        font.put(panel, text, pad + bar_w + tick + pad, y)
    return panel


def preview_image(image_rgb_uint8: np.ndarray, depth: np.ndarray, confidence: np.ndarray,
                  depth_range: tuple[float, float], unit: str | None = None) -> np.ndarray:
    """(H, W', 3) BGR uint8: the image | depth over ``depth_range`` with its bar | confidence
    with its 0..1 bar. ``unit`` (such as ``"mm"``) follows the depth bar's end values.

    The image is resized to the depth map's size where it differs.
    """
    h, w = depth.shape
    if confidence.shape != depth.shape:
        raise ValueError(f"preview_image: confidence is {confidence.shape}, depth {depth.shape}")
    lo, hi = float(depth_range[0]), float(depth_range[1])
    if not hi > lo:
        raise ValueError(f"preview_image: depth range ({lo}, {hi}) is empty")
    image = np.asarray(image_rgb_uint8, np.uint8)
    if image.shape[:2] != (h, w):
        image = cv2.resize(image, (w, h), interpolation=cv2.INTER_AREA)
    font = _Font(h)
    return np.concatenate([
        cv2.cvtColor(image, cv2.COLOR_RGB2BGR),
        colourise(depth, lo, hi, "depth"),
        _colour_bar(h, lo, hi, _DEPTH_LUT, unit, font),
        colourise(confidence, 0.0, 1.0, "confidence"),
        _colour_bar(h, 0.0, 1.0, _CONFIDENCE_LUT, None, font),
    ], axis=1)


def render_scan_previews(out_scan_dir, view_ids, unit: str | None = None) -> tuple[float, float]:
    """(Re)write ``preview/<id>.png`` of every view in ``view_ids`` of an output scan directory
    (README, "Output layout") from its ``depth/<id>.pfm``, ``confidence/<id>.pfm`` and
    ``images/<id>.jpg``, all on one :func:`preview_scale`; returns that scale ``(lo, hi)``. The
    confidence drawn is that of the three stages together (``confidence/<id>_stage1.pfm``,
    ``_stage2`` and ``<id>.pfm``: :func:`~ucsnet_deploy.runtime.confidence.joint_confidence`).

    The maps are read twice, once for the scale and once to draw, so that memory holds one
    view's maps at a time rather than the whole scan's. A preview whose bytes would not change
    is not rewritten: a rerun that redoes no view leaves every file as it was.
    """
    out = Path(out_scan_dir)
    names = [f"{int(v):08d}" for v in view_ids]

    def maps(name):
        depth_path, conf_path = out / "depth" / f"{name}.pfm", out / "confidence" / f"{name}.pfm"
        depth, confidence = read_pfm(depth_path), read_pfm(conf_path)
        if depth.ndim != 2 or confidence.shape != depth.shape:
            raise UcsError(f"{conf_path}: confidence map of shape {confidence.shape}, but "
                           f"{depth_path} has shape {depth.shape}; expected two (H, W) maps of one size")
        coarse = []
        for suffix in STAGE_SUFFIXES[:-1]:
            path = out / "confidence" / f"{name}{suffix}.pfm"
            stage = read_pfm(path)
            if stage.ndim != 2:
                raise UcsError(f"{path}: confidence map of shape {stage.shape}; expected (h, w)")
            coarse.append(stage)
        return depth, joint_confidence([*coarse, confidence])

    budget = SCALE_SAMPLES // max(len(names), 1)
    depth_range = _scale_from_samples([_scale_samples(*maps(n), budget) for n in names])
    for name in names:
        depth, confidence = maps(name)
        image = np.rint(load_image(out / "images" / f"{name}.jpg") * 255).astype(np.uint8)
        png = _encode_png(preview_image(image, depth, confidence, depth_range, unit))
        path = out / "preview" / f"{name}.png"
        if not (path.is_file() and path.read_bytes() == png):
            write_bytes_atomic(path, png)
    return depth_range


def _encode_png(bgr: np.ndarray) -> bytes:
    ok, buf = cv2.imencode(".png", bgr)
    if not ok:
        raise RuntimeError("PNG encoding failed")
    return buf.tobytes()


def write_png(path, bgr: np.ndarray) -> None:
    write_bytes_atomic(path, _encode_png(bgr))


def write_jpg(path, rgb: np.ndarray, quality: int = 95) -> None:
    ok, buf = cv2.imencode(".jpg", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, quality])
    if not ok:
        raise RuntimeError("JPEG encoding failed")
    with atomic_path(path) as tmp:
        tmp.write_bytes(buf.tobytes())
