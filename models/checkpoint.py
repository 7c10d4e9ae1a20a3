"""Loading UCS-Net checkpoints: the official format, bare state_dicts, DataParallel prefixes.

A checkpoint is data, not code: it is read with ``torch.load(weights_only=True)``, and a file
that needs more than tensors and plain containers is refused unless the caller trusts it.
"""

from __future__ import annotations

import pickle
from pathlib import Path

import torch

from ucsnet_deploy.common.config import UCSNetConfig
from ucsnet_deploy.common.errors import CheckpointError, UcsError

from .network import UCSNet

_LIST_AT_MOST = 10


def _shape(t) -> str:
    return "x".join(str(s) for s in t.shape) if t.dim() else "scalar"


#: Parts of torch's loader messages that are advice to load the file some other way (with code
#: execution) rather than a description of the file: never passed on.
_TORCH_ADVICE = ("weights only load failed", "weights_only", "two options", "pytorch 2.6", "trust the source",
                 "safe_globals", "you can", "to do so")


def _torch_reason(exc) -> str:
    """What torch's message says about the file, without its advice to load it with code
    execution, terminal colour codes, or more than one short line."""
    import re

    text = re.sub(r"\x1b\[[0-9;]*m", "", str(exc))
    for line in (s.strip() for s in text.splitlines()):
        if line and not any(a in line.lower() for a in _TORCH_ADVICE):
            return line[:160]
    return type(exc).__name__


def read_checkpoint(path, trust: bool = False):
    """Return the raw object stored in ``path``."""
    path = Path(path)
    if path.is_dir():
        what = ("an export directory (ucs-run takes it with --model)" if (path / "manifest.json").is_file()
                else "a directory")
        raise CheckpointError(f"{path}: {what}; expected a checkpoint file (.ckpt, .pth)")
    if not path.is_file():
        raise CheckpointError(f"{path}: no such checkpoint file")
    try:
        return torch.load(path, map_location="cpu", weights_only=not trust)
    except pickle.UnpicklingError as exc:
        first = _torch_reason(exc)
        # torch's message for a zip archive that is cut short is also an UnpicklingError.
        if "Weights only load failed" in str(exc) and "GLOBAL" in str(exc) or "Unsupported global" in str(exc):
            raise CheckpointError(
                f"{path}: refused: loading it would execute code stored in the file "
                f"(it holds objects other than tensors and plain containers: {first}). "
                f"Pass --trust-checkpoint only if you trust where it came from."
            ) from None
        raise CheckpointError(f"{path}: not a PyTorch checkpoint ({first})") from None
    except Exception as exc:  # torch's loader raises whatever arbitrary bytes lead its unpickler to
        msg = _torch_reason(exc)
        if "central directory" in msg or "truncated" in msg.lower() or isinstance(exc, EOFError):
            raise CheckpointError(f"{path}: truncated or corrupt checkpoint ({msg})") from None
        raise CheckpointError(f"{path}: not a PyTorch checkpoint ({msg})") from None


def extract_state_dict(obj, path="checkpoint") -> dict:
    """The state_dict inside an official ``{"model": ...}`` file or a bare one; ``module.`` stripped."""
    if isinstance(obj, dict) and "model" in obj and isinstance(obj["model"], dict):
        obj = obj["model"]
    elif isinstance(obj, dict) and "state_dict" in obj and isinstance(obj["state_dict"], dict):
        obj = obj["state_dict"]
    if not isinstance(obj, dict) or not obj or not all(
        isinstance(k, str) and isinstance(v, torch.Tensor) for k, v in obj.items()
    ):
        raise CheckpointError(
            f"{path}: expected a state_dict (names to tensors) or a dict with one under 'model', "
            f"got {type(obj).__name__}"
            + (f" with keys {sorted(map(str, obj))[:_LIST_AT_MOST]}" if isinstance(obj, dict) else "")
        )
    if all(k.startswith("module.") for k in obj):
        obj = {k[len("module."):]: v for k, v in obj.items()}
    return obj


def match_state_dict(model: torch.nn.Module, state: dict, path="checkpoint") -> None:
    """Load ``state`` into ``model`` with strict key and shape matching, or say what differs."""
    expected = model.state_dict()
    if not any(k in expected for k in state):
        raise CheckpointError(
            f"{path}: comes from another network: none of its {len(state)} tensors is a UCS-Net "
            f"tensor (first keys: {', '.join(sorted(state)[:5])}; expected names such as "
            f"'feature_extraction.conv0.0.conv.weight')"
        )
    missing = [k for k in expected if k not in state]
    unexpected = [k for k in state if k not in expected]
    wrong = [k for k in expected if k in state and state[k].shape != expected[k].shape]
    if missing or unexpected or wrong:
        parts = []
        if missing:
            parts.append(f"{len(missing)} missing: " + ", ".join(
                f"{k} ({_shape(expected[k])})" for k in missing[:_LIST_AT_MOST]))
        if unexpected:
            parts.append(f"{len(unexpected)} unexpected: " + ", ".join(
                f"{k} ({_shape(state[k])})" for k in unexpected[:_LIST_AT_MOST]))
        if wrong:
            parts.append(f"{len(wrong)} wrongly shaped: " + ", ".join(
                f"{k} (file {_shape(state[k])}, model {_shape(expected[k])})" for k in wrong[:_LIST_AT_MOST]))
        raise CheckpointError(f"{path}: does not match UCS-Net: " + "; ".join(parts))
    model.load_state_dict(state, strict=True)


#: A weight this large in magnitude is no trained network's (BatchNorm variances included).
ABSURD_WEIGHT = 1e8


def check_weights(state_dict: dict, path) -> None:
    """Refuse non-finite or absurd floating-point tensors, naming them: such a network gives
    all-NaN depth (or an index error in the regression) instead of an error."""
    bad = []
    for key, t in state_dict.items():
        if not t.is_floating_point() or t.numel() == 0:
            continue
        finite = torch.isfinite(t)
        if not bool(finite.all()):
            bad.append(f"{key} ({int((~finite).sum())} non-finite)")
        elif float(t.abs().max()) > ABSURD_WEIGHT:
            bad.append(f"{key} (|w| up to {float(t.abs().max()):.3g})")
    if bad:
        shown = ", ".join(bad[:5]) + (f" and {len(bad) - 5} more" if len(bad) > 5 else "")
        raise CheckpointError(f"{path}: {len(bad)} tensor(s) with non-finite or absurd values (above "
                              f"{ABSURD_WEIGHT:g}): {shown}; the training that wrote it diverged or the file is damaged")


#: A checkpoint's own inference settings: ``{"inference": {"interval_scale": 2.0}}`` beside
#: ``"model"``. Weights trained here may record the settings they were calibrated for; the
#: published weights record none, and take the published configuration.
INFERENCE_KEY = "inference"
INFERENCE_SETTINGS = ("planes", "interval_scale")


def recorded_settings(obj, path="checkpoint") -> dict:
    """The inference settings a raw checkpoint object records (checked), ``{}`` where none."""
    recorded = obj.get(INFERENCE_KEY) if isinstance(obj, dict) else None
    if recorded is None:
        return {}
    if not isinstance(recorded, dict) or not set(recorded) <= set(INFERENCE_SETTINGS):
        raise CheckpointError(f"{path}: '{INFERENCE_KEY}' must map some of {', '.join(INFERENCE_SETTINGS)} to "
                              f"values, got {recorded!r:.200}")
    settings = dict(recorded)
    if "planes" in settings:
        planes = settings["planes"]
        settings["planes"] = tuple(planes) if isinstance(planes, (list, tuple)) else planes
    try:
        UCSNetConfig(**settings).validate()
    except UcsError as exc:
        raise CheckpointError(f"{path}: '{INFERENCE_KEY}': {exc}") from None
    return settings


def inference_config(obj, path="checkpoint", **given) -> UCSNetConfig:
    """The configuration to run a checkpoint with: each setting in ``given`` (not ``None``), else
    the one the checkpoint records (:data:`INFERENCE_KEY`), else the published one."""
    chosen = {**recorded_settings(obj, path), **{k: v for k, v in given.items() if v is not None}}
    return UCSNetConfig(**chosen).validate()


def load_model(path, config: UCSNetConfig | None = None, trust: bool = False) -> UCSNet:
    """A UCS-Net in eval mode with the weights of ``path`` (checked: finite, not absurd), run with
    ``config``, or where it is ``None`` with the settings the checkpoint records
    (:func:`inference_config`)."""
    return model_from(read_checkpoint(path, trust), path, config)


def model_from(obj, path, config: UCSNetConfig | None = None) -> UCSNet:
    """:func:`load_model` for a checkpoint object already read from ``path``."""
    model = UCSNet(config if config is not None else inference_config(obj, path))
    state = extract_state_dict(obj, path)
    check_weights(state, path)
    match_state_dict(model, state, path)
    return model.eval()


def save_checkpoint(model: UCSNet, path, epoch: int = 0, optimizer=None, **extra) -> None:
    """Write the official format ``{"epoch", "model", "optimizer"}`` atomically."""
    from ucsnet_deploy.common.fsutil import atomic_path

    obj = {"epoch": int(epoch), "model": _on_cpu(model.state_dict()),
           "optimizer": _on_cpu(optimizer.state_dict()) if optimizer is not None else None, **extra}
    with atomic_path(path) as tmp:
        torch.save(obj, tmp)


def _on_cpu(obj):
    """``obj`` with every tensor in it on the CPU (a checkpoint trained on a GPU loads anywhere)."""
    if isinstance(obj, torch.Tensor):
        return obj.detach().cpu()
    if isinstance(obj, dict):
        return type(obj)((k, _on_cpu(v)) for k, v in obj.items())
    if isinstance(obj, (list, tuple)):
        return type(obj)(_on_cpu(v) for v in obj)
    return obj
