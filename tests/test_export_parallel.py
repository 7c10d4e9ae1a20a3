"""``ucs-export --jobs``: the graphs traced in child processes, and what becomes of those children
when the export is interrupted, when one of them dies, and when the export itself is killed.

(That a parallel export writes the bytes of a serial one: test_export_reproducible.py.)
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

EXPORT = "import sys; from ucsnet_deploy.export.cli import main; sys.exit(main())"

linux_only = pytest.mark.skipif(not sys.platform.startswith("linux"),
                                reason="the children are found and watched through Linux's /proc")


def children(pid: int) -> list[int]:
    """The tracing children of ``pid`` (multiprocessing's spawned processes, not its resource tracker)."""
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
            cmdline = (entry / "cmdline").read_bytes()
        except OSError:
            continue
        ppid = int(stat.rsplit(")", 1)[1].split()[1])
        if ppid == pid and b"spawn_main" in cmdline:
            found.append(int(entry.name))
    return found


def alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def cpu_seconds(pid: int) -> float:
    """User and system CPU time of ``pid`` so far (0 once it is gone)."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return 0.0
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def wait_for(predicate, timeout: float, what: str):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(0.05)
    raise AssertionError(f"timed out after {timeout} s waiting for {what}")


def _as_from_a_terminal():
    """The export takes SIGINT as a shell's foreground command does: pytest-xdist's workers ignore
    it, and an ignored SIGINT is inherited (a command started that way, like ``nohup``'s, is not
    interrupted by Ctrl-C)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    signal.pthread_sigmask(signal.SIG_SETMASK, set())


@pytest.fixture
def exporting(peaked_checkpoint, tmp_path):
    """``start()``: an ``ucs-export --jobs 3`` in a session of its own (it traces too), once its
    two tracing children are running; returns ``(process, children)``. Killed at the end of the test."""
    started = []

    def start(cpu: float = 4.0):
        proc = subprocess.Popen([sys.executable, "-c", EXPORT, str(peaked_checkpoint), "--out",
                                 str(tmp_path / "out" / "export"), "--jobs", "3"],
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                start_new_session=True, cwd=tmp_path, preexec_fn=_as_from_a_terminal)
        started.append(proc)
        kids = wait_for(lambda: len(children(proc.pid)) == 2 and children(proc.pid), 120,
                        "the export's two tracing processes")
        # cpu 4: into their tracing, past PyTorch's import and the network's arrival (about 2 s of
        # CPU); 0: as they start.
        wait_for(lambda: all(cpu_seconds(k) >= cpu for k in kids), 120, "the children to be tracing")
        return proc, kids

    yield start
    for proc in started:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
        proc.communicate()


def assert_nothing_left(tmp_path: Path):
    out = tmp_path / "out"
    assert not out.exists() or not any(out.iterdir()), sorted(p.name for p in out.iterdir())


@linux_only
@pytest.mark.parametrize("cpu", [0.0, 4.0], ids=["as-they-start", "tracing"])
def test_ctrl_c_stops_every_tracing_process_and_leaves_nothing(exporting, tmp_path, cpu):
    proc, kids = exporting(cpu)
    os.killpg(proc.pid, signal.SIGINT)  # what a terminal's Ctrl-C does: the whole foreground group
    try:
        _, err = proc.communicate(timeout=120)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        out, err = proc.communicate()
        pytest.fail(f"the interrupted export was still running 120 s later:\n{out}\n{err}")
    assert proc.returncode == 130, err
    assert err.strip().splitlines()[-1] == "interrupted" and "Traceback" not in err, err
    assert not [k for k in kids if alive(k)], "tracing processes outlived the interrupted export"
    assert_nothing_left(tmp_path)


@linux_only
def test_a_tracing_process_that_dies_is_an_error_naming_its_graph(exporting, tmp_path):
    proc, kids = exporting()
    os.kill(kids[0], signal.SIGKILL)  # as the kernel's out-of-memory killer would
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 2, err
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and "Traceback" not in err, err
    assert lines[0].startswith("error: tracing ") and ".onnx: its process ended without a graph" in lines[0], err
    assert "--jobs 1" in lines[0], err
    assert not [k for k in kids if alive(k)], "the other tracing process outlived the failed export"
    assert_nothing_left(tmp_path)


@linux_only
def test_tracing_processes_end_with_an_export_killed_outright(exporting):
    """(PR_SET_PDEATHSIG, Linux's.)"""
    proc, kids = exporting()
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait(timeout=30)  # not communicate(): the children hold its pipes open while they live
    wait_for(lambda: not [k for k in kids if alive(k)], 5, "the tracing processes to end after their parent")


@pytest.mark.parametrize("jobs", [0, -1, 1.5, True])
def test_a_jobs_value_that_is_not_a_count_is_refused_before_any_work(jobs, peaked_checkpoint, tmp_path, monkeypatch):
    import ucsnet_deploy.models.checkpoint as checkpoint
    from ucsnet_deploy.common.errors import UcsError
    from ucsnet_deploy.export import export_checkpoint

    monkeypatch.setattr(checkpoint, "read_checkpoint", lambda *a, **k: pytest.fail("the checkpoint was read"))
    with pytest.raises(UcsError, match=r"^jobs .*: expected a whole number, 1 or more"):
        export_checkpoint(peaked_checkpoint, tmp_path / "out", jobs=jobs)
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("value", ["0", "x", "65"])
def test_the_cli_refuses_a_jobs_option_out_of_range_naming_it(value, peaked_checkpoint, tmp_path, capsys):
    from ucsnet_deploy.export import cli

    assert cli.main([str(peaked_checkpoint), "--out", str(tmp_path / "out"), "--jobs", value]) == 2
    err = capsys.readouterr().err
    assert "--jobs" in err and "Traceback" not in err, err
    assert not (tmp_path / "out").exists()


needs_signal_masks = pytest.mark.skipif(not hasattr(signal, "pthread_sigmask"),
                                        reason="this platform offers no signal masks, and the export holds nothing")


@needs_signal_masks
def test_a_ctrl_c_another_thread_takes_while_sigint_is_held_is_raised_after_the_block():
    """The kernel hands a process's SIGINT to any thread not blocking it (here one started before
    the block, as the reader threads of earlier children are), and Python then runs the handler
    in the main thread wherever it is: inside a child's start. It must wait for the block's end."""
    import threading

    from ucsnet_deploy.export.parallel import _sigint_held

    taken, stop = [], threading.Event()
    waiter = threading.Thread(target=stop.wait, daemon=True)
    waiter.start()  # not blocking SIGINT
    previous = signal.signal(signal.SIGINT, lambda signum, frame: taken.append(signum))
    try:
        with _sigint_held():
            os.kill(os.getpid(), signal.SIGINT)
            deadline = time.monotonic() + 0.5
            while time.monotonic() < deadline:  # bytecode runs: a handler would be called here
                sum(range(1000))
            inside = list(taken)
        after = list(taken)
    finally:
        signal.signal(signal.SIGINT, previous)
        stop.set()
    assert inside == [], "the handler ran while SIGINT was held"
    assert after == [signal.SIGINT], f"the held SIGINT was not taken after the block: {after}"


@needs_signal_masks
def test_starting_the_resource_tracker_keeps_the_signal_mask_and_the_tracker_runs():
    """(In a fresh process, whose tracker is not running yet: its start unblocks SIGINT and SIGTERM.)"""
    code = ("import json, signal; from multiprocessing import resource_tracker as r; "
            "from ucsnet_deploy.export.parallel import _start_resource_tracker; "
            "signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT, signal.SIGTERM}); "
            "assert r._resource_tracker._fd is None; _start_resource_tracker(); "
            "print(json.dumps({'mask': sorted(int(s) for s in signal.pthread_sigmask(signal.SIG_BLOCK, set())), "
            "'running': r._resource_tracker._fd is not None}))")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    state = json.loads(proc.stdout)
    assert {int(signal.SIGINT), int(signal.SIGTERM)} <= set(state["mask"]), state
    assert state["running"], state
