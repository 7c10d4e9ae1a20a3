"""``ucs-run --ray``: the same depth as one process (a local Ray, a cluster started here), a
worker killed in the middle of a view, unreachable addresses, a scan failing on a worker, Ray
missing, and the Ray Data predictor.

Every Ray here is this test's own: started by it (``ray.init`` in this process, or ``ray start``
in a process group of its own) and stopped by it, by that group's id, never by ``ray stop``.
"""

from __future__ import annotations

import json
import os
import secrets
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import pytest

from portable_support import rel_diff, ucs_run
from test_runtime import layout_files, leftovers
from turn_support import store_turned

from ucsnet_deploy.formats.mvsnet import read_pair
from ucsnet_deploy.formats.pfm import read_pfm
from ucsnet_deploy.synth.scene import synthesize

ray = pytest.importorskip("ray", reason="Ray is not installed (pip install -e '.[test]' brings it)")

WIDTH, HEIGHT, VIEWS = 160, 128, 3
#: The depth of a run on Ray against one process's: the same graphs and kernels on the same
#: inputs, so only the threads' summation order may differ.
DEPTH_RTOL = 1e-4
OBJECT_STORE_BYTES = 150 << 20
#: Two workers of one thread each: the two cores of CI, not oversubscribed.
RAY_LOCAL = ("--ray", "local", "--workers", 2, "--threads", 1, "--views", VIEWS)


@pytest.fixture(scope="module", autouse=True)
def ray_token(tmp_path_factory):
    """Ray's token (Ray >= 2.5x authenticates by default) in a file of this test, not ~/.ray."""
    path = tmp_path_factory.mktemp("ray-auth") / "auth_token"
    path.write_text(secrets.token_hex(32))
    before = os.environ.get("RAY_AUTH_TOKEN_PATH")
    os.environ["RAY_AUTH_TOKEN_PATH"] = str(path)
    yield path
    if before is None:
        os.environ.pop("RAY_AUTH_TOKEN_PATH", None)
    else:
        os.environ["RAY_AUTH_TOKEN_PATH"] = before


@pytest.fixture(scope="module")
def scans(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("ray-scans")
    for name, seed in (("alpha", 21), ("beta", 22)):
        synthesize(root / name, seed=seed, views=VIEWS, width=WIDTH, height=HEIGHT)
    # A view stored upside down: the workers featurise it turned back for the references it serves
    # (a half turn keeps its size, which a Ray Data row of one (N, H, W, 3) array needs).
    store_turned(root / "beta", 1, 2)
    return root


@pytest.fixture(scope="module")
def single_process(scans, exported, tmp_path_factory) -> Path:
    """The reference: both scans run by one process, no Ray."""
    out = tmp_path_factory.mktemp("ray-reference")
    assert ucs_run(scans, exported, out, "--views", VIEWS) == 0
    return out


def depth_difference(out: Path, reference: Path) -> float:
    """The largest relative difference of any depth map (every stage, every view) of ``out`` from ``reference``'s."""
    maps = sorted(reference.glob("*/depth/*.pfm"))
    assert len(maps) == 2 * VIEWS * 3, maps
    return max(float(rel_diff(read_pfm(out / p.relative_to(reference)), read_pfm(p)).max()) for p in maps)


def check_complete_and_equal(out: Path, reference: Path, scans: Path) -> dict:
    """Every layout file and record of both scans, no leftovers, the depth of ``reference``; the reports."""
    reports = {}
    for name in ("alpha", "beta"):
        refs = [r for r, _ in read_pair(scans / name / "pair.txt")]
        assert all(p.is_file() for vid in refs for p in layout_files(out / name, vid))
        assert sorted(p.name for p in (out / name / "records").iterdir()) == [f"{r:08d}.json" for r in refs]
        reports[name] = json.loads((out / name / "report.json").read_text())
        assert [v["id"] for v in reports[name]["views"]] == refs and not reports[name]["failed"]
    assert not leftovers(out)
    assert not list(out.glob(".ucs-ray-*")), "the driver's marker file was left behind"
    diff = depth_difference(out, reference)
    print(f"max relative depth difference from the single-process run: {diff:.3g}")
    assert diff <= DEPTH_RTOL
    return reports


def view_workers(reports: dict) -> set:
    return {(v["worker"]["node"], v["worker"]["pid"]) for rep in reports.values() for v in rep["views"]}


# --------------------------------------------------------------------------------------------
# The same depth as one process


def test_ray_local_on_two_scans_gives_the_depth_of_one_process_with_every_file_and_record(
        scans, exported, single_process, tmp_path):
    assert ucs_run(scans, exported, tmp_path, *RAY_LOCAL) == 0
    reports = check_complete_and_equal(tmp_path, single_process, scans)
    # Both workers ran views (they are both free when a scan's features are back), and each
    # scan's report lists its workers with their node, views, time and peak memory.
    assert len(view_workers(reports)) == 2
    for rep in reports.values():
        assert rep["ray"]["views_written_by"] == ["workers"] and rep["threads"] == 1
        rows = rep["ray"]["workers_of_scan"]
        assert sum(r["views"] for r in rows) == VIEWS
        assert all(r["node"] and r["seconds"] > 0 and r["peak_rss_mb"] > 50 for r in rows)
        assert all(v["worker"]["wrote_files"] and v["worker"]["object_store_bytes"] > 0 for v in rep["views"])
    turns = {v["id"]: dict(zip(v["sources"], v["source_turns"])) for v in reports["beta"]["views"]}
    # View 1 stored upside down: turned back as a source; as a reference turned to its two upright
    # sources, which then run as stored.
    assert turns[0][1] == 2 and turns[2][1] == 2 and turns[1] == {0: 0, 2: 0}, turns
    assert {v["id"]: v["reference_turns"] for v in reports["beta"]["views"]} == {0: 0, 1: 2, 2: 0}
    # Each view fetches each of its views' features at the one turn it runs it at: as many bytes as
    # the scan of the same sizes with nothing turned.
    moved = {n: sorted(v["worker"]["object_store_bytes"] for v in rep["views"]) for n, rep in reports.items()}
    assert moved["beta"] == moved["alpha"], moved

    # A rerun finds every view done (the records are a local run's), locally and on Ray.
    assert ucs_run(scans, exported, tmp_path, "--views", VIEWS) == 0
    assert all(json.loads((tmp_path / n / "report.json").read_text())["skipped"] == list(range(VIEWS))
               for n in ("alpha", "beta"))


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def stop_group(pgid: int) -> None:
    """Stop the processes of our own ``ray start``'s process group, and only those."""
    assert pgid != os.getpgid(0)
    for sig, wait in ((signal.SIGTERM, 3.0), (signal.SIGKILL, 5.0)):
        try:
            os.killpg(pgid, sig)
        except ProcessLookupError:
            return
        deadline = time.monotonic() + wait
        while time.monotonic() < deadline:
            try:
                os.killpg(pgid, 0)
            except ProcessLookupError:
                return
            time.sleep(0.2)


@pytest.fixture
def ray_head(ray_token):
    """A one-node cluster on 127.0.0.1 with two CPUs, in a process group of its own."""
    port = free_port()
    temp = tempfile.mkdtemp(prefix="ucsray-", dir="/tmp")  # short: Ray's socket paths must fit 107 bytes
    ray_cli = Path(sys.executable).with_name("ray")
    proc = subprocess.Popen([str(ray_cli), "start", "--head", f"--port={port}", "--node-ip-address=127.0.0.1",
                             "--include-dashboard=false", "--num-cpus=2", f"--temp-dir={temp}",
                             "--disable-usage-stats"],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, start_new_session=True)
    try:
        output, _ = proc.communicate(timeout=120)
        assert proc.returncode == 0, output[-3000:]
        yield f"127.0.0.1:{port}"
    finally:
        stop_group(proc.pid)
        shutil.rmtree(temp, ignore_errors=True)


def test_ray_cluster_address_gives_the_depth_of_one_process_with_the_driver_writing(
        scans, exported, single_process, ray_head, tmp_path):
    # --ray-writes driver: the maps come back through the object store, as on nodes without --out.
    assert ucs_run(scans, exported, tmp_path, "--ray", ray_head, "--threads", 1, "--views", VIEWS,
                   "--ray-writes", "driver") == 0
    reports = check_complete_and_equal(tmp_path, single_process, scans)
    for rep in reports.values():
        assert rep["ray"]["address"] == ray_head and rep["ray"]["views_written_by"] == ["driver"]
        assert not any(v["worker"]["wrote_files"] for v in rep["views"])


# --------------------------------------------------------------------------------------------
# Faults


def descendants(pid: int) -> list[int]:
    """Processes below ``pid`` (children, their children, ...)."""
    children = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                ppid = int((entry / "stat").read_text().rsplit(")", 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                continue
            children.setdefault(ppid, []).append(int(entry.name))
    found, todo = [], [pid]
    while todo:
        for child in children.get(todo.pop(), []):
            found.append(child)
            todo.append(child)
    return found


def title(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace").strip()
    except OSError:
        return ""


class Killer(threading.Thread):
    """Kills, by its pid, the first worker of this test's Ray seen computing a view."""

    def __init__(self):
        super().__init__(daemon=True)
        self.killed, self.workers, self.stop = None, set(), threading.Event()

    def run(self):
        while not self.stop.is_set() and self.killed is None:
            ours = [p for p in descendants(os.getpid()) if title(p).startswith("ray::ViewWorker")]
            self.workers.update(ours)
            for pid in ours:
                if title(pid).startswith("ray::ViewWorker.run_view"):
                    os.kill(pid, signal.SIGKILL)
                    self.killed = pid
                    break
            time.sleep(0.02)


def test_worker_killed_in_the_middle_of_a_view_is_replaced_and_the_run_gives_the_same_outputs(
        scans, exported, single_process, tmp_path):
    killer = Killer()
    killer.start()
    try:
        rc = ucs_run(scans, exported, tmp_path, *RAY_LOCAL)
    finally:
        killer.stop.set()
        killer.join()
    assert killer.killed is not None, "no worker was seen computing a view: the test killed nothing"
    assert rc == 0
    reports = check_complete_and_equal(tmp_path, single_process, scans)
    # The killed view ran again in a new process (the actor restarted by Ray).
    assert {pid for _, pid in view_workers(reports)} - killer.workers


def test_unreachable_address_is_refused_in_one_line_within_the_stated_timeout(scans, exported, tmp_path, capfd):
    from ucsnet_deploy.distributed.cluster import CONNECT_TIMEOUT_S, check_reachable
    from ucsnet_deploy.common.errors import UcsError

    address = f"127.0.0.1:{free_port()}"  # bound and released: nothing listens there
    t = time.monotonic()
    assert ucs_run(scans, exported, tmp_path, "--ray", address) == 2
    assert time.monotonic() - t < CONNECT_TIMEOUT_S + 5
    err = capfd.readouterr().err.strip().splitlines()
    assert len(err) == 1 and address in err[0] and "cannot reach" in err[0], err
    assert ucs_run(scans, exported, tmp_path, "--ray", "nowhere") == 2
    assert "expected local, auto, HOST:PORT" in capfd.readouterr().err
    # An address where something else (or nothing) answers, TEST-NET-3: refused when the
    # timeout is up at the latest (some networks, this one, accept any connection).
    t = time.monotonic()
    with pytest.raises(UcsError, match="203.0.113.1:6379"):
        check_reachable("203.0.113.1:6379", timeout_s=1.0)
    assert time.monotonic() - t < 1.0 + 2


def test_scan_failing_on_a_worker_is_named_and_the_others_finish_under_keep_going(
        scans, exported, single_process, tmp_path, capfd):
    root = tmp_path / "scans"
    shutil.copytree(scans / "alpha", root / "alpha")
    shutil.copytree(scans / "beta", root / "broken")
    out = tmp_path / "out"
    # A file where the worker must make the folder depth/ (in an earlier run's output, so the run
    # takes the folder): each of its writes fails there.
    (out / "broken" / "records").mkdir(parents=True)
    (out / "broken" / "depth").write_text("not a folder")
    assert ucs_run(root, exported, out, *RAY_LOCAL, "--keep-going") == 1
    err = capfd.readouterr().err
    assert "scan" in err and "broken" in err and "failed on a worker" in err and "depth" in err, err
    assert not (out / "broken" / "report.json").exists()
    refs = [r for r, _ in read_pair(root / "alpha" / "pair.txt")]
    assert all(p.is_file() for vid in refs for p in layout_files(out / "alpha", vid))
    worst = max(float(rel_diff(read_pfm(p), read_pfm(single_process / "alpha" / p.relative_to(out / "alpha"))).max())
                for p in (out / "alpha" / "depth").glob("*.pfm"))
    assert worst <= DEPTH_RTOL
    assert not list(out.glob(".ucs-ray-*"))


def test_ray_missing_says_which_extra_to_install_in_one_line(scans, exported, tmp_path, monkeypatch, capfd):
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray now raises ImportError
    assert ucs_run(scans, exported, tmp_path, "--ray", "local") == 2
    err = capfd.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "ucsnet-deploy[distributed]" in err[0], err
    # Ray's companions without --ray are refused, naming the flag.
    assert ucs_run(scans, exported, tmp_path, "--workers", 2) == 2
    assert "--workers: only with --ray" in capfd.readouterr().err


def test_worker_sees_the_driver_marker_only_with_its_token(tmp_path):
    from ucsnet_deploy.distributed.worker import remove_marker, sees_marker, write_marker

    marker = write_marker(tmp_path)
    assert sees_marker(*marker)
    assert not sees_marker(marker[0], "another run's token")
    remove_marker(marker)
    assert not sees_marker(*marker) and not list(tmp_path.iterdir())


# --------------------------------------------------------------------------------------------
# Ray Data, and a worker without the export at the driver's path


@pytest.fixture(scope="module")
def ray_here():
    """A Ray in this process (the driver), for the tests that call Ray themselves."""
    ray.init(num_cpus=2, object_store_memory=OBJECT_STORE_BYTES, include_dashboard=False, logging_level="ERROR",
             log_to_driver=False)
    yield ray
    ray.shutdown()


def test_ray_data_predictor_gives_the_depth_of_ucs_run_for_a_tiny_dataset(scans, exported, single_process, ray_here):
    from ucsnet_deploy.distributed.data import DepthPredictor, scan_rows

    rows = scan_rows(scans / "alpha", exported, views=VIEWS)
    ds = ray.data.from_items(rows).map_batches(
        DepthPredictor, fn_constructor_kwargs={"export_dir": str(exported), "threads": 1},
        batch_size=2, compute=ray.data.ActorPoolStrategy(size=1), num_cpus=1)
    out = ds.take_all()
    assert sorted(r["id"] for r in out) == [r["id"] for r in rows] and {r["scan"] for r in out} == {"alpha"}
    assert "images" not in out[0]
    worst = 0.0
    for r in out:
        expected = read_pfm(single_process / "alpha" / "depth" / f"{r['id']:08d}.pfm")
        assert r["depth"].shape == expected.shape == r["confidence"].shape == r["interval"].shape
        worst = max(worst, float(rel_diff(r["depth"], expected).max()))
    print(f"max relative depth difference of the Ray Data predictor from ucs-run: {worst:.3g}")
    assert worst <= DEPTH_RTOL


def test_worker_without_the_export_at_the_driver_path_unpacks_the_shipped_one(exported, ray_here, tmp_path,
                                                                               monkeypatch):
    from ucsnet_deploy.common.fsutil import sha256_file
    from ucsnet_deploy.distributed.worker import local_export, pack_export

    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))  # where a node unpacks it
    sha = sha256_file(exported / "manifest.json")
    pack = [ray.put(pack_export(exported))]
    assert local_export(exported, sha, pack) == exported  # visible: used where it is
    here = local_export(tmp_path / "not-on-this-node", sha, pack)
    assert here.parent == tmp_path
    assert sorted(p.name for p in here.iterdir()) == sorted(p.name for p in exported.iterdir())
    assert all((here / p.name).read_bytes() == p.read_bytes() for p in exported.iterdir())
