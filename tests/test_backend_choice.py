"""``--backend auto``, the default: it opens the backend it says it chose, prefers a GPU provider,
then OpenVINO, then onnxruntime on the CPU, runs ``--precision bf16``, falls back to onnxruntime
where OpenVINO cannot be imported (simulated by making its import fail) and refuses, naming the
option, what only OpenVINO offers; the report records the choice and why."""

from __future__ import annotations

import argparse
import json
import sys

import pytest

from ucsnet_deploy.backends import BackendOptions, backend_class, open_backend
from ucsnet_deploy.backends.args import add_backend_arguments, backend_options
from ucsnet_deploy.backends.auto import choose_backend, openvino_import_error
from ucsnet_deploy.backends.openvino import cpu_capabilities, runs_precision
from ucsnet_deploy.common.errors import ExportDirError

CPU_ONLY = ["CPUExecutionProvider"]


@pytest.fixture
def no_openvino(monkeypatch):
    """OpenVINO's import fails, as on a machine where it is not installed."""
    for name in [m for m in sys.modules if m == "openvino" or m.startswith("openvino.")]:
        monkeypatch.delitem(sys.modules, name)
    monkeypatch.setitem(sys.modules, "openvino", None)  # ``import openvino`` now raises ImportError
    assert openvino_import_error() is not None


@pytest.fixture(scope="module")
def have_openvino():
    if openvino_import_error() is not None:
        pytest.skip(f"OpenVINO cannot be imported here ({openvino_import_error()}): auto cannot pick it")


def test_auto_is_the_default_backend_of_the_shared_options():
    parser = argparse.ArgumentParser()
    add_backend_arguments(parser)
    args = parser.parse_args([])
    assert args.backend == "auto" and backend_options(args) == BackendOptions()
    assert "auto" in parser.format_help()


def test_auto_on_the_cpu_picks_openvino_and_opens_exactly_that(exported, have_openvino):
    assert choose_backend(BackendOptions(), CPU_ONLY)[0] == "openvino"
    backend = open_backend("auto", exported, threads=1)
    assert backend.name == "openvino" and type(backend) is backend_class("openvino")
    info = backend.describe()
    assert info["backend"] == "openvino" and info["requested"] == "auto" and info["chosen"] == "openvino"
    assert "fastest" in info["why"] and "fp32" in info["why"]
    assert info["precision"] == "fp32" and info["startup_ms"] > 0


def test_auto_with_bf16_runs_openvino_in_bf16_where_this_cpu_can(exported, have_openvino):
    if not runs_precision("bf16"):  # a CPU without AVX512-BF16 or AMX: refused, not run in fp32
        with pytest.raises(ExportDirError, match=r"^--precision bf16: this CPU has no BF16 support in OpenVINO "
                                                 r"\(it offers [^)]*FP32[^)]*\); use --precision fp32$"):
            open_backend("auto", exported, threads=1, precision="bf16")
        print(f"this CPU has no BF16 in OpenVINO ({', '.join(cpu_capabilities())}): checked the refusal only")
        return
    backend = open_backend("auto", exported, threads=1, precision="bf16")
    assert backend.name == "openvino" and backend.precision == "bf16"
    assert "--precision bf16" in backend.describe()["why"]


def test_without_openvino_auto_falls_back_to_onnxruntime_and_says_why(exported, no_openvino):
    name, why = choose_backend(BackendOptions(), CPU_ONLY)
    assert name == "onnxruntime" and "OpenVINO cannot be imported" in why
    backend = open_backend("auto", exported, threads=1)
    assert backend.name == "onnxruntime" and backend.providers == ["CPUExecutionProvider"]
    assert backend.describe()["chosen"] == "onnxruntime" and "OpenVINO" in backend.describe()["why"]


@pytest.mark.parametrize("options, flag", [(BackendOptions(precision="bf16"), "--precision bf16"),
                                           (BackendOptions(precision="fp16"), "--precision fp16"),
                                           (BackendOptions(keep_buffers=True), "--keep-buffers"),
                                           (BackendOptions(keep_buffers=False), "--release-buffers")])
def test_without_openvino_what_only_openvino_offers_is_refused_not_run_otherwise(exported, no_openvino, options, flag):
    with pytest.raises(ExportDirError) as info:
        open_backend("auto", exported, options)
    message = str(info.value)
    assert flag in message and "OpenVINO" in message and "pip install openvino" in message


def test_a_gpu_provider_is_preferred_to_every_cpu_backend():
    gpu = ["CUDAExecutionProvider", "CPUExecutionProvider"]
    name, why = choose_backend(BackendOptions(), gpu)
    assert name == "onnxruntime-cuda" and "CUDAExecutionProvider" in why
    both = ["TensorrtExecutionProvider", "CUDAExecutionProvider", "CPUExecutionProvider"]
    assert choose_backend(BackendOptions(), both)[0] == "onnxruntime-cuda"
    assert choose_backend(BackendOptions(), ["TensorrtExecutionProvider", "CPUExecutionProvider"])[0] == \
        "onnxruntime-tensorrt"


def test_a_gpu_does_not_take_what_only_openvino_offers(have_openvino):
    gpu = ["CUDAExecutionProvider", "CPUExecutionProvider"]
    assert choose_backend(BackendOptions(precision="bf16"), gpu)[0] == "openvino"
    assert choose_backend(BackendOptions(keep_buffers=True), gpu)[0] == "openvino"
    assert choose_backend(BackendOptions(keep_buffers=False), gpu)[0] == "openvino"
    assert choose_backend(BackendOptions(), gpu)[0] == "onnxruntime-cuda"


def test_providers_name_onnxruntime(exported):
    options = BackendOptions(providers=("CPUExecutionProvider",))
    assert choose_backend(options, CPU_ONLY) == ("onnxruntime", "--providers names onnxruntime execution providers")
    backend = open_backend("auto", exported, options)
    assert backend.name == "onnxruntime" and backend.describe()["chosen"] == "onnxruntime"


def test_auto_refuses_a_precision_no_backend_has():
    with pytest.raises(ExportDirError, match="--precision int4"):
        backend_class("auto").check_options(BackendOptions(precision="int4"))


def test_ucs_run_with_no_backend_flag_reports_what_auto_chose(exported, tmp_path, capsys):
    from ucsnet_deploy.runtime.cli import main
    from ucsnet_deploy.synth.scene import synthesize

    scan = tmp_path / "scan"
    synthesize(scan, seed=5, views=2, width=64, height=64)
    assert main([str(scan), "--model", str(exported), "--out", str(tmp_path / "out"), "--views", "2",
                 "--threads", "1", "--no-progress"]) == 0
    report = json.loads((tmp_path / "out" / "scan" / "report.json").read_text())
    expected, why = choose_backend(BackendOptions(threads=1))
    assert report["backend"] == expected and report["chosen"] == expected and report["requested"] == "auto"
    assert report["why"] == why
    assert report["startup_ms"] > 0 and report["kernels"]["ms"] > 0
