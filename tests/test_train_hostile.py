"""ucs-train fed bad options, bad checkpoints to resume and a second run into the same OUT: one
line naming the flag, file or key, exit 2, no traceback, refused before any scene is generated,
and no run's checkpoints mixed with another's."""

from __future__ import annotations

import pytest
import torch

from hostile_support import Child, Untouched, assert_one_line_error, assert_usage_error, run_tool

import ucsnet_deploy.training.data as train_data

#: The reviewer's tiny run.
T = ["--scenes", "1", "--val-scenes", "1", "--size", "160x128", "--batch", "1", "--threads", "1",
     "--steps", "2", "--steps-per-epoch", "1", "--keep-checkpoints"]


def _with(args, flag, value):
    """``args`` with ``flag``'s value replaced (or appended)."""
    args = list(args)
    if flag in args:
        args[args.index(flag) + 1] = value
    else:
        args += [flag, value]
    return args


@pytest.fixture
def no_scenes(monkeypatch):
    """Fail the test if any scene is generated (each refusal comes before the expensive work)."""
    def refuse(*a, **k):
        raise AssertionError("scenes were generated before the refusal")

    for name in ("SyntheticSource", "WorldSource", "DtuSource"):
        monkeypatch.setattr(train_data, name, refuse)


@pytest.fixture(scope="module")
def base_checkpoint(tmp_path_factory):
    """A valid checkpoint of a run at step 1 (model, Adam state after one step, history)."""
    from ucsnet_deploy.models import UCSNet, save_checkpoint

    torch.manual_seed(0)
    model = UCSNet()
    opt = torch.optim.Adam(model.parameters(), lr=1e-4)
    for p in model.parameters():
        p.grad = torch.zeros_like(p)
    opt.step()
    path = tmp_path_factory.mktemp("train-hostile") / "base.ckpt"
    save_checkpoint(model, path, epoch=1, optimizer=opt, step=1, history=[{"epoch": 1, "step": 1, "loss": 1.0}])
    return path


def _variant(base, dest, edit):
    obj = torch.load(base, weights_only=True)
    edit(obj)
    dest.parent.mkdir(parents=True, exist_ok=True)
    torch.save(obj, dest)
    return dest


def _set(key, value):
    return lambda obj: obj.__setitem__(key, value)


def _nan_weight(obj):
    key = next(k for k, v in obj["model"].items() if v.is_floating_point() and v.dim() > 1)
    obj["model"][key] = obj["model"][key].clone()
    obj["model"][key].view(-1)[0] = float("nan")


def _first_weight_key(obj):
    return next(k for k, v in obj["model"].items() if v.is_floating_point() and v.dim() > 1)


def _wrong_moment_shape(obj):
    state = obj["optimizer"]["state"]
    first = next(iter(state))
    state[first]["exp_avg"] = torch.zeros(3)


# --------------------------------------------------------------------------------------------
# Options


@pytest.mark.parametrize("flag, value", [("--steps-per-epoch", "0"), ("--batch", "0"), ("--scenes", "0"),
                                         ("--threads", "-1"), ("--threads", "0"), ("--steps", "0"),
                                         ("--steps", "-3"), ("--views", "1"), ("--views", "0"),
                                         ("--val-scenes", "-1"), ("--pool", "0"), ("--warmup", "-5")])
def test_option_out_of_range_is_a_usage_error_before_any_scene(tmp_path, capsys, no_scenes, flag, value):
    out = tmp_path / "run"
    rc, _, err = run_tool("ucs-train", [out, *_with(T, flag, value)], capsys)
    assert_usage_error(rc, err, flag)
    assert not out.exists()


def test_out_that_is_a_regular_file_is_refused_up_front(tmp_path, capsys, no_scenes):
    out = tmp_path / "notes.txt"
    out.write_text("mine\n")
    keep = Untouched(tmp_path)
    rc, _, err = run_tool("ucs-train", [out, *T], capsys)
    assert_one_line_error(rc, err, str(out), "not a directory")
    keep.check("a refused ucs-train")


def test_out_holding_someone_elses_files_is_refused_up_front(tmp_path, capsys, no_scenes):
    out = tmp_path / "photos"
    out.mkdir()
    for name in ("a.jpg", "b.jpg"):
        (out / name).write_bytes(b"not a checkpoint")
    keep = Untouched(tmp_path)
    rc, _, err = run_tool("ucs-train", [out, *T], capsys)
    assert_one_line_error(rc, err, str(out), "a.jpg", "b.jpg", "ucs-train does not write")
    keep.check("a refused ucs-train")


def test_out_of_ucs_trains_own_files_is_not_refused_for_them(tmp_path):
    from ucsnet_deploy.training.train import check_training_out

    out = tmp_path / "run"
    out.mkdir()
    for name in ("validation.json", "average.ckpt", ".ucs-train.lock", ".last.ckpt.1234.tmp"):
        (out / name).write_text("")
    check_training_out(out)  # what its own modes write there


def test_resume_of_a_missing_file_names_it_before_out(tmp_path, capsys, no_scenes):
    out = tmp_path / "run"
    out.mkdir()
    (out / "last.ckpt").write_bytes(b"")  # a run's folder: the message must be about --resume
    rc, _, err = run_tool("ucs-train", [out, *T, "--resume", tmp_path / "nosuch.ckpt"], capsys)
    assert_one_line_error(rc, err, "--resume", str(tmp_path / "nosuch.ckpt"), "no such checkpoint file")


# --------------------------------------------------------------------------------------------
# --resume of a checkpoint that cannot be continued


@pytest.mark.parametrize("step, steps", [(5900, "100"), (10, "1"), (2, "2")])
def test_resume_at_or_past_steps_is_refused_before_any_scene(tmp_path, capsys, no_scenes, base_checkpoint,
                                                             step, steps):
    ckpt = _variant(base_checkpoint, tmp_path / "in" / "at.ckpt", _set("step", step))
    out = tmp_path / "run"
    keep = Untouched(tmp_path, out)
    rc, out_text, err = run_tool("ucs-train", [out, *_with(T, "--steps", steps), "--resume", ckpt], capsys)
    assert_one_line_error(rc, err, str(ckpt), f"at step {step}", f"--steps {steps}", "nothing to train")
    assert "wrote" not in out_text and "resumed" not in out_text
    assert not out.exists() or not any(out.iterdir())
    keep.check("a refused resume")


BAD_CHECKPOINTS = {
    "step 3.7": (_set("step", 3.7), ["'step'", "3.7"]),
    "step abc": (_set("step", "abc"), ["'step'", "abc"]),
    "step -50": (_set("step", -50), ["'step'", "-50"]),
    "step True": (_set("step", True), ["'step'"]),
    "history 5": (_set("history", 5), ["'history'"]),
    "history of numbers": (_set("history", [1, 2]), ["'history'"]),
    "optimizer a string": (_set("optimizer", "abc"), ["'optimizer'"]),
    "optimizer without groups": (_set("optimizer", {"state": {}, "param_groups": []}), ["'optimizer'"]),
    "optimizer moments of the wrong shape": (_wrong_moment_shape, ["'optimizer'", "exp_avg"]),
    "NaN weight": (_nan_weight, ["non-finite"]),
}


@pytest.mark.parametrize("case", sorted(BAD_CHECKPOINTS))
def test_resume_of_a_malformed_checkpoint_names_the_key_before_any_scene(tmp_path, capsys, no_scenes,
                                                                         base_checkpoint, case):
    edit, needles = BAD_CHECKPOINTS[case]
    ckpt = _variant(base_checkpoint, tmp_path / "in" / "bad.ckpt", edit)
    if case == "NaN weight":
        needles = [*needles, _first_weight_key(torch.load(ckpt, weights_only=True))]
    out = tmp_path / "run"
    keep = Untouched(tmp_path, out)
    rc, _, err = run_tool("ucs-train", [out, *_with(T, "--steps", "5"), "--resume", ckpt], capsys)
    assert_one_line_error(rc, err, str(ckpt), *needles)
    assert not out.exists() or not any(out.iterdir())
    keep.check("a refused resume")


# --------------------------------------------------------------------------------------------
# One run at a time in OUT


def test_a_second_run_into_a_busy_out_is_refused_naming_the_holder(tmp_path, capsys, monkeypatch):
    """A run stopped (SIGSTOP) right after its first checkpoint holds OUT; continuing that run from
    OUT/last.ckpt meanwhile (which check_training_out allows) would mix the two runs' checkpoints,
    so it is refused, naming the folder and the holder's pid, before any scene; once the holder
    is gone (killed: no clean-up), the folder can be continued."""
    out = tmp_path / "run"
    holder = Child("ucs-train", [out, *_with(T, "--steps", "3")], tmp_path / "logs",
                   env={"HOSTILE_AFTER_RE": r"step1\.ckpt$", "HOSTILE_AFTER_SIGNAL": "STOP"})
    try:
        assert holder.wait_stopped(180), f"the first run did not reach its first checkpoint: {holder.poll()}"
        before = {p.name: p.read_bytes() for p in out.glob("*.ckpt")}
        assert set(before) == {"last.ckpt", "step1.ckpt"}
        with monkeypatch.context() as m:
            m.setattr(train_data, "SyntheticSource",
                      lambda *a, **k: pytest.fail("scenes were generated before the refusal"))
            rc, _, err = run_tool("ucs-train", [out, *_with(T, "--steps", "3"), "--seed", "2",
                                                "--resume", out / "last.ckpt"], capsys)
        assert_one_line_error(rc, err, str(out), f"pid {holder.pid}", "ucs-train")
        assert {p.name: p.read_bytes() for p in out.glob("*.ckpt")} == before
    finally:
        holder.kill()
    # The kernel let go of the killed holder's lock: the run can be continued now.
    rc, _, err = run_tool("ucs-train", [out, *_with(T, "--steps", "2"), "--resume", out / "last.ckpt"], capsys)
    assert rc == 0, err
    assert torch.load(out / "last.ckpt", weights_only=True)["step"] == 2
    assert not [p.name for p in out.iterdir() if "lock" in p.name], "the lock file stayed after the run"
