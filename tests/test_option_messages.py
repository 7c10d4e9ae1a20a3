"""A refusal of an option carries which option it is (``exc.option``, a field name) and each
front end says it its own way: ``ucs-run`` as its flag, the API as its keyword, ``ucs-bench`` as
its contender suffix. Nothing here opens an export."""

from __future__ import annotations

import pytest

from ucsnet_deploy.backends import BackendOptions, backend_class
from ucsnet_deploy.common.errors import ExportDirError, UcsError
from ucsnet_deploy.common.options import RUN_FLAGS, Option

#: (backend, options it cannot honour, the field refused, ucs-run's words, the API's words)
REFUSALS = [
    ("onnxruntime", BackendOptions(precision="bf16"), "precision", "--precision bf16: ", "precision='bf16': "),
    ("onnxruntime", BackendOptions(keep_buffers=True), "keep_buffers", "--keep-buffers: ", "keep_buffers=True: "),
    ("onnxruntime", BackendOptions(keep_buffers=False), "keep_buffers", "--release-buffers: ", "keep_buffers=False: "),
    ("openvino", BackendOptions(providers=("CPUExecutionProvider",)), "providers", "--providers: ", "providers: "),
    ("onnxruntime", BackendOptions(threads=0), "threads", "--threads 0: ", "threads=0: "),
    ("auto", BackendOptions(precision="int4"), "precision", "--precision int4: ", "precision='int4': "),
]


@pytest.mark.parametrize("backend, options, field, flag, keyword", REFUSALS,
                         ids=[f"{r[0]}-{r[3].split(':')[0].strip()}" for r in REFUSALS])
def test_a_backends_refusal_names_its_option_field_and_each_front_end_says_it_its_own_way(backend, options, field,
                                                                                           flag, keyword):
    from ucsnet_deploy.api import _keyword

    with pytest.raises(ExportDirError) as info:
        backend_class(backend).check_options(options)
    exc = info.value
    assert exc.option == field, (exc.option, str(exc))
    assert str(exc).startswith(flag), str(exc)
    assert exc.phrased(_keyword).startswith(keyword), exc.phrased(_keyword)
    assert "--" not in exc.phrased(_keyword), exc.phrased(_keyword)
    # The rest of the message is the same words in every front end.
    assert str(exc)[len(flag):].replace("--backend openvino", "backend='openvino'") == \
        exc.phrased(_keyword)[len(keyword):]


def test_a_hint_naming_another_option_is_said_in_the_front_ends_terms_too():
    from ucsnet_deploy.api import _keyword

    with pytest.raises(ExportDirError) as info:
        backend_class("onnxruntime").check_options(BackendOptions(precision="fp16"))
    assert "use --backend openvino for reduced precision" in str(info.value)
    assert "use backend='openvino' for reduced precision" in info.value.phrased(_keyword)


@pytest.mark.parametrize("suffix, flag", [("keep", "--keep-buffers"), ("release", "--release-buffers")])
def test_ucs_bench_says_the_buffer_option_as_its_contender_suffix(suffix, flag):
    from ucsnet_deploy.bench.bench import parse_contender

    with pytest.raises(UcsError) as info:
        parse_contender(f"onnxruntime:fp32:{suffix}")
    message = str(info.value)
    assert message.startswith(f"--backends onnxruntime:fp32:{suffix}: :{suffix}: does not apply"), message
    assert flag not in message, message


def test_an_error_without_options_is_left_as_it_is_and_other_commands_keep_their_flags():
    """Only the options a message holds are said anew: a suggested command of another tool
    (``ucs-export ... --out EXPORT_DIR``) is text, and keeps its flags in the API."""
    from ucsnet_deploy.api import _keyword

    plain = ExportDirError("x.ckpt: a file; export it first: ucs-export x.ckpt --out EXPORT_DIR")
    assert plain.option is None and plain.reworded(_keyword) is plain
    mixed = ExportDirError(Option("out"), ": overlaps; run ucs-export x.ckpt --out EXPORT_DIR, then ",
                           Option("export_dir"))
    assert str(mixed) == "--out: overlaps; run ucs-export x.ckpt --out EXPORT_DIR, then --model"
    reworded = mixed.reworded(_keyword)
    assert type(reworded) is ExportDirError and reworded.option == "out"
    assert str(reworded) == "out: overlaps; run ucs-export x.ckpt --out EXPORT_DIR, then export_dir"


def test_the_api_refuses_a_checkpoint_given_as_export_naming_ucs_exports_own_flag(tmp_path):
    from ucsnet_deploy import api

    checkpoint = tmp_path / "x.ckpt"
    checkpoint.write_bytes(b"not read")
    with pytest.raises(ExportDirError) as info:
        api.open_export(checkpoint)
    assert f"ucs-export {checkpoint} --out EXPORT_DIR" in str(info.value), str(info.value)


def test_every_option_a_message_can_name_is_a_flag_of_ucs_run():
    """RUN_FLAGS, how messages say an option on the command line, holds ucs-run's own flags."""
    from ucsnet_deploy.runtime.cli import build_parser

    flags = set(build_parser()._option_string_actions)
    named = {f for v in RUN_FLAGS.values() for f in (v.values() if isinstance(v, dict) else [v])}
    assert named <= flags, sorted(named - flags)
    with pytest.raises(KeyError):
        Option("thread")  # a misspelt option fails where the message is written, not in front of a user


@pytest.mark.parametrize("multiple", [32, 64])
@pytest.mark.parametrize("size", [(8, 8), (160, 31), (31, 160), (32, 32), (63, 64), (64, 64), (1600, 1184)])
def test_ucs_run_and_the_api_refuse_a_max_size_by_one_rule_naming_the_multiple_and_the_option(size, multiple):
    """The API refused a side below the export's size multiple, ucs-run --max-size took any
    positive side (and then refused every image in turn): one rule now, said by each front end."""
    from ucsnet_deploy import api
    from ucsnet_deploy.runtime.run import RunOptions, check_max_size

    width, height = size
    refused = min(size) < multiple
    try:
        check_max_size(RunOptions(max_width=width, max_height=height), multiple)
        run_refused = None
    except UcsError as exc:
        run_refused = str(exc)
    try:
        api._checked_max_size(size, multiple)
        api_refused = None
    except api.ArrayError as exc:
        api_refused = str(exc)
    assert (run_refused is not None) == (api_refused is not None) == refused, (run_refused, api_refused)
    if refused:
        assert run_refused.startswith(f"--max-size {width}x{height}: "), run_refused
        assert api_refused.startswith("max_size: "), api_refused
        for message in (run_refused, api_refused):
            assert f"{multiple} pixels" in message and message.count("size multiple") == 1, message


def test_an_error_built_of_several_plain_parts_is_one_message_and_survives_pickling():
    import pickle

    from ucsnet_deploy.common.errors import ScanError

    exc = ScanError("colmap: holds fused.ply; ", "this run would remove it")
    assert str(exc) == "colmap: holds fused.ply; this run would remove it"
    assert exc.option is None and exc.phrased(str) == str(exc)
    again = pickle.loads(pickle.dumps(exc))
    assert type(again) is ScanError and str(again) == str(exc)


@pytest.mark.parametrize("flag, field, bad, meaning", [
    ("--fuse-min-views", "min_consistent", -1, "source views that must agree on a point"),
    ("--fuse-confidence", "min_confidence", 1.5, "the smallest stage-3 confidence kept"),
    ("--fuse-reprojection", "max_reprojection_px", 0, "the largest reprojection error in pixels"),
])
def test_a_fusion_setting_out_of_bounds_says_what_the_setting_is_in_both_front_ends(flag, field, bad, meaning,
                                                                                      capsys):
    import dataclasses

    from ucsnet_deploy import api
    from ucsnet_deploy.runtime.cli import build_parser
    from ucsnet_deploy.runtime.fusion import FusionSettings

    with pytest.raises(SystemExit) as stop:
        build_parser().parse_args(["scan", "--model", "m", "--out", "o", flag, str(bad)])
    assert stop.value.code == 2
    err = capsys.readouterr().err
    assert f"argument {flag}: " in err and meaning in err and f"got {bad}" in err and "'" not in err.splitlines()[-1]
    with pytest.raises(api.ArgumentError) as refused:
        api._checked_fusion(dataclasses.replace(FusionSettings(), **{field: bad}), FusionSettings)
    assert str(refused.value).startswith(f"fusion.{field}: ") and meaning in str(refused.value)


def test_the_api_says_keep_going_as_its_keyword_for_a_workspace_with_a_missing_image(exported, tmp_path):
    from test_colmap_convert import write_workspace

    from ucsnet_deploy import api

    ws = write_workspace(tmp_path / "ws")
    (ws / "images" / "c_view.png").unlink()
    model = api.open_export(exported, threads=1)
    with pytest.raises(UcsError) as refused:
        model.run(ws, tmp_path / "out")
    message = str(refused.value)
    assert "c_view.png" in message and "keep_going=True" in message and "--keep-going" not in message, message
