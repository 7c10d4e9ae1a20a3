"""The camera-fits-image rule on the principal point alone (``formats.base.check_principal_point``),
over image shapes of every common aspect in both orientations: real cameras (a principal point a
few percent off the centre) and off-centre crops with their cameras pass; the camera of an image
resized by half or double is refused, named as a resize."""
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


def test_an_off_centre_crop_with_its_camera_changed_to_match_passes():
    """A 640x480 crop at (260, 80) of a 1000x800 photo, cx and cy shifted by the crop: its
    principal point lands exactly where the landscape camera of the image turned a quarter
    would put it (the centre of 480x640), so no rule on the principal point alone can refuse
    a portrait photo given its landscape camera without refusing this legitimate crop."""
    K = _camera(499.5 - 260, 399.5 - 80)
    assert (K[0, 2], K[1, 2]) == ((480 - 1) / 2, (640 - 1) / 2)
    assert _refusal(K, (640, 480)) is None


@pytest.mark.parametrize("size", SIZES, ids=lambda s: f"{s[0]}x{s[1]}")
@pytest.mark.parametrize("factor", [0.5, 2.0])
def test_the_camera_of_a_resized_image_is_refused_as_a_resize(size, factor):
    """The image resized by ``1 / factor`` (its camera left at ``factor`` x its size): named as a
    resize, in either orientation."""
    w, h = size
    K = _camera(factor * w / 2 - 0.5, factor * h / 2 - 0.5)
    said = _refusal(K, size)
    assert said is not None and "another size" in said, (size, said)
    assert f"resized by about {1 / factor:.3g}" in said, said
