"""The camera-fits-image rule on the principal point alone (``formats.base.check_principal_point``),
over image shapes of every common aspect in both orientations: real cameras (a principal point a
few percent off the centre) pass; the camera of the image turned a quarter and the camera of an
image resized by half or double are refused, each naming what it is."""
from __future__ import annotations

import numpy as np
import pytest

from ucsnet_deploy.common.errors import ScanError
from ucsnet_deploy.formats.base import check_principal_point

#: (width, height) of landscape photos: 4:3, 3:2, 16:9, 5:4, 2:1, and a nearly square one.
LANDSCAPE = [(640, 480), (4032, 3024), (6000, 4000), (1920, 1080), (1280, 1024), (736, 368), (1000, 960)]
SIZES = LANDSCAPE + [(h, w) for w, h in LANDSCAPE] + [(512, 512)]


def _camera(cx, cy, f=500.0):
    return np.array([[f, 0, cx], [0, f, cy], [0, 0, 1]], np.float64)


def _refusal(K, size):
    try:
        check_principal_point(K, size, "img.png", "cam.txt")
    except ScanError as e:
        return str(e)
    return None


@pytest.mark.parametrize("size", SIZES, ids=lambda s: f"{s[0]}x{s[1]}")
def test_a_real_camera_a_few_percent_off_centre_passes(size):
    rng = np.random.default_rng(size)
    w, h = size
    for _ in range(200):
        dx, dy = rng.uniform(-0.05, 0.05, 2)
        K = _camera((w - 1) / 2 + dx * w, (h - 1) / 2 + dy * h, f=rng.uniform(0.5, 3) * w)
        assert _refusal(K, size) is None, (size, dx, dy)


@pytest.mark.parametrize("size", [s for s in SIZES if abs(s[0] - s[1]) >= 0.1 * max(s)], ids=lambda s: f"{s[0]}x{s[1]}")
def test_the_camera_of_the_image_turned_a_quarter_is_refused_naming_both_shapes(size):
    rng = np.random.default_rng(size)
    w, h = size
    for _ in range(50):
        dx, dy = rng.uniform(-0.01, 0.01, 2)  # the turned image's own camera, a little off its centre
        K = _camera((h - 1) / 2 + dx * h, (w - 1) / 2 + dy * w)
        said = _refusal(K, size)
        assert said is not None and "turned a quarter" in said, (size, said)
        assert f"the centre of a {h}x{w} image" in said and f"this {w}x{h} one" in said, said
        assert said.startswith("cam.txt: the intrinsic of img.png"), said


def test_a_nearly_square_image_is_not_judged_by_its_turned_twin():
    """1000x960: the turned image's centre is 2 % from its own, inside a real camera's spread."""
    w, h = 1000, 960
    assert _refusal(_camera((h - 1) / 2, (w - 1) / 2), (w, h)) is None


@pytest.mark.parametrize("size", SIZES, ids=lambda s: f"{s[0]}x{s[1]}")
@pytest.mark.parametrize("factor", [0.5, 2.0])
def test_the_camera_of_a_resized_image_is_refused_as_a_resize(size, factor):
    """The image resized by ``1 / factor`` (its camera left at ``factor`` x its size): named as a
    resize, not as a turn, in either orientation."""
    w, h = size
    K = _camera(factor * w / 2 - 0.5, factor * h / 2 - 0.5)
    said = _refusal(K, size)
    assert said is not None and "another size" in said and "turned" not in said, (size, said)
    assert f"resized by about {1 / factor:.3g}" in said, said
