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
                                         ("--val-scenes", "-1"), ("--pool", "0"), ("--warmup", "-5"),
                                         ("--seed", "-1"), ("--seed", str(2**64)),
                                         ("--views", "999999999")])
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


def _moments(**values):
    """Set every parameter's Adam moments: ``exp_avg=1e30`` (a number) or a function of the tensor."""
    def edit(obj):
        for st in obj["optimizer"]["state"].values():
            for key, v in values.items():
                st[key] = v(st[key]) if callable(v) else torch.full_like(st[key], v)
    return edit


def _group_flag(key, value):
    def edit(obj):
        for g in obj["optimizer"]["param_groups"]:
            g[key] = value
    return edit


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
    # Adam moments no real run has: each would write NaN or 1e33 weights into OUT/last.ckpt.
    "exp_avg_sq negative": (_moments(exp_avg_sq=-1.0), ["'optimizer'", "exp_avg_sq", "negative"]),
    "exp_avg 1e30": (_moments(exp_avg=1e30, exp_avg_sq=1e30), ["'optimizer'", "exp_avg", "1e+30"]),
    "exp_avg_sq 1e30": (_moments(exp_avg_sq=1e30), ["'optimizer'", "exp_avg_sq", "1e+30"]),
    "exp_avg beyond its exp_avg_sq": (_moments(exp_avg=1.0, exp_avg_sq=1e-8), ["'optimizer'", "exp_avg",
                                                                               "exp_avg_sq"]),
    "exp_avg int32": (_moments(exp_avg=lambda t: t.to(torch.int32)), ["'optimizer'", "exp_avg", "int32"]),
    "exp_avg sparse": (_moments(exp_avg=lambda t: t.to_sparse()), ["'optimizer'", "exp_avg", "sparse"]),
    "exp_avg_sq complex": (_moments(exp_avg_sq=lambda t: t.to(torch.complex64)), ["'optimizer'", "exp_avg_sq",
                                                                                  "complex64"]),
    # Adam variants ucs-train's Adam is not: a crash on the first step, or gradient ascent.
    "amsgrad": (_group_flag("amsgrad", True), ["'optimizer'", "amsgrad"]),
    "capturable": (_group_flag("capturable", True), ["'optimizer'", "capturable"]),
    "maximize": (_group_flag("maximize", True), ["'optimizer'", "maximize"]),
    "differentiable": (_group_flag("differentiable", True), ["'optimizer'", "differentiable"]),
    "fused": (_group_flag("fused", True), ["'optimizer'", "fused"]),
    "foreach a string": (_group_flag("foreach", "yes"), ["'optimizer'", "foreach"]),
    "inference record ucs-export refuses": (_set("inference", {"interval_scale": -3}), ["'inference'"]),
    "weights of dtype int32": (lambda obj: obj.__setitem__("model", {k: v.to(torch.int32) for k, v in
                                                                     obj["model"].items()}), ["int32"]),
    "a float8 weight": (lambda obj: obj["model"].__setitem__(
        _first_weight_key(obj), obj["model"][_first_weight_key(obj)].to(torch.float8_e4m3fn)), ["float8_e4m3fn"]),
}


@pytest.mark.parametrize("case", sorted(BAD_CHECKPOINTS))
def test_resume_of_a_malformed_checkpoint_names_the_key_before_any_scene(tmp_path, capsys, no_scenes,
                                                                         base_checkpoint, case):
    edit, needles = BAD_CHECKPOINTS[case]
    ckpt = _variant(base_checkpoint, tmp_path / "in" / "bad.ckpt", edit)
    if case in ("NaN weight", "weights of dtype int32", "a float8 weight"):
        needles = [*needles, _first_weight_key(torch.load(base_checkpoint, weights_only=True))]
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


def test_adam_states_of_real_runs_are_within_the_bounds(tmp_path):
    """The bounds on Adam's moments refuse no state ucs-train writes: the repository's resume
    checkpoints (thousands of steps of real runs) and one after a step on real gradients."""
    from pathlib import Path

    from ucsnet_deploy.training.train import TrainSettings, _model_and_optimizer, check_resume

    for ckpt in sorted((Path(__file__).resolve().parents[1] / "checkpoints").glob("*_resume.ckpt")):
        check_resume(ckpt, TrainSettings(steps=10**7))
    # A state after updates on large gradients (a loss in mm, far from the truth).
    torch.manual_seed(0)
    model, opt = _model_and_optimizer(TrainSettings())
    for _ in range(2):
        loss = sum((p * 1e3).square().sum() for p in model.parameters())
        opt.zero_grad()
        loss.backward()
        opt.step()
    from ucsnet_deploy.models import save_checkpoint

    path = tmp_path / "big.ckpt"
    save_checkpoint(model, path, epoch=1, optimizer=opt, step=2)
    check_resume(path, TrainSettings(steps=10))


# --------------------------------------------------------------------------------------------
# Training that diverges: never a checkpoint of non-finite or absurd weights


TINY = ["--scenes", "2", "--size", "64x64", "--views", "3", "--threads", "1", "--val-scenes", "0",
        "--steps", "2", "--steps-per-epoch", "1", "--no-bf16"]


@pytest.mark.parametrize("poison", [float("nan"), 1e33], ids=["nan", "1e33"])
def test_weights_that_diverge_are_never_saved(tmp_path, capsys, monkeypatch, poison):
    """Whatever makes an update write NaN or 1e33 into a weight (the gradients are finite, so the
    skip of non-finite updates does not see it), the checkpoint is not written: one line saying
    training diverged and naming the tensor."""
    step = torch.optim.Adam.step
    target = {}

    def poisoned(self, *a, **k):
        out = step(self, *a, **k)
        with torch.no_grad():
            p = self.param_groups[0]["params"][3]
            p.view(-1)[0] = poison
            target["p"] = p
        return out

    monkeypatch.setattr(torch.optim.Adam, "step", poisoned)
    out = tmp_path / "run"
    rc, _, err = run_tool("ucs-train", [out, *TINY], capsys)
    from ucsnet_deploy.models import UCSNet

    name = [n for n, _ in UCSNet().named_parameters()][3]
    assert_one_line_error(rc, err, "training diverged", name, "step 1")
    assert not (out / "last.ckpt").exists()


# --------------------------------------------------------------------------------------------
# --views, --val-scenes, --validate: refused before any scene is rendered


@pytest.mark.parametrize("generator", ["planes", "world"])
def test_more_views_than_a_generated_scene_has_is_refused_before_any_scene(tmp_path, capsys, no_scenes, generator):
    out = tmp_path / "run"
    rc, _, err = run_tool("ucs-train", [out, *_with(T, "--views", "6"), "--generator", generator], capsys)
    assert_one_line_error(rc, err, "--views", "2 to 5", "got 6")
    assert not out.exists()


@pytest.mark.parametrize("extra", [[], ["--generator", "world"], ["--dtu", "nosuch"],
                                   ["--validate", "nosuch.ckpt"]], ids=["planes", "world", "dtu", "validate"])
def test_an_absurd_view_count_is_a_usage_error_saying_the_bound(tmp_path, capsys, no_scenes, extra):
    out = tmp_path / "run"
    rc, _, err = run_tool("ucs-train", [out, *_with(T, "--views", "999999999"), *extra], capsys)
    assert_usage_error(rc, err, "--views")
    assert "at most 49" in err, err
    assert not out.exists()


def test_more_views_than_a_dtu_pair_file_gives_is_refused_before_training(tmp_path, capsys):
    from test_train import _dtu_tree

    _dtu_tree(tmp_path / "dtu")  # 3 views, each with 2 sources
    out = tmp_path / "run"
    rc, _, err = run_tool("ucs-train", [out, "--dtu", tmp_path / "dtu", "--views", "4", "--steps", "1",
                                        "--threads", "1"], capsys)
    assert_one_line_error(rc, err, "--views", "pair.txt", "2 to 3", "got 4")
    assert not (out / "last.ckpt").exists()


@pytest.fixture
def no_rendering(monkeypatch):
    """Fail the test if --validate renders or loads its samples."""
    from ucsnet_deploy.training import validate

    def refuse(*a, **k):
        raise AssertionError("validation samples were made before the refusal")

    monkeypatch.setattr(train_data, "world_validation_samples", refuse)
    monkeypatch.setattr(validate, "motorcycle_pair", refuse)
    monkeypatch.setattr(validate, "demo_sample", refuse)


def test_validate_with_no_scenes_is_refused_naming_the_option(tmp_path, capsys, base_checkpoint, no_rendering):
    rc, _, err = run_tool("ucs-train", ["--validate", base_checkpoint, "--val-scenes", "0"], capsys)
    assert_one_line_error(rc, err, "--val-scenes", "at least 1")


def test_validate_reads_every_checkpoint_before_rendering(tmp_path, capsys, base_checkpoint, no_rendering):
    """A checkpoint that cannot be loaded, given last, is refused before the minutes of rendering."""
    def negative_variance(obj):
        key = next(k for k in obj["model"] if k.endswith("running_var"))
        obj["model"][key] = -torch.ones_like(obj["model"][key])

    bad = _variant(base_checkpoint, tmp_path / "bad.ckpt", negative_variance)
    rc, _, err = run_tool("ucs-train", ["--validate", base_checkpoint, bad, "--val-scenes", "1"], capsys)
    assert_one_line_error(rc, err, str(bad), "running_var", "negative")


def test_resume_of_a_fifo_says_it_is_not_a_regular_file(tmp_path, capsys, no_scenes):
    import os

    fifo = tmp_path / "pipe.ckpt"
    os.mkfifo(fifo)
    rc, _, err = run_tool("ucs-train", [tmp_path / "run", *T, "--resume", fifo], capsys)
    assert_one_line_error(rc, err, "--resume", str(fifo), "FIFO", "not a regular file")
    assert "no such" not in err


def test_running_out_of_memory_gives_ucs_trains_own_advice(tmp_path, capsys, monkeypatch):
    """The advice names ucs-train's options (--size, --batch ...), not ucs-run's --max-size."""
    from ucsnet_deploy.training import train

    def no_memory(*a, **k):
        raise MemoryError

    monkeypatch.setattr(train, "check_training_out", no_memory)
    rc, _, err = run_tool("ucs-train", [tmp_path / "run", *T], capsys)
    line = assert_one_line_error(rc, err, "out of memory", "--size", "--batch", code=1)
    assert "--max-size" not in line


@pytest.mark.parametrize("extra,named", [(["--steps", "5"], "--steps"), (["--seed", "3"], "--seed"),
                                         (["--generator", "world", "--families", "tabletop"], "--generator, --families"),
                                         (["--loss-in-intervals"], "--loss-in-intervals")])
def test_validate_refuses_the_training_options_it_would_pass_over(tmp_path, capsys, base_checkpoint, no_rendering,
                                                                 extra, named):
    rc, _, err = run_tool("ucs-train", ["--validate", base_checkpoint, "--val-scenes", "1", *extra], capsys)
    assert_one_line_error(rc, err, named, "--validate does not read", "--val-families")


def test_average_refuses_the_validation_options_it_would_pass_over(tmp_path, capsys, base_checkpoint):
    out = tmp_path / "avg"
    rc, _, err = run_tool("ucs-train", [out, "--average", base_checkpoint, base_checkpoint, "--size", "320x256"], capsys)
    assert_one_line_error(rc, err, "--size", "--average does not read")
    assert not out.exists()


def test_validate_scores_the_families_asked_for(tmp_path, capsys, base_checkpoint, monkeypatch):
    """--val-families tabletop: the rendered scenes are tabletop's (it was garden's, without a word),
    and the tables say it is a family training draws."""
    from ucsnet_deploy.training import validate

    asked = []

    def record(families, *a, **k):
        asked.append(tuple(families))
        raise KeyboardInterrupt  # stop before the rendering: what was asked is known

    monkeypatch.setattr(train_data, "world_validation_samples", record)
    rc, _, err = run_tool("ucs-train", ["--validate", base_checkpoint, "--val-scenes", "1", "--val-families",
                                        "tabletop"], capsys)
    assert rc != 0 and "interrupted" in err, err  # stopped where the samples would be rendered
    assert asked == [("tabletop",)]
    assert validate.family_label(("tabletop",)) == "tabletop (trained on)"
    assert validate.family_label(None) == validate.family_label(("garden",)) == "held-out family"


def test_a_refused_validate_leaves_no_output_folder_behind(tmp_path, capsys, no_rendering):
    out = tmp_path / "new" / "deep"
    rc, _, err = run_tool("ucs-train", ["--validate", tmp_path / "nosuch.ckpt", "--val-scenes", "1", out], capsys)
    assert rc == 2 and "nosuch.ckpt" in err, err
    assert not (tmp_path / "new").exists()


def test_validate_with_the_stereo_family_needs_two_views(tmp_path, capsys, base_checkpoint, no_rendering):
    """The stereo family renders 2 views whatever --views asks: scoring it with 3 would print
    "3 views each" over pairs."""
    rc, _, err = run_tool("ucs-train", ["--validate", base_checkpoint, "--val-scenes", "1", "--val-families",
                                        "garden,stereo", "--views", "3"], capsys)
    assert_one_line_error(rc, err, "--val-families garden,stereo", "--views 3", "always 2 views", "--views 2")
