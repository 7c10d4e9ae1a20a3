"""The README's Python API example runs as written and gives what ucs-run writes."""

from __future__ import annotations

import contextlib
import os
import re
from pathlib import Path

import numpy as np
import pytest

from ucsnet_deploy.formats.pfm import read_pfm
from ucsnet_deploy.synth.scene import synthesize

README = Path(__file__).resolve().parents[1] / "README.md"


def readme_api_example() -> str:
    text = README.read_text(encoding="utf-8")
    section = text.split("## Python API", 1)[1]
    blocks = re.findall(r"```python\n(.*?)```", section, flags=re.S)
    assert blocks, "README.md: the Python API section has no python code block"
    return blocks[0]


@pytest.fixture(scope="module")
def api_workdir(exported, tmp_path_factory):
    work = tmp_path_factory.mktemp("api")
    synthesize(work / "scan", seed=31, views=4, width=160, height=128)
    os.symlink(exported, work / "export")
    return work


def test_readme_api_example_runs_and_matches_the_files_ucs_run_writes(api_workdir, monkeypatch, capsys):
    monkeypatch.chdir(api_workdir)
    namespace = {}
    exec(compile(readme_api_example(), str(README), "exec"), namespace)
    result, reports = namespace["result"], namespace["reports"]
    assert result.depth.shape == (128, 160) and result.stages[0]["depth"].shape == (32, 40)
    assert reports[0]["summary"]["views"] == 4 and Path(reports[0]["output"]) == api_workdir / "out" / "scan"
    on_disk = read_pfm(api_workdir / "out" / "scan" / "depth" / "00000000.pfm")
    # The in-memory view and the run's file are the same computation on the same inputs.
    np.testing.assert_allclose(result.depth, on_disk, rtol=1e-6)
    assert (api_workdir / "out" / "scan" / "fused.ply").is_file()
    assert "(128, 160)" in capsys.readouterr().out


def test_api_infer_on_arrays_equals_infer_view_on_the_same_scan(api_workdir):
    from ucsnet_deploy import api
    from ucsnet_deploy.formats import open_scan
    from ucsnet_deploy.formats.images import load_image

    model = api.open_export(api_workdir / "export", threads=1)
    scan = open_scan(api_workdir / "scan")
    by_view = model.infer_view(scan, ref=0, views=3)
    ids = by_view.view_ids
    cams = [scan.camera(v) for v in ids]
    images = np.stack([load_image(scan.image_path(v)) for v in ids])
    arrays = model.infer(images, [c.intrinsic for c in cams], [c.extrinsic for c in cams],
                         model.config.depth_range(cams[0]))
    for s in range(3):
        np.testing.assert_array_equal(arrays.stages[s]["depth"], by_view.stages[s]["depth"])
    np.testing.assert_array_equal(arrays.camera.intrinsic, by_view.camera.intrinsic)
    # The returned camera states the range it ran with, as a cam file would: the published rule
    # turns its d_min and DEPTH_INTERVAL back into the range given (not a zero interval).
    d_min, d_max = model.config.depth_range(cams[0])
    np.testing.assert_allclose(model.config.depth_range(arrays.camera), (d_min, d_max), rtol=1e-9)
    assert arrays.camera.depth_interval > 0


@pytest.mark.parametrize("bad", [(0.0, 1.0), (5.0, 5.0), (9.0, 3.0), (float("nan"), 2.0), (-1.0, 2.0)])
def test_api_infer_refuses_a_depth_range_that_is_not_increasing_and_positive(api_workdir, bad):
    from ucsnet_deploy import api

    model = api.open_export(api_workdir / "export", threads=1)
    images = np.zeros((2, 64, 80, 3), np.float32)
    K = np.array([[80.0, 0, 40], [0, 80, 32], [0, 0, 1]])
    moved = np.eye(4)
    moved[0, 3] = 0.1
    with pytest.raises(ValueError, match="^depth_range"):
        model.infer(images, [K, K], [np.eye(4), moved], bad)


@pytest.mark.parametrize("case", ["fusion without the sources for it", "output inside the scan"])
def test_api_run_refuses_before_any_work_what_ucs_run_refuses(api_workdir, tmp_path, case):
    """``Model.run`` goes through ucs-run's checks: a fusion whose min_consistent (ucs-run's
    --fuse-min-views) no view has the sources for (it wrote an empty fused.ply), an output inside
    the scan it reads; the message names the API's keyword, not the flag."""
    import shutil

    from ucsnet_deploy import api
    from ucsnet_deploy.common.errors import UcsError
    from ucsnet_deploy.formats.mvsnet import read_pair, write_pair

    scan = tmp_path / "scan"
    shutil.copytree(api_workdir / "scan", scan)
    out = tmp_path / "out"
    if case.startswith("fusion"):
        write_pair(scan / "pair.txt", [(ref, sources[:1]) for ref, sources in read_pair(scan / "pair.txt")])
        options, expect = {"fuse": True}, "fusion.min_consistent=2"
    else:
        out, options, expect = scan / "runs", {}, str(scan)
    model = api.open_export(api_workdir / "export", threads=1)
    with pytest.raises(UcsError, match=re.escape(expect)) as info:
        model.run(scan, out=out, **options)
    assert "--" not in str(info.value), str(info.value)
    assert not (out / "scan").exists()


def test_api_refuses_a_view_that_is_not_a_reference_view(api_workdir):
    from ucsnet_deploy import api

    model = api.open_export(api_workdir / "export", threads=1)
    with pytest.raises(ValueError, match="not a reference view"):
        model.infer_view(api_workdir / "scan", ref=99)


def test_api_prepares_the_backend_for_each_image_size_before_its_first_features(api_workdir):
    """The API's first view of a size costs what a later one does: the backend is prepared for
    the processed size before that view's features (as ucs-run's start-up does), once per size
    as far as the backend is concerned, and the results do not change."""
    from ucsnet_deploy import api

    model = api.open_export(api_workdir / "export", backend="openvino", threads=1)
    calls = []
    backend = model.backend
    original_prepare, original_features = backend.prepare, backend.features

    def prepare(h, w):
        calls.append(("prepare", h, w))
        original_prepare(h, w)

    def features(images):
        calls.append(("features",) + tuple(images.shape[-2:]))
        return original_features(images)

    backend.prepare, backend.features = prepare, features
    first = model.infer_view(api_workdir / "scan", ref=0, views=3)
    compiled = backend.compiled
    again = model.infer_view(api_workdir / "scan", ref=0, views=3, max_size=(160, 128))
    assert calls[0] == ("prepare", 128, 160), calls[:2]
    assert all(c[0] == "features" and c[1:] == (128, 160) for c in calls[1:4]), calls[:4]
    assert backend.compiled == compiled, "a second view of the same size compiled a graph"
    np.testing.assert_array_equal(first.depth, again.depth)
    small = model.infer_view(api_workdir / "scan", ref=0, views=3, max_size=(96, 64))
    at = calls.index(("prepare", *small.depth.shape))
    assert calls[at + 1] == ("features", *small.depth.shape), calls[at:at + 2]


@pytest.fixture(scope="module")
def scan_arrays(api_workdir):
    """A real view's inputs as arrays (reference 0 and two sources), with the model."""
    from ucsnet_deploy import api
    from ucsnet_deploy.formats import open_scan
    from ucsnet_deploy.formats.images import load_image

    model = api.open_export(api_workdir / "export", threads=1)
    scan = open_scan(api_workdir / "scan")
    ids = [0, 1, 2]
    cams = [scan.camera(v) for v in ids]
    images = np.stack([load_image(scan.image_path(v)) for v in ids])
    return (model, images, np.stack([c.intrinsic for c in cams]), np.stack([c.extrinsic for c in cams]),
            model.config.depth_range(cams[0]))


def _spoil(case, images, K, E, depth_range):
    images, K, E = images.copy(), K.copy(), E.copy()
    if case == "nan pixels":
        images[1, 5:9, 5:9, 0] = np.nan
    elif case == "infinite pixels":
        images[2, 0, 0] = np.inf
    elif case == "0-255 floats":
        images = images * 255.0
    elif case == "16-bit integers":
        images = np.round(images * 65535).astype(np.uint16)
    elif case == "ragged views":
        images = [images[0], images[1][:-32], images[2]]
    elif case == "complex dtype":
        images = images.astype(np.complex64)
    elif case == "no pixels":
        images = images[:, :0]
    elif case == "one intrinsic short":
        K = K[:2]
    elif case == "nan principal point":
        K[1, 0, 2] = np.nan
    elif case == "lower-triangular intrinsic":
        K[1, 1, 0] = 3.0
    elif case == "intrinsic scaled by 2":
        K[2] *= 2.0
    elif case == "infinite translation":
        E[1, 0, 3] = np.inf
    elif case == "projection matrix as extrinsic":
        E[2, 3] = [0.0, 0.0, 1.0, 0.0]
    elif case == "scaled rotation":
        E[1, :3, :3] *= 2.0
    elif case == "extrinsics 4x3":
        E = E[:, :, :3]
    elif case == "source at the reference's centre":
        E[2] = E[0]
    elif case == "source a million depths away":
        E[1, :3, 3] += 1e6 * depth_range[1]
    elif case == "depth range over 1000x":
        depth_range = (depth_range[0], depth_range[0] * 5000)
    elif case == "depth range of one value":
        depth_range = (depth_range[0],)
    elif case == "empty depth range":
        depth_range = (depth_range[0], depth_range[0] * (1 + 1e-9))
    else:
        assert case == "none", case
    return images, K, E, depth_range


#: case -> (the argument and view the message starts with, what it must say)
HOSTILE_ARRAYS = {
    "nan pixels": ("images[1]:", "NaN or infinite"),
    "infinite pixels": ("images[2]:", "NaN or infinite"),
    "0-255 floats": ("images[0]:", r"span \[0, \d{3}\].*divide 0-255"),
    "16-bit integers": ("images:", "uint16 values span.*16-bit"),
    "ragged views": ("images:", "not one numeric array"),
    "complex dtype": ("images:", "dtype complex64"),
    "no pixels": ("images:", r"got shape \(3, 0, 160, 3\)"),
    "one intrinsic short": ("intrinsics:", r"\(3, 3, 3\), one per image, got \(2, 3, 3\)"),
    "nan principal point": ("intrinsics[1]:", "not finite"),
    "lower-triangular intrinsic": ("intrinsics[1]:", "upper-triangular"),
    "intrinsic scaled by 2": ("intrinsics[2]:", "last entry is 2: expected 1"),
    "infinite translation": ("extrinsics[1]:", "not finite"),
    "projection matrix as extrinsic": ("extrinsics[2]:", "last row .* not a projection"),
    "scaled rotation": ("extrinsics[1]:", "not orthonormal"),
    "extrinsics 4x3": ("extrinsics:", r"\(3, 4, 4\) or \(3, 3, 4\), one per image, got \(3, 4, 3\)"),
    "source at the reference's centre": ("extrinsics[2]:", "same camera centre"),
    "source a million depths away": ("extrinsics[1]:", "cannot see the same points"),
    "depth range over 1000x": ("depth_range:", "spans 5e\\+03 x d_min"),
    "depth range of one value": ("depth_range:", r"got shape \(1,\)"),
    "empty depth range": ("depth_range:", "apart by more than"),
}


@pytest.mark.parametrize("case", sorted(HOSTILE_ARRAYS))
def test_api_infer_refuses_arrays_that_break_the_convention_naming_the_argument(scan_arrays, case):
    """Every such array is refused before the backend is prepared or any graph runs (a NaN pixel
    used to end in onnxruntime's GatherElements 'Out of range value in index tensor'; a NaN or
    singular camera gave finite, meaningless depth), with an error that names the argument and
    view and says what is wrong."""
    import re

    from ucsnet_deploy import api

    model, *inputs = scan_arrays
    with _backend_calls(model) as calls:
        with pytest.raises(api.ArrayError) as info:
            model.infer(*_spoil(case, *inputs))
    message = str(info.value)
    where, reason = HOSTILE_ARRAYS[case]
    assert message.startswith(where) and re.search(reason, message), message
    assert isinstance(info.value, ValueError) and not calls, (message, calls)


def test_the_backend_spy_sees_a_valid_call(scan_arrays):
    """The refusals above reach no backend call; on the same arrays unspoiled, the spy sees them."""
    model, *inputs = scan_arrays
    with _backend_calls(model) as calls:
        result = model.infer(*_spoil("none", *inputs))
    assert "features" in calls and np.isfinite(result.depth).all()


@contextlib.contextmanager
def _backend_calls(model):
    calls, backend = [], model.backend
    originals = {name: getattr(backend, name) for name in ("prepare", "features")}
    for name, method in originals.items():
        setattr(backend, name, lambda *a, _name=name, _method=method: calls.append(_name) or _method(*a))
    try:
        yield calls
    finally:
        for name, method in originals.items():
            setattr(backend, name, method)


def test_api_infer_takes_a_float32_rounded_last_row(scan_arrays):
    """A float32 pose inverted numerically ends in [~1e-8, ~1e-8, ~1e-8, 0.99999994], not exactly
    [0, 0, 0, 1]: that is still a rigid transform, and the result is that of the exact row."""
    model, images, K, E, depth_range = scan_arrays
    rounded = E.copy()
    rounded[:, 3] = [5.6e-9, -6.9e-12, 2.0e-8, 0.99999994]
    np.testing.assert_array_equal(model.infer(images, K, rounded, depth_range).depth,
                                  model.infer(images, K, E, depth_range).depth)


def test_api_infer_takes_uint8_images_and_3x4_extrinsics_as_their_float_and_4x4_forms(scan_arrays):
    model, images, K, E, depth_range = scan_arrays
    as_uint8 = np.round(images * 255).astype(np.uint8)
    reference = model.infer(as_uint8.astype(np.float32) / 255, K, E, depth_range)
    assert np.isfinite(reference.depth).all() and reference.depth.min() > 0
    np.testing.assert_array_equal(model.infer(as_uint8, K, E, depth_range).depth, reference.depth)
    np.testing.assert_array_equal(model.infer(as_uint8.astype(np.float32) / 255, K, E[:, :3], depth_range).depth,
                                  reference.depth)


def test_api_infer_accepts_the_overshoot_of_a_cubic_resize(scan_arrays):
    """A float image resized with a cubic kernel leaves [0, 1] a little at sharp edges; that is
    still an image in [0, 1], not one in 0-255."""
    import cv2

    model, images, K, E, depth_range = scan_arrays
    step = np.zeros_like(images)
    step[:, :, images.shape[2] // 2:] = 1.0
    h, w = images.shape[1:3]
    overshoot = np.stack([cv2.resize(cv2.resize(im, (w // 4, h // 4), interpolation=cv2.INTER_NEAREST), (w, h),
                                     interpolation=cv2.INTER_CUBIC) for im in step])
    assert overshoot.min() < 0 and overshoot.max() > 1
    mixed = np.clip(0.5 * images + 0.5 * overshoot, -1, 2).astype(np.float32)
    assert mixed.max() > 1 or mixed.min() < 0
    assert model.infer(mixed, K, E, depth_range).depth.shape == images.shape[1:3]


def test_depth_predictor_takes_uint8_rows_and_names_the_row_it_refuses(api_workdir, scan_arrays):
    """Ray Data's callable (called directly here: no cluster needed) gives a uint8 row the maps of
    its float / 255 form, and a row whose arrays are refused fails with the row's own columns."""
    from ucsnet_deploy.distributed.data import DepthPredictor

    _, images, K, E, depth_range = scan_arrays
    predictor = DepthPredictor(api_workdir / "export", threads=1)
    as_uint8 = np.round(images * 255).astype(np.uint8)
    batch = {"scan": np.array(["a", "b"]), "id": np.array([7, 8]),
             "images": [as_uint8, as_uint8.astype(np.float32) / 255],
             "intrinsics": [K, K], "extrinsics": [E, E], "depth_range": [depth_range, depth_range]}
    out = predictor(batch)
    np.testing.assert_array_equal(out["depth"][0], out["depth"][1])
    assert list(out["id"]) == [7, 8] and "images" not in out
    E_bad = E.copy()
    E_bad[1] = E_bad[0]
    batch["extrinsics"] = [E, E_bad]
    with pytest.raises(ValueError, match=r"^DepthPredictor: row 1 of the batch \(scan b, id 8\): extrinsics\[1\]: .*same "
                                         r"camera centre"):
        predictor(batch)
