"""A run stopped and resumed is the run that was not stopped: the same samples, weights, history
(its epochs numbered on, an interrupted epoch's loss over all its steps) and a record of each
phase's settings; options of another source of scenes are refused, not passed over."""

from __future__ import annotations

import contextlib
import json

import pytest
import torch

from ucsnet_deploy.training import cli as train_cli
from ucsnet_deploy.training import train as train_mod
from ucsnet_deploy.training.data import SyntheticSource, WorldSource, restorable_pool
from ucsnet_deploy.training.train import TrainSettings, train

from hostile_support import assert_one_line_error, run_tool

SETTINGS = dict(steps=4, batch=1, steps_per_epoch=2, bf16=False, seed=3, threads=1, warmup=2)
DATA = {"source": "planes", "size": [64, 64], "views": 3}


def _source():
    return SyntheticSource(range(3), width=64, height=64, views=3)


class _StopAfter:
    """A source that asks the run to stop once ``n`` samples have been drawn (as Ctrl-C would
    between two steps), recording what each step drew."""

    def __init__(self, source, n, stop):
        self.source, self.n, self.stop, self.drawn = source, n, stop, []

    def __getattr__(self, name):  # what else the source offers (the world generator's state)
        return getattr(self.source, name)

    def sample(self, rng, batch):
        out = self.source.sample(rng, batch)
        self.drawn.append([(s["images"][0, 0, 0, 0].item(), s["depth_min"]) for s in out])
        if self.n is not None and len(self.drawn) >= self.n:
            self.stop.append("SIGINT")
        return out


def _run(tmp_path, name, stop_after=None, resume=None, log=print, source=None, data=DATA, **kw):
    stop = []

    @contextlib.contextmanager
    def requests():
        yield stop

    source = _StopAfter(source or _source(), stop_after, stop)
    settings = TrainSettings(**{**SETTINGS, **kw})
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(train_mod, "_stop_requests", requests)
        try:
            train(source, tmp_path / name, settings, resume=resume, data=data, log=log)
        except KeyboardInterrupt:
            pass
    return torch.load(tmp_path / name / "last.ckpt", weights_only=True), source.drawn


def _call(main, argv, capsys):
    capsys.readouterr()
    rc = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return rc, out, err


def _without_times(history):
    return [{k: v for k, v in h.items() if k != "seconds"} for h in history]


def test_a_run_stopped_mid_epoch_and_resumed_is_the_run_that_was_not_stopped(tmp_path):
    straight, drawn = _run(tmp_path, "straight")
    first, drawn_a = _run(tmp_path, "stopped", stop_after=3)
    assert first["step"] == 3 and len(first["history"]) == 1  # stopped inside epoch 2
    assert first["partial_epoch"]["step"] == 3 and len(first["partial_epoch"]["losses"]) == 1
    resumed, drawn_b = _run(tmp_path, "stopped", resume=tmp_path / "stopped" / "last.ckpt")
    assert drawn_a + drawn_b == drawn  # the same samples, step by step
    assert resumed["step"] == 4 and "partial_epoch" not in resumed
    for k, v in straight["model"].items():
        assert torch.equal(v, resumed["model"][k]), k
    # Epoch 2's loss is the mean over its two steps, one before the stop and one after.
    assert _without_times(resumed["history"]) == _without_times(straight["history"])
    assert resumed["epoch"] == straight["epoch"] == 2
    phases = resumed["phases"]
    assert [(p["from_step"], p["to_step"]) for p in phases] == [(0, 3), (3, 4)]
    assert all(p["data"] == DATA for p in phases) and phases[1]["resumed_from"].endswith("last.ckpt")


#: A world generator small enough to render in a second or two: two families and rings of planes,
#: each sample replacing a scene of the pool with probability 2/3.
WORLD = dict(families=("ring", "stereo"), width=64, height=64, views=3, pool=3, reuse=1.5, seed=5,
             legacy_fraction=0.3)
WORLD_DATA = {"source": "world", "size": [64, 64], "views": 3}


def _world(restore=None):
    return WorldSource(**WORLD, restore=restore)


def test_a_world_run_resumed_renders_the_pool_it_was_stopped_with_and_ends_as_the_run_not_stopped(tmp_path):
    world = _world()
    first_pool = world.state()["pool"]
    straight, drawn = _run(tmp_path, "straight", source=world, data=WORLD_DATA)
    first, drawn_a = _run(tmp_path, "stopped", stop_after=3, source=_world(), data=WORLD_DATA)
    state = first["data_state"]
    assert state["size"] == [64, 64] and state["scene_views"] == 5 and len(state["pool"]) == 3
    # Scenes were replaced before the stop: the pool a resume would draw afresh is not this one.
    assert state["pool"] != first_pool
    keys, why = restorable_pool(state, WORLD["families"], 64, 64, 3, WORLD["legacy_fraction"])
    assert why is None and [[f, n] for f, n, _ in keys] == state["pool"] and [d for *_, d in keys] == state["digests"]
    resumed, drawn_b = _run(tmp_path, "stopped", resume=tmp_path / "stopped" / "last.ckpt", source=_world(keys),
                            data=WORLD_DATA)
    assert drawn_a + drawn_b == drawn  # the same samples, step by step
    for k, v in straight["model"].items():
        assert torch.equal(v, resumed["model"][k]), k
    assert _without_times(resumed["history"]) == _without_times(straight["history"])
    assert resumed["data_state"] == straight["data_state"]


@pytest.mark.parametrize("change, needle", [
    ({"width": 96}, "rendered at 64x64"),
    ({"pool": 4}, "holds 3 scenes, --pool 4"),
    ({"families": ("ring",)}, "scenes of stereo"),
    ({"legacy_fraction": 0.0}, "--legacy-fraction 0"),
])
def test_a_pool_this_run_would_not_draw_is_not_restored_and_says_why(change, needle):
    state = {"pool": [["ring", 100_000_001], ["stereo", 100_000_002], [None, 100_000_003]], "size": [64, 64],
             "scene_views": 5}
    same = {"families": ("ring", "stereo"), "width": 64, "height": 64, "pool": 3, "legacy_fraction": 0.1}
    assert restorable_pool(state, **same) == ([("ring", 100_000_001, None), ("stereo", 100_000_002, None),
                                               (None, 100_000_003, None)], None)
    keys, why = restorable_pool(state, **{**same, **change})
    assert keys is None and needle in why


GOOD = {"pool": [["ring", 100_000_001]], "size": [64, 64], "scene_views": 5}


@pytest.mark.parametrize("state", [
    None, {"pool": "x"}, {**GOOD, "pool": [["ring", 5]]}, {**GOOD, "pool": [["ring", True]]}, {"pool": []},
    {**GOOD, "scene_views": torch.tensor([5, 5])}, {**GOOD, "scene_views": "5\nTraceback (most recent call last):"},
    {**GOOD, "size": [torch.tensor(64), 64]}, {**GOOD, "size": ["64\nerror: forged", 64]},
    {**GOOD, "pool": [["ring\nerror: the disk is on fire", 100_000_001]]}, {**GOOD, "digests": ["a", "b"]}])
def test_a_missing_or_damaged_pool_record_starts_afresh_saying_why_in_one_line(state):
    keys, why = restorable_pool(state, ("ring",), 64, 64, 1, 0.1)
    assert keys is None and why and why.isprintable(), why
    assert restorable_pool(GOOD, ("ring",), 64, 64, 1, 0.1)[1] is None  # the record it was damaged from


def test_a_restored_scene_that_renders_otherwise_is_counted_so_the_resume_can_say_so():
    key = ("ring", 100_000_001)
    good = WorldSource(("ring",), width=64, height=64, views=3, pool=1, legacy_fraction=0, restore=[key])
    assert (good.restored, good.changed) == (1, 0) and good.keys == [key]
    again = WorldSource(("ring",), width=64, height=64, views=3, pool=1, legacy_fraction=0,
                        restore=[(*key, good.digests[0])])
    assert (again.restored, again.changed) == (1, 0)
    other = WorldSource(("ring",), width=64, height=64, views=3, pool=1, legacy_fraction=0,
                        restore=[(*key, "0" * 16)])  # the digest of a scene the generator made before
    assert (other.restored, other.changed) == (1, 1)


def test_the_cli_renders_the_checkpoints_pool_again_or_says_it_starts_afresh(tmp_path, capsys):
    out = tmp_path / "run"
    base = [str(out), "--generator", "world", "--families", "ring", "--legacy-fraction", "0", "--size", "64x64",
            "--val-scenes", "0", "--batch", "1", "--threads", "1", "--no-bf16", "--warmup", "1", "--seed", "2",
            "--steps-per-epoch", "1"]
    assert train_cli.main([*base, "--pool", "2", "--steps", "1"]) == 0
    capsys.readouterr()
    assert train_cli.main([*base, "--pool", "2", "--steps", "2", "--resume", str(out / "last.ckpt")]) == 0
    said = capsys.readouterr().out
    assert "rendering again the pool of 2 scenes" in said and "afresh" not in said and "note:" not in said
    assert train_cli.main([*base, "--pool", "1", "--steps", "3", "--resume", str(out / "last.ckpt")]) == 0
    said = capsys.readouterr().out
    assert "note:" in said and "holds 2 scenes, --pool 1" in said and "starts afresh" in said


def test_epochs_are_numbered_on_when_a_phase_changes_their_length_and_changes_are_noted(tmp_path):
    first, _ = _run(tmp_path, "run")
    said = []
    again, _ = _run(tmp_path, "run", resume=tmp_path / "run" / "last.ckpt", log=said.append, steps=7,
                    steps_per_epoch=3, batch=2)
    assert [h["epoch"] for h in again["history"]] == [1, 2, 3, 4]  # epochs at steps 2, 4, then 6 and 7
    assert [h["step"] for h in again["history"]] == [2, 4, 6, 7] and again["epoch"] == 4
    note = next(line for line in said if line.startswith("note:"))
    assert "batch 1 -> 2" in note and "steps_per_epoch 2 -> 3" in note and "seed" not in note
    assert [p["settings"]["batch"] for p in again["phases"]] == [1, 2]  # each phase keeps its own


def test_a_checkpoint_from_before_phases_were_kept_is_compared_by_its_settings(tmp_path):
    first, _ = _run(tmp_path, "run")
    del first["phases"]
    torch.save(first, tmp_path / "old.ckpt")
    said = []
    again, _ = _run(tmp_path, "next", resume=tmp_path / "old.ckpt", log=said.append, steps=5, warmup=5)
    assert any(line.startswith("note:") and "warmup 2 -> 5" in line for line in said), said
    assert len(again["phases"]) == 1 and again["phases"][0]["from_step"] == 4


def test_the_cli_takes_the_checkpoints_epoch_length_on_resume(tmp_path, capsys):
    out = tmp_path / "run"
    base = [str(out), "--scenes", "2", "--val-scenes", "0", "--size", "64x64", "--batch", "1", "--threads", "1",
            "--no-bf16", "--warmup", "2"]
    assert train_cli.main([*base, "--steps", "2", "--steps-per-epoch", "1"]) == 0
    assert train_cli.main([*base, "--steps", "4", "--resume", str(out / "last.ckpt")]) == 0
    obj = torch.load(out / "last.ckpt", weights_only=True)
    assert [h["epoch"] for h in obj["history"]] == [1, 2, 3, 4] and obj["settings"]["steps_per_epoch"] == 1
    assert obj["phases"][0]["data"] == {"views": 3, "source": "planes", "size": [64, 64], "scenes": 2,
                                        "val_scenes": 0}


@pytest.mark.parametrize("argv, needles", [
    (["--families", "ring"], ["--families", "--generator world"]),
    (["--pool", "4"], ["--pool", "--generator world"]),
    (["--val-families", "garden"], ["--val-families"]),
    (["--generator", "world", "--scenes", "10"], ["--scenes", "planes generator"]),
    (["--dtu", "DTU", "--generator", "world"], ["--dtu", "--generator world", "one source"]),
    (["--dtu", "DTU", "--val-scenes", "3"], ["--val-scenes", "DTU"]),
    (["--dtu", "DTU", "--size", "640x480"], ["--size", "DTU"]),
])
def test_an_option_of_another_source_of_scenes_is_refused(tmp_path, capsys, argv, needles):
    argv = [a.replace("DTU", str(tmp_path / "dtu")) for a in argv]
    rc, _, err = run_tool("ucs-train", [str(tmp_path / "out"), "--steps", "1", *argv], capsys)
    assert_one_line_error(rc, err, *needles)
    assert not (tmp_path / "out").exists()


def test_validate_with_out_written_last_says_to_give_it_first(tmp_path, capsys):
    ckpt = tmp_path / "a.ckpt"
    ckpt.write_bytes(b"")
    rc, _, err = run_tool("ucs-train", ["--validate", str(ckpt), str(tmp_path / "vout")], capsys)
    assert_one_line_error(rc, err, "vout", "give it first", f"ucs-train {tmp_path / 'vout'} --validate {ckpt}")
    rc, _, err = run_tool("ucs-train", ["--validate", str(ckpt), "--pair-downscale", "2"], capsys)
    assert_one_line_error(rc, err, "--pair-downscale 2", "--pair DIR")


def test_publishing_refuses_to_write_over_the_validation_it_reads(tmp_path, capsys):
    from ucsnet_deploy.training import provenance

    first, _ = _run(tmp_path, "run")
    val = tmp_path / "validation.json"
    val.write_text(json.dumps({"tables": {}}))
    ckpt = tmp_path / "run" / "last.ckpt"
    for argv in ([ckpt, tmp_path / "pub.ckpt", "--json", val],  # the provenance over it
                 [ckpt, val, "--json", tmp_path / "p.json"]):  # the weights over it
        rc, _, err = _call(provenance.main, [*argv, "--validation", val], capsys)
        assert_one_line_error(rc, err, str(val), "--validation")
        assert json.loads(val.read_text()) == {"tables": {}}
    rc, _, err = _call(provenance.main, [str(tmp_path / "run" / "last.ckpt"), str(tmp_path / "pub.ckpt"),
                                            "--validation", str(val)], capsys)
    assert rc == 0, err
    info = json.loads((tmp_path / "pub.json").read_text())
    assert info["validation"] == {"tables": {}} and info["phases"][0]["data"] == DATA


@pytest.mark.parametrize("mode", ["--average", "--validate"])
def test_average_and_validate_refuse_a_folder_of_someone_elses(tmp_path, capsys, mode):
    first, _ = _run(tmp_path, "run")
    out = tmp_path / "mine"
    out.mkdir()
    (out / "notes.txt").write_text("mine\n")
    ckpt = tmp_path / "run" / "last.ckpt"
    rc, _, err = run_tool("ucs-train", [out, mode, ckpt, ckpt], capsys)
    assert_one_line_error(rc, err, str(out), "notes.txt", "ucs-train does not write")
    assert sorted(p.name for p in out.iterdir()) == ["notes.txt"]


def test_a_resume_whose_optimizer_lost_its_moments_is_refused(tmp_path, capsys):
    first, _ = _run(tmp_path, "run")
    first["optimizer"]["state"] = {}
    torch.save(first, tmp_path / "emptied.ckpt")
    base = ["--scenes", "2", "--val-scenes", "0", "--size", "64x64", "--batch", "1", "--threads", "1", "--no-bf16"]
    rc, _, err = run_tool("ucs-train", [tmp_path / "again", "--steps", "6", *base, "--resume", tmp_path / "emptied.ckpt"],
                          capsys)
    assert_one_line_error(rc, err, "emptied.ckpt", "'optimizer'", "empty at step 4")
    assert not (tmp_path / "again").exists()


def test_fine_tuning_weights_that_record_inference_settings_says_the_new_ones_do_not(tmp_path):
    from ucsnet_deploy.models.checkpoint import INFERENCE_KEY

    first, _ = _run(tmp_path, "run")
    first[INFERENCE_KEY] = {"interval_scale": 1.75}
    torch.save(first, tmp_path / "tuned.ckpt")
    said = []
    again, _ = _run(tmp_path, "next", resume=tmp_path / "tuned.ckpt", log=said.append, steps=5)
    assert any("interval_scale 1.75" in line and "do not" in line for line in said), said
    assert INFERENCE_KEY not in again
