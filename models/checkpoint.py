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
    execution, terminal colour codes, or more than one short line (cut where a sentence ends,
    else at a word, never mid-word)."""
    import re

    text = re.sub(r"\x1b\[[0-9;]*m", "", str(exc))
    text = re.sub(r"\[enforce fail at [^\]]*\]\s*\.?\s*", "", text)  # where in torch's C++ it failed
    for line in (s.strip() for s in text.splitlines()):
        if line and not any(a in line.lower() for a in _TORCH_ADVICE):
            return _shortened(line)
    return type(exc).__name__


#: The most characters of a message of torch's passed on.
_REASON_AT_MOST = 160


def _shortened(line: str, limit: int = _REASON_AT_MOST) -> str:
    """``line`` up to its first sentences that fit in ``limit`` characters, leaving out what
    torch appends about its own internals; else cut at the last word that fits, with "...".
    """
    import re

    sentences = re.split(r"(?<=[.!?])\s+", line)
    kept = ""
    for sentence in sentences:
        if "internal" in sentence.lower() and kept:  # "This is an internal miniz error. ..."
            break
        candidate = f"{kept} {sentence}".strip()
        if len(candidate) > limit:
            break
        kept = candidate
    if kept:
        return kept.rstrip(".")
    cut = line[:limit]
    if " " in cut:
        cut = cut[:cut.rindex(" ")]
    return cut.rstrip(" ,;:") + " ..."


#: What a checkpoint file's first bytes say it is, where torch cannot read it.
_MAGIC = ((b"\x89PNG", "a PNG image"), (b"\xff\xd8\xff", "a JPEG image"), (b"\x1f\x8b", "a gzip archive"),
          (b"\x89HDF", "an HDF5 file (Keras, h5py)"), (b"\x93NUMPY", "a NumPy .npy array"),
          (b"%PDF", "a PDF document"),
          (b"\x7fELF", "a program (ELF)"))
#: ``torch.save(..., _use_new_zipfile_serialization=False)``'s files start with this (protocol 2).
_LEGACY_START = b"\x80\x02"


def _what_it_starts_with(head: bytes) -> str:
    """A user's description of a file torch cannot read, from its first bytes."""
    for magic, what in _MAGIC:
        if head.startswith(magic):
            return f"it is {what}"
    if len(head) >= 9 and head[8:9] == b"{" and int.from_bytes(head[:8], "little") < 100_000_000:
        return "it is a safetensors file (not a torch.save file)"
    if head.startswith(b"\x80") and not head.startswith(_LEGACY_START):
        return "it is a Python pickle that torch.save did not write"
    try:
        text = head.decode("utf-8")
    except UnicodeDecodeError:
        text = None
    if text is not None and text and all(c.isprintable() or c in "\t\r\n" for c in text):
        shown = " ".join(text.split())[:40]
        return f"it starts with text ({shown!r})"
    return "it starts with the bytes " + " ".join(f"{b:02x}" for b in head[:8])


def non_file_kind(mode: int) -> str:
    """What a path whose ``st_mode`` is ``mode`` is, where it is not a regular file."""
    import stat

    for test, what in ((stat.S_ISFIFO, "a FIFO (named pipe)"), (stat.S_ISCHR, "a character device"),
                       (stat.S_ISBLK, "a block device"), (stat.S_ISSOCK, "a socket")):
        if test(mode):
            return what
    return "not a regular file"


def _check_zip_crcs(path: Path, head: bytes) -> None:
    """Refuse a zip-format checkpoint one of whose members' bytes do not match the CRC-32 stored
    for them: torch's reader does not check them, so flipped bytes in a stored tensor would load
    as other weights. (A file Python's zip reader cannot open at all is left to torch, whose
    message says what is wrong with it.)"""
    import zipfile
    import zlib

    if not head.startswith(b"PK\x03\x04"):
        return  # the legacy (pickle) format has no checksums
    try:
        archive = zipfile.ZipFile(path)
    except (zipfile.BadZipFile, OSError, ValueError, EOFError):
        return
    with archive:
        try:
            bad = archive.testzip()
        except (zipfile.BadZipFile, OSError, ValueError, EOFError, zlib.error, NotImplementedError) as exc:
            raise CheckpointError(f"{path}: truncated or corrupt checkpoint (its zip archive cannot be read: "
                                  f"{_shortened(str(exc))})") from None
    if bad is not None:
        raise CheckpointError(f"{path}: damaged: the stored CRC of {bad} does not match its bytes (the file "
                              "changed after it was written: copy or download it again)")


def _has_data_pkl(path) -> bool:
    """Whether the zip archive ``path`` holds a ``<folder>/data.pkl`` as torch.save writes (True
    where the archive cannot be listed: then it is torch's message that says what is wrong)."""
    import zipfile

    try:
        with zipfile.ZipFile(path) as archive:
            return any(n.count("/") == 1 and n.endswith("/data.pkl") for n in archive.namelist())
    except (zipfile.BadZipFile, OSError, ValueError, EOFError):
        return True


def _missing_member(msg: str):
    """The member torch's reader says a zip checkpoint lacks, if that is its message."""
    import re

    found = re.search(r"failed locating file (\S+): file not found", msg)
    return found.group(1) if found else None


def read_checkpoint(path, trust: bool = False):
    """Return the raw object stored in ``path``: a regular file (a FIFO, a device or a socket is
    refused without being opened), whose zip members' CRC-32s match their bytes."""
    import os
    import stat

    path = Path(path)
    if path.is_dir():
        what = ("an export directory (ucs-run takes it with --model)" if (path / "manifest.json").is_file()
                else "a directory")
        raise CheckpointError(f"{path}: {what}; expected a checkpoint file (.ckpt, .pth)")
    try:
        mode = os.stat(path).st_mode  # never open(): opening a FIFO blocks until someone writes to it
    except FileNotFoundError:
        broken = " (a link to a missing file)" if path.is_symlink() else ""
        raise CheckpointError(f"{path}: no such checkpoint file{broken}") from None
    except OSError as exc:
        raise CheckpointError(f"{path}: cannot be read ({exc.strerror or exc})") from None
    if not stat.S_ISREG(mode):
        link = f" (a link to {os.path.realpath(path)})" if path.is_symlink() else ""
        raise CheckpointError(f"{path}: is {non_file_kind(mode)}{link}, not a regular file; expected a "
                              "checkpoint file (.ckpt, .pth)")
    try:
        with open(path, "rb") as f:
            head = f.read(64)
    except OSError as exc:
        raise CheckpointError(f"{path}: cannot be read ({exc.strerror or exc})") from None
    if not head:
        raise CheckpointError(f"{path}: is empty (0 bytes); expected a checkpoint file (.ckpt, .pth)")
    _check_zip_crcs(path, head)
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
        raise _unreadable(path, head, first, exc) from None
    except Exception as exc:  # torch's loader raises whatever arbitrary bytes lead its unpickler to
        raise _unreadable(path, head, _torch_reason(exc), exc) from None


def _unreadable(path, head: bytes, msg: str, exc) -> CheckpointError:
    """The error for a file torch's loader failed on with ``exc`` (``msg``: its reason, shortened)."""
    member = _missing_member(str(exc))
    if member is not None and member.rsplit("/", 1)[-1] == "data.pkl":
        return CheckpointError(f"{path}: not a PyTorch checkpoint: it is a zip archive without PyTorch's data.pkl")
    if member is not None:
        return CheckpointError(f"{path}: truncated or corrupt checkpoint (its zip archive lacks {member}, "
                               "which its index refers to)")
    if "central directory" in msg or "truncated" in msg.lower() or isinstance(exc, EOFError):
        return CheckpointError(f"{path}: truncated or corrupt checkpoint ({msg})")
    if head.startswith(b"PK\x03\x04") and not _has_data_pkl(path):
        return CheckpointError(f"{path}: not a PyTorch checkpoint: it is a zip archive without PyTorch's data.pkl")
    if head.startswith(b"PK\x03\x04") or head.startswith(_LEGACY_START):
        # A file in one of torch's own formats whose contents torch cannot make sense of.
        return CheckpointError(f"{path}: corrupt checkpoint ({msg})")
    return CheckpointError(f"{path}: not a PyTorch checkpoint: {_what_it_starts_with(head)}")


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
    """Load ``state`` into ``model`` with strict key, shape and dtype matching (a floating tensor of
    the network takes a float16/bfloat16/float32/float64 one, an integer buffer an integer one:
    nothing is cast from another kind), or say what differs."""
    _refuse_odd_kinds(state, path)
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
    other_dtype = [k for k in expected if k in state and k not in wrong
                   and state[k].dtype not in (FLOAT_DTYPES if expected[k].is_floating_point() else INTEGER_DTYPES)]
    if missing or unexpected or wrong or other_dtype:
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
        if other_dtype:
            parts.append(f"{len(other_dtype)} of another kind of dtype (a floating tensor takes {_FLOAT_NAMES}, "
                         "an integer buffer an integer dtype): " + ", ".join(
                             f"{k} (file {_dtype(state[k].dtype)}, model {_dtype(expected[k].dtype)})"
                             for k in other_dtype[:_LIST_AT_MOST]))
        raise CheckpointError(f"{path}: does not match UCS-Net: " + "; ".join(parts))
    model.load_state_dict(state, strict=True)


#: The dtypes a floating tensor of the network may have in a checkpoint (cast to the network's
#: float32 on loading), and those its integer buffers (BatchNorm's ``num_batches_tracked``) may have.
FLOAT_DTYPES = (torch.float16, torch.bfloat16, torch.float32, torch.float64)
INTEGER_DTYPES = (torch.uint8, torch.int8, torch.int16, torch.int32, torch.int64)
_FLOAT_NAMES = "float16, bfloat16, float32 or float64"


def _dtype(dtype) -> str:
    return str(dtype).replace("torch.", "")


def tensor_kind_problem(t) -> str | None:
    """What makes ``t`` no tensor a checkpoint of ours holds, in a few words (None where it is
    one): a layout other than dense (sparse, nested), no values (meta), another device, or a
    dtype other than :data:`FLOAT_DTYPES` and :data:`INTEGER_DTYPES` (bool, complex, float8,
    quantized ...)."""
    if t.layout != torch.strided or t.is_nested:
        return "nested" if t.is_nested else str(t.layout).replace("torch.", "").replace("_", " ")
    if t.device.type == "meta":
        return "meta: a shape without values"
    if t.device.type != "cpu":
        return f"on {t.device}"
    if t.dtype not in FLOAT_DTYPES + INTEGER_DTYPES:
        return _dtype(t.dtype)
    return None


#: What every tensor of a checkpoint is, as messages say it.
_EXPECTED_KIND = f"expected dense CPU tensors of {_FLOAT_NAMES}, or integer counters"


def _listed(items, at_most: int = 5) -> str:
    return ", ".join(items[:at_most]) + (f" and {len(items) - at_most} more" if len(items) > at_most else "")


def _refuse_odd_kinds(state_dict: dict, path) -> None:
    """Refuse, naming them, tensors no checkpoint of ours holds (:func:`tensor_kind_problem`):
    checking their values would fail inside torch, and loading them would cast them."""
    odd = [f"{k} ({why})" for k, t in state_dict.items() if (why := tensor_kind_problem(t))]
    if odd:
        raise CheckpointError(f"{path}: {len(odd)} tensor(s) of a kind UCS-Net's weights never are "
                              f"({_EXPECTED_KIND}): {_listed(odd)}")


#: A weight this large in magnitude is no trained network's (BatchNorm variances included).
ABSURD_WEIGHT = 1e8


def check_weights(state_dict: dict, path) -> None:
    """Refuse, naming them, tensors that are not dense CPU tensors of a floating or integer dtype,
    non-finite or absurd floating-point tensors, and negative BatchNorm variances: such a network
    gives all-NaN depth (or an index error in the regression) instead of an error."""
    _refuse_odd_kinds(state_dict, path)
    bad = []
    for key, t in state_dict.items():
        if not t.is_floating_point() or t.numel() == 0:
            continue
        finite = torch.isfinite(t)
        if not bool(finite.all()):
            bad.append(f"{key} ({int((~finite).sum())} non-finite)")
        elif float(t.abs().max()) > ABSURD_WEIGHT:
            bad.append(f"{key} (|w| up to {float(t.abs().max()):.3g}, above {ABSURD_WEIGHT:g})")
        elif key.rsplit(".", 1)[-1] == "running_var" and float(t.min()) < 0:
            bad.append(f"{key} (a variance, negative: down to {float(t.min()):.3g})")
    if bad:
        raise CheckpointError(f"{path}: {len(bad)} tensor(s) with values no trained network has (non-finite, absurd "
                              f"or a negative variance): {_listed(bad)}; the training that wrote it diverged or the file "
                              "is damaged")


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
