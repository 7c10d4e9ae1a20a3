"""Surface materials: photographs (scikit-image's bundled images) mixed with procedural ones.

A :class:`Material` is an RGB image in [0, 1] laid over a surface's ``uv`` (millimetres) at
``texel`` mm per texel, mirror-tiled beyond its edges so that no seam appears. Photographs are
split once into a training set and a held-out set (:data:`HELD_OUT_PHOTOS`), so the held-out
family renders textures no training scene contains. The Middlebury motorcycle pair that
``skimage.data`` also ships is never a texture: it is the real validation pair.

Convention: images (h, w, 3) float32 RGB, row 0 on top; texture coordinate ``(u, v)`` in texels
is ``uv / texel + offset``, sampled bilinearly with pixel (0, 0) the centre of the first texel.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field

import cv2
import numpy as np

from ucsnet_deploy.common.errors import UcsError

#: Bundled photographs used as textures in training scenes.
TRAIN_PHOTOS = ("astronaut", "brick", "camera", "coffee", "grass", "gravel", "rocket", "coins",
                "moon", "page", "text", "hubble_deep_field", "retina", "immunohistochemistry")
#: Bundled photographs only the held-out validation family uses.
HELD_OUT_PHOTOS = ("chelsea", "clock", "cell", "colorwheel")
#: Procedural kinds and photographs, with the probability of each when a material is drawn.
KIND_WEIGHTS = {"photo": 0.5, "noise": 0.25, "pattern": 0.13, "flat": 0.12}


@functools.lru_cache(maxsize=None)
def photo(name: str) -> np.ndarray:
    """A bundled scikit-image photograph as float32 RGB in [0, 1] (grey ones replicated)."""
    try:
        import skimage.data
    except ImportError:
        raise UcsError("the photographic textures of the world families (ucs-synth --family other than planes, "
                       "ucs-train --generator world) need scikit-image: pip install 'ucsnet-deploy[synth]' (no torch; the "
                       "train extra has it too)") from None
    img = np.asarray(getattr(skimage.data, name)())
    if img.dtype == bool:
        img = img.astype(np.uint8) * 255
    if img.ndim == 2:
        img = np.repeat(img[..., None], 3, -1)
    return np.ascontiguousarray(img[..., :3], np.float32) / 255.0


@dataclass
class Material:
    image: np.ndarray  # (h, w, 3) float32
    texel: float  # mm per texel
    offset: tuple = (0.0, 0.0)  # texels
    pyramid: list = field(default_factory=list, repr=False)

    def level(self, k: int):
        """``(image, texel)`` of pyramid level ``k`` (each level half the size)."""
        if not self.pyramid:
            self.pyramid.append(self.image)
        while len(self.pyramid) <= k and min(self.pyramid[-1].shape[:2]) > 8:
            self.pyramid.append(cv2.pyrDown(self.pyramid[-1]))
        k = min(k, len(self.pyramid) - 1)
        return self.pyramid[k], self.texel * 2**k, k

    def sample(self, uv: np.ndarray, footprint: float) -> np.ndarray:
        """Colours (n, 3) at surface coordinates ``uv`` (n, 2) mm, prefiltered for a sampling
        distance of ``footprint`` mm (the mip level whose texel is nearest below it)."""
        k = max(int(np.floor(np.log2(max(footprint / self.texel, 1.0)))), 0)
        img, texel, k = self.level(k)
        h, w = img.shape[:2]
        u = uv[:, 0] / texel + self.offset[0] / 2**k
        v = uv[:, 1] / texel + self.offset[1] / 2**k
        u, v = _mirror(u, w), _mirror(v, h)
        n = len(u)
        cols = 1024
        rows = -(-n // cols)
        pu = np.zeros(rows * cols, np.float32)
        pv = np.zeros(rows * cols, np.float32)
        pu[:n], pv[:n] = u, v
        out = cv2.remap(img, pu.reshape(rows, cols), pv.reshape(rows, cols), cv2.INTER_LINEAR,
                        borderMode=cv2.BORDER_REFLECT_101)
        return out.reshape(-1, 3)[:n]


def _mirror(x, n):
    """Mirror-tile coordinate ``x`` into [0, n - 1]."""
    period = 2 * (n - 1)
    x = np.mod(x, period)
    return np.where(x > n - 1, period - x, x)


def value_noise(rng, h: int, w: int, octaves: int = 6, channels: int = 1, persistence: float = 0.6):
    """Multi-octave value noise (random lattices, bicubically upsampled), zero mean, unit std."""
    out = np.zeros((h, w, channels), np.float32)
    for o in range(octaves):
        n = 2 ** (o + 1) + 1
        lattice = rng.standard_normal((n, n * w // h + 1, channels)).astype(np.float32)
        up = cv2.resize(lattice, (w, h), interpolation=cv2.INTER_CUBIC).reshape(h, w, channels)
        out += up * np.float32(persistence ** (octaves - 1 - o) if o else 1.0)
    out -= out.mean((0, 1))
    return out / (out.std((0, 1)) + 1e-6)


def _palette(rng):
    c1 = rng.uniform(0.1, 0.95, 3).astype(np.float32)
    c2 = np.clip(c1 * rng.uniform(0.2, 0.8) + rng.uniform(-0.1, 0.4, 3), 0.02, 1).astype(np.float32)
    return c1, c2


def procedural(kind: str, rng, size: int = 256) -> np.ndarray:
    """A (size, size, 3) procedural texture of ``kind``: ``noise`` (two colours mixed by value
    noise with fine grain), ``pattern`` (stripes, checks or tiles: repetitive, the hard case for
    matching), or ``flat`` (nearly textureless: one colour, a faint gradient)."""
    c1, c2 = _palette(rng)
    if kind == "noise":
        lum = np.tanh(value_noise(rng, size, size, persistence=rng.uniform(0.4, 0.8)) * rng.uniform(0.6, 2.0))
        mix = 1 / (1 + np.exp(-4 * value_noise(rng, size, size, octaves=3)))
        img = c1 * (1 - mix) + c2 * mix
        img = img * (0.6 + 0.4 * lum) + 0.05 * value_noise(rng, size, size, channels=3)
    elif kind == "pattern":
        y, x = np.mgrid[0:size, 0:size].astype(np.float32)
        a = rng.uniform(0, np.pi)
        period = rng.uniform(6, 48)
        xr = x * np.cos(a) + y * np.sin(a)
        yr = -x * np.sin(a) + y * np.cos(a)
        style = rng.integers(3)
        if style == 0:  # stripes
            m = (np.sin(2 * np.pi * xr / period) > rng.uniform(-0.5, 0.5)).astype(np.float32)
        elif style == 1:  # checks
            m = ((np.floor(xr / period) + np.floor(yr / period)) % 2).astype(np.float32)
        else:  # tiles with mortar lines, rows offset by half a tile
            row = np.floor(yr / period)
            xs = xr + (row % 2) * period
            m = ((np.mod(xs, 2 * period) > 0.12 * period) & (np.mod(yr, period) > 0.12 * period)).astype(np.float32)
        m = cv2.GaussianBlur(m, (0, 0), 0.6)[..., None]
        img = c1 * m + c2 * (1 - m) + 0.04 * value_noise(rng, size, size, channels=3)
    elif kind == "flat":
        g = value_noise(rng, size, size, octaves=2)
        img = c1 * (1 + 0.03 * g) + 0.004 * rng.standard_normal((size, size, 3)).astype(np.float32)
    else:
        raise ValueError(f"unknown procedural texture kind {kind!r}")
    return np.clip(img, 0, 1).astype(np.float32)


def random_photo_texture(rng, names, size: int = 256) -> np.ndarray:
    """A random crop of a random photograph of ``names``, rotated, flipped, colour-jittered."""
    img = photo(str(rng.choice(names)))
    h, w = img.shape[:2]
    # crops no smaller than the texture: a magnified photograph is smooth at the pixel scale
    crop = int(rng.uniform(0.5, 1.0) * min(h, w))
    y0, x0 = rng.integers(0, h - crop + 1), rng.integers(0, w - crop + 1)
    tex = cv2.resize(img[y0:y0 + crop, x0:x0 + crop], (size, size), interpolation=cv2.INTER_AREA)
    tex = np.rot90(tex, int(rng.integers(4)))
    if rng.random() < 0.5:
        tex = tex[:, ::-1]
    gain = rng.uniform(0.6, 1.3, 3).astype(np.float32)
    if rng.random() < 0.3:  # desaturate
        tex = tex.mean(-1, keepdims=True) * np.ones(3, np.float32)
    return np.clip(np.ascontiguousarray(tex) * gain, 0, 1).astype(np.float32)


def random_material(rng, footprint: float, held_out: bool = False, flat_ok: bool = True) -> Material:
    """A material whose texel is ``footprint`` (mm per image pixel at the surface's distance)
    times a log-uniform factor in [0.25, 2]: textures from finer than a pixel (averaged into
    low contrast) to two pixels per texel. (Up to 3 pixels per texel and photographs cropped to
    30 % left most of a held-out scene smooth at the pixel scale, unlike real surfaces.)"""
    kinds = [k for k in KIND_WEIGHTS if flat_ok or k != "flat"]
    p = np.array([KIND_WEIGHTS[k] for k in kinds])
    kind = str(rng.choice(kinds, p=p / p.sum()))
    if kind == "photo":
        img = random_photo_texture(rng, HELD_OUT_PHOTOS if held_out else TRAIN_PHOTOS)
    else:
        img = procedural(kind, rng)
    texel = footprint * float(np.exp(rng.uniform(np.log(0.25), np.log(2.0))))
    return Material(img, texel, tuple(rng.uniform(0, 256, 2)))
