"""Shared fixtures: a checkpoint whose plane probabilities are peaked, and its export.

Random-init UCS-Net weights give nearly uniform plane probabilities, and on those any export
matches PyTorch trivially (every depth is the middle of the range). ``peaked_checkpoint``
rescales the networks so that each stage commits to a few planes, which makes the depth
sensitive to every mistake in the logits, the hypotheses or the warp.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

#: Scale of each stage's ``prob`` convolution: enough for a median max-probability well above
#: uniform at 64, 32 and 8 planes (stage 1's logits vary least along D, so it needs the most).
PEAK_FACTORS = (100.0, 40.0, 20.0)


#: Most worker processes ``pytest -n auto`` starts (each holds torch, onnxruntime and OpenVINO:
#: 1-3 GB), whatever the number of cores.
MAX_WORKERS = 4


def pytest_xdist_auto_num_workers(config):
    """``-n auto``: a worker per core this process may run on and one more, at most
    :data:`MAX_WORKERS`. With a worker per core the cores stood idle for an eighth of the suite
    (measured here on two cores: about 2950 s of CPU in 1703 s): tests wait on the processes they
    start (a tool's start, Ray's, Chromium's), on files and on signals, and the extra worker's
    tests run meanwhile (the next run, with a worker more: 95 % of both cores, 1298 s)."""
    from ucsnet_deploy.common.versions import usable_cores

    return max(1, min(MAX_WORKERS, usable_cores() + 1))


#: The modules that take longest (minutes each on a 2-core machine: exports, kill fuzzing, COLMAP's
#: structure from motion, runs at several sizes), longest first. They are collected first, so that
#: ``--dist loadfile`` hands them out before the many short ones, which then fill the workers' ends.
#: The first two build the two exports everything else shares (the seeded weights', the bundled
#: weights'), so that neither worker starts by waiting for the other's.
SLOW_MODULES = ("test_kill_fuzz", "test_run_sizes", "test_export_reproducible", "test_export", "test_colmap_sfm",
                "test_colmap_turned", "test_colmap_sizes", "test_turned_sources", "test_stereo", "test_run_mixing",
                "test_api", "test_ray", "test_runtime", "test_node", "test_trained", "test_bench", "test_export_parallel")


def pytest_collection_modifyitems(config, items):
    rank = {name: i for i, name in enumerate(SLOW_MODULES)}
    items.sort(key=lambda item: rank.get(item.path.stem, len(rank)))  # stable: each module's order kept


def shared_dir() -> Path:
    """The project's ``shared/`` folder (beside the repository), or ``$UCSNET_SHARED``."""
    env = os.environ.get("UCSNET_SHARED")
    return Path(env) if env else Path(__file__).resolve().parents[2] / "shared"


#: A copy of the spec's key list, so that a clone without ``shared/`` beside it still tests.
VENDORED_KEYS = Path(__file__).resolve().parent / "data" / "ucsnet_official_keys.tsv"


@pytest.fixture(scope="session")
def official_keys_tsv() -> Path:
    path = shared_dir() / "ucsnet_official_keys.tsv"
    if path.is_file():
        # Where the spec's own copy is at hand, the vendored one must not have drifted from it.
        assert path.read_bytes() == VENDORED_KEYS.read_bytes(), f"{VENDORED_KEYS} differs from {path}"
        return path
    if not VENDORED_KEYS.is_file():
        pytest.fail(f"{path}: not found, nor {VENDORED_KEYS}; set UCSNET_SHARED to the folder holding "
                    "ucsnet_official_keys.tsv")
    return VENDORED_KEYS


def build_peaked_model(seed: int = 1234):
    """A ``UCSNet()`` in eval mode with seeded weights, non-trivial BN and peaked probabilities."""
    import torch
    import torch.nn as nn

    from ucsnet_deploy.models import UCSNet

    torch.manual_seed(seed)
    model = UCSNet()
    convs = (nn.Conv2d, nn.Conv3d, nn.ConvTranspose2d, nn.ConvTranspose3d)
    with torch.no_grad():
        for mod in model.modules():
            if isinstance(mod, convs):
                # He init keeps the activations' scale through the U-Nets (PyTorch's default
                # shrinks them layer by layer, which flattens the logits).
                nn.init.kaiming_normal_(mod.weight, nonlinearity="relu")
            elif isinstance(mod, nn.modules.batchnorm._BatchNorm):
                mod.running_mean.uniform_(-0.2, 0.2)
                mod.running_var.uniform_(0.5, 2.0)
                mod.weight.uniform_(0.7, 1.3)
                mod.bias.uniform_(-0.1, 0.1)
                mod.num_batches_tracked.fill_(1000)
        for reg, factor in zip(model.cost_regularization, PEAK_FACTORS):
            reg.prob.weight.mul_(factor)
    return model.eval()


@pytest.fixture(scope="session")
def peaked_checkpoint(tmp_path_factory) -> Path:
    """Official-format checkpoint (``{"epoch", "model", "optimizer"}``) of :func:`build_peaked_model`."""
    from shared_support import shared_folder

    from ucsnet_deploy.models import save_checkpoint

    def build(folder):
        folder.mkdir()
        save_checkpoint(build_peaked_model(), folder / "ucsnet_peaked.pth", epoch=16)

    return shared_folder(tmp_path_factory, "peaked-checkpoint", build) / "ucsnet_peaked.pth"


@pytest.fixture(scope="session")
def exported(peaked_checkpoint, tmp_path_factory) -> Path:
    """``ucs-export`` of ``peaked_checkpoint`` with the default (published) configuration.

    Treat it as read-only: copy it before modifying anything inside.
    """
    from shared_support import plain_export

    return plain_export(peaked_checkpoint, tmp_path_factory)
