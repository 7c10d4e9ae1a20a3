"""Previews: one depth scale per scan (a colour means one depth in every view), colour bars whose
ends are the colours of the range's ends, the input image beside, no depth shown as black."""

import os

import cv2
import numpy as np
import pytest

from ucsnet_deploy.common.errors import UcsError
from ucsnet_deploy.formats.pfm import write_pfm
from ucsnet_deploy.runtime.preview import preview_image, preview_scale, render_scan_previews

H, W = 128, 160
WHITE = 255


def _ramp(lo, hi, h=H, w=W):
    """Depth rising left to right from ``lo`` to ``hi``."""
    return np.repeat(np.linspace(lo, hi, w, dtype=np.float32)[None], h, 0)


def _image(h=H, w=W, seed=0):
    return np.random.default_rng(seed).integers(0, 256, (h, w, 3)).astype(np.uint8)


def _panels(preview, w=W):
    """(image, depth, depth bar, confidence, confidence bar) panels of a preview. The bar panels
    have white margins; the confidence panel starts at the first column with no white pixel."""
    white = (preview == WHITE).all(-1)
    conf = next(x for x in range(2 * w, preview.shape[1]) if not white[:, x].any())
    return (preview[:, :w], preview[:, w: 2 * w], preview[:, 2 * w: conf], preview[:, conf: conf + w],
            preview[:, conf + w:])


def _depth_panel(preview, w=W):
    return _panels(preview, w)[1]


def _bar_and_labels(bar_panel):
    """The bar's colours top to bottom (one column), and the panel right of its tick marks."""
    blank = (bar_panel == WHITE).all(-1)
    col = next(x for x in range(bar_panel.shape[1]) if not blank[:, x].all())
    rows = np.flatnonzero(~blank[:, col])
    x = col
    while not blank[rows[0]: rows[-1] + 1, x].any():  # the bar's own columns
        x += 1
    while not blank[:, x].all():  # tick marks
        x += 1
    while blank[:, x].all():  # the gap before the labels
        x += 1
    return bar_panel[rows[0]: rows[-1] + 1, col], bar_panel[:, x:]


def test_one_scale_gives_one_depth_one_colour_in_every_view():
    near, far = _ramp(2.0, 6.0), _ramp(4.0, 10.0)
    near[10, 10] = far[20, 30] = 5.0
    conf = np.ones((H, W), np.float32)
    scale = preview_scale([near, far], [conf, conf])
    a = _depth_panel(preview_image(_image(), near, conf, scale))[10, 10]
    b = _depth_panel(preview_image(_image(), far, conf, scale))[20, 30]
    assert np.array_equal(a, b)
    # Not vacuous: each view on a scale of its own shows 5.0 in two different colours.
    a_own = _depth_panel(preview_image(_image(), near, conf, preview_scale([near])))[10, 10]
    b_own = _depth_panel(preview_image(_image(), far, conf, preview_scale([far])))[20, 30]
    assert np.abs(a_own.astype(int) - b_own.astype(int)).max() > 40


def test_scale_spans_all_views_and_ignores_wild_and_unconfident_pixels():
    near, far = _ramp(2.0, 6.0), _ramp(4.0, 10.0)
    lo, hi = preview_scale([near, far])
    union = np.concatenate([near.ravel(), far.ravel()])
    assert lo == pytest.approx(np.percentile(union, 2), abs=0.05)
    assert hi == pytest.approx(np.percentile(union, 98), abs=0.05)
    assert 2.0 < lo < 2.5 and 9.5 < hi < 10.0
    wild = far.copy()
    wild[:2, :5] = 1e6  # 10 wild pixels of 40960
    wild[50, 50], wild[51, 51], wild[52, 52] = np.nan, np.inf, 0.0
    assert preview_scale([near, wild])[1] == pytest.approx(hi, abs=0.05)
    conf = np.ones((H, W), np.float32)
    unsure = far.copy()
    unsure[:, : W // 2] = 500.0  # half a view of guesses, all of low confidence
    low = conf.copy()
    low[:, : W // 2] = 0.1
    assert preview_scale([near, unsure])[1] > 400  # counted without confidence
    assert preview_scale([near, unsure], [conf, low])[1] < 10.0


def test_scale_of_a_large_scan_from_its_sample_matches_the_full_percentiles():
    rng = np.random.default_rng(4)
    # Depth varies along columns with a period that a strided sample could alias with.
    maps = [(100.0 + 50.0 * v + 40.0 * np.sin(np.arange(800) * 2 * np.pi / 8)[None]
             + rng.normal(0, 5, (600, 800))).astype(np.float32) for v in range(3)]
    lo, hi = preview_scale(maps)
    full = np.percentile(np.concatenate([m.ravel() for m in maps]), [2, 98])
    assert lo == pytest.approx(full[0], abs=1.0) and hi == pytest.approx(full[1], abs=1.0)


def test_bar_exists_and_its_ends_have_the_colours_of_lo_and_hi():
    lo, hi = 3.0, 7.0
    depth = _ramp(lo, hi)
    depth[0, :4] = lo, hi, lo - 1, hi + 100  # the ends exactly, and beyond them (clipped)
    conf = np.ones((H, W), np.float32)
    preview = preview_image(_image(), depth, conf, (lo, hi), unit="m")
    bar, labels = _bar_and_labels(_panels(preview)[2])
    assert len(bar) > 0.6 * H and len(np.unique(bar, axis=0)) > 50  # a gradient, not a block
    panel = _depth_panel(preview)
    assert np.array_equal(bar[0], panel[0, 1]) and np.array_equal(bar[-1], panel[0, 0])
    assert not np.array_equal(bar[0], bar[-1])
    assert np.array_equal(panel[0, 2], panel[0, 0]) and np.array_equal(panel[0, 3], panel[0, 1])
    ink = (labels < 100).all(-1).any(1)
    assert ink[: H // 5].any() and ink[-H // 5:].any() and ink[H // 3: 2 * H // 3].any()  # ends and ticks
    plain = preview_image(_image(), depth, conf, (lo, hi))
    assert preview.shape[1] > plain.shape[1]  # the unit is written on the bar


def test_image_panel_is_the_input_image():
    image = _image(seed=5)
    preview = preview_image(image, _ramp(1, 2), np.ones((H, W), np.float32), (1.0, 2.0))
    assert preview.dtype == np.uint8 and preview.shape[0] == H
    assert np.array_equal(preview[:, :W, ::-1], image)


def test_pixels_without_depth_or_confidence_are_black():
    depth, conf = _ramp(1, 2), np.full((H, W), 0.5, np.float32)
    depth[5, 5], depth[5, 6], depth[5, 7], depth[5, 8] = np.nan, np.inf, -np.inf, 0.0
    conf[7, 7] = np.nan
    preview = preview_image(_image(), depth, conf, (1.0, 2.0))
    panel = _depth_panel(preview)
    assert (panel[5, 5:9] == 0).all()
    assert (panel[6, 5:9] != 0).any(-1).all() and (panel[5, [4, 9]] != 0).any(-1).all()  # neighbours
    conf_panel = _panels(preview)[3]
    assert (conf_panel[7, 7] == 0).all() and (conf_panel[7, 8] != 0).any()


@pytest.mark.parametrize("h, w", [(128, 160), (1184, 1600)])
def test_preview_layout_is_sane_from_small_to_large(h, w):
    depth, conf = _ramp(425.0, 935.0, h, w), np.full((h, w), 0.7, np.float32)
    preview = preview_image(_image(h, w), depth, conf, preview_scale([depth]), unit="mm")
    assert preview.shape[0] == h
    bars = preview.shape[1] - 3 * w
    assert 0 < bars < w  # two bars together narrower than one panel
    bar, labels = _bar_and_labels(_panels(preview, w)[2])
    assert len(bar) > 0.7 * h
    ink_rows = np.flatnonzero((labels < 100).all(-1).any(1))
    first_label = ink_rows[: np.argmax(np.diff(ink_rows) > 1) + 1]
    assert len(first_label) >= max(6, h // 80)  # text grows with the preview, legible when small


def _output_scan(root, depths, confs, images, coarse=None):
    """An output scan folder; ``coarse``: per view the stage-1 and stage-2 confidences (default
    all ones, so that the joint confidence is the stage-3 map)."""
    for vid, (d, c, img) in enumerate(zip(depths, confs, images)):
        write_pfm(root / "depth" / f"{vid:08d}.pfm", d)
        write_pfm(root / "confidence" / f"{vid:08d}.pfm", c)
        h, w = d.shape
        c1, c2 = coarse[vid] if coarse else (np.ones((h // 4, w // 4), np.float32), np.ones((h // 2, w // 2), np.float32))
        write_pfm(root / "confidence" / f"{vid:08d}_stage1.pfm", c1)
        write_pfm(root / "confidence" / f"{vid:08d}_stage2.pfm", c2)
        (root / "images").mkdir(parents=True, exist_ok=True)
        cv2.imwrite(str(root / "images" / f"{vid:08d}.jpg"), cv2.cvtColor(img, cv2.COLOR_RGB2BGR))


def test_render_scan_previews_draws_every_view_on_one_scale(tmp_path):
    near, far = _ramp(2.0, 6.0), _ramp(4.0, 10.0)
    near[10, 10] = far[20, 30] = 5.0
    confs = [np.full((H, W), 0.9, np.float32), np.full((H, W), 0.8, np.float32)]
    _output_scan(tmp_path, [near, far], confs, [_image(seed=1), _image(seed=2)])
    scale = render_scan_previews(tmp_path, [0, 1], unit="mm")
    assert scale == preview_scale([near, far], confs)
    previews = [cv2.imread(str(tmp_path / "preview" / f"{v:08d}.png"), cv2.IMREAD_UNCHANGED) for v in (0, 1)]
    for vid, (d, c, p) in enumerate(zip([near, far], confs, previews)):
        image = cv2.cvtColor(cv2.imread(str(tmp_path / "images" / f"{vid:08d}.jpg")), cv2.COLOR_BGR2RGB)
        assert np.array_equal(p, preview_image(image, d, c, scale, unit="mm"))
    assert np.array_equal(_depth_panel(previews[0])[10, 10], _depth_panel(previews[1])[20, 30])
    assert sorted(p.name for p in (tmp_path / "preview").iterdir()) == ["00000000.png", "00000001.png"]
    # Drawn again from the same maps: nothing is rewritten. With one view's depth changed, the
    # scan's scale moves and every preview is redrawn.
    for p in (tmp_path / "preview").iterdir():
        os.utime(p, ns=(1, 1))
    assert render_scan_previews(tmp_path, [0, 1], unit="mm") == scale
    assert all(p.stat().st_mtime_ns == 1 for p in (tmp_path / "preview").iterdir())
    write_pfm(tmp_path / "depth" / "00000001.pfm", far * 2)
    assert render_scan_previews(tmp_path, [0, 1], unit="mm")[1] > scale[1]
    assert all(p.stat().st_mtime_ns != 1 for p in (tmp_path / "preview").iterdir())


def test_render_scan_previews_names_a_missing_or_mismatched_map(tmp_path):
    _output_scan(tmp_path, [_ramp(1, 2)], [np.ones((H, W), np.float32)], [_image()])
    (tmp_path / "confidence" / "00000000.pfm").unlink()
    with pytest.raises(UcsError, match=r"confidence.00000000\.pfm"):
        render_scan_previews(tmp_path, [0])
    write_pfm(tmp_path / "confidence" / "00000000.pfm", np.ones((H // 2, W), np.float32))
    with pytest.raises(UcsError, match=r"confidence.00000000\.pfm.*shape"):
        render_scan_previews(tmp_path, [0])
    assert not (tmp_path / "preview").exists()


def test_joint_confidence_is_the_product_of_the_stages_brought_to_the_final_size():
    from ucsnet_deploy.runtime.confidence import joint_confidence

    rng = np.random.default_rng(3)
    c3 = rng.uniform(0.2, 1.0, (H, W)).astype(np.float32)
    ones = [np.ones((H // 4, W // 4), np.float32), np.ones((H // 2, W // 2), np.float32)]
    np.testing.assert_allclose(joint_confidence([*ones, c3]), c3, rtol=1e-6)
    # Constant coarse stages scale the final map by their product.
    c1, c2 = np.full((H // 4, W // 4), 0.5, np.float32), np.full((H // 2, W // 2), 0.8, np.float32)
    np.testing.assert_allclose(joint_confidence([c1, c2, c3]), 0.4 * c3, rtol=1e-5)
    # A stage-1 doubt over a block shows at the same place of the final map (x4), and nowhere far from it.
    c1 = np.ones((H // 4, W // 4), np.float32)
    c1[8:16, 10:20] = 0.05
    joint = joint_confidence([c1, ones[1], np.ones((H, W), np.float32)])
    assert joint.shape == (H, W)
    assert joint[34:62, 42:78].max() < 0.1, "the doubtful block is not flagged where it lies"
    far = np.ones((H, W), bool)
    far[24:72, 32:88] = False
    assert joint[far].min() > 0.99
    assert np.isnan(joint_confidence([np.full((H // 4, W // 4), np.nan, np.float32), *ones[1:], c3])).all()


def test_previews_draw_the_confidence_of_all_stages_not_only_the_last(tmp_path):
    """A stage-1 doubt (a textureless wall: the plane sweep has no minimum) darkens the preview's
    confidence panel even where stage 3, searching a thin volume, is sure."""
    depth, c3 = _ramp(2.0, 6.0), np.full((H, W), 0.95, np.float32)
    c1 = np.ones((H // 4, W // 4), np.float32)
    c1[:, : W // 8] = 0.05  # the left half of stage 1 is in doubt
    _output_scan(tmp_path, [depth], [c3], [_image()], coarse=[(c1, np.ones((H // 2, W // 2), np.float32))])
    render_scan_previews(tmp_path, [0])
    preview = cv2.imread(str(tmp_path / "preview" / "00000000.png"), cv2.IMREAD_UNCHANGED)
    conf_panel = _panels(preview)[3].astype(int)
    left, right = conf_panel[:, : W // 2 - 8].mean((0, 1)), conf_panel[:, W // 2 + 8:].mean((0, 1))
    confident = preview_image(_image(), depth, np.ones((H, W), np.float32), (2.0, 6.0))
    doubtful = preview_image(_image(), depth, np.zeros((H, W), np.float32), (2.0, 6.0))
    # Viridis: 0 is dark purple, 1 bright yellow; the left half is drawn near 0, the right near 0.95.
    assert np.abs(left - _panels(doubtful)[3].astype(int).mean((0, 1))).max() < 40
    assert np.abs(right - _panels(confident)[3].astype(int).mean((0, 1))).max() < 40
