"""Validation scores per parallax bin: how far a 2 % depth change moves a point in the best
source that sees it (training/data.py parallax_2pct), and the held-out table's breakdown by it
(training/validate.py). Expected values come from the rectified-pair formula, not the code."""

import json
from types import SimpleNamespace

import numpy as np
import pytest
import torch

from ucsnet_deploy.training.data import parallax_2pct
from ucsnet_deploy.runtime.depth_scores import PARALLAX_BINS, by_parallax
from ucsnet_deploy.training.validate import format_tables, stage_table

H, W, F = 24, 40, 50.0


def _K():
    return np.array([[F, 0, W / 2], [0, F, H / 2], [0, 0, 1]], np.float64)


def _moved(dx):
    """World-to-camera of a camera whose centre is at x = dx (same orientation as the reference)."""
    E = np.eye(4)
    E[0, 3] = -dx
    return E


def _scene(depths, centres):
    return SimpleNamespace(intrinsics=np.stack([_K()] * len(depths)), depths=np.stack(depths),
                           extrinsics=np.stack([_moved(c) for c in centres]))


def test_a_rectified_pair_moves_each_point_by_the_disparity_change_of_two_percent():
    Z, b = 1000.0, 40.0
    plane = np.full((H, W), Z)
    p = parallax_2pct(_scene([plane, plane], [0.0, b]), 0, [1])
    expected = F * b / Z * (1 - 1 / 1.02)  # disparity at Z minus disparity at 1.02 Z
    disparity = F * b / Z  # 2 px: the source sees the point 2 px to the left
    u = np.arange(W)
    seen_cols = u - disparity > -0.5
    assert np.allclose(p[:, seen_cols], expected, rtol=1e-9)
    assert np.all(p[:, ~seen_cols] == 0) and (~seen_cols).sum() == 2  # outside the source image


def test_a_point_the_source_sees_something_nearer_at_is_unseen_and_the_best_source_counts():
    Z, b = 1000.0, 40.0
    plane = np.full((H, W), Z)
    occluder = plane.copy()
    occluder[:, 10:20] = Z / 2  # the first source sees a nearer surface there
    p = parallax_2pct(_scene([plane, occluder, plane], [0.0, b, -3 * b]), 0, [1])
    assert np.all(p[:, 12:22] == 0)  # columns u whose match u - 2 falls on the occluder
    assert np.allclose(p[:, 25:30], F * b / Z * (1 - 1 / 1.02))
    # With a second source three times as far on the other side, it is the one that counts.
    both = parallax_2pct(_scene([plane, occluder, plane], [0.0, b, -3 * b]), 0, [1, 2])
    assert np.allclose(both[:, 12:22], 3 * F * b / Z * (1 - 1 / 1.02))
    # No depth at the reference pixel (background): unseen, not a huge parallax.
    hole = plane.copy()
    hole[3, 7] = 0
    assert parallax_2pct(_scene([hole, plane], [0.0, b]), 0, [1])[3, 7] == 0


def test_the_bins_partition_the_pixels_and_score_each_alone():
    parallax = np.array([0, 0, 0.1, 0.3, 0.3, 0.7, 1.5, 3.0, 0.25, 2.0])
    rel = np.array([0.5, 0.0, 0.03, 0.01, 0.04, 0.0, 0.019, 0.021, 0.0, 0.0])
    table = by_parallax(rel, parallax)
    assert list(table) == ["unseen", "0-0.25 px", "0.25-0.5 px", "0.5-1 px", "1-2 px", ">= 2 px"]
    assert sum(b["pixels"] for b in table.values()) == rel.size
    assert sum(b["share"] for b in table.values()) == pytest.approx(1.0)
    assert table["unseen"]["pixels"] == 2 and table["unseen"]["within_2pct"] == 0.5
    assert table["0-0.25 px"]["pixels"] == 1 and table["0-0.25 px"]["within_2pct"] == 0.0
    # 0.25 belongs to the bin it opens, 2.0 likewise.
    assert table["0.25-0.5 px"]["pixels"] == 3 and table["0.25-0.5 px"]["within_2pct"] == pytest.approx(2 / 3)
    assert table["1-2 px"]["pixels"] == 1 and table["1-2 px"]["within_2pct"] == 1.0
    assert table[">= 2 px"]["pixels"] == 2 and table[">= 2 px"]["within_2pct"] == 0.5
    assert len(PARALLAX_BINS) + 1 == len(table)


class _Offset(torch.nn.Module):
    """Stands in for the network: stage 3 returns the ground truth 1 % too far on the left half of
    the image and 5 % too far on the right half (stages 1 and 2 the same, downsampled)."""

    def __init__(self, gt):
        super().__init__()
        self.gt = torch.from_numpy(gt)

    def forward(self, images, K, E, dmin, dmax):
        d = self.gt.clone()
        d[:, : W // 2] *= 1.01
        d[:, W // 2:] *= 1.05
        outs = []
        for s in (4, 2, 1):
            x = d[::s, ::s][None]
            outs.append({"depth": x, "confidence": torch.ones_like(x)})
        return outs


def test_the_held_out_table_breaks_stage_three_down_by_parallax_and_prints_it():
    gt = np.full((H, W), 1000.0, np.float32)
    parallax = np.zeros((H, W), np.float32)
    parallax[:, : W // 2] = 1.5   # the left half is well seen ...
    parallax[:, W // 2:] = 0.1    # ... the right half barely
    parallax[:2] = 0              # two rows no source sees
    sample = {"images": np.full((3, 3, H, W), 0.5, np.float32), "intrinsics": np.stack([_K()] * 3).astype(np.float32),
              "extrinsics": np.stack([_moved(c) for c in (0, 40, -40)]).astype(np.float32), "depth_gt": gt,
              "depth_min": 500.0, "depth_max": 2000.0, "parallax_2pct": parallax}
    table = stage_table(_Offset(gt), [sample])
    bins = table["stage3_by_parallax"]
    assert sum(b["pixels"] for b in bins.values()) == table["stage3"]["pixels"] == H * W
    assert bins["1-2 px"]["within_2pct"] == 1.0 and bins["0-0.25 px"]["within_2pct"] == 0.0
    assert bins["unseen"]["pixels"] == 2 * W and bins["unseen"]["within_2pct"] == 0.5
    assert bins["1-2 px"]["share"] == pytest.approx((H - 2) * (W // 2) / (H * W))
    # Samples without it (the real pair) have no breakdown, and the table still prints.
    del sample["parallax_2pct"]
    assert "stage3_by_parallax" not in stage_table(_Offset(gt), [sample])
    result = {"checkpoint": "c", "seconds": 1.0, "held_out": table, "demo_scene": table,
              "held_out_protocol": {"size": [W, H], "views": 3, "scenes": 1}, "real_pair": {"all": table}}
    text = format_tables(result, {"all": {"all_gt_pixels": table["stage3"]}})
    assert "by parallax" in text and "1-2 px 45.8%: 100.0%" in text and ">= 2 px: none" in text


# --------------------------------------------------------------------------------------------
# ucs-eval --gt SCAN: the same breakdown for any run whose ground-truth scan has cams


def _eval_scene(tmp_path, occlude=False, run_step=1):
    """A scan of a fronto-parallel plane at Z = 1000 seen by the reference and two sources (centres
    x = +400 and -600: disparities 20 and -30 px), the second's ground truth optionally nearer
    over its columns 30-34 (it sees an occluder there), and a run whose stage-3 depth is 1 % off
    on the left half and 5 % on the right. Returns the scan, the run and the first source's
    parallax for 2 % (50 * 400 / 1000 * (1 - 1 / 1.02) = 0.392 px; the second's is 1.5 x)."""
    import cv2

    from ucsnet_deploy.formats.base import Camera
    from ucsnet_deploy.formats.mvsnet import write_cam, write_pair
    from ucsnet_deploy.formats.pfm import write_pfm

    Z, b = 1000.0, 400.0
    scan, run = tmp_path / "scan", tmp_path / "run" / "scan"
    (scan / "images").mkdir(parents=True)
    (scan / "cams").mkdir()
    for i, centre in enumerate((0.0, b, -1.5 * b)):
        cv2.imwrite(str(scan / "images" / f"{i:08d}.png"), np.zeros((H, W, 3), np.uint8))
        write_cam(scan / "cams" / f"{i:08d}_cam.txt", Camera(_moved(centre), _K(), 500.0, 5.0))
        gt = np.full((H, W), Z, np.float32)
        if occlude and i == 2:
            gt[:, 30:35] = Z / 2
        write_pfm(scan / "depth_gt" / f"{i:08d}.pfm", gt)
    write_pair(scan / "pair.txt", [(0, [(1, 1.0), (2, 1.0)])])
    d = np.full((H, W), Z, np.float32)
    d[:, : W // 2] *= 1.01
    d[:, W // 2:] *= 1.05
    for suffix, s in (("_stage1", 4), ("_stage2", 2), ("", 1)):
        s *= run_step  # run_step 2: a run at half the images' size (ucs-run --max-size)
        write_pfm(run / "depth" / f"00000000{suffix}.pfm", np.ascontiguousarray(d[::s, ::s]))
        write_pfm(run / "interval" / f"00000000{suffix}.pfm", np.ones((H // s, W // s), np.float32))
    (run / "report.json").write_text(json.dumps({"views": [{"id": 0, "sources": [1, 2]}]}))
    return scan, run, F * b / Z * (1 - 1 / 1.02)


def test_ucs_eval_breaks_stage_three_down_by_parallax_with_the_runs_sources(tmp_path, capsys):
    from ucsnet_deploy.runtime import eval_cli
    from ucsnet_deploy.runtime.evaluate import evaluate_run

    scan, run, one = _eval_scene(tmp_path)
    assert 0.25 < one < 0.5 < 1.5 * one < 1
    bins = evaluate_run(run, scan)["stage3_by_parallax"]
    # Source 1 sees column u at u - 20 (columns 20-39), source 2 at u + 30 (columns 0-9);
    # columns 10-19 neither. The left half is 1 % off, the right half 5 %.
    assert bins["unseen"]["pixels"] == 10 * H and bins["unseen"]["within_2pct"] == 1.0
    assert bins["0.25-0.5 px"]["pixels"] == 20 * H and bins["0.25-0.5 px"]["within_2pct"] == 0.0
    assert bins["0.5-1 px"]["pixels"] == 10 * H and bins["0.5-1 px"]["within_2pct"] == 1.0
    assert bins["0.5-1 px"]["share"] == pytest.approx(0.25)
    assert eval_cli.main([str(run), "--gt", str(scan), "--json", str(tmp_path / "e.json")]) == 0
    assert "0.5-1 px 25.0%: 100.0%" in capsys.readouterr().out
    assert json.loads((tmp_path / "e.json").read_text())["stage3_by_parallax"] == bins


def test_a_source_seeing_an_occluder_does_not_count_and_a_plain_folder_gives_no_breakdown(tmp_path):
    from ucsnet_deploy.runtime.evaluate import evaluate_run

    scan, run, one = _eval_scene(tmp_path, occlude=True)
    bins = evaluate_run(run, scan)["stage3_by_parallax"]
    # Columns 0-4 land on source 2's occluder (u + 30 in 30-34): unseen now.
    assert bins["unseen"]["pixels"] == 15 * H and bins["0.5-1 px"]["pixels"] == 5 * H
    plain = evaluate_run(run, scan / "depth_gt")
    assert "stage3_by_parallax" not in plain and "cams" in plain["stage3_by_parallax_missing"]


def test_parallax_is_counted_in_the_runs_pixels_where_the_run_is_smaller_than_the_images(tmp_path):
    from ucsnet_deploy.runtime.evaluate import evaluate_run

    scan, run, one = _eval_scene(tmp_path, run_step=2)  # the network matched at half the size
    bins = evaluate_run(run, scan)["stage3_by_parallax"]
    # Half the pixels of motion: 0.196 px (source 1, run columns 10-19) and 0.294 px (source 2,
    # run columns 0-4); run columns 5-9 unseen; 12 rows at half size.
    assert bins["0-0.25 px"]["pixels"] == 10 * 12 and bins["0.25-0.5 px"]["pixels"] == 5 * 12
    assert bins["unseen"]["pixels"] == 5 * 12 and bins["0.5-1 px"]["pixels"] == 0


class _Counted(_Offset):
    calls = 0

    def forward(self, *args):
        type(self).calls += 1
        return super().forward(*args)


def test_the_real_pair_is_run_once_and_scored_in_each_region_as_alone():
    """validate_checkpoint runs the network once on the real pair (not once per region: 18 s
    apiece at 736x480 on two cores) and each region's table is what scoring it alone gives."""
    from ucsnet_deploy.training.validate import validate_checkpoint

    gt = np.full((H, W), 1000.0, np.float32)
    gt[:, W // 4: W // 2] = 1300.0  # another depth in part of the left half, so the regions differ
    sample = {"images": np.full((2, 3, H, W), 0.5, np.float32), "intrinsics": np.stack([_K()] * 2).astype(np.float32),
              "extrinsics": np.stack([_moved(c) for c in (0, 40)]).astype(np.float32), "depth_gt": gt,
              "depth_min": 500.0, "depth_max": 2000.0}
    cols = np.arange(W)[None, :] < W // 2
    regions = {"left": np.broadcast_to(cols, (H, W)), "right": np.broadcast_to(~cols, (H, W)),
               "all": np.ones((H, W), bool)}
    model = _Counted(gt)
    model.config = SimpleNamespace(planes=[64, 32, 8], interval_scale=1.5)
    _Counted.calls = 0
    result = validate_checkpoint("fake.ckpt", held=[sample], pair=(sample, {"regions": regions}), model=model)
    assert _Counted.calls == 2, "once for the held-out sample, once for the pair"
    for name, mask in regions.items():
        assert result["real_pair"][name] == stage_table(_Offset(gt), [sample], [mask]), name
    # The regions' tables are not one table: left is 1 % off everywhere, right 5 %.
    assert result["real_pair"]["left"]["stage3"]["within_2pct"] == 1.0
    assert result["real_pair"]["right"]["stage3"]["within_2pct"] == 0.0
