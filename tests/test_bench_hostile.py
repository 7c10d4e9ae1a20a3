"""ucs-bench fed bad options, a --work-dir that is not its own and a --json over its work dir or
an input: one line naming the flag and the path, exit 2, no traceback, refused before any work,
and nothing of the user's replaced or written over."""

from __future__ import annotations

import json

import pytest

from hostile_support import Untouched, assert_one_line_error, assert_usage_error, run_tool

import ucsnet_deploy.bench.bench as bench_module

#: Options that keep a real run small (where one gets as far as run_bench).
SMALL = ["--size", "128x96", "--views", "3", "--reps", "1", "--warmup", "0", "--threads", "1",
         "--backends", "onnxruntime:fp32", "--no-memory"]


@pytest.fixture
def no_bench(monkeypatch):
    """Fail the test if the benchmark starts (each refusal comes before any work)."""
    def refuse(*a, **k):
        raise AssertionError("the benchmark ran before the refusal")

    monkeypatch.setattr(bench_module, "run_bench", refuse)


def _fake_run(monkeypatch):
    """run_bench replaced by one that does nothing and returns an empty result (what the CLI does
    around it is what is tested)."""
    calls = []

    def fake(*a, **k):
        calls.append(k.get("work_dir"))
        return {"contenders": {}}

    monkeypatch.setattr(bench_module, "run_bench", fake)
    monkeypatch.setattr(bench_module, "format_result", lambda r: "")
    return calls


def _users_export(folder):
    """What ``ucs-export ... --out folder`` leaves (a manifest and graphs), as far as the bench can tell."""
    folder.mkdir(parents=True)
    (folder / "manifest.json").write_text(json.dumps({"format": "ucsnet-deploy-export", "planes": [32, 16, 8],
                                                      "checkpoint": {"sha256": "1" * 64}}) + "\n")
    (folder / "features.onnx").write_bytes(b"the user's graph")
    return folder


# --------------------------------------------------------------------------------------------
# Options


@pytest.mark.parametrize("flag, value", [("--threads", "0"), ("--threads", "-1"), ("--warmup", "-5"),
                                         ("--reps", "0"), ("--views", "1"), ("--sweep-reps", "0"),
                                         ("--threads", "two")])
def test_option_out_of_range_is_a_usage_error_before_any_work(capsys, no_bench, flag, value):
    rc, _, err = run_tool("ucs-bench", [flag, value, "--no-memory"], capsys)
    assert_usage_error(rc, err, flag)


# --------------------------------------------------------------------------------------------
# The work dir is the bench's own


def _users_notes(work: Path) -> None:
    work.mkdir()
    (work / "notes.txt").write_text("mine\n")


@pytest.mark.parametrize("held, named", [(lambda w: _users_export(w / "export"), "export"),
                                         (_users_notes, "notes.txt")], ids=["a_users_export", "other_files"])
def test_work_dir_the_bench_did_not_make_is_refused_naming_what_it_holds(held, named, tmp_path, capsys, no_bench):
    work = tmp_path / "W1"
    held(work)
    keep = Untouched(tmp_path)
    rc, _, err = run_tool("ucs-bench", [*SMALL, "--work-dir", work], capsys)
    assert_one_line_error(rc, err, "--work-dir", str(work), named)
    keep.check("a refused ucs-bench")


def test_work_dir_that_is_a_file_is_refused(tmp_path, capsys, no_bench):
    work = tmp_path / "W"
    work.write_text("mine\n")
    rc, _, err = run_tool("ucs-bench", [*SMALL, "--work-dir", work], capsys)
    assert_one_line_error(rc, err, "--work-dir", str(work), "not a directory")
    assert work.read_text() == "mine\n"


def test_a_work_dir_the_bench_made_is_reused_but_a_users_export_put_in_it_is_not_replaced(
        tmp_path, capsys, monkeypatch):
    work = tmp_path / "W"
    calls = _fake_run(monkeypatch)
    assert run_tool("ucs-bench", [*SMALL, "--work-dir", work], capsys)[0] == 0
    assert run_tool("ucs-bench", [*SMALL, "--work-dir", work], capsys)[0] == 0  # its own: reused
    assert len(calls) == 2
    assert not [p.name for p in work.iterdir() if "lock" in p.name], "the lock file stayed after the run"
    _users_export(work / "export")  # the user's ucs-export --out W/export
    keep = Untouched(tmp_path)
    monkeypatch.setattr(bench_module, "run_bench", lambda *a, **k: pytest.fail("the benchmark ran"))
    rc, _, err = run_tool("ucs-bench", [*SMALL, "--work-dir", work], capsys)
    assert_one_line_error(rc, err, "--work-dir", str(work / "export"))
    keep.check("a refused ucs-bench")


def test_an_export_the_bench_wrote_in_its_work_dir_may_be_replaced(tmp_path, capsys, monkeypatch):
    """The bench's own export (of another checkpoint, say) is not the user's: it is replaced."""
    import ucsnet_deploy.export.exporter as exporter

    class Stop(Exception):
        pass

    def fake_export(checkpoint, out_dir, **kw):
        out_dir.mkdir(parents=True, exist_ok=True)
        (out_dir / "manifest.json").write_text(json.dumps({"checkpoint": {"sha256": "2" * 64}}) + "\n")

    def stop(*a, **k):
        raise Stop

    work = tmp_path / "W"
    with monkeypatch.context() as m:
        _fake_run(m)
        assert run_tool("ucs-bench", [*SMALL, "--work-dir", work], capsys)[0] == 0  # made and marked
    with monkeypatch.context() as m:
        m.setattr(exporter, "export_checkpoint", fake_export)
        m.setattr(bench_module, "read_export", stop)  # right after the export
        with pytest.raises(Stop):
            bench_module.run_bench(128, 96, views=3, backends=(), reps=1, warmup=0, threads=1, memory=False,
                                   work_dir=work, log=lambda m: None)
    assert (work / "export" / "manifest.json").is_file()
    calls = _fake_run(monkeypatch)
    rc, _, err = run_tool("ucs-bench", [*SMALL, "--work-dir", work], capsys)
    assert rc == 0, err
    assert calls == [str(work)]


def test_a_second_bench_in_a_busy_work_dir_is_refused_naming_the_holder(tmp_path, capsys, monkeypatch):
    import os

    from ucsnet_deploy.runtime.outdir import OutputLock

    work = tmp_path / "W"
    _fake_run(monkeypatch)
    assert run_tool("ucs-bench", [*SMALL, "--work-dir", work], capsys)[0] == 0
    monkeypatch.setattr(bench_module, "run_bench", lambda *a, **k: pytest.fail("the benchmark ran"))
    with OutputLock(work, tool="ucs-bench", what="work dir"):
        rc, _, err = run_tool("ucs-bench", [*SMALL, "--work-dir", work], capsys)
    assert_one_line_error(rc, err, str(work), "ucs-bench", f"pid {os.getpid()}")


# --------------------------------------------------------------------------------------------
# --json apart from the work dir and the inputs


@pytest.mark.parametrize("where", ["export/manifest.json", "results.json", "."])
def test_json_in_the_work_dir_is_refused_before_any_work(tmp_path, capsys, monkeypatch, where):
    work = tmp_path / "W1"
    calls = _fake_run(monkeypatch)
    assert run_tool("ucs-bench", [*SMALL, "--work-dir", work], capsys)[0] == 0
    assert calls
    (work / "export").mkdir()
    (work / "export" / "manifest.json").write_text("{}\n")
    keep = Untouched(tmp_path)
    monkeypatch.setattr(bench_module, "run_bench", lambda *a, **k: pytest.fail("the benchmark ran"))
    target = work / where
    rc, _, err = run_tool("ucs-bench", [*SMALL, "--work-dir", work, "--json", target], capsys)
    assert_one_line_error(rc, err, "--json", str(target))
    keep.check("a refused ucs-bench")


def test_json_over_the_checkpoint_is_refused(tmp_path, capsys, no_bench):
    ckpt = tmp_path / "mine.ckpt"
    ckpt.write_bytes(b"weights")
    rc, _, err = run_tool("ucs-bench", [*SMALL, "--checkpoint", ckpt, "--json", ckpt], capsys)
    assert_one_line_error(rc, err, "--json", "--checkpoint")
    assert ckpt.read_bytes() == b"weights"


def test_json_that_is_a_directory_is_refused_before_the_benchmark(tmp_path, capsys, no_bench):
    target = tmp_path / "results"
    target.mkdir()
    rc, _, err = run_tool("ucs-bench", [*SMALL, "--json", target], capsys)
    assert_one_line_error(rc, err, "--json", str(target), "directory")
    assert not any(target.iterdir())


def test_json_under_a_file_is_refused_before_the_benchmark(tmp_path, capsys, no_bench):
    (tmp_path / "notes.txt").write_text("mine\n")
    target = tmp_path / "notes.txt" / "results.json"
    rc, _, err = run_tool("ucs-bench", [*SMALL, "--json", target], capsys)
    assert_one_line_error(rc, err, "--json", str(tmp_path / "notes.txt"))
