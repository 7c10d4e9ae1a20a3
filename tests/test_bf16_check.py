"""Training checks, before it starts, that bf16 autocast gives each stage's 3D U-Net the gradients
fp32 gives, and trains a stage whose gradients it does not in fp32 (training/bf16_check.py)."""

import re

import torch
import torch.nn as nn

from ucsnet_deploy.models import UCSNet
from ucsnet_deploy.training import cli as train_cli
from ucsnet_deploy.training import train as train_mod
from ucsnet_deploy.training.bf16_check import stage_defects


class _WrongUnderAutocast:
    """A convolution with fp32's outputs everywhere, whose gradients are 4 times too large under
    autocast only: what a defective reduced-precision backward looks like from outside."""

    def forward(self, x):
        y = super().forward(x)
        return y + 3 * (y - y.detach()) if torch.is_autocast_enabled(x.device.type) else y


class _WrongConv3d(_WrongUnderAutocast, nn.Conv3d):
    pass


class _WrongConv2d(_WrongUnderAutocast, nn.Conv2d):
    pass


def _with_defect(model, stage, layer):
    getattr(model.cost_regularization[stage], layer).conv.__class__ = _WrongConv3d
    return model


def _kernel_defective() -> bool:
    """Whether this torch's bf16 Conv3d backward is wrong where stage 3's conv4 runs it (32
    channels, 2 planes deep), checked here directly, without the code under test."""
    torch.manual_seed(0)
    conv = nn.Conv3d(32, 32, 3, padding=1, bias=False)
    x, gy = torch.randn(1, 32, 2, 8, 16), torch.randn(1, 32, 2, 8, 16)
    conv(x).backward(gy)
    ref = conv.weight.grad.clone()
    for _ in range(3):
        conv.weight.grad = None
        with torch.autocast("cpu", dtype=torch.bfloat16):
            y = conv(x)
        y.float().backward(gy)
        err = (conv.weight.grad - ref).abs().max() / ref.abs().max()
        if not bool(err < 0.05):
            return True
    return False


def test_a_stage_whose_bf16_gradients_are_wrong_is_found_and_named():
    model = _with_defect(UCSNet(), 1, "conv2")
    found = stage_defects(model, stages=[0, 1])
    assert set(found) == {1}, found
    assert re.fullmatch(r"conv2\.conv's (weight|input) gradient off by (2\.9\d*|3(\.0\d*)?) of its largest value for an input of "
                        r"16 channels, 16 planes deep", found[1]), found[1]
    # The model itself is untouched: no gradient, the same batch-norm statistics as a fresh one.
    assert all(p.grad is None for p in model.parameters())
    fresh = UCSNet()
    for (k, a), b in zip(model.state_dict().items(), fresh.state_dict().values()):
        if not k.endswith(".weight") and not k.endswith(".bias"):
            assert torch.equal(a, b), k


def test_the_check_agrees_with_this_torchs_kernel_on_stage_3():
    defective = _kernel_defective()
    print(f"torch {torch.__version__}: bf16 Conv3d backward at 2 planes deep is "
          f"{'defective' if defective else 'sound'} on this CPU")
    found = stage_defects(UCSNet())
    assert (2 in found) == defective, found
    if defective:
        assert "conv4.conv's weight gradient" in found[2] and "32 channels, 2 planes deep" in found[2]
    # Stages 1 and 2 never run a volume 2 planes deep (64 and 32 planes, halved three times).
    assert not {0, 1} & set(found), found


def test_a_feature_network_whose_bf16_gradients_are_wrong_is_found_and_named():
    from ucsnet_deploy.training.bf16_check import feature_defect

    model = UCSNet()
    assert feature_defect(model) is None  # this torch's 2D convolutions are sound
    model.feature_extraction.conv1[0].conv.__class__ = _WrongConv2d
    found = feature_defect(model)
    assert found and re.fullmatch(r"conv1\.0\.conv's (weight|input) gradient off by (2\.9\d*|3(\.0\d*)?) of its "
                                  r"largest value for an input of 8 channels, 64x32", found), found


def _train(tmp_path, monkeypatch, *extra, feature=False):
    class Defective(train_mod.UCSNet):
        def __init__(self, *a, **k):
            super().__init__(*a, **k)
            _with_defect(self, 0, "conv0")
            if feature:
                self.feature_extraction.conv0[0].conv.__class__ = _WrongConv2d

    monkeypatch.setattr(train_mod, "UCSNet", Defective)
    out = tmp_path / "run"
    assert train_cli.main([str(out), "--steps", "1", "--steps-per-epoch", "1", "--scenes", "1", "--size", "64x64",
                           "--views", "3", "--threads", "1", "--val-scenes", "0", *extra]) == 0
    return torch.load(out / "last.ckpt", weights_only=True)["settings"]


def test_training_puts_a_stage_with_wrong_bf16_gradients_in_fp32_and_records_it(tmp_path, monkeypatch, capsys):
    settings = _train(tmp_path, monkeypatch, "--fp32-stages", "2")
    out = capsys.readouterr().out
    assert re.search(r"bf16 backward of stage 1's 3D U-Net is wrong on this machine \(conv0.conv's (weight|input) gradient off by (2\.9|3)", out), out
    assert "that network trains in fp32, as with --fp32-stages 1" in out
    assert "stage 2's" not in out  # asked for in fp32: not probed
    assert settings["bf16"] and 0 in settings["fp32_stages"] and 1 in settings["fp32_stages"]
    assert (2 in settings["fp32_stages"]) == _kernel_defective()


def test_training_in_fp32_probes_nothing(tmp_path, monkeypatch, capsys):
    settings = _train(tmp_path, monkeypatch, "--no-bf16")
    assert "bf16 backward" not in capsys.readouterr().out
    assert not settings["bf16"] and list(settings["fp32_stages"]) == []


def test_training_with_a_wrong_feature_network_turns_bf16_off_and_records_it(tmp_path, monkeypatch, capsys):
    settings = _train(tmp_path, monkeypatch, feature=True)
    out = capsys.readouterr().out
    assert "bf16 backward of the feature network is wrong on this machine (conv0.0.conv's" in out
    assert "the run trains in fp32, as with --no-bf16" in out and "3D U-Net" not in out
    assert not settings["bf16"]
