"""Checkpoint files a user should never have, and what loading them says: one error naming the
file and the tensor (or zip member) and what was expected, raised before any export work.

- tensors of another dtype, layout or device (int32, bool, complex64, float8, sparse, meta) are
  refused instead of being cast or failing inside torch;
- a negative BatchNorm variance is refused;
- bytes changed in a stored tensor are found by the zip members' CRC-32s;
- a FIFO or a device is refused without being opened, a text file is said to be text, and torch's
  own messages are passed on cut at a sentence or a word, never mid-word.
"""

from __future__ import annotations

import os
import re
import struct
import threading
import warnings
import zipfile
from pathlib import Path

import pytest
import torch

from hostile_support import assert_one_line_error, run_tool
from test_hostile_exports import no_graph_export  # noqa: F401  (the guard: a graph export fails the test)

from ucsnet_deploy.common.errors import CheckpointError
from ucsnet_deploy.models import load_model
from ucsnet_deploy.models.checkpoint import _torch_reason

BUNDLED = Path(__file__).resolve().parents[1] / "models" / "weights" / "ucsnet_synth.ckpt"
FIRST_CONV = "feature_extraction.conv0.0.conv.weight"
A_VARIANCE = "feature_extraction.conv1.0.bn.running_var"
A_COUNTER = "feature_extraction.conv1.0.bn.num_batches_tracked"


@pytest.fixture(scope="module")
def bundled():
    """The bundled weights as saved (a dict with "model")."""
    return torch.load(BUNDLED, map_location="cpu", weights_only=True)


def _variant(bundled, path: Path, edit) -> Path:
    obj = dict(bundled)
    obj["model"] = dict(bundled["model"])
    edit(obj["model"])
    torch.save(obj, path)
    return path


def _refusal(path) -> str:
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a cast torch warns about is no refusal
        with pytest.raises(CheckpointError) as info:
            load_model(path)
    msg = str(info.value)
    assert str(path) in msg, f"the message does not name the file: {msg}"
    return msg




# --------------------------------------------------------------------------------------------
# dtypes, layouts, devices


def _all_floats_to(dtype):
    def edit(sd):
        for k, v in list(sd.items()):
            if v.is_floating_point():
                sd[k] = v.to(dtype)
    return edit


def _one(key, make):
    def edit(sd):
        sd[key] = make(sd[key])
    return edit


ODD_TENSORS = {
    "int32": (_all_floats_to(torch.int32), "int32"),
    "bool": (_all_floats_to(torch.bool), "bool"),
    "complex64": (_all_floats_to(torch.complex64), "complex64"),
    "float8": (_one(FIRST_CONV, lambda t: t.to(torch.float8_e4m3fn)), "float8_e4m3fn"),
    "sparse": (_one(FIRST_CONV, lambda t: t.to_sparse()), "sparse"),
    "meta": (_one(FIRST_CONV, lambda t: torch.empty(t.shape, device="meta")), "meta"),
    "float counter": (_one(A_COUNTER, lambda t: t.float()), "float32"),
}


@pytest.mark.parametrize("case", list(ODD_TENSORS))
def test_a_tensor_of_another_kind_is_refused_naming_it(bundled, tmp_path, case):
    edit, kind = ODD_TENSORS[case]
    path = _variant(bundled, tmp_path / "odd.ckpt", edit)
    msg = _refusal(path)
    key = A_COUNTER if case == "float counter" else FIRST_CONV
    assert key in msg and kind in msg, msg


@pytest.mark.parametrize("dtype", [torch.float16, torch.bfloat16, torch.float64])
def test_weights_of_another_floating_dtype_still_load_with_their_values(bundled, tmp_path, dtype):
    path = _variant(bundled, tmp_path / "other.ckpt", _all_floats_to(dtype))
    got = load_model(path).state_dict()[FIRST_CONV]
    assert got.dtype == torch.float32
    assert torch.equal(got, bundled["model"][FIRST_CONV].to(dtype).float())


@pytest.mark.parametrize("case", ["int32", "float8", "sparse", "meta"])
def test_ucs_export_refuses_a_tensor_of_another_kind_in_one_line_before_exporting(
        bundled, tmp_path, capsys, no_graph_export, case):
    edit, kind = ODD_TENSORS[case]
    path = _variant(bundled, tmp_path / "odd.ckpt", edit)
    rc, _, err = run_tool("ucs-export", [path, "--out", tmp_path / "export", "--no-verify"], capsys)
    assert_one_line_error(rc, err, str(path), FIRST_CONV, kind)
    assert not (tmp_path / "export").exists()


# --------------------------------------------------------------------------------------------
# BatchNorm variances


def test_a_negative_batchnorm_variance_is_refused_naming_it(bundled, tmp_path):
    def negative(sd):
        sd[A_VARIANCE] = sd[A_VARIANCE].clone()
        sd[A_VARIANCE][2] = -0.5

    msg = _refusal(_variant(bundled, tmp_path / "negvar.ckpt", negative))
    assert A_VARIANCE in msg and "negative" in msg, msg


def test_a_zero_batchnorm_variance_still_loads(bundled, tmp_path):
    """eps keeps a zero variance harmless: it is no reason to refuse a file."""
    path = _variant(bundled, tmp_path / "zerovar.ckpt", _one(A_VARIANCE, torch.zeros_like))
    assert float(load_model(path).state_dict()[A_VARIANCE].abs().max()) == 0.0


def test_ucs_export_refuses_a_negative_variance_before_exporting(bundled, tmp_path, capsys, no_graph_export):
    path = _variant(bundled, tmp_path / "negvar.ckpt", _one(A_VARIANCE, lambda t: -torch.ones_like(t)))
    rc, _, err = run_tool("ucs-export", [path, "--out", tmp_path / "export", "--no-verify"], capsys)
    assert_one_line_error(rc, err, str(path), A_VARIANCE, "negative")


# --------------------------------------------------------------------------------------------
# Damaged bytes


def _member_data_offset(path: Path, name: str) -> int:
    """Where the bytes of zip member ``name`` start in ``path`` (after its local header)."""
    with zipfile.ZipFile(path) as z:
        info = z.getinfo(name)
    with open(path, "rb") as f:
        f.seek(info.header_offset)
        header = f.read(30)
    name_len, extra_len = struct.unpack("<HH", header[26:30])
    return info.header_offset + 30 + name_len + extra_len


def _damaged_copy(tmp_path) -> tuple[Path, str]:
    """The bundled checkpoint with the lowest mantissa bit of one stored float flipped: finite,
    plausible weights that only the CRC tells from the written ones. Returns it and the member."""
    path = tmp_path / "damaged.ckpt"
    path.write_bytes(BUNDLED.read_bytes())
    with zipfile.ZipFile(path) as z:
        member = max((i for i in z.infolist() if "/data/" in i.filename), key=lambda i: i.file_size).filename
    at = _member_data_offset(path, member) + 400  # little-endian float32: byte 0 holds the lowest bits
    data = bytearray(path.read_bytes())
    data[at - at % 4] ^= 0x01
    path.write_bytes(bytes(data))
    return path, member


def test_a_flipped_bit_in_a_stored_tensor_is_refused_naming_the_member(tmp_path):
    path, member = _damaged_copy(tmp_path)
    # The damage is one torch's reader does not see: the file loads, with other weights.
    raw = torch.load(path, map_location="cpu", weights_only=True)["model"]
    good = torch.load(BUNDLED, map_location="cpu", weights_only=True)["model"]
    assert any(not torch.equal(raw[k], good[k]) for k in good), "test setup: the flip changed no weight"
    msg = _refusal(path)
    assert "damaged" in msg and member in msg and "CRC" in msg, msg


def test_ucs_export_refuses_a_damaged_checkpoint_before_exporting(tmp_path, capsys, no_graph_export):
    path, member = _damaged_copy(tmp_path)
    rc, _, err = run_tool("ucs-export", [path, "--out", tmp_path / "export", "--no-verify"], capsys)
    assert_one_line_error(rc, err, str(path), "damaged", member)


def test_the_legacy_format_without_checksums_still_loads(bundled, tmp_path):
    path = tmp_path / "legacy.ckpt"
    torch.save(bundled, path, _use_new_zipfile_serialization=False)
    assert torch.equal(load_model(path).state_dict()[FIRST_CONV], bundled["model"][FIRST_CONV])


# --------------------------------------------------------------------------------------------
# What the path is, and what the file starts with


def test_a_fifo_is_refused_without_being_opened(tmp_path):
    fifo = tmp_path / "pipe.ckpt"
    os.mkfifo(fifo)
    result = {}

    def load():
        try:
            load_model(fifo)
        except CheckpointError as exc:
            result["msg"] = str(exc)

    worker = threading.Thread(target=load, daemon=True)
    worker.start()
    worker.join(20)
    if worker.is_alive():  # blocked in open(): let it go, then fail
        fd = os.open(fifo, os.O_WRONLY | os.O_NONBLOCK)
        os.close(fd)
        worker.join(20)
        pytest.fail("loading a FIFO opened it (and blocked until a writer came)")
    msg = result.get("msg", "")
    assert str(fifo) in msg and "FIFO" in msg and "not a regular file" in msg, msg
    assert "no such" not in msg, msg


def test_a_link_to_a_device_is_refused_as_not_a_regular_file(tmp_path):
    link = tmp_path / "zero.ckpt"
    link.symlink_to("/dev/zero")
    msg = _refusal(link)
    assert "character device" in msg and "/dev/zero" in msg and "not a regular file" in msg, msg
    assert "no such" not in msg, msg


def test_a_text_file_is_said_to_be_text(tmp_path):
    path = tmp_path / "notes.ckpt"
    path.write_text("hello world\n")
    msg = _refusal(path)
    assert "not a PyTorch checkpoint" in msg and "text" in msg and "hello world" in msg, msg
    assert not re.search(r"\(\d+\)", msg), f"an internal opcode number in the message: {msg}"


def test_an_empty_file_is_said_to_be_empty(tmp_path):
    path = tmp_path / "nothing.ckpt"
    path.write_bytes(b"")
    msg = _refusal(path).replace(str(path), "<file>")
    assert "empty" in msg and "0 bytes" in msg, msg


MINIZ = ("PytorchStreamReader failed reading zip archive: failed finding central directory. This is an "
         "internal miniz error. If you are seeing this error, there is a high likelihood that your checkpoint "
         "file is corrupted or truncated.")


def test_torchs_message_is_cut_where_a_sentence_ends():
    assert _torch_reason(RuntimeError(MINIZ)) == ("PytorchStreamReader failed reading zip archive: failed "
                                                   "finding central directory")


def test_a_long_sentence_is_cut_at_a_word_not_inside_one():
    words = [f"word{i:03d}" for i in range(60)]
    line = " ".join(words)  # 479 characters, no full stop
    got = _torch_reason(RuntimeError(line))
    assert got.endswith(" ...") and len(got) <= 170, got
    kept = got[: -len(" ...")].split(" ")
    assert kept == words[: len(kept)] and len(kept) > 5, got


def test_a_truncated_checkpoint_names_the_reason_in_whole_sentences(tmp_path):
    path = tmp_path / "cut.ckpt"
    data = BUNDLED.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    msg = _refusal(path)
    assert re.search(r"truncat|corrupt", msg) and "central directory" in msg, msg
    assert "there is a high" not in msg and "likelihood that" not in msg, msg
