"""``ucs-train OUT --average CKPT [CKPT ...]``: one checkpoint whose weights are the uniform mean
of several checkpoints of one training run (stochastic weight averaging over its last epochs).

Checkpoints late in one run lie near one another, and their mean usually sits nearer the middle
of the basin than any one of them: it generalises at least as well at no cost at inference.
Every floating-point tensor is averaged in float64 (BatchNorm running means and variances too:
recomputing them on training scenes instead changed no held-out figure beyond noise here);
integer tensors (BatchNorm's ``num_batches_tracked``) take the largest value. Each input is
loaded as ``load_model`` loads it (official format, finite weights, UCS-Net's exact keys and
shapes), so a file from another network or a damaged one is refused naming it.

The result is written atomically to ``OUT/average.ckpt`` in the official format, without an
optimizer (it is not a point of any run to resume), and records its inputs under
``averaged_from`` (path, step, sha256), so provenance can name what it is made of. Where the
inputs record the inference settings they are to be run with (``inference``, checked as
``ucs-export`` checks it), the mean records the same; inputs that record different ones (or
some none) are refused, naming them: the mean would be exported with one of them silently.
"""

from __future__ import annotations

from pathlib import Path

import torch

from ucsnet_deploy.common.errors import UcsError
from ucsnet_deploy.common.fsutil import sha256_file
from ucsnet_deploy.models import UCSNet, save_checkpoint
from ucsnet_deploy.models.checkpoint import (INFERENCE_KEY, check_weights, extract_state_dict, match_state_dict,
                                             read_checkpoint, recorded_settings)

AVERAGE_NAME = "average.ckpt"


def _step_of(obj):
    return int(obj["step"]) if isinstance(obj, dict) and isinstance(obj.get("step"), int) else None


def average_state_dicts(states: list) -> dict:
    """The uniform mean of ``states`` (same keys, same shapes; the caller checks that)."""
    out = {}
    for key, first in states[0].items():
        tensors = [s[key] for s in states]
        if first.is_floating_point():
            out[key] = (sum(t.double() for t in tensors) / len(tensors)).to(first.dtype)
        else:
            out[key] = torch.stack(tensors).max(0).values
    return out


def _shown_settings(settings: dict) -> str:
    if not settings:
        return "none (the published settings)"
    return ", ".join(f"{k} {list(v) if isinstance(v, tuple) else v}" for k, v in sorted(settings.items()))


def _common_settings(paths, settings: list) -> dict:
    """The inference settings every input records (``{}``: none does), as the file records them;
    refused, naming the files, where the inputs record different ones."""
    groups: dict = {}
    for p, rec in zip(paths, settings):
        groups.setdefault(tuple(sorted(rec.items())), []).append(p)
    if len(groups) > 1:
        shown = "; ".join(f"{', '.join(map(str, files[:3]))}{' ...' if len(files) > 3 else ''}: "
                          f"{_shown_settings(dict(key))}" for key, files in groups.items())
        raise UcsError(f"--average: the checkpoints record different inference settings ('{INFERENCE_KEY}': "
                       f"{shown}); their mean would be run with one of them: average checkpoints that record "
                       "the same")
    return {k: list(v) if isinstance(v, tuple) else v for k, v in settings[0].items()}


def average_checkpoints(paths, out_dir) -> Path:
    """Average the checkpoints ``paths`` into ``out_dir/average.ckpt``; returns its path."""
    paths = [Path(p) for p in paths]
    if len(paths) < 2:
        raise UcsError(f"--average: expected at least two checkpoints to average, got {len(paths)}")
    out = Path(out_dir) / AVERAGE_NAME
    resolved = {p.resolve() for p in paths}
    if len(resolved) != len(paths):
        raise UcsError("--average: a checkpoint is named twice (the mean would weigh it double)")
    if out.resolve() in resolved:
        raise UcsError(f"--average: {out} is one of the inputs; choose another OUT (an input is never written over)")
    model = UCSNet()  # checks every input's keys and shapes, then takes the mean
    states, sources, settings = [], [], []
    for p in paths:
        obj = read_checkpoint(p)
        state = extract_state_dict(obj, p)
        check_weights(state, p)  # as every loader checks: kinds, dtypes, values
        match_state_dict(model, state, p)  # UCS-Net's exact keys, shapes and dtypes, or an error naming p
        settings.append(recorded_settings(obj, p))  # as ucs-export checks it
        states.append(state)
        sources.append({"path": str(p), "step": _step_of(obj), "sha256": sha256_file(p)})
    inference = _common_settings(paths, settings)
    model.load_state_dict(average_state_dicts(states), strict=True)
    steps = [s["step"] for s in sources if s["step"] is not None]
    extra = {"averaged_from": sources}
    if steps:
        extra["step"] = max(steps)
    if inference:
        extra[INFERENCE_KEY] = inference
    Path(out_dir).mkdir(parents=True, exist_ok=True)
    save_checkpoint(model, out, **extra)
    return out
