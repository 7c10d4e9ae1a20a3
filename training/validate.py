"""Validation of a checkpoint where training never looks: a held-out scene family and a real pair.

``ucs-train --validate CKPT [CKPT ...]`` prints, per checkpoint, the stage-wise table (median
relative error, fractions within 1/2/5 %) for

- the held-out rendered family (:data:`ucsnet_deploy.synth.world.HELD_OUT_FAMILIES`: scene
  composition, rig and photographs no training scene has), seeds from ``VAL_SEED_BASE``;
- the real Middlebury 2014 *Motorcycle* pair that scikit-image ships (never a texture, never
  trained on), as a 2-view scan, beside OpenCV SGBM's depth on the same pixels.

The pair is scored on two halves: ``dev`` (the upper rows: the one to look at while improving
training) and ``final`` (the lower rows: set aside for the final figure), on ``all`` pixels, and
on ``sgbm_filled``, the pixels where SGBM gives a disparity (elsewhere SGBM's holes count as
misses in its figures).

Convention (the real pair): the calibration is the one scikit-image documents for its
quarter-size images (f = 994.978 px, principal point (311.193, 254.877), the right camera's
principal point ``doffs`` = 31.086 px further right, baseline 193.001 mm), so depth
``z = f * baseline / (disparity + doffs)`` in mm, and the right camera is the left one moved by
the baseline along x. Relative depth error does not depend on that global scale. The images are
cropped (not resized) to a multiple of 32, which only shifts the principal points; the cams'
depth range is the one :func:`ucsnet_deploy.synth.scene.depth_range` gives the ground truth (as
for the rendered scans: a user states a scene's range in the cam files).
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import cv2
import numpy as np

from ucsnet_deploy.runtime.depth_scores import by_parallax, format_parallax_line, scores
from ucsnet_deploy.stereo.motorcycle import MOTORCYCLE, motorcycle_cameras  # scikit-image's calibration
from ucsnet_deploy.stereo.sgbm import sgbm_depth
from ucsnet_deploy.synth.seeds import VAL_SEED_BASE

from .data import make_sample

#: A pixel is textureless where the grey level's standard deviation over 7x7 pixels is below
#: this (of 255); "unflagged" errors are those above 5 % where the confidence (of all stages
#: together, as the previews draw it: runtime/confidence.py) is at least 0.5.
TEXTURELESS_STD = 3.0
CONFIDENT = 0.5
def motorcycle_pair(size=(736, 480)):
    """The real pair as a training-style sample plus what scoring needs.

    Returns ``(sample, extra)``: ``sample`` as :func:`ucsnet_deploy.training.data.make_sample`
    (left view first); ``extra`` holds ``left``, ``right`` (uint8 RGB crops), ``rows`` (the
    region masks ``dev``/``final``/``all`` (H, W) bool) and the calibration.
    """
    import skimage.data

    from ucsnet_deploy.synth.scene import depth_range

    left, right, disp = skimage.data.stereo_motorcycle()
    w, h = size
    y0, x0 = (left.shape[0] - h) // 2, (left.shape[1] - w) // 2
    crop = (slice(y0, y0 + h), slice(x0, x0 + w))
    left, right, disp = left[crop], right[crop], disp[crop]
    c = MOTORCYCLE
    with np.errstate(divide="ignore", invalid="ignore"):
        depth = np.where(np.isfinite(disp), c["f"] * c["baseline"] / (disp + c["doffs"]), 0.0).astype(np.float32)
    K0, K1 = motorcycle_cameras(x0, y0)
    E0, E1 = np.eye(4), np.eye(4)
    E1[0, 3] = -c["baseline"]
    d_min, interval = depth_range(depth)
    imgs = np.stack([left, right]).astype(np.float32).transpose(0, 3, 1, 2) / 255.0
    sample = make_sample(imgs, np.stack([K0, K1]), np.stack([E0, E1]), depth, d_min, interval)
    rows = np.arange(h)[:, None] < h // 2
    # "sgbm_filled": the pixels where SGBM gives a disparity, so that the model and SGBM are also
    # compared on exactly the same pixels (on the others, SGBM's holes count as misses).
    # SGBM searches the depth range the network searches (disparities from its far end to its near end).
    max_disparity = c["f"] * c["baseline"] / sample["depth_min"] - c["doffs"]
    min_disparity = c["f"] * c["baseline"] / sample["depth_max"] - c["doffs"]
    sgbm = sgbm_depth(left, right, c["f"], c["baseline"], c["doffs"], max_disparity, min_disparity)
    regions = {"dev": np.broadcast_to(rows, (h, w)), "final": np.broadcast_to(~rows, (h, w)),
               "all": np.ones((h, w), bool), "sgbm_filled": sgbm > 0}
    return sample, {"left": left, "right": right, "regions": regions, "sgbm": sgbm, **c}


def _rel(depth, gt):
    return np.abs(depth - gt) / gt


def textureless(image_rgb: np.ndarray) -> np.ndarray:
    """(H, W) bool: pixels whose 7x7 grey-level standard deviation is below TEXTURELESS_STD."""
    g = cv2.cvtColor(image_rgb, cv2.COLOR_RGB2GRAY).astype(np.float32)
    m = cv2.blur(g, (7, 7))
    var = cv2.blur(g * g, (7, 7)) - m * m
    return np.sqrt(np.maximum(var, 0)) < TEXTURELESS_STD


def run_model(model, sample):
    """Stage outputs of ``model`` on one sample: per stage ``(depth, confidence)`` numpy (h, w)."""
    import torch

    with torch.no_grad():
        t = lambda k: torch.from_numpy(np.asarray(sample[k])[None])
        outs = model(t("images"), t("intrinsics"), t("extrinsics"), torch.tensor([sample["depth_min"]]),
                     torch.tensor([sample["depth_max"]]))
    return [(o["depth"][0].float().numpy(), o["confidence"][0].float().numpy()) for o in outs]


def _at(gt, shape):
    return gt if gt.shape == shape else cv2.resize(gt, (shape[1], shape[0]), interpolation=cv2.INTER_NEAREST)


def stage_table(model, samples, masks=None, outputs=None) -> dict:
    """Scores per stage over ``samples`` (pixels with ground truth in the cams' range, and in
    ``masks[i]`` where given), and at stage 3 the textureless pixels' unflagged error rate.
    ``outputs``: the model's outputs on each sample (:func:`run_model`), where they are at hand
    (one sample scored under several masks); else the model is run on each."""
    from ucsnet_deploy.runtime.confidence import joint_confidence

    rel = [[], [], []]
    par = []  # stage 3's pixels' parallax, where every sample carries it
    with_parallax = all("parallax_2pct" in s for s in samples)
    flat_bad, flat_bad3, flat_n = 0, 0, 0
    for i, s in enumerate(samples):
        gt_full = s["depth_gt"]
        keep = (gt_full >= s["depth_min"]) & (gt_full <= s["depth_max"])
        if masks is not None:
            keep &= masks[i]
        outs = outputs[i] if outputs is not None else run_model(model, s)
        for k, (d, conf) in enumerate(outs):
            gt = _at(gt_full, d.shape)
            m = _at(keep.astype(np.uint8), d.shape).astype(bool)
            rel[k].append(_rel(d[m], gt[m]))
        d, conf = outs[2]
        if with_parallax:
            par.append(_at(s["parallax_2pct"], d.shape)[_at(keep.astype(np.uint8), d.shape).astype(bool)])
        joint = joint_confidence([c for _, c in outs])
        img = np.round(s["images"][0].transpose(1, 2, 0) * 255).astype(np.uint8)
        flat = textureless(img) & keep
        wrong = np.zeros_like(flat)
        wrong[flat] = _rel(d[flat], gt_full[flat]) > 0.05
        flat_bad += int((wrong & (joint >= CONFIDENT)).sum())
        flat_bad3 += int((wrong & (conf >= CONFIDENT)).sum())
        flat_n += int(flat.sum())
    table = {f"stage{k + 1}": scores(np.concatenate(r)) for k, r in enumerate(rel)}
    if with_parallax and samples:
        table["stage3_by_parallax"] = by_parallax(np.concatenate(rel[2]), np.concatenate(par))
    # Flagged by the confidence the previews draw (all stages together), and by stage 3's alone.
    table["textureless_unflagged_error_rate"] = flat_bad / max(flat_n, 1)
    table["textureless_unflagged_error_rate_stage3"] = flat_bad3 / max(flat_n, 1)
    return table


def held_out_samples(size, scenes: int, views: int = 3, families=None):
    """``scenes`` validation scenes (seeds from :data:`VAL_SEED_BASE`) of each of ``families``
    (default: the held-out ones, which training never draws)."""
    from ucsnet_deploy.common.errors import UcsError
    from ucsnet_deploy.synth.world import HELD_OUT_FAMILIES

    from .data import check_scene_views, world_validation_samples

    check_scene_views(views, "a held-out scene")
    if scenes < 1:
        raise UcsError(f"--val-scenes {scenes}: validation scores at least 1 held-out scene")
    return world_validation_samples(families or HELD_OUT_FAMILIES, range(VAL_SEED_BASE, VAL_SEED_BASE + scenes),
                                    *size, views, parallax=True)


def family_label(families) -> str:
    """How the tables name the rendered families scored: "held-out family" for the held-out ones
    (the default), else the families' names, those training draws marked so."""
    from ucsnet_deploy.synth.world import HELD_OUT_FAMILIES

    if not families or tuple(families) == tuple(HELD_OUT_FAMILIES):
        return "held-out family"
    return ", ".join(f if f in HELD_OUT_FAMILIES else f"{f} (trained on)" for f in families)


def demo_sample():
    """The demo's held-out scene (``synth.scene``, the demo's seed and size, all 5 views)."""
    from ucsnet_deploy.synth.seeds import HELD_OUT_SEED

    from .data import SyntheticSource

    return SyntheticSource([HELD_OUT_SEED], width=640, height=480, views=5).fixed_samples()


def validate_checkpoint(path, size=(320, 256), scenes: int = 6, pair_size=(736, 480), held=None, pair=None,
                        demo=None, views: int = 3, extra_pairs=(), model=None, families=None) -> dict:
    """The held-out family's, the real pair's and (where ``demo`` samples are given) the demo
    scene's tables for checkpoint ``path``, run with the settings it records (as ``ucs-export``
    exports it); ``model``: the network already loaded from ``path``."""
    from ucsnet_deploy.models import load_model
    from ucsnet_deploy.synth.world import HELD_OUT_FAMILIES

    if model is None:
        model = load_model(path)
    t0 = time.perf_counter()
    held = held if held is not None else held_out_samples(size, scenes, views, families)
    views_n, _, h, w = np.shape(held[0]["images"])  # what the samples are, whoever made them
    out = {"checkpoint": str(path), "planes": list(model.config.planes),
           "interval_scale": model.config.interval_scale, "held_out": stage_table(model, held),
           "held_out_protocol": {"size": [int(w), int(h)], "views": int(views_n), "scenes": len(held),
                                 "families": list(families or HELD_OUT_FAMILIES)}}
    sample, extra = pair if pair is not None else motorcycle_pair(pair_size)
    # One run of the network on the pair (18 s at 736x480 on two cores), scored in each region.
    outs = [run_model(model, sample)]
    out["real_pair"] = {name: stage_table(model, [sample], [m], outs) for name, m in extra["regions"].items()}
    if demo:
        out["demo_scene"] = stage_table(model, demo)
    if extra_pairs:
        out["pairs"] = {name: {**stage_table(model, [s]), "sgbm": sg} for name, s, sg in extra_pairs}
    out["seconds"] = time.perf_counter() - t0
    return out


def sgbm_table(pair) -> dict:
    """SGBM's scores on the pair's regions: every ground-truth pixel (no disparity = a miss) and
    SGBM's own valid pixels."""
    sample, extra = pair
    gt, d = sample["depth_gt"], extra["sgbm"]
    out = {}
    for name, m in extra["regions"].items():
        keep = m & (gt > 0)
        rel = np.where(d[keep] > 0, _rel(d[keep], gt[keep]), np.inf)
        out[name] = {"all_gt_pixels": scores(rel), "sgbm_valid": scores(rel[np.isfinite(rel)])}
    return out


def format_tables(result: dict, sgbm: dict) -> str:
    run_with = (f", planes {','.join(map(str, result['planes']))}, lambda {result['interval_scale']:g}"
                if "interval_scale" in result else "")
    lines = [f"checkpoint {result['checkpoint']} (scored in {result['seconds']:.0f} s{run_with})"]
    head = f"  {'set':<22}{'stage':<8}{'median rel':>11}{'<1%':>8}{'<2%':>8}{'<5%':>8}"
    lines.append(head)

    def row(name, stage, s):
        return (f"  {name:<22}{stage:<8}{s['median_rel'] * 100:>10.2f}%{s['within_1pct']:>8.1%}"
                f"{s['within_2pct']:>8.1%}{s['within_5pct']:>8.1%}")
    proto = result["held_out_protocol"]
    label = family_label(proto.get("families"))
    lines.append(f"  {label}: {proto['scenes']} scenes at {proto['size'][0]}x{proto['size'][1]}, "
                 f"{proto['views']} views each")
    for k in ("stage1", "stage2", "stage3"):
        lines.append(row(label if len(label) <= 21 else "rendered families", k, result["held_out"][k]))
    if "stage3_by_parallax" in result["held_out"]:
        short = ("held-out" if label == "held-out family" else label.split(" (")[0] if "," not in label
                 else "rendered families")
        lines.append(f"  {short} stage 3 by parallax (pixels a 2 % depth change moves in the best source "
                     "that sees the point): share of pixels, within 2 %")
        lines.append("    " + format_parallax_line(result["held_out"]["stage3_by_parallax"]))
    for region, table in result["real_pair"].items():
        for k in ("stage1", "stage2", "stage3"):
            lines.append(row(f"real pair {region}", k, table[k]))
        lines.append(row(f"  SGBM {region}", "", sgbm[region]["all_gt_pixels"]))
    for name, table in result.get("pairs", {}).items():
        for k in ("stage1", "stage2", "stage3"):
            lines.append(row(f"pair {name}"[:21], k, table[k]))
        lines.append(row("  SGBM (holes: misses)", "", table["sgbm"]["all_gt_pixels"]))
    if "demo_scene" in result:
        for k in ("stage1", "stage2", "stage3"):
            lines.append(row("demo scene (planes)", k, result["demo_scene"][k]))
    lines.append(f"  textureless pixels confidently wrong (>5 %, conf >= {CONFIDENT}): held-out "
                 f"{result['held_out']['textureless_unflagged_error_rate']:.1%}, real pair "
                 f"{result['real_pair']['all']['textureless_unflagged_error_rate']:.1%}")
    return "\n".join(lines)


def pair_samples(folders, downscale: int = 1) -> list:
    """``[(name, sample, sgbm record)]`` of rectified pairs in the Middlebury layout
    (:func:`ucsnet_deploy.stereo.convert.load_pair`, as ``ucs-stereo`` reads them), each with its
    ground truth (refused without one) and OpenCV SGBM's scores on it."""
    from ucsnet_deploy.common.errors import UcsError
    from ucsnet_deploy.stereo.convert import load_pair, pair_sgbm

    out = []
    for folder in folders:
        pair = load_pair(folder, downscale)
        if pair.depth is None:
            raise UcsError(f"--pair {folder}: no ground truth (disp0.pfm or disp0GT.pfm) to score against")
        imgs = np.stack(pair.images).astype(np.float32).transpose(0, 3, 1, 2) / 255.0
        sample = make_sample(imgs, np.stack(pair.K), np.stack(pair.E), pair.depth, pair.d_min, pair.interval)
        out.append((Path(folder).resolve().name, sample, pair_sgbm(pair)[1]))
    return out


def main_validate(checkpoints, size=(320, 256), scenes=6, out_json=None, log=print, demo=True, views=3,
                  pairs=(), pair_downscale: int = 1, families=None) -> list:
    """Validate every checkpoint of ``checkpoints`` (:func:`validate_checkpoint`) on the same
    samples. What a user can get wrong is refused before anything is rendered: ``views`` and
    ``scenes`` out of range, a checkpoint that cannot be loaded (each is read and checked first),
    a ``pairs`` folder."""
    from ucsnet_deploy.common.errors import UcsError
    from ucsnet_deploy.models import load_model

    from .data import check_scene_views

    check_scene_views(views, "a held-out scene")
    if scenes < 1:
        raise UcsError(f"--val-scenes {scenes}: --validate scores at least 1 held-out scene (of each held-out "
                       "family); give --val-scenes 1 or more")
    models = [load_model(ckpt) for ckpt in checkpoints]  # a bad last one found now, not after the rendering
    extra_pairs = pair_samples(pairs, pair_downscale)  # a folder a user got wrong, before any rendering
    held = held_out_samples(size, scenes, views, families)
    pair = motorcycle_pair()
    sgbm = sgbm_table(pair)
    demo = demo_sample() if demo else None
    results = []
    for ckpt, model in zip(checkpoints, models):
        r = validate_checkpoint(ckpt, size, scenes, held=held, pair=pair, demo=demo, extra_pairs=extra_pairs,
                                model=model, families=families)
        r["sgbm"] = sgbm
        results.append(r)
        log(format_tables(r, sgbm))
    if out_json:
        from ucsnet_deploy.common.fsutil import write_text_atomic

        write_text_atomic(out_json, json.dumps(results, indent=1))
    return results

