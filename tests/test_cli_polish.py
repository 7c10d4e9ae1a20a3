"""What a newcomer meets first: --version and defaults on every tool, and reports that say what ran."""

from __future__ import annotations

import importlib
import json
import re

import pytest

import ucsnet_deploy
from ucsnet_deploy.synth.scene import synthesize

#: Every console script of pyproject.toml, and its parser.
TOOLS = {
    "ucs-export": "ucsnet_deploy.export.cli",
    "ucs-run": "ucsnet_deploy.runtime.cli",
    "ucs-synth": "ucsnet_deploy.synth.cli",
    "ucs-train": "ucsnet_deploy.training.cli",
    "ucs-eval": "ucsnet_deploy.runtime.eval_cli",
    "ucs-demo": "ucsnet_deploy.demo.cli",
    "ucs-bench": "ucsnet_deploy.bench.cli",
    "ucs-web": "ucsnet_deploy.web.cli",
    "ucs-colmap": "ucsnet_deploy.colmap.cli",
    "ucs-stereo": "ucsnet_deploy.stereo.cli",
}


def test_every_console_script_is_covered_here():
    import tomllib
    from pathlib import Path

    scripts = tomllib.loads((Path(__file__).resolve().parents[1] / "pyproject.toml").read_text())["project"]["scripts"]
    assert set(TOOLS) <= set(scripts), f"tools without a test here: {set(scripts) - set(TOOLS)}"


@pytest.mark.parametrize("tool", sorted(TOOLS))
def test_version_prints_the_package_version_and_exits_0(tool, capsys):
    module = importlib.import_module(TOOLS[tool])
    with pytest.raises(SystemExit) as exc:
        module.build_parser().parse_args(["--version"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    assert tool in out and ucsnet_deploy.__version__ in out


@pytest.mark.parametrize("tool", sorted(TOOLS))
def test_every_option_with_a_value_shows_its_default(tool):
    """An option that has a default value (not None, not a flag; 0 is a value) says it in --help,
    and says what it is."""
    parser = importlib.import_module(TOOLS[tool]).build_parser()
    help_text = parser.format_help()
    formatter = parser._get_formatter()
    for action in parser._actions:
        if not action.option_strings or any(action.default is v for v in (None, False, True)) or action.help is None:
            continue
        if action.default == "==SUPPRESS==":
            continue
        flag = max(action.option_strings, key=len)
        shown = formatter._get_help_string(action) % {**vars(action), "prog": parser.prog}
        assert "default" in shown, f"{tool} {flag}: no default shown in {shown!r}"
        assert not re.search(r"\(default: *\)", shown), f"{tool} {flag}: an empty default shown in {shown!r}"
        assert flag in help_text


@pytest.mark.parametrize("value", ["4", "0", "1,x", ","])
def test_fp32_stages_outside_1_to_3_is_a_usage_error(value, capsys):
    from ucsnet_deploy.training.cli import build_parser

    with pytest.raises(SystemExit) as exc:
        build_parser().parse_args(["out", "--fp32-stages", value])
    assert exc.value.code == 2
    assert "--fp32-stages" in capsys.readouterr().err
    assert build_parser().parse_args(["out", "--fp32-stages", "3,1"]).fp32_stages == (0, 2)
    assert build_parser().parse_args(["out"]).fp32_stages == ()


def test_package_version_has_one_source():
    from importlib import metadata

    assert metadata.version("ucsnet-deploy") == ucsnet_deploy.__version__


@pytest.fixture(scope="module")
def small_run(exported, tmp_path_factory):
    from ucsnet_deploy.runtime.cli import main

    work = tmp_path_factory.mktemp("polish")
    synthesize(work / "scan", seed=5, views=3, width=160, height=128)
    return work


def test_report_records_the_providers_onnxruntime_runs_not_the_requested_list(small_run, exported, monkeypatch):
    import onnxruntime as ort

    from ucsnet_deploy.runtime.cli import main

    # An onnxruntime that falls back from what was asked: the report must say what ran.
    monkeypatch.setattr(ort.InferenceSession, "get_providers", lambda self: ["CPUExecutionProvider", "FallbackEP"])
    out = small_run / "out_providers"
    assert main([str(small_run / "scan"), "--model", str(exported), "--out", str(out), "--no-progress",
                 "--providers", "CPUExecutionProvider"]) == 0
    report = json.loads((out / "scan" / "report.json").read_text())
    assert report["providers"] == ["CPUExecutionProvider", "FallbackEP"]
    assert report["requested_providers"] == ["CPUExecutionProvider"]


def test_report_has_timestamp_cpu_wall_time_startup_and_marks_the_warm_up_view(small_run, exported, capsys):
    import datetime

    from ucsnet_deploy.runtime.cli import main

    out = small_run / "out_report"
    assert main([str(small_run / "scan"), "--model", str(exported), "--out", str(out), "--no-progress"]) == 0
    report = json.loads((out / "scan" / "report.json").read_text())
    started = datetime.datetime.fromisoformat(report["started"])
    assert abs((datetime.datetime.now(datetime.timezone.utc) - started).total_seconds()) < 600
    assert report["cpu"]["cores"] >= 1 and report["cpu"]["model"]
    assert report["wall_seconds"] > 0 and report["startup_ms"] > 0
    assert [v["warm_up"] for v in report["views"]] == [True, False, False]
    printed = capsys.readouterr().out
    assert str(out / "scan") in printed, "the summary must say where the outputs went"


@pytest.mark.parametrize("args, needle", [(["--threads", "-1"], "--threads"), (["--threads", "5000"], "at most 1024"),
                                          (["--views", "1"], "--views"), (["--seed", "-3"], "--seed"),
                                          (["--size", "16x16"], "--size"), (["--size", "9000x480"], "--size")])
def test_ucs_demo_refuses_bad_options_before_writing_anything(args, needle, tmp_path, capsys):
    from ucsnet_deploy.demo import cli as demo_cli

    out = tmp_path / "demo"
    assert demo_cli.main(["--out", str(out), *args]) == 2
    err = capsys.readouterr().err
    assert needle in err and "Traceback" not in err and "internal error" not in err, err
    assert not out.exists()  # no scene and no export before the refusal


@pytest.mark.parametrize("case", ["someone's file in OUT/export", "a checkpoint that is text"])
def test_ucs_demo_refuses_what_a_later_step_would_before_the_scene(case, tmp_path, capsys):
    from ucsnet_deploy.demo import cli as demo_cli

    out = tmp_path / "demo"
    args = ["--out", str(out), "--size", "64x64", "--views", "3"]
    if case.startswith("someone"):
        (out / "export").mkdir(parents=True)
        (out / "export" / "notes.txt").write_text("mine\n")
        needle = str(out / "export")
    else:
        (tmp_path / "text.ckpt").write_text("not a checkpoint\n")
        args += ["--checkpoint", str(tmp_path / "text.ckpt")]
        needle = "text.ckpt"
    assert demo_cli.main(args) == 2
    err = capsys.readouterr().err
    assert needle in err and "Traceback" not in err and "internal error" not in err, err
    assert not (out / "scene").exists()  # refused before the scene was generated


def test_ucs_demo_with_two_views_fuses_with_the_one_source_each_view_has(tmp_path, monkeypatch):
    """--views 2 is accepted by its parser: the run it starts must be one ucs-run's fusion check
    takes (the default --fuse-min-views 2 needs two sources)."""
    import ucsnet_deploy.export.exporter as exporter
    import ucsnet_deploy.runtime.run as run
    from ucsnet_deploy.demo import cli as demo_cli

    from ucsnet_deploy.common.errors import UcsError

    seen = []

    def run_scans(path, export_dir, out_root, options, **kw):
        run.open_scans(path, options, out_root)  # ucs-run's checks, fusion's included
        seen.append(options.fusion.min_consistent)
        raise UcsError("stopped here by the test")

    monkeypatch.setattr(exporter, "export_checkpoint", lambda *a, **k: None)
    monkeypatch.setattr(run, "run_scans", run_scans)
    assert demo_cli.main(["--out", str(tmp_path / "demo"), "--size", "64x64", "--views", "2"]) == 2
    assert seen == [1]


def test_ucs_demo_reads_the_checkpoint_once_and_hands_it_to_the_export(tmp_path, monkeypatch, capsys):
    """ucs-demo read the checkpoint to refuse a bad one early, and the export read it again
    (about a second): the export now takes the object read. Stopped after the export's model is
    built (no graph is exported)."""
    import ucsnet_deploy.export.exporter as exporter
    import ucsnet_deploy.models.checkpoint as checkpoint
    from ucsnet_deploy.common.errors import UcsError
    from ucsnet_deploy.demo import cli as demo_cli

    reads, built = [], []
    real_read, real_model_from = checkpoint.read_checkpoint, checkpoint.model_from

    def read_checkpoint(path, *args, **kwargs):
        reads.append(path)
        return real_read(path, *args, **kwargs)

    def model_from(obj, path, config=None):
        built.append(obj)
        return real_model_from(obj, path, config)

    def stop(config):
        raise UcsError("stopped here by the test")

    monkeypatch.setattr(checkpoint, "read_checkpoint", read_checkpoint)
    monkeypatch.setattr(checkpoint, "model_from", model_from)
    monkeypatch.setattr(exporter, "graph_specs", stop)  # the first step after the export's model
    assert demo_cli.main(["--out", str(tmp_path / "demo"), "--size", "64x64", "--views", "2"]) == 2
    assert "stopped here by the test" in capsys.readouterr().err
    assert len(reads) == 1, reads
    assert len(built) == 2 and built[0] is built[1], "the export did not build its model from the object read"


_PRINTER = """
import select
import sys
import time
from ucsnet_deploy.common.errors import cli_entry

@cli_entry
def main(argv):
    if sys.argv[1] == "other":  # a broken pipe that is not stdout's: an error to report
        raise BrokenPipeError(32, "Broken pipe")
    for i in range(int(sys.argv[1])):
        print("line", i, flush=i == 0)  # the first line out at once, the rest in the buffer
    if sys.argv[2:] == ["wait"]:  # until the reader has gone (poll: an error on the pipe's write end)
        poller = select.poll()
        poller.register(1, select.POLLOUT)
        deadline = time.monotonic() + 60
        while not any(ev & select.POLLERR for _, ev in poller.poll(0)) and time.monotonic() < deadline:
            time.sleep(0.01)
    return 0

raise SystemExit(main())
"""


@pytest.mark.parametrize("lines", [30, 200000])  # all in the buffer at exit; many blocks while running
def test_a_reader_that_closes_the_pipe_early_stops_the_tool_quietly(lines, tmp_path):
    import os
    import subprocess
    import sys

    # As a user runs it: `tool | head -n 1`, in a shell of its own (the pipe is the shell's: no
    # process this test suite forks holds its read end open).
    script = tmp_path / "tool.py"
    script.write_text(_PRINTER)
    shell = f'"{sys.executable}" "{script}" {lines} wait | head -n 1; echo "status ${{PIPESTATUS[0]}}" >&2'
    # Block-buffered, as a tool's stdout into a pipe is (PYTHONUNBUFFERED would write each line at once).
    env = {k: v for k, v in os.environ.items() if k != "PYTHONUNBUFFERED"}
    done = subprocess.run(["bash", "-c", shell], capture_output=True, timeout=120, env=env)
    assert done.stdout == b"line 0\n"
    assert done.stderr == b"status 141\n", done.stderr  # the shell's status for SIGPIPE, nothing said
    done = subprocess.run([sys.executable, "-c", _PRINTER, str(lines)], capture_output=True, stdin=subprocess.DEVNULL)
    assert done.returncode == 0 and done.stdout.count(b"\n") == lines  # a reader that stays: all of it


def test_a_broken_pipe_that_is_not_stdout_is_reported():
    import subprocess
    import sys

    done = subprocess.run([sys.executable, "-c", _PRINTER, "other"], capture_output=True, text=True)
    assert done.returncode == 1 and "Broken pipe" in done.stderr and "Traceback" not in done.stderr, done.stderr
