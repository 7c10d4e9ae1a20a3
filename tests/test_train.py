"""ucs-train: the published schedule and loss, checkpoints in the official format, resuming,
and a DTU tree with missing files refused before training starts."""

import numpy as np
import pytest
import torch

from ucsnet_deploy.models import load_model
from ucsnet_deploy.formats.base import Camera
from ucsnet_deploy.formats.mvsnet import write_cam, write_pair
from ucsnet_deploy.formats.pfm import write_pfm
from ucsnet_deploy.training import cli as train_cli
from ucsnet_deploy.training.train import STAGE_WEIGHTS, TrainSettings, learning_rate, stage_loss


def test_learning_rate_warms_up_from_a_third_and_halves_three_times():
    s = TrainSettings(steps=1600, batch=16, warmup=500)
    assert learning_rate(0, s) == pytest.approx(0.0016 / 3)
    assert learning_rate(499, s) < 0.0016 < learning_rate(499, s) * 1.01
    assert learning_rate(600, s) == pytest.approx(0.0016)
    # Halved after 10/16, 12/16 and 14/16 of the run, as after epochs 10, 12, 14 of 16.
    assert learning_rate(1000, s) == pytest.approx(0.0008)
    assert learning_rate(1200, s) == pytest.approx(0.0004)
    assert learning_rate(1599, s) == pytest.approx(0.0002)
    assert TrainSettings(batch=2).lr == pytest.approx(0.0016 * 2 / 16)


def test_loss_weights_stages_and_ignores_ground_truth_outside_the_range():
    gt = torch.full((1, 8, 8), 10.0)
    gt[0, :, :4] = 100.0  # outside [d_min, d_max]: ignored
    outs = [{"depth": torch.full((1, 8 // s, 8 // s), 12.0)} for s in (4, 2, 1)]
    loss, per_stage = stage_loss(outs, gt, torch.tensor([5.0]), torch.tensor([20.0]))
    # smooth L1 of an error of 2 is 1.5 at every counted pixel of every stage.
    assert per_stage == pytest.approx([1.5, 1.5, 1.5])
    assert float(loss) == pytest.approx(1.5 * sum(STAGE_WEIGHTS))


def test_train_writes_official_checkpoints_and_resumes(tmp_path, capsys):
    out = tmp_path / "run"
    args = [str(out), "--steps", "2", "--steps-per-epoch", "1", "--scenes", "2", "--val-scenes", "1",
            "--size", "64x64", "--views", "3", "--threads", "1"]
    assert train_cli.main(args) == 0
    ckpt = out / "last.ckpt"
    obj = torch.load(ckpt, weights_only=True)
    assert {"epoch", "model", "optimizer"} <= set(obj) and obj["step"] == 2
    assert [h["step"] for h in obj["history"]] == [1, 2]
    assert all("median_rel" in h["val"] for h in obj["history"])
    load_model(ckpt)  # strict official-format load
    before = {k: v.clone() for k, v in obj["model"].items()}
    assert train_cli.main([*args[:2], "4", *args[3:], "--resume", str(ckpt)]) == 0
    again = torch.load(ckpt, weights_only=True)
    assert again["step"] == 4 and [h["step"] for h in again["history"]] == [1, 2, 3, 4]
    assert any(not torch.equal(before[k], again["model"][k]) for k in before)


def _dtu_tree(root, drop=None):
    """A minimal DTU training tree (Cameras/, Rectified/, Depths/) for views 0-2 of scan 1."""
    cams = root / "Cameras" / "train"
    K = np.array([[50.0, 0, 20], [0, 50.0, 16], [0, 0, 1]])
    for v in range(3):
        E = np.eye(4)
        E[0, 3] = -10.0 * v
        write_cam(cams / f"{v:08d}_cam.txt", Camera(E, K, 425.0, 2.5))
    write_pair(root / "Cameras" / "pair.txt", [(v, [(s, 1.0) for s in range(3) if s != v]) for v in range(3)])
    import cv2

    for v in range(3):
        img_dir = root / "Rectified" / "scan1_train"
        img_dir.mkdir(parents=True, exist_ok=True)
        cv2.imwrite(str(img_dir / f"rect_{v + 1:03d}_3_r5000.png"), np.full((128, 160, 3), 100, np.uint8))
        write_pfm(root / "Depths" / "scan1_train" / f"depth_map_{v:04d}.pfm", np.full((128, 160), 500.0, np.float32))
    if drop:
        (root / drop).unlink()


@pytest.mark.parametrize("drop", ["Depths/scan1_train/depth_map_0001.pfm", "Cameras/train/00000002_cam.txt"])
def test_dtu_tree_with_a_missing_file_names_it_and_trains_nothing(tmp_path, capsys, drop):
    _dtu_tree(tmp_path / "dtu", drop=drop)
    out = tmp_path / "run"
    assert train_cli.main([str(out), "--dtu", str(tmp_path / "dtu"), "--steps", "1"]) != 0
    err = capsys.readouterr().err
    assert drop.split("/")[-1] in err and "Traceback" not in err
    assert not (out / "last.ckpt").exists()


def test_dtu_samples_scale_quarter_resolution_intrinsics_to_the_images(tmp_path):
    from ucsnet_deploy.training.data import DtuSource

    _dtu_tree(tmp_path / "dtu")
    src = DtuSource(tmp_path / "dtu", views=3)
    s = src.sample(np.random.default_rng(0), 1)[0]
    assert s["images"].shape == (3, 3, 128, 160) and s["depth_gt"].shape == (128, 160)
    assert s["intrinsics"][0][0, 0] == pytest.approx(200.0) and s["intrinsics"][0][2, 2] == 1.0
    assert s["depth_max"] == pytest.approx(425.0 + 1.06 * 191.5 * 2.5)


def _nan_gradient_net(monkeypatch, bad_calls, bad=float("nan"), param=0):
    """UCS-Net whose ``param``-th parameter's gradient is ``bad`` (NaN unless given) on the backward
    passes in ``bad_calls``."""
    from ucsnet_deploy.training import train as train_mod

    calls = {"n": 0}

    class Flaky(train_mod.UCSNet):
        def __init__(self, *a, **k):
            super().__init__(*a, **k)

            def hook(g):
                calls["n"] += 1
                return torch.full_like(g, bad) if calls["n"] in bad_calls else g
            list(self.parameters())[param].register_hook(hook)
    monkeypatch.setattr(train_mod, "UCSNet", Flaky)
    return calls


def test_a_non_finite_gradient_skips_the_update_and_training_goes_on(tmp_path, monkeypatch, capsys):
    calls = _nan_gradient_net(monkeypatch, bad_calls={2})
    out = tmp_path / "run"
    assert train_cli.main([str(out), "--steps", "3", "--steps-per-epoch", "3", "--scenes", "2", "--size", "64x64",
                           "--views", "3", "--threads", "1", "--val-scenes", "0"]) == 0
    assert calls["n"] == 4  # three updates, one retried
    obj = torch.load(out / "last.ckpt", weights_only=True)
    assert obj["step"] == 3 and obj["history"][-1]["skipped_updates"] == 1
    assert all(torch.isfinite(v).all() for v in obj["model"].values() if v.is_floating_point())
    assert "step 2: non-finite loss or gradient (or one above 1e+06), update skipped" in capsys.readouterr().out
    load_model(out / "last.ckpt")


@pytest.mark.parametrize("bad", [1e20, -3e8])
def test_a_finite_but_absurd_gradient_skips_the_update_so_the_checkpoint_resumes(tmp_path, monkeypatch, capsys, bad):
    """A finite gradient whose square overflows float32 (1e20: what garbage from a kernel looks like)
    passes an isfinite check, yet Adam would make its exp_avg_sq infinite and every later checkpoint
    one that --resume refuses; one beyond what a checkpoint's moments may hold (3e8: exp_avg_sq
    1e-3 * 9e16) likewise. Such an update is skipped like a NaN one, and the run resumes from its
    checkpoint. (A stage-3 U-Net weight, as in the CI run where this was seen.)"""
    from ucsnet_deploy.models import UCSNet

    names = [n for n, _ in UCSNet().named_parameters()]
    param = names.index("cost_regularization.2.conv4.conv.weight")
    calls = _nan_gradient_net(monkeypatch, bad_calls={1}, bad=bad, param=param)
    out = tmp_path / "run"
    args = ["--steps-per-epoch", "1", "--scenes", "2", "--size", "64x64", "--views", "3", "--threads", "1",
            "--val-scenes", "0"]
    assert train_cli.main([str(out), "--steps", "2", *args]) == 0
    assert calls["n"] == 3  # two updates, the first retried
    assert "step 1: non-finite loss or gradient (or one above 1e+06), update skipped" in capsys.readouterr().out
    state = torch.load(out / "last.ckpt", weights_only=True)["optimizer"]["state"][param]
    assert torch.isfinite(state["exp_avg_sq"]).all() and float(state["exp_avg_sq"].max()) < 1e12
    assert train_cli.main([str(out), "--steps", "3", *args, "--resume", str(out / "last.ckpt")]) == 0, \
        capsys.readouterr().err
    assert torch.load(out / "last.ckpt", weights_only=True)["step"] == 3


def test_training_that_keeps_failing_stops_with_a_message_and_no_nan_checkpoint(tmp_path, monkeypatch, capsys):
    _nan_gradient_net(monkeypatch, bad_calls=set(range(1, 100)))
    out = tmp_path / "run"
    assert train_cli.main([str(out), "--steps", "3", "--steps-per-epoch", "1", "--scenes", "2", "--size", "64x64",
                           "--views", "3", "--threads", "1", "--val-scenes", "0"]) == 2
    err = capsys.readouterr().err
    assert "step 1: 5 updates in a row had a non-finite loss or gradient (or one above 1e+06)" in err and "Traceback" not in err
    assert "no checkpoint was written" in err
    assert not (out / "last.ckpt").exists()


#: A child that trains and signals itself during its third step (in a process of its own, so that
#: the signal meets nothing the rest of the suite left in this one).
_SIGNAL_CHILD = """
import os, signal, sys
from ucsnet_deploy.training import cli, data
# What the run must put back: Python's own handler, or what this process was started with (a
# shell starts a background job with SIGINT ignored, and its children inherit that).
found = signal.getsignal(signal.SIGINT)
real = data.SyntheticSource.sample
sent = [0]
def sample(self, rng, batch):
    sent[0] += 1
    if sent[0] == 3:  # during the third step, after two were done
        os.kill(os.getpid(), getattr(signal, sys.argv[1]))
    return real(self, rng, batch)
data.SyntheticSource.sample = sample
rc = cli.main(sys.argv[2:])
print("samples", sent[0], "handler restored", signal.getsignal(signal.SIGINT) is found, "found", found)
sys.exit(rc)
"""


@pytest.mark.parametrize("signame", ["SIGINT", "SIGTERM"])
def test_a_stop_signal_keeps_the_steps_since_the_last_epoch(tmp_path, signame):
    """Ctrl-C or a time limit's signal during training: the step in hand finishes, the steps
    since the last epoch are saved (last.ckpt and, kept, step{N}.ckpt), and the run exits 130."""
    import subprocess
    import sys

    out = tmp_path / "run"
    proc = subprocess.run([sys.executable, "-c", _SIGNAL_CHILD, signame, str(out), "--steps", "50",
                           "--steps-per-epoch", "20", "--scenes", "2", "--size", "64x64", "--views", "3",
                           "--threads", "1", "--val-scenes", "0", "--keep-checkpoints", "--no-bf16"],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 130, proc.stderr[-2000:]
    obj = torch.load(out / "last.ckpt", weights_only=True)
    assert obj["step"] == 3  # the step in hand was finished and saved
    assert "samples 3 " in proc.stdout and "handler restored True" in proc.stdout  # no other step begun
    assert (out / "step3.ckpt").is_file() and f"stopped ({signame}) at step 3" in proc.stdout + proc.stderr
    load_model(out / "last.ckpt")
