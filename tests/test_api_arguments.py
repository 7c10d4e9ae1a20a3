"""The Python API checks every argument where it comes in: a wrong type or value is refused
before any work with a :class:`UcsError` naming the keyword (never a ucs-run flag), what was
given and what is expected; nothing is opened, read or written for a refused call."""

from __future__ import annotations

import re
import shutil

import numpy as np
import pytest

from ucsnet_deploy.common.errors import UcsError
from test_api import api_workdir  # noqa: F401  (the fixture: the README example's scan and export)




@pytest.fixture(scope="module")
def model(api_workdir):
    from ucsnet_deploy import api

    return api.open_export(api_workdir / "export", backend="onnxruntime", threads=1)


def _refused(error, call, keyword, *, kind=None):
    """``call()`` raises ``kind`` (default the API's ArgumentError), a UcsError whose message
    starts with ``keyword`` and names no command-line flag; the message."""
    from ucsnet_deploy import api

    with pytest.raises(UcsError) as info:
        call()
    exc, message = info.value, str(info.value)
    assert isinstance(exc, kind or api.ArgumentError), (type(exc), message)
    assert message.startswith(keyword), message
    assert not re.search(r"(?<![\w-])--[a-z]", message), f"names a command-line flag: {message}"
    if error is TypeError:
        assert isinstance(exc, TypeError) and isinstance(exc, api.ArgumentTypeError), (type(exc), message)
    return message


@pytest.fixture
def no_reading(monkeypatch):
    """Fails a test whose call opens a scan or reads a view."""
    from ucsnet_deploy import api

    def refuse(*args, **kwargs):
        raise AssertionError(f"read before the arguments were checked: {args}")

    monkeypatch.setattr(api, "open_scan", refuse)
    monkeypatch.setattr(api, "load_view_input", refuse)


#: (views, the error kind: ValueError a value out of range, TypeError a wrong type); a list, as
#: True == 1 would merge them in a dict
BAD_VIEWS = [(1, ValueError), (0, ValueError), (-5, ValueError), ("3", TypeError), (2.0, TypeError),
             (True, TypeError), (None, TypeError)]


@pytest.mark.parametrize("views, kind", BAD_VIEWS, ids=[repr(v) for v, _ in BAD_VIEWS])
def test_infer_view_refuses_views_that_are_not_an_int_of_at_least_2(api_workdir, model, no_reading, views, kind):
    """views=1 used to return a depth made from no source at all, 0 or -5 raised select_sources'
    bare 'n_views must be >= 1', "3" a TypeError from a comparison."""
    message = _refused(kind, lambda: model.infer_view(api_workdir / "scan", ref=0, views=views), "views: ")
    assert "at least 2" in message and repr(views) in message, message


@pytest.mark.parametrize("views, kind", [(1, ValueError), ("2", TypeError)])
def test_run_refuses_views_before_anything_is_written(api_workdir, model, tmp_path, views, kind):
    """run(views=1) used to fail in the scan's first view, blaming pair.txt, with OUT/scan/records/
    left behind."""
    out = tmp_path / "out"
    _refused(kind, lambda: model.run(api_workdir / "scan", out=out, views=views), "views: ")
    assert not out.exists()


def test_infer_view_refuses_a_ref_that_is_not_an_int_naming_its_type(api_workdir, model, no_reading):
    """ref="0" used to say 'view 0 is not a reference view', which it is."""
    message = _refused(TypeError, lambda: model.infer_view(api_workdir / "scan", ref="0"), "ref: ")
    assert "'0' (str)" in message, message
    _refused(TypeError, lambda: model.infer_view(api_workdir / "scan", ref=True), "ref: ")


def test_infer_view_names_ref_and_the_reference_views_for_an_unknown_view(api_workdir, model):
    message = _refused(ValueError, lambda: model.infer_view(api_workdir / "scan", ref=99), "ref: ")
    assert "view 99 is not a reference view" in message and "0, 1, 2, 3" in message, message


def test_infer_view_refuses_a_scan_that_is_neither_a_path_nor_a_scan(model, no_reading):
    _refused(TypeError, lambda: model.infer_view(5, ref=0), "scan: ")


#: max_size -> what the message must say
BAD_MAX_SIZES = {64: r"got 64 \(int\)", ("64", "64"): r"width is '64' \(str\)", (160,): r"got \(160,\)",
                 (8, 8): "width of 8", (160, 0): "height of 0", (160.0, 128): r"width is 160.0 \(float\)",
                 "160x128": r"got '160x128' \(str\)", None: "got None"}


@pytest.mark.parametrize("max_size", list(BAD_MAX_SIZES), ids=repr)
def test_infer_view_and_infer_refuse_a_max_size_that_is_not_a_pair_of_ints_fitting_the_export(
        api_workdir, model, no_reading, max_size):
    """max_size=64 used to raise "'int' object is not subscriptable", ("64", "64") a TypeError in
    formats/images.py; a side below the export's size multiple leaves no image a pixel (ucs-run
    refuses every image for it), so it is refused here at once."""
    from ucsnet_deploy import api

    for call in (lambda: model.infer_view(api_workdir / "scan", ref=0, max_size=max_size),
                 lambda: model.infer(np.zeros((2, 64, 64, 3), np.float32), [np.eye(3)] * 2, [np.eye(4)] * 2,
                                     (1.0, 2.0), max_size=max_size)):
        message = _refused(ValueError, call, "max_size: ", kind=api.ArrayError)
        assert "two ints of at least 32" in message and re.search(BAD_MAX_SIZES[max_size], message), message


def test_infer_view_refuses_use_depth_max_and_max_pixels_of_the_wrong_type(api_workdir, model, no_reading):
    _refused(TypeError, lambda: model.infer_view(api_workdir / "scan", ref=0, use_depth_max="yes"), "use_depth_max: ")
    _refused(ValueError, lambda: model.infer_view(api_workdir / "scan", ref=0, max_pixels=0), "max_pixels: ")


def test_infer_refuses_a_depth_range_that_is_not_a_pair_naming_it(model):
    from ucsnet_deploy import api

    images, K, E = np.zeros((2, 64, 64, 3), np.float32), [np.eye(3)] * 2, [np.eye(4)] * 2
    message = _refused(ValueError, lambda: model.infer(images, K, E, None), "depth_range: ", kind=api.ArrayError)
    assert "got None" in message, message
    _refused(ValueError, lambda: model.infer(images, K, E, "12"), "depth_range: ", kind=api.ArrayError)


#: open_export keyword -> (value, error kind, what the message must say)
BAD_OPEN_ARGUMENTS = {
    "threads str": ("threads", "2", TypeError, r"'2' \(str\)"),
    "threads float": ("threads", 1.5, TypeError, r"1.5 \(float\)"),
    "threads bool": ("threads", True, TypeError, r"True \(bool\)"),
    "threads zero": ("threads", 0, ValueError, "from 1 to 1024"),
    "threads thousands": ("threads", 100000, ValueError, "from 1 to 1024"),
    "keep_buffers str": ("keep_buffers", "no", TypeError, r"True or False, or None.*'no' \(str\)"),
    "precision unknown": ("precision", "fp8", ValueError, "'fp32', 'bf16', 'fp16'"),
    "precision type": ("precision", 32, TypeError, r"32 \(int\)"),
    "backend unknown": ("backend", "bogus", ValueError, "'auto', 'onnxruntime', 'openvino'"),
    "ops unknown": ("ops", "bogus", ValueError, "'fast', 'reference'"),
    "ops type": ("ops", None, TypeError, "'fast', 'reference'"),
    "providers entry": ("providers", ["CPUExecutionProvider", 1], TypeError, r"got 1 \(int\)"),
    "providers set": ("providers", {"CPUExecutionProvider"}, TypeError, r"\(set\)"),
    "export_dir type": ("export_dir", None, TypeError, "str or os.PathLike"),
}


@pytest.mark.parametrize("case", list(BAD_OPEN_ARGUMENTS))
def test_open_export_refuses_each_argument_of_the_wrong_type_or_value_before_opening(api_workdir, monkeypatch, case):
    """threads="2" or 1.5 and keep_buffers="no" used to be taken silently; ops="bogus" raised
    runtime/pipeline.py's bare ValueError after the export was opened."""
    from ucsnet_deploy import api

    def refuse(*args, **kwargs):
        raise AssertionError("the backend was opened before the arguments were checked")

    monkeypatch.setattr(api, "open_backend", refuse)
    keyword, value, kind, says = BAD_OPEN_ARGUMENTS[case]
    arguments = {"export_dir": api_workdir / "export", "backend": "onnxruntime", keyword: value}
    message = _refused(kind, lambda: api.open_export(**arguments), f"{keyword}")
    assert re.search(says, message), message


@pytest.mark.parametrize("arguments, keyword", [
    ({"backend": "onnxruntime", "precision": "bf16"}, "precision='bf16'"),
    ({"backend": "onnxruntime", "keep_buffers": False}, "keep_buffers=False"),
    ({"backend": "openvino", "providers": "CPUExecutionProvider"}, "providers"),
])
def test_open_export_names_the_keyword_of_an_option_the_backend_cannot_honour(api_workdir, arguments, keyword):
    """The backends' own refusals said --precision, --release-buffers, --providers."""
    from ucsnet_deploy import api

    message = _refused(ValueError, lambda: api.open_export(api_workdir / "export", threads=1, **arguments), keyword)
    assert "backend" in message, message


def test_open_export_takes_one_provider_as_a_string(api_workdir):
    """providers="CPUExecutionProvider" used to be split into its characters ('C', 'P', 'U', ...)."""
    from ucsnet_deploy import api

    model = api.open_export(api_workdir / "export", backend="onnxruntime", threads=1, providers="CPUExecutionProvider")
    assert model.backend.requested_providers == ["CPUExecutionProvider"]
    message = _refused(None, lambda: api.open_export(api_workdir / "export", backend="onnxruntime", threads=1,
                                                     providers="NoSuchExecutionProvider"), "providers: ",
                       kind=UcsError)
    assert "NoSuchExecutionProvider not available" in message, message


@pytest.fixture
def run_options(monkeypatch):
    """The RunOptions Model.run hands the runtime (which is not run: nothing is read or written)."""
    from ucsnet_deploy.runtime import run as runtime

    seen = []
    monkeypatch.setattr(runtime, "open_scans", lambda path, opts, out, export_dir: seen.append(opts) or ([], []))
    monkeypatch.setattr(runtime, "run_opened", lambda *args, **kwargs: [])
    return seen


def test_run_honours_progress_max_size_and_the_models_ops(api_workdir, model, tmp_path, run_options):
    """progress=True used to raise "got multiple values for keyword argument 'progress'"; ops
    followed RunOptions' default, not the model's."""
    from ucsnet_deploy import api

    model.run(api_workdir / "scan", out=tmp_path / "out", progress=True, max_size=(96, 64))
    model.run(api_workdir / "scan", out=tmp_path / "out")
    (first, second) = run_options
    assert first.progress is True and (first.max_width, first.max_height) == (96, 64) and first.ops == "fast"
    assert second.progress is False and second.max_size == (1600, 1184)
    reference = api.Model(model.backend, "reference")
    reference.run(api_workdir / "scan", out=tmp_path / "out")
    assert run_options[-1].ops == "reference"


#: run options -> (the keyword the message starts with, error kind, what it must say)
BAD_RUN_OPTIONS = {
    "unknown": ({"bogus": 1, "views": 3}, "run: ", TypeError, "no option bogus; expected keywords among views, "),
    "two sizes": ({"max_size": (96, 64), "max_width": 96}, "run: ", TypeError, "max_size and max_width"),
    "max_size": ({"max_size": 64}, "max_size: ", ValueError, "two ints"),
    "max_width": ({"max_width": 10}, "max_width: ", ValueError, "at least 32"),
    "max_height type": ({"max_height": "64"}, "max_height: ", TypeError, r"'64' \(str\)"),
    "fuse": ({"fuse": "yes"}, "fuse: ", TypeError, "True or False"),
    "overwrite": ({"overwrite": 1}, "overwrite: ", TypeError, "True or False"),
    "ops": ({"ops": "bogus"}, "ops: ", ValueError, "'fast', 'reference'"),
    "max_pixels": ({"max_pixels": -1}, "max_pixels: ", ValueError, "at least 1"),
    "fusion type": ({"fusion": {"min_consistent": 1}}, "fusion: ", TypeError, "FusionSettings"),
}


@pytest.mark.parametrize("case", list(BAD_RUN_OPTIONS))
def test_run_refuses_options_by_name_before_anything_is_read_or_written(api_workdir, model, tmp_path, run_options,
                                                                          case):
    from ucsnet_deploy import api

    options, keyword, kind, says = BAD_RUN_OPTIONS[case]
    message = _refused(kind, lambda: model.run(api_workdir / "scan", out=tmp_path / "out", **options), keyword,
                       kind=api.ArrayError if keyword == "max_size: " else None)
    assert re.search(says, message), message
    assert not run_options and not (tmp_path / "out").exists()


@pytest.mark.parametrize("field, value, kind", [("min_consistent", -1, ValueError), ("min_confidence", 2.0, ValueError),
                                                ("max_reprojection_px", 0.0, ValueError),
                                                ("max_relative_depth", "0.01", TypeError)])
def test_run_refuses_fusion_settings_ucs_run_would_refuse_naming_the_field(api_workdir, model, tmp_path, run_options,
                                                                            field, value, kind):
    from ucsnet_deploy.runtime.fusion import FusionSettings

    fusion = FusionSettings(**{field: value})
    _refused(kind, lambda: model.run(api_workdir / "scan", out=tmp_path / "out", fuse=True, fusion=fusion),
             f"fusion.{field}: ")
    assert not run_options


@pytest.mark.parametrize("where", ["path", "out"])
def test_run_refuses_a_path_or_out_that_is_no_path(api_workdir, model, tmp_path, run_options, where):
    paths = {"path": api_workdir / "scan", "out": tmp_path / "out", where: 5}
    message = _refused(TypeError, lambda: model.run(paths["path"], out=paths["out"]), f"{where}: ")
    assert "5 (int)" in message and "os.PathLike" in message, message


def test_run_says_the_keyword_where_ucs_run_names_its_flag(api_workdir, model, tmp_path):
    """What ucs-run refuses before it starts says --out and --fuse-min-views there; here out and
    fusion.min_consistent."""
    from ucsnet_deploy.formats.mvsnet import read_pair, write_pair

    scan = tmp_path / "scan"
    shutil.copytree(api_workdir / "scan", scan)
    message = _refused(None, lambda: model.run(scan, out=scan / "runs"), "out: ", kind=UcsError)
    assert "would overlap the input scan" in message, message
    write_pair(scan / "pair.txt", [(ref, sources[:1]) for ref, sources in read_pair(scan / "pair.txt")])
    message = _refused(None, lambda: model.run(scan, out=tmp_path / "out", fuse=True), "fusion.min_consistent=2: ",
                       kind=UcsError)
    assert not (tmp_path / "out" / "scan").exists()


def test_every_refusal_of_the_api_is_a_ucs_error_that_one_except_catches(api_workdir, model):
    """The documented promise: ``except UcsError`` catches every user error of the API."""
    from ucsnet_deploy import api

    calls = [lambda: model.infer_view(api_workdir / "scan", ref=0, views=1),
             lambda: model.infer_view(api_workdir / "scan", ref="0"),
             lambda: model.infer_view(api_workdir / "nowhere", ref=0),
             lambda: api.open_export(api_workdir / "export", threads="2"),
             lambda: api.open_export(api_workdir / "nowhere"),
             lambda: model.infer(np.zeros((1, 8, 8, 3)), [], [], (1, 2))]
    for call in calls:
        with pytest.raises(UcsError):
            call()
    assert issubclass(api.ArgumentTypeError, api.ArgumentError) and issubclass(api.ArgumentError, ValueError)
    assert api.UcsError is UcsError
