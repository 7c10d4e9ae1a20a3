"""ucs-train OUT --average: the uniform mean of checkpoints' weights, written atomically in the
official format with its inputs named; refusals name the file and write nothing."""

import hashlib

import pytest
import torch

from ucsnet_deploy.models import UCSNet, load_model, save_checkpoint
from ucsnet_deploy.training import cli as train_cli


def _checkpoint(path, seed, step, batches):
    torch.manual_seed(seed)
    model = UCSNet()
    with torch.no_grad():  # BatchNorm statistics that differ between the files, as after training
        for m in model.modules():
            if isinstance(m, torch.nn.modules.batchnorm._BatchNorm):
                m.running_mean.normal_()
                m.running_var.uniform_(0.5, 2.0)
                m.num_batches_tracked.fill_(batches)
    save_checkpoint(model, path, epoch=1, step=step)
    return {k: v.clone() for k, v in model.state_dict().items()}


def _sha(path):
    return hashlib.sha256(path.read_bytes()).hexdigest()


def test_average_is_the_mean_of_every_weight_and_names_its_inputs(tmp_path, capsys):
    paths = [tmp_path / f"step{s}.ckpt" for s in (100, 200, 300)]
    states = [_checkpoint(p, seed, s, 10 * s) for p, seed, s in zip(paths, (1, 2, 3), (100, 200, 300))]
    out = tmp_path / "avg"
    assert train_cli.main([str(out), "--average", *map(str, paths)]) == 0
    assert "average.ckpt" in capsys.readouterr().out
    got = load_model(out / "average.ckpt").state_dict()  # strict official-format load
    floats = 0
    for key, t in got.items():
        if t.is_floating_point():
            mean = (states[0][key].double() + states[1][key].double() + states[2][key].double()) / 3
            torch.testing.assert_close(t.double(), mean, rtol=1e-6, atol=1e-7)
            assert not torch.equal(t, states[0][key]) or torch.equal(states[0][key], states[1][key])
            floats += 1
        else:
            assert int(t) == 3000, key  # num_batches_tracked: the largest
    assert floats > 100
    obj = torch.load(out / "average.ckpt", weights_only=True)
    assert obj["step"] == 300 and obj["optimizer"] is None
    assert [s["path"] for s in obj["averaged_from"]] == [str(p) for p in paths]
    assert [s["sha256"] for s in obj["averaged_from"]] == [_sha(p) for p in paths]
    assert [s["step"] for s in obj["averaged_from"]] == [100, 200, 300]


def test_average_of_a_file_with_itself_and_another_copy_is_that_file(tmp_path):
    a, b = tmp_path / "a.ckpt", tmp_path / "b.ckpt"
    state = _checkpoint(a, 5, 7, 3)
    b.write_bytes(a.read_bytes())
    assert train_cli.main([str(tmp_path / "o"), "--average", str(a), str(b)]) == 0
    got = load_model(tmp_path / "o" / "average.ckpt").state_dict()
    for key, t in got.items():
        torch.testing.assert_close(t, state[key], rtol=1e-6, atol=0)


@pytest.mark.parametrize("case", ["one", "twice", "over_input", "other_network", "not_a_checkpoint", "nan"])
def test_average_refusals_name_the_problem_and_write_nothing(tmp_path, capsys, case):
    a, b = tmp_path / "a.ckpt", tmp_path / "b.ckpt"
    _checkpoint(a, 1, 1, 1)
    _checkpoint(b, 2, 2, 2)
    out = tmp_path / "out"
    args, expect = [str(a), str(b)], None
    if case == "one":
        args, expect = [str(a)], "at least two"
    elif case == "twice":
        args, expect = [str(a), str(tmp_path / "." / "a.ckpt")], "named twice"
    elif case == "over_input":
        out.mkdir()
        target = out / "average.ckpt"
        target.write_bytes(a.read_bytes())
        args, expect = [str(target), str(b)], "never written over"
        before = target.read_bytes()
    elif case == "other_network":
        torch.save({"model": {"encoder.weight": torch.zeros(3, 3)}}, b)
        expect = str(b)
    elif case == "not_a_checkpoint":
        b.write_bytes(b"no checkpoint here")
        expect = str(b)
    elif case == "nan":
        obj = torch.load(b, weights_only=True)
        key = next(k for k, v in obj["model"].items() if v.is_floating_point() and v.dim() > 1)
        obj["model"][key][0] = float("nan")
        torch.save(obj, b)
        expect = key
    assert train_cli.main([str(out), "--average", *args]) == 2
    err = capsys.readouterr().err
    assert expect in err and "Traceback" not in err
    if case == "over_input":
        assert (out / "average.ckpt").read_bytes() == before
    else:
        assert not (out / "average.ckpt").exists()


def test_validate_and_average_together_are_refused(tmp_path, capsys):
    a = tmp_path / "a.ckpt"
    _checkpoint(a, 1, 1, 1)
    assert train_cli.main([str(tmp_path / "o"), "--average", str(a), str(a), "--validate", str(a)]) == 2
    assert "--validate and --average" in capsys.readouterr().err


def test_published_average_names_the_checkpoints_it_is_the_mean_of(tmp_path):
    import json

    from ucsnet_deploy.training.provenance import publish

    paths = [tmp_path / f"s{i}.ckpt" for i in (1, 2)]
    for i, p in enumerate(paths):
        _checkpoint(p, i, 10 * (i + 1), 1)
    assert train_cli.main([str(tmp_path / "avg"), "--average", *map(str, paths)]) == 0
    publish(tmp_path / "avg" / "average.ckpt", tmp_path / "w.ckpt", {"commands": ["ucs-train --average"]},
            weights_only=True)
    prov = json.loads((tmp_path / "w.json").read_text())
    assert [s["sha256"] for s in prov["averaged_from"]] == [_sha(p) for p in paths]
    assert prov["step"] == 20


def test_published_weights_record_the_interval_scale_to_run_with_and_a_bad_one_writes_nothing(tmp_path):
    import json

    from ucsnet_deploy.common.errors import UcsError
    from ucsnet_deploy.training.provenance import publish, record_inference

    weights = _checkpoint(tmp_path / "s.ckpt", 0, 10, 1)
    publish(tmp_path / "s.ckpt", tmp_path / "w.ckpt", {"notes": ["first"]}, weights_only=True)
    assert load_model(tmp_path / "w.ckpt").config.interval_scale == 1.5  # nothing recorded: the published one
    before = json.loads((tmp_path / "w.json").read_text())
    info = record_inference(tmp_path / "w.ckpt", {"interval_scale": 1.75}, "calibrated")
    after = json.loads((tmp_path / "w.json").read_text())
    assert after == info and after["inference"] == {"interval_scale": 1.75} and after["notes"] == ["first", "calibrated"]
    assert after["sha256"] == _sha(tmp_path / "w.ckpt") != before["sha256"]
    assert {k: v for k, v in after.items() if k not in ("sha256", "bytes", "inference", "notes")} == \
        {k: v for k, v in before.items() if k not in ("sha256", "bytes", "notes")}
    model = load_model(tmp_path / "w.ckpt")
    assert model.config.interval_scale == 1.75
    assert all(torch.equal(model.state_dict()[k], v) for k, v in weights.items())  # the weights as they were
    snapshot = (tmp_path / "w.ckpt").read_bytes(), (tmp_path / "w.json").read_text()
    for bad in ({"interval_scale": 0.0}, {"lambda": 2.0}):
        with pytest.raises(UcsError, match="inference"):
            record_inference(tmp_path / "w.ckpt", bad, "bad")
        with pytest.raises(UcsError, match="inference"):
            publish(tmp_path / "s.ckpt", tmp_path / "w.ckpt", {}, weights_only=True, inference=bad)
        assert ((tmp_path / "w.ckpt").read_bytes(), (tmp_path / "w.json").read_text()) == snapshot
    publish(tmp_path / "s.ckpt", tmp_path / "w2.ckpt", {}, weights_only=True, inference={"interval_scale": 2.0})
    assert load_model(tmp_path / "w2.ckpt").config.interval_scale == 2.0
    assert json.loads((tmp_path / "w2.json").read_text())["inference"] == {"interval_scale": 2.0}


@pytest.mark.parametrize("mode", ["average", "validate"])
def test_a_second_average_or_validation_into_a_busy_folder_is_refused_naming_the_holder(tmp_path, capsys,
                                                                                       monkeypatch, mode):
    import os

    from ucsnet_deploy.runtime.outdir import OutputLock
    from ucsnet_deploy.training import average, validate

    a = tmp_path / "a.ckpt"
    _checkpoint(a, 1, 1, 1)
    out = tmp_path / "o"
    out.mkdir()
    monkeypatch.setattr(average, "average_checkpoints", lambda *a, **k: pytest.fail("averaged while busy"))
    monkeypatch.setattr(validate, "main_validate", lambda *a, **k: pytest.fail("validated while busy"))
    with OutputLock(out, tool=f"ucs-train-{'average' if mode == 'average' else 'validation'}", what="x"):
        rc = train_cli.main([str(out), f"--{mode}", str(a)])
    err = capsys.readouterr().err
    assert rc == 2 and str(out) in err and f"pid {os.getpid()}" in err and "Traceback" not in err, err
    assert sorted(p.name for p in out.iterdir() if not p.name.startswith(".")) == []


@pytest.mark.parametrize("case", ["json_over_ckpt", "dest_over_ckpt", "json_over_dest"])
def test_publish_never_writes_over_its_input_checkpoint_or_its_own_copy(tmp_path, capsys, case):
    from ucsnet_deploy.training.provenance import main as publish_main

    ckpt = tmp_path / "run.ckpt"
    _checkpoint(ckpt, 1, 10, 1)
    before = _sha(ckpt)
    dest, json_path = tmp_path / "pub.ckpt", tmp_path / "pub.json"
    argv = {"json_over_ckpt": [ckpt, dest, "--json", ckpt], "dest_over_ckpt": [ckpt, ckpt, "--weights-only"],
            "json_over_dest": [ckpt, dest, "--json", dest]}[case]
    assert publish_main([str(a) for a in argv]) == 2
    err = capsys.readouterr().err
    assert "overlaps the input" in err and "Traceback" not in err, err
    assert _sha(ckpt) == before and not dest.exists() and not json_path.exists()


def _recording(path, seed, inference):
    """A checkpoint of :func:`_checkpoint` that records ``inference`` (None: records none)."""
    _checkpoint(path, seed, seed, 1)
    if inference is not None:
        obj = torch.load(path, weights_only=True)
        obj["inference"] = inference
        torch.save(obj, path)
    return path


def test_average_keeps_the_inference_settings_its_inputs_record(tmp_path, capsys):
    """Checkpoints calibrated for lambda 1.75: their mean is exported with 1.75, not the
    published 1.5."""
    paths = [_recording(tmp_path / f"s{i}.ckpt", i, {"interval_scale": 1.75, "planes": [64, 32, 16]})
             for i in (1, 2)]
    assert train_cli.main([str(tmp_path / "avg"), "--average", *map(str, paths)]) == 0
    avg = tmp_path / "avg" / "average.ckpt"
    obj = torch.load(avg, weights_only=True)
    assert obj["inference"] == {"interval_scale": 1.75, "planes": [64, 32, 16]}
    config = load_model(avg).config
    assert config.interval_scale == 1.75 and tuple(config.planes) == (64, 32, 16)


@pytest.mark.parametrize("second", [{"interval_scale": 2.0}, None], ids=["another", "none"])
def test_average_of_inputs_recording_different_settings_is_refused_naming_them(tmp_path, capsys, second):
    a = _recording(tmp_path / "a.ckpt", 1, {"interval_scale": 1.75})
    b = _recording(tmp_path / "b.ckpt", 2, second)
    out = tmp_path / "avg"
    assert train_cli.main([str(out), "--average", str(a), str(b)]) == 2
    err = capsys.readouterr().err
    assert str(a) in err and str(b) in err and "inference" in err and "1.75" in err, err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1, err
    assert not (out / "average.ckpt").exists()


def test_average_of_an_input_whose_record_ucs_export_refuses_is_refused(tmp_path, capsys):
    a = _recording(tmp_path / "a.ckpt", 1, {"interval_scale": -1.0})
    b = _recording(tmp_path / "b.ckpt", 2, {"interval_scale": -1.0})
    out = tmp_path / "avg"
    assert train_cli.main([str(out), "--average", str(a), str(b)]) == 2
    err = capsys.readouterr().err
    assert str(a) in err and "'inference'" in err and "interval_scale" in err and "Traceback" not in err, err
    assert not (out / "average.ckpt").exists()


FIRST_CONV = "feature_extraction.conv0.0.conv.weight"


@pytest.mark.parametrize("kind", ["int32", "bool", "float8", "sparse", "meta"])
def test_average_refuses_an_input_of_another_dtype_or_layout_naming_the_tensor(tmp_path, capsys, kind):
    """The inputs go through the checks every loader makes: no int32 weights averaged into 0/1,
    no internal error on a float8 or sparse tensor."""
    a, b = tmp_path / "a.ckpt", tmp_path / "b.ckpt"
    _checkpoint(a, 1, 1, 1)
    _checkpoint(b, 2, 2, 2)
    obj = torch.load(b, weights_only=True)
    t = obj["model"][FIRST_CONV]
    obj["model"][FIRST_CONV] = {"int32": lambda: t.to(torch.int32), "bool": lambda: t.to(torch.bool),
                                "float8": lambda: t.to(torch.float8_e4m3fn), "sparse": t.to_sparse,
                                "meta": lambda: torch.empty(t.shape, device="meta")}[kind]()
    torch.save(obj, b)
    out = tmp_path / "avg"
    assert train_cli.main([str(out), "--average", str(a), str(b)]) == 2
    err = capsys.readouterr().err
    assert str(b) in err and FIRST_CONV in err and "Traceback" not in err and "internal error" not in err, err
    assert not (out / "average.ckpt").exists()


def test_published_weights_of_an_average_keep_the_settings_it_records(tmp_path):
    """``provenance --weights-only`` of an average whose inputs record lambda 1.75 keeps 1.75
    (the file and its JSON), rather than falling back to the published 1.5."""
    import json

    from ucsnet_deploy.training.provenance import publish

    paths = [_recording(tmp_path / f"s{i}.ckpt", i, {"interval_scale": 1.75}) for i in (1, 2)]
    assert train_cli.main([str(tmp_path / "avg"), "--average", *map(str, paths)]) == 0
    publish(tmp_path / "avg" / "average.ckpt", tmp_path / "w.ckpt", {}, weights_only=True)
    assert load_model(tmp_path / "w.ckpt").config.interval_scale == 1.75
    assert json.loads((tmp_path / "w.json").read_text())["inference"] == {"interval_scale": 1.75}
