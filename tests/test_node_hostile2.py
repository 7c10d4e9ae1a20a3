"""``examples/node/run.js`` against a damaged export and hostile scan files: a manifest that points
outside the export or holds values the Python reader refuses, a graph that is not the portable one,
a PNG whose data stops short, an image header that declares gigapixels, numbers Python's
``float()`` does not read. Each is refused as ``ucs-run`` refuses it: exit 2, one line naming the
file and the key or line, nothing written.

Skipped, with the reason, where ``node`` or the example's packages are absent (as tests/test_node.py).
"""

from __future__ import annotations

import json
import re
import shutil
import struct
import subprocess
import time
import zlib
from pathlib import Path

import cv2
import numpy as np
import pytest
from portable_support import png_scan, portable_export
from test_node import FAST, NODE_DIR, _assert_refused, _leftovers, _node, _node_binary, run_node

from ucsnet_deploy.common.errors import ScanError
from ucsnet_deploy.formats.images import load_image
from ucsnet_deploy.formats.mvsnet import read_cam, read_pair


@pytest.fixture(scope="module")
def export_dir(peaked_checkpoint, tmp_path_factory):
    _node()  # skip before the export costs anything
    return portable_export(peaked_checkpoint, tmp_path_factory)


@pytest.fixture
def small_scan(tmp_path, tmp_path_factory) -> Path:
    """A fresh 3-view 160x128 PNG scan named ``myscan``, the test's own to change."""
    scan = tmp_path / "scans" / "myscan"
    shutil.copytree(png_scan(tmp_path_factory, views=3), scan)
    return scan


def _copy_export(export_dir: Path, dest: Path) -> Path:
    shutil.copytree(export_dir, dest)
    return dest


def _edit_manifest(export: Path, edit) -> None:
    path = export / "manifest.json"
    manifest = json.loads(path.read_text())
    manifest = edit(manifest)
    path.write_text(json.dumps(manifest, indent=2))


def _sha256(path: Path) -> str:
    import hashlib

    return hashlib.sha256(path.read_bytes()).hexdigest()


def _refused_before_work(proc, out: Path, *names):
    _assert_refused(proc, *names)
    assert not (out / "myscan").exists() and _leftovers(out) == []


# 1. the portable graph is a file of the export folder --------------------------------------------

@pytest.mark.parametrize("case", ["relative path out", "absolute path", "link out", "subfolder"])
def test_node_runner_refuses_a_portable_graph_outside_the_export(case, export_dir, small_scan, tmp_path):
    export = _copy_export(export_dir, tmp_path / "exports" / "ex")
    outside = tmp_path / "elsewhere"
    outside.mkdir()
    shutil.copyfile(export_dir / "ucsnet.onnx", outside / "ucsnet.onnx")  # the same bytes: its sha256 matches
    if case == "link out":
        (export / "ucsnet.onnx").unlink()
        (export / "ucsnet.onnx").symlink_to(outside / "ucsnet.onnx")
    else:
        name = {"relative path out": "../../elsewhere/ucsnet.onnx", "absolute path": str(outside / "ucsnet.onnx"),
                "subfolder": "sub/ucsnet.onnx"}[case]
        if case == "subfolder":
            (export / "sub").mkdir()
            shutil.copyfile(export_dir / "ucsnet.onnx", export / "sub" / "ucsnet.onnx")

        def point(m):
            m["portable"]["file"] = name
            return m
        _edit_manifest(export, point)
    out = tmp_path / "out"
    proc = run_node(export, small_scan, out, *FAST, check=False)
    _refused_before_work(proc, out, export / "manifest.json", "'portable.file'",
                         "not a file name inside the export folder")


def test_node_runner_follows_a_link_to_a_graph_inside_the_export(export_dir, small_scan, tmp_path):
    # What is refused is leaving the folder, not a link as such (as common/manifest.py's file_in_export).
    export = _copy_export(export_dir, tmp_path / "ex")
    (export / "ucsnet.onnx").rename(export / "graph-v1.onnx")
    (export / "ucsnet.onnx").symlink_to("graph-v1.onnx")
    run_node(export, small_scan, tmp_path / "out", *FAST)
    assert (tmp_path / "out" / "myscan" / "depth" / "00000000.pfm").is_file()


# 2. a damaged manifest names its key --------------------------------------------------------------

def _set(*keys_and_value):
    *keys, value = keys_and_value

    def edit(m):
        d = m
        for k in keys[:-1]:
            d = d[k]
        d[keys[-1]] = value
        return m
    return edit


def _drop(*keys):
    def edit(m):
        d = m
        for k in keys[:-1]:
            d = d[k]
        del d[keys[-1]]
        return m
    return edit


def _stage1_as_portable(m, export=None):
    m["portable"]["file"] = m["graphs"]["stage1"]["file"]
    m["portable"]["sha256"] = m["graphs"]["stage1"]["sha256"]
    return m


#: (case, edit of the manifest, the key its message names). Each value is one the Python reader
#: refuses (checked below, with common/manifest.py's read_manifest).
MANIFEST_CASES = [
    ("manifest null", lambda m: None, "'format'"),
    ("manifest a list", lambda m: [m], "'format'"),
    ("format_version 99", _set("format_version", 99), "'format_version'"),
    ("format_version true", _set("format_version", True), "'format_version'"),
    ("model missing", _drop("model"), "'model'"),
    ("model key missing", _drop("model", "feature_channels"), "'model.feature_channels'"),
    ("planes [1, 2, 3]", _set("model", "planes", [1, 2, 3]), "'model.planes'"),
    ("planes of two stages", _set("model", "planes", [64, 32]), "'model.planes'"),
    ("interval_scale -5", _set("model", "interval_scale", -5), "'model.interval_scale'"),
    ("interval_scale a string", _set("model", "interval_scale", "1.5"), "'model.interval_scale'"),
    ("depth_interval_factor 0", _set("model", "depth_interval_factor", 0), "'model.depth_interval_factor'"),
    ("feature_scales [4, 2]", _set("model", "feature_scales", [4, 2]), "'model.feature_scales'"),
    ("feature_scales [8, 4, 2]", _set("model", "feature_scales", [8, 4, 2]), "'model.feature_scales'"),
    ("size_multiple 0", _set("model", "size_multiple", 0), "'model.size_multiple'"),
    ("size_multiple 16", _set("model", "size_multiple", 16), "'model.size_multiple'"),
    ("feature_channels", _set("model", "feature_channels", [8, 16, 32]), "'model.feature_channels'"),
    ("sampling", _set("model", "sampling", "nearest"), "'model.sampling'"),
    ("graphs.feature missing", _drop("graphs", "feature"), "'graphs.feature'"),
    ("graphs.stage2 file out", _set("graphs", "stage2", "file", "/etc/passwd"), "'graphs.stage2.file'"),
    ("portable.file '.'", _set("portable", "file", "."), "'portable.file'"),
    ("portable.file ''", _set("portable", "file", ""), "'portable.file'"),
    ("portable.sha256 missing", _drop("portable", "sha256"), "'portable.sha256'"),
]


@pytest.mark.parametrize("case, edit, key", MANIFEST_CASES, ids=[c[0] for c in MANIFEST_CASES])
def test_node_runner_refuses_a_damaged_manifest_naming_its_key(case, edit, key, export_dir, small_scan, tmp_path):
    from ucsnet_deploy.backends.export_dir import read_export
    from ucsnet_deploy.common.errors import UcsError
    from ucsnet_deploy.common.manifest import portable_graph

    export = _copy_export(export_dir, tmp_path / "ex")
    _edit_manifest(export, edit)
    with pytest.raises(UcsError):  # the Python runtime refuses this manifest too
        info = read_export(export)
        portable_graph(info.manifest, export)
    out = tmp_path / "out"
    proc = run_node(export, small_scan, out, *FAST, check=False)
    _refused_before_work(proc, out, export / "manifest.json", key)


def test_node_runner_refuses_a_split_graph_named_as_the_portable_one(export_dir, small_scan, tmp_path):
    # stage1.onnx with its own, correct sha256: the digest matches, the graph is not the one fed.
    export = _copy_export(export_dir, tmp_path / "ex")
    _edit_manifest(export, _stage1_as_portable)
    out = tmp_path / "out"
    proc = run_node(export, small_scan, out, *FAST, check=False)
    _refused_before_work(proc, out, export / "stage1.onnx", "images", "projections", "depth_range")
    assert "cost_volume" in proc.stderr  # what the graph takes instead


def test_node_runner_refuses_a_portable_graph_without_a_map_it_writes(export_dir, small_scan, tmp_path):
    import onnx

    export = _copy_export(export_dir, tmp_path / "ex")
    model = onnx.load(str(export / "ucsnet.onnx"))
    kept = [o for o in model.graph.output if o.name != "interval_stage2"]
    assert len(kept) == len(model.graph.output) - 1
    del model.graph.output[:]
    model.graph.output.extend(kept)
    onnx.save(model, str(export / "ucsnet.onnx"))
    _edit_manifest(export, _set("portable", "sha256", _sha256(export / "ucsnet.onnx")))
    out = tmp_path / "out"
    proc = run_node(export, small_scan, out, *FAST, check=False)
    _refused_before_work(proc, out, export / "ucsnet.onnx", "interval_stage2")


# 3, 4. images: short data, gigapixel headers -----------------------------------------------------

def _chunk(kind: bytes, data: bytes) -> bytes:
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)


def _png(width: int, height: int, rows: int) -> bytes:
    """An 8-bit RGB PNG whose header says ``width`` x ``height`` and whose (complete, valid) zlib
    stream holds only ``rows`` rows."""
    raw = b"".join(b"\x00" + bytes(range(256)) * (3 * width // 256) + b"\x80" * (3 * width % 256) for _ in range(rows))
    return (b"\x89PNG\r\n\x1a\n" + _chunk(b"IHDR", struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0))
            + _chunk(b"IDAT", zlib.compress(raw)) + _chunk(b"IEND", b""))


def test_node_runner_refuses_a_png_whose_data_ends_before_its_last_row(export_dir, small_scan, tmp_path):
    image = small_scan / "images" / "00000001.png"
    h, w = cv2.imread(str(image)).shape[:2]
    image.write_bytes(_png(w, h, rows=h // 4))
    with pytest.raises(ScanError):  # OpenCV: "Not enough image data"; ucs-run refuses it
        load_image(image)
    out = tmp_path / "out"
    proc = run_node(export_dir, small_scan, out, *FAST, check=False)
    _refused_before_work(proc, out, image, "image data")


def test_node_runner_reads_a_png_whose_data_is_whole_in_many_chunks(export_dir, small_scan, tmp_path):
    # The check counts the data of every IDAT chunk: an image split in small chunks is whole.
    image = small_scan / "images" / "00000001.png"
    pixels = cv2.imread(str(image))
    h, w = pixels.shape[:2]
    raw = b"".join(b"\x00" + pixels[y, :, ::-1].tobytes() for y in range(h))
    data = zlib.compress(raw)
    chunks = b"".join(_chunk(b"IDAT", data[i:i + 100]) for i in range(0, len(data), 100))
    image.write_bytes(b"\x89PNG\r\n\x1a\n" + _chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0)) + chunks
                      + _chunk(b"IEND", b""))
    assert np.array_equal(cv2.imread(str(image)), pixels)
    run_node(export_dir, small_scan, tmp_path / "out", *FAST, "--ref", 0)


def _jpeg_declaring(width: int, height: int) -> bytes:
    """A real small JPEG whose start-of-frame marker is rewritten to say ``width`` x ``height``."""
    _, buf = cv2.imencode(".jpg", np.full((16, 16, 3), 128, np.uint8))
    data = bytearray(buf.tobytes())
    sof = data.index(b"\xff\xc0")
    data[sof + 5:sof + 9] = struct.pack(">HH", height, width)
    return bytes(data)


@pytest.mark.parametrize("kind", ["png", "jpg"])
def test_node_runner_refuses_a_gigapixel_header_before_decoding(kind, export_dir, small_scan, tmp_path):
    image = small_scan / "images" / f"00000001.{kind}"  # a .jpg is read before the .png beside it
    image.write_bytes(_png(24000, 24000, rows=1) if kind == "png" else _jpeg_declaring(24000, 24000))
    assert image.stat().st_size < 10_000
    with pytest.raises(ScanError, match="refused before decoding"):  # ucs-run's limit refuses it too
        load_image(image)
    out = tmp_path / "out"
    start = time.monotonic()
    proc = subprocess.run([_node(), str(NODE_DIR / "run.js"), str(export_dir), str(small_scan), str(out),
                           *map(str, FAST)], capture_output=True, text=True, timeout=120)
    # Decoding 24000x24000 took pngjs 37 s and 9 GB; the header is read in microseconds.
    assert time.monotonic() - start < 30
    _refused_before_work(proc, out, image, "24000x24000", "before decoding")


# 5. numbers: Python's float() grammar -------------------------------------------------------------

#: Tokens for a number in pair.txt (a score) and a cam file (an extrinsic entry); each is read or
#: refused as Python's reader reads or refuses it. (Python also reads digits of other scripts;
#: the Node reader does not, and they are not listed.)
TOKENS = ["0x1", "0x10", "1_0.5", "1__0", "_1", "1_", ".5", "5.", "-.5e-3", "+1E+2", "1e", ".", "0b1", "1e400",
          "inf", "-Infinity", "nan", "NaN", "1,5", "0o7", "00012", "1e5_0", "12.25"]


def _js_read(kind: str, files: list[Path]) -> list[dict]:
    script = ("const scan = require(process.argv[1]);"
              "console.log(JSON.stringify(JSON.parse(process.argv[2]).map((f) => {"
              f"try {{ const r = scan.{kind}(f); return {{ ok: r }}; }} catch (e) {{ return {{ error: e.message }}; }} }})));")
    proc = subprocess.run([_node_binary(), "-e", script, str(NODE_DIR / "lib" / "scan.js"),
                           json.dumps([str(f) for f in files])], capture_output=True, text=True, timeout=60, check=True)
    return json.loads(proc.stdout)


def _py_read(reader, path: Path):
    try:
        return {"ok": reader(path)}
    except ScanError as exc:
        return {"error": str(exc)}


@pytest.mark.parametrize("where", ["pair score", "cam entry"])
def test_node_reads_numbers_as_python_float_reads_them(where, small_scan, tmp_path):
    _node_binary()
    files = []
    for i, token in enumerate(TOKENS):
        path = tmp_path / f"{i:02d}.txt"
        if where == "pair score":
            lines = (small_scan / "pair.txt").read_text().split("\n")
            parts = lines[2].split()
            parts[2] = token
            lines[2] = " ".join(parts)
        else:
            lines = (small_scan / "cams" / "00000000_cam.txt").read_text().split("\n")
            parts = lines[1].split()
            # An entry whose value does not matter: the translation's x, by any value it may take.
            parts[3] = token
            lines[1] = " ".join(parts)
        path.write_text("\n".join(lines), encoding="utf-8")
        files.append(path)
    js = _js_read("readPair" if where == "pair score" else "readCam", files)
    reader = read_pair if where == "pair score" else read_cam
    accepted = 0
    for token, path, got in zip(TOKENS, files, js):
        py = _py_read(reader, path)
        if "error" in py:
            assert "error" in got, f"{token!r}: Python refuses it ({py['error']}), Node reads {got['ok']}"
            if "expected a" in py["error"]:  # the number itself: the same message (file, line, what,
                assert got["error"] == py["error"], token  # the token as Python's repr shows it)
        else:
            accepted += 1
            assert "ok" in got, f"{token!r}: Python reads it, Node refuses it: {got['error']}"
            if where == "cam entry":
                assert got["ok"]["extrinsic"][0][3] == py["ok"].extrinsic[0, 3], token
    assert 0 < accepted < len(TOKENS)


def test_node_runner_refuses_a_hex_cam_entry_as_ucs_run_does(export_dir, small_scan, tmp_path):
    cam = small_scan / "cams" / "00000000_cam.txt"
    lines = cam.read_text().split("\n")
    parts = lines[1].split()
    parts[0] = "0x1"
    lines[1] = " ".join(parts)
    cam.write_text("\n".join(lines))
    with pytest.raises(ScanError) as info:
        read_cam(cam)
    out = tmp_path / "out"
    proc = run_node(export_dir, small_scan, out, *FAST, check=False)
    _refused_before_work(proc, out, str(info.value))


# 6. what the README claims is what is tested -------------------------------------------------------

def test_node_readme_states_the_depth_bound_the_tests_check():
    from portable_support import DEPTH_P99_RTOL

    fidelity = (NODE_DIR / "README.md").read_text(encoding="utf-8").split("\n## Fidelity\n")[1].split("\n## ")[0]
    text = " ".join(fidelity.split())
    stated = [float(x) for x in re.findall(r"\d+(?:\.\d+)?e-\d+", text)]
    assert DEPTH_P99_RTOL in stated and "tests/test_node.py" in text, stated
    # The two onnxruntime builds do not agree to the bit: the README may not say they do.
    assert "bit for bit in" not in text and "matches `ucs-run --portable` bit for bit" not in text
    top = " ".join((Path(__file__).resolve().parents[1] / "README.md").read_text(encoding="utf-8").split())
    assert "exact parity" not in top
