"""Checkpoints: the official layout, the forms found in the wild, and every way a file can be wrong."""

from __future__ import annotations

import builtins
import re
from pathlib import Path

import numpy as np
import pytest
import torch

from ucsnet_deploy.common.errors import CheckpointError
from ucsnet_deploy.export import cli
from ucsnet_deploy.models import UCSNet, load_model


def read_official_keys(tsv: Path) -> dict[str, tuple[int, ...]]:
    keys = {}
    for n, line in enumerate(tsv.read_text(encoding="utf-8").splitlines(), 1):
        if not line.strip() or line.startswith("#"):
            continue
        name, _, shape = line.partition("\t")
        shape = shape.strip()
        assert name not in keys, f"{tsv}:{n}: {name} listed twice"
        keys[name.strip()] = tuple(int(s) for s in shape.split("x")) if shape else ()
    assert keys, f"{tsv}: no keys"
    return keys


def shape_str(shape) -> str:
    return "x".join(map(str, shape))


def random_state_dict(seed: int = 0) -> dict:
    """A UCS-Net state_dict in which every tensor, buffers included, differs from a fresh model's."""
    gen = torch.Generator().manual_seed(seed)
    sd = UCSNet().state_dict()
    out = {}
    for k, v in sd.items():
        if v.is_floating_point():
            out[k] = torch.rand(v.shape, generator=gen) + 0.5
        else:
            out[k] = torch.randint(1, 10_000, v.shape, generator=gen, dtype=v.dtype)
    return out


def mentions_with_shape(msg: str, key: str, *shapes) -> bool:
    """``key`` followed by a parenthesised note holding each of ``shapes`` (``8x3x3x3`` or ``8, 3, 3, 3``)."""
    dims = [r"(?<!\d)" + r"\s*[x×,]\s*".join(map(str, s)) + r"(?!\d)" for s in shapes]
    pattern = r"(?<![\w.])" + re.escape(key) + r"\s*[(\[][^)\]]*?" + r"[^)\]]*?".join(dims) + r"[^)\]]*[)\]]"
    return re.search(pattern, msg) is not None


# --------------------------------------------------------------------------- layout and forms


def test_state_dict_has_exactly_the_official_keys_and_shapes(official_keys_tsv):
    official = read_official_keys(official_keys_tsv)
    ours = {k: tuple(v.shape) for k, v in UCSNet().state_dict().items()}
    missing = sorted(set(official) - set(ours))
    extra = sorted(set(ours) - set(official))
    wrong = sorted(f"{k}: ours {shape_str(ours[k]) or 'scalar'}, official {shape_str(official[k]) or 'scalar'}"
                   for k in set(ours) & set(official) if ours[k] != official[k])
    assert not missing and not extra and not wrong, (
        f"missing {missing[:10]} ({len(missing)}); extra {extra[:10]} ({len(extra)}); wrong {wrong[:10]}")


def test_save_checkpoint_writes_the_official_format(peaked_checkpoint):
    obj = torch.load(peaked_checkpoint, map_location="cpu", weights_only=True)  # plain data only
    assert set(obj) == {"epoch", "model", "optimizer"}
    assert isinstance(obj["epoch"], int) and obj["optimizer"] is None
    assert obj["model"].keys() == UCSNet().state_dict().keys()


FORMS = {
    "official": lambda sd: {"epoch": 15, "model": sd, "optimizer": None},
    "bare": lambda sd: sd,
    "module_prefixed": lambda sd: {f"module.{k}": v for k, v in sd.items()},
    "official_module_prefixed": lambda sd: {"epoch": 3, "model": {f"module.{k}": v for k, v in sd.items()},
                                            "optimizer": None},
}


@pytest.mark.parametrize("form", list(FORMS))
def test_checkpoint_forms_load_with_the_saved_weights(tmp_path, form):
    sd = random_state_dict(seed=len(form))
    path = tmp_path / f"{form}.pth"
    torch.save(FORMS[form](sd), path)
    model = load_model(path)
    assert not model.training, "load_model must return the network in eval mode"
    loaded = model.state_dict()
    assert loaded.keys() == sd.keys()
    fresh = UCSNet().state_dict()
    for k, v in sd.items():
        assert torch.equal(loaded[k], v), f"{k}: loaded tensor differs from the saved one"
        assert not torch.equal(fresh[k], v), f"test setup: {k} equals the fresh model's"


# --------------------------------------------------------------------------- bad files


@pytest.fixture(scope="module")
def good_checkpoint(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("good") / "good.pth"
    torch.save({"epoch": 1, "model": random_state_dict(), "optimizer": None}, path)
    return path


def _random_bytes(path: Path) -> None:
    data = np.random.default_rng(0).bytes(8192)
    path.write_bytes(b"\xff" + data)  # neither a pickle opcode nor a zip signature


def _truncated(path: Path, good: Path) -> None:
    data = good.read_bytes()
    path.write_bytes(data[: len(data) // 2])


def _other_network(path: Path) -> None:
    torch.save({"epoch": 0, "model": torch.nn.Linear(4, 3).state_dict(), "optimizer": None}, path)


def _not_a_state_dict(path: Path) -> None:
    torch.save({"epoch": 0, "weights": [1, 2, 3]}, path)


BAD_FILES = {
    "random_bytes": (lambda p, g: _random_bytes(p), r"not a (pytorch )?checkpoint"),
    "truncated": (_truncated, r"truncat|corrupt"),
    "other_network": (lambda p, g: _other_network(p), r"another network|not .*ucs-?net"),
    "not_a_state_dict": (lambda p, g: _not_a_state_dict(p), r"state_dict"),
    "no_such_file": (lambda p, g: None, r"no such"),
}


@pytest.mark.parametrize("case", list(BAD_FILES))
def test_bad_checkpoint_is_refused_with_its_reason(tmp_path, good_checkpoint, case):
    make, reason = BAD_FILES[case]
    path = tmp_path / f"{case}.pth"
    make(path, good_checkpoint)
    with pytest.raises(CheckpointError) as info:
        load_model(path)
    msg = str(info.value)
    assert str(path) in msg, f"message does not name the file: {msg}"
    assert re.search(reason, msg, re.IGNORECASE), f"message does not say why ({reason}): {msg}"


@pytest.mark.parametrize("case", list(BAD_FILES))
def test_cli_reports_bad_checkpoint_in_one_line_without_traceback(tmp_path, good_checkpoint, case, capsys):
    make, reason = BAD_FILES[case]
    path = tmp_path / f"{case}.pth"
    make(path, good_checkpoint)
    out = tmp_path / "export"
    rc = cli.main([str(path), "--out", str(out)])
    err = capsys.readouterr().err
    assert rc != 0
    assert "error:" in err and "Traceback" not in err, err
    assert re.search(reason, err, re.IGNORECASE), err
    assert not out.exists()


def _bad_state_dict(kind: str, count: int):
    """A state_dict with ``count`` tensors missing, unexpected or wrongly shaped; returns it and
    the offending ``(key, shape_in_file, shape_in_model)``s."""
    sd = random_state_dict()
    keys = [k for k, v in sd.items() if v.dim() > 0]
    bad = []
    if kind == "missing":
        for k in keys[-count:]:
            bad.append((k, None, tuple(sd.pop(k).shape)))
    elif kind == "unexpected":
        for i in range(count):
            k = f"refinement.conv{i}.weight"
            sd[k] = torch.zeros(2, 3 + i)
            bad.append((k, (2, 3 + i), None))
    else:
        for k in keys[:count]:
            shape = tuple(sd[k].shape)
            new = (shape[0] + 1,) + shape[1:]
            sd[k] = torch.zeros(new)
            bad.append((k, new, shape))
    return sd, bad


@pytest.mark.parametrize("kind", ["missing", "unexpected", "wrongly shaped"])
def test_mismatch_lists_offending_tensors_with_shapes(tmp_path, kind):
    sd, bad = _bad_state_dict(kind, 3)
    path = tmp_path / "bad.pth"
    torch.save({"epoch": 0, "model": sd, "optimizer": None}, path)
    with pytest.raises(CheckpointError) as info:
        load_model(path)
    msg = str(info.value).replace(str(path), "<file>")
    assert kind in msg, msg
    for key, in_file, in_model in bad:
        shapes = [s for s in (in_file, in_model) if s is not None]
        assert mentions_with_shape(msg, key, *shapes), f"{key} {shapes} not listed: {msg}"


@pytest.mark.parametrize("kind", ["missing", "unexpected", "wrongly shaped"])
def test_mismatch_lists_at_most_ten_and_gives_the_count(tmp_path, kind):
    n = 13
    sd, bad = _bad_state_dict(kind, n)
    path = tmp_path / "bad.pth"
    torch.save(sd, path)
    with pytest.raises(CheckpointError) as info:
        load_model(path)
    msg = str(info.value).replace(str(path), "<file>")
    listed = [k for k, _, _ in bad if re.search(r"(?<![\w.])" + re.escape(k) + r"(?![\w.])", msg)]
    assert len(listed) == 10, f"{len(listed)} of {n} {kind} tensors listed: {msg}"
    assert re.search(rf"(?<!\d){n}(?!\d)[^;]*{kind}|{kind}[^;]*(?<!\d){n}(?!\d)", msg), f"count {n} not given: {msg}"


def test_mismatch_reports_missing_unexpected_and_wrong_together(tmp_path):
    sd = random_state_dict()
    gone = "cost_regularization.1.conv3.conv.weight"
    shape_gone = tuple(sd.pop(gone).shape)
    sd["refinement.weight"] = torch.zeros(4, 5)
    wrong = "feature_extraction.out2.weight"
    shape_model = tuple(sd[wrong].shape)
    sd[wrong] = torch.zeros(7, 16, 1, 1)
    path = tmp_path / "mixed.pth"
    torch.save(sd, path)
    with pytest.raises(CheckpointError) as info:
        load_model(path)
    msg = str(info.value)
    assert mentions_with_shape(msg, gone, shape_gone), msg
    assert mentions_with_shape(msg, "refinement.weight", (4, 5)), msg
    assert mentions_with_shape(msg, wrong, (7, 16, 1, 1), shape_model), msg


# --------------------------------------------------------------------------- code in checkpoints


class _WritesMarker:
    """Unpickling this runs ``exec``, which writes ``marker``: code a checkpoint must not smuggle in."""

    def __init__(self, marker: Path):
        self.marker = str(marker)

    def __reduce__(self):
        return builtins.exec, (f"open({self.marker!r}, 'w').write('pwned')",)


def _checkpoint_with_callable(path: Path, marker: Path) -> None:
    torch.save({"epoch": 0, "model": random_state_dict(), "optimizer": None,
                "hook": _WritesMarker(marker)}, path)


def test_marker_payload_runs_under_an_unrestricted_unpickler(tmp_path):
    """Control: the payload really executes under a plain unpickler, so its absence below means something."""
    marker = tmp_path / "control_marker"
    path = tmp_path / "evil.pth"
    _checkpoint_with_callable(path, marker)
    torch.load(path, weights_only=False)
    assert marker.read_text() == "pwned"


def test_checkpoint_with_pickled_callable_is_refused_without_running_it(tmp_path):
    marker = tmp_path / "marker"
    path = tmp_path / "evil.pth"
    _checkpoint_with_callable(path, marker)
    with pytest.raises(CheckpointError) as info:
        load_model(path)
    assert "--trust-checkpoint" in str(info.value)
    assert str(path) in str(info.value)
    assert not marker.exists(), "the checkpoint's code ran"


def test_cli_refuses_checkpoint_with_pickled_callable_without_running_it(tmp_path, capsys):
    marker = tmp_path / "marker"
    path = tmp_path / "evil.pth"
    _checkpoint_with_callable(path, marker)
    out = tmp_path / "export"
    rc = cli.main([str(path), "--out", str(out)])
    err = capsys.readouterr().err
    assert rc != 0
    assert "error:" in err and "--trust-checkpoint" in err and "Traceback" not in err, err
    assert not marker.exists(), "the checkpoint's code ran"
    assert not out.exists()
