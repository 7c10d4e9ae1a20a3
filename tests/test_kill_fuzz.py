"""``ucs-run`` killed at any moment, rerun with another export or other options, or started twice:
the output scan never lies about what made it (issue 11, cases 1, 2 and 4).

A view counts as done only when everything of it was made by this run's identity (the export's
manifest, the backend, the options). So a rerun after a SIGKILL redoes what the killed run left
half-changed, removes what it left half-written, and ends byte for byte where an uninterrupted
run ends; the scan's products (``fused.ply``, ``eval.json``, ``report.json``) never outlive the
identity they were made with; one run at a time writes an output scan.

Two exports (:func:`hostile_support.retrained_variant`: the same network, other weights) and two
option sets (``--views 3``, ``--views 2``) on a 3-view 160 x 128 scan make four configurations.
Kills are placed by event (the N-th file given its final name, just before or after the
rename) or by clock, all drawn from one seed, so a failure names a reproducible schedule.
"""

from __future__ import annotations

import os
import random
import shutil
import signal
import time
from pathlib import Path

import pytest
from hostile_support import (Child, Untouched, assert_same_outputs, comparable_outputs, leftover_temporaries,
                             module_scan, retrained_variant, run_argv, run_child, run_tool,
                             scan_copy)

from ucsnet_deploy.runtime.cli import main as ucs_run_main

#: name: (export, options). ``A3`` is the configuration every schedule ends with.
CONFIGS = {
    "A3": ("A", ("--views", "3")),
    "B2": ("B", ("--views", "2")),
    "A2": ("A", ("--views", "2")),
    "B3": ("B", ("--views", "3")),
}
#: The first map any run writes for view 0 (whichever of the nine its step writes first).
VIEW0_MAP = r"/00000000[^/]*\.pfm$"
KILLS = int(os.environ.get("HOSTILE_KILLS", "20"))
SEED = 20261214


@pytest.fixture(scope="module")
def scan(tmp_path_factory) -> Path:
    """The scan every run here reads (never written: each test checks that it is untouched); the
    folder beside it holds the uninterrupted runs."""
    return module_scan(tmp_path_factory, "kill-fuzz")


@pytest.fixture(scope="module")
def exports(exported, tmp_path_factory) -> dict:
    return {"A": exported, "B": retrained_variant(exported, tmp_path_factory)}


def config_argv(name, scan, exports, out, *extra):
    export, options = CONFIGS[name]
    return run_argv(scan, exports[export], out, *options, *extra)


@pytest.fixture(scope="module")
def fresh(scan, exports):
    """``fresh(name)``: OUT/<scan> of an uninterrupted run of configuration ``name`` into an
    empty OUT (run in this process once, then cached). Read-only."""
    done = {}

    def get(name: str) -> Path:
        if name not in done:
            out = scan.parent / f"fresh-{name}"
            assert ucs_run_main(config_argv(name, scan, exports, out)) == 0
            done[name] = out / scan.name
        return done[name]

    return get


@pytest.fixture
def inputs_untouched(scan, exports):
    """Every test here ends with the scan and both exports as they were."""
    watches = [Untouched(scan), *(Untouched(e) for e in exports.values())]
    yield
    for w in watches:
        w.check("a run (or a kill) of this test")


def copy_output(fresh_scan_dir: Path, dest_root: Path) -> Path:
    """A copy of an OUT holding one finished run; returns the copy's OUT."""
    shutil.copytree(fresh_scan_dir, dest_root / fresh_scan_dir.name)
    return dest_root


def test_exports_a_and_b_give_different_maps_so_that_mixing_them_shows(fresh):
    a, b = comparable_outputs(fresh("A3")), comparable_outputs(fresh("B3"))
    differing = [k for k in a if k.endswith(".pfm") and k.startswith("depth/") and a[k] != b.get(k)]
    assert differing, "exports A and B gave identical depth maps: the resume tests would be vacuous"


# --------------------------------------------------------------------------------------------
# 1. Resume identity


def test_rerun_after_a_kill_mid_view_of_another_export_redoes_the_view_and_matches_an_uninterrupted_run(
        scan, exports, fresh, tmp_path, capsys, inputs_untouched):
    """OUT holds a finished run of export A; a run of export B into it is SIGKILLed right after it
    gave view 0's first map its final name. The rerun with A must not count view 0 as done (its
    record still says A) with B's map inside: it redoes it and ends identical to A's run."""
    out = copy_output(fresh("A3"), tmp_path / "out")
    killed = run_child("ucs-run", config_argv("B3", scan, exports, out), tmp_path / "logs",
                       env={"HOSTILE_AFTER_RE": VIEW0_MAP, "HOSTILE_AFTER_SIGNAL": "KILL"})
    assert killed.signal == signal.SIGKILL, f"the run of B was not killed mid-view: {killed}"
    mixed = comparable_outputs(out / scan.name)
    want = comparable_outputs(fresh("A3"))
    # Changed, or removed: a view being redone loses its earlier files before its first is written.
    assert any(mixed.get(k) != want[k] for k in want if k.startswith(("depth/", "confidence/", "interval/"))), \
        "the killed run changed no map of view 0: the test would be vacuous"

    rc, printed, err = run_tool("ucs-run", config_argv("A3", scan, exports, out), capsys)
    assert rc == 0, err
    assert "0 views run" not in printed, f"the rerun took B's half-written view 0 for A's:\n{printed}"
    assert_same_outputs(out / scan.name, fresh("A3"))


def test_temporary_files_left_by_a_kill_are_removed_by_the_next_run(scan, exports, fresh, tmp_path,
                                                                     inputs_untouched):
    """A SIGKILL between writing a file and renaming it onto its name leaves ``.<name>.*.tmp``;
    the next run clears it (and still ends identical to an uninterrupted run)."""
    out = tmp_path / "out"
    killed = run_child("ucs-run", config_argv("A3", scan, exports, out), tmp_path / "logs",
                       env={"HOSTILE_EVENT": "5", "HOSTILE_EVENT_WHEN": "before"})
    assert killed.signal == signal.SIGKILL, f"not killed at the 5th rename: {killed}"
    assert leftover_temporaries(out), "the kill left no temporary file: the test would be vacuous"
    rerun = run_child("ucs-run", config_argv("A3", scan, exports, out), tmp_path / "logs")
    assert rerun.rc == 0, rerun.stderr
    assert leftover_temporaries(out) == []
    assert_same_outputs(out / scan.name, fresh("A3"))


@pytest.fixture(scope="module")
def finished_with_products(fresh, scan, exports) -> Path:
    """OUT/<scan> of A3 with fused.ply (``--fuse``: every view skipped as done, then fused) and
    eval.json (``ucs-eval`` against the scan's ground truth). Read-only."""
    from ucsnet_deploy.runtime.eval_cli import main as ucs_eval_main

    out = copy_output(fresh("A3"), scan.parent / "with-products")
    assert ucs_run_main(config_argv("A3", scan, exports, out, "--fuse")) == 0
    assert ucs_eval_main([str(out / scan.name), "--gt", str(scan)]) == 0
    assert (out / scan.name / "fused.ply").is_file() and (out / scan.name / "eval.json").is_file()
    return out / scan.name


@pytest.mark.parametrize("changed", ["B3", "A2"], ids=["another_export", "other_options"])
def test_a_rerun_with_another_identity_leaves_no_product_of_the_old_one(changed, finished_with_products, scan,
                                                                         exports, fresh, tmp_path, capsys,
                                                                         inputs_untouched):
    """fused.ply and eval.json of export A (or of --views 3) must not sit beside the maps of a
    rerun with export B (or --views 2) that did not fuse; report.json is the new run's."""
    out = copy_output(finished_with_products, tmp_path / "out")
    rc, _, err = run_tool("ucs-run", config_argv(changed, scan, exports, out), capsys)
    assert rc == 0, err
    left = out / scan.name
    assert not (left / "fused.ply").exists(), "fused.ply of the previous identity survived the rerun"
    assert not (left / "eval.json").exists(), "eval.json of the previous identity survived the rerun"
    assert_same_outputs(left, fresh(changed))


# --------------------------------------------------------------------------------------------
# 2. Kill fuzz


def _kill_once(rng, victim, scan, exports, out, logs, n_renames) -> str:
    """Run ``victim`` into ``out`` and SIGKILL it at a drawn moment; returns what happened."""
    how = rng.choice(["before", "after", "clock"])
    argv = config_argv(victim, scan, exports, out)
    if how == "clock":
        delay = rng.uniform(0.0, 8.0)
        child = Child("ucs-run", argv, logs)
        deadline = time.monotonic() + delay
        while time.monotonic() < deadline and child.poll() is None:
            time.sleep(0.01)
        result = child.kill("drawn moment")
        where = f"after {delay:.2f} s"
    else:
        n = rng.randint(1, n_renames + 2)  # past the last rename: the run ends before the kill
        result = run_child("ucs-run", argv, logs, env={"HOSTILE_EVENT": str(n), "HOSTILE_EVENT_WHEN": how})
        where = f"{how} rename {n}"
    fate = "killed" if result.signal == signal.SIGKILL else f"exited {result.rc}"
    assert result.signal == signal.SIGKILL or result.rc == 0, \
        f"{victim} ({where}) failed on its own:\n{result.stderr}"
    return f"{victim} {where}: {fate}"


def test_twenty_seeded_kills_across_two_exports_and_two_option_sets_end_identical_to_an_uninterrupted_run(
        scan, exports, fresh, tmp_path, inputs_untouched, capsys):
    """20 SIGKILLs at drawn moments into one OUT, each followed by a rerun (cycling through the
    four configurations) that must end identical to an uninterrupted run of its configuration;
    then a final run of A3, identical to A3 run once into an empty OUT.

    The killed runs are child processes; the reruns run in this process (what they find is on
    disk: they start no sooner for being children, and a child's start, the libraries' imports
    and kernels' loading, was most of the time a rerun took here)."""
    rng = random.Random(SEED)
    names = list(CONFIGS)
    renames = {n: len(comparable_outputs(fresh(n))) for n in names}  # every file of a run is one rename
    out, logs = tmp_path / "out", tmp_path / "logs"
    history = []
    for i in range(KILLS):
        victim = rng.choice(names)
        history.append(_kill_once(rng, victim, scan, exports, out, logs, renames[victim]))
        rerun = names[i % len(names)]
        rc, _, err = run_tool("ucs-run", config_argv(rerun, scan, exports, out), capsys)
        history.append(f"rerun {rerun}: exited {rc}")
        schedule = f"seed {SEED}, schedule so far: " + "; ".join(history) + "\n"
        assert rc == 0, schedule + err
        assert_same_outputs(out / scan.name, fresh(rerun), schedule)
    rc, _, err = run_tool("ucs-run", config_argv("A3", scan, exports, out), capsys)
    assert rc == 0, err
    assert_same_outputs(out / scan.name, fresh("A3"), f"seed {SEED}, after " + "; ".join(history) + "\n")


# --------------------------------------------------------------------------------------------
# 4. One lock per output scan


def _stopped_holder(scan, exports, out, logs) -> Child:
    """A run of A3 into ``out`` that stopped itself (SIGSTOP) right after view 0's first map."""
    holder = Child("ucs-run", config_argv("A3", scan, exports, out), logs,
                   env={"HOSTILE_AFTER_RE": VIEW0_MAP, "HOSTILE_AFTER_SIGNAL": "STOP"})
    assert holder.wait_stopped(), f"the first run did not reach view 0: {holder.poll()}"
    return holder


def test_a_second_run_into_an_output_scan_in_use_refuses_or_waits_naming_the_holders_pid(
        scan, exports, fresh, tmp_path, inputs_untouched):
    out, logs = tmp_path / "out", tmp_path / "logs"
    holder = _stopped_holder(scan, exports, out, logs)
    second = None
    try:
        second = Child("ucs-run", config_argv("A3", scan, exports, out), logs)
        pid = str(holder.pid)
        deadline = time.monotonic() + 90
        while time.monotonic() < deadline and second.poll() is None and pid not in second.stderr_so_far():
            time.sleep(0.05)
        # Having named the holder, a refusing run exits at once; a waiting one is still there later.
        grace = time.monotonic() + 10
        while time.monotonic() < grace and second.poll() is None:
            time.sleep(0.05)
        result = second.poll()
        if result is not None:
            # Refused: it must not have run while the other run holds the scan.
            assert result.rc not in (0, None), \
                f"a second run wrote into {out / scan.name} while run {pid} was writing it:\n{result.stderr}"
            assert "Traceback" not in result.stderr
            lines = [line for line in result.stderr.splitlines() if line.strip()]
            assert len(lines) == 1 and pid in lines[0] and str(out / scan.name) in lines[0], result.stderr
        else:
            assert pid in second.stderr_so_far(), \
                f"the second run neither ended nor said it waits for pid {pid} within 90 s"
            os.kill(holder.pid, signal.SIGCONT)
            assert holder.wait(timeout=300).rc == 0
            assert second.wait(timeout=300).rc == 0
            assert_same_outputs(out / scan.name, fresh("A3"))
    finally:
        for child in (second, holder):
            if child is not None:
                child.kill("test over")


def test_a_run_proceeds_when_the_lock_holder_was_killed(scan, exports, fresh, tmp_path, inputs_untouched):
    out, logs = tmp_path / "out", tmp_path / "logs"
    holder = run_child("ucs-run", config_argv("A3", scan, exports, out), logs,
                       env={"HOSTILE_AFTER_RE": VIEW0_MAP, "HOSTILE_AFTER_SIGNAL": "KILL"})
    assert holder.signal == signal.SIGKILL, holder
    # A run that waits on a dead holder's lock would hang: the timeout turns that into a failure.
    after = run_child("ucs-run", config_argv("A3", scan, exports, out), logs, timeout=180)
    assert after.killed_by_test is None, f"the run after the holder's SIGKILL was {after.killed_by_test}"
    assert after.rc == 0, after.stderr
    assert_same_outputs(out / scan.name, fresh("A3"))


def test_a_run_into_another_scan_of_the_same_output_root_is_not_blocked(scan, exports, tmp_path,
                                                                        tmp_path_factory, inputs_untouched):
    out, logs = tmp_path / "out", tmp_path / "logs"
    other = scan_copy(tmp_path_factory, tmp_path / "other")
    holder = _stopped_holder(scan, exports, out, logs)
    try:
        result = run_child("ucs-run", config_argv("A3", other, exports, out), logs, timeout=180)
        assert result.killed_by_test is None, f"a run of another scan was {result.killed_by_test}"
        assert result.rc == 0, result.stderr
        assert (out / "other" / "report.json").is_file()
    finally:
        holder.kill("test over")
