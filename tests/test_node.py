"""``examples/node/run.js``: the portable export in Node.js (onnxruntime-node) reproduces the Python
runtime's depth, with the scan parsing, the published resize rule and the camera math in JS, and
writes ``ucs-run``'s layout (maps, processed cameras and images, report) so that the Python fusion
turns its output into the cloud ``ucs-run --portable --fuse`` makes.

Skipped, with the reason, where ``node`` is absent; the tests that run a graph also where
``examples/node/node_modules`` is not installed (``npm run setup`` there, or
``scripts/node_setup.sh``, installs it). The command-line tests need node only: ``--help`` and
usage errors work before the packages are installed.
"""

from __future__ import annotations

import json
import re
import shutil
import signal
import subprocess
from pathlib import Path

import numpy as np
import pytest
from portable_support import DEPTH_P99_RTOL, STAGE_SUFFIXES, png_scan, portable_export, rel_diff, split_run, ucs_run

from ucsnet_deploy.formats.images import load_image, resize_for_network
from ucsnet_deploy.formats.mvsnet import find_image, read_cam, read_pair
from ucsnet_deploy.formats.pfm import read_pfm
from ucsnet_deploy.formats.ply import read_ply
from ucsnet_deploy.runtime.fusion import ViewMaps, fuse_views
from ucsnet_deploy.runtime.report import LATENCY_KEYS

NODE_DIR = Path(__file__).resolve().parents[1] / "examples" / "node"
#: Needs a resize by the published rule: 176x150 floors to 160x128.
RESIZED = (176, 150)
#: Fusion over Node's output and ucs-run's may differ by this fraction of points where the depth
#: maps are not identical (thread counts, a different onnxruntime build).
POINT_COUNT_RTOL = 0.03
#: What run.js writes into each OUT_DIR/<scan> it makes, and what tells a later run that it made it.
MARKER = ".ucs-node-run.json"
#: Small, quick runs for the tests of what is written where (3 views at 160x128, one thread).
FAST = ("--views", 3, "--threads", 1)


def _node_binary() -> str:
    node = shutil.which("node")
    if node is None:
        pytest.skip("node is not installed: the Node.js example cannot run")
    return node


def _node() -> str:
    node = _node_binary()
    for pkg in ("onnxruntime-node", "pngjs", "jpeg-js"):
        if not (NODE_DIR / "node_modules" / pkg).is_dir():
            pytest.skip(f"{NODE_DIR / 'node_modules' / pkg} is missing: run `npm run setup` in {NODE_DIR} "
                        "(or scripts/node_setup.sh) to install the Node.js example's dependencies")
    return node


def run_node(*args, check=True, cwd=None, node=None) -> subprocess.CompletedProcess:
    proc = subprocess.run([node or _node(), str(NODE_DIR / "run.js"), *map(str, args)], capture_output=True,
                          text=True, timeout=300, cwd=cwd)
    if check:
        assert proc.returncode == 0, f"node run.js exited {proc.returncode}:\n{proc.stdout}\n{proc.stderr}"
    return proc


@pytest.fixture(scope="module")
def export_dir(peaked_checkpoint, tmp_path_factory):
    _node()  # skip before the export costs anything
    return portable_export(peaked_checkpoint, tmp_path_factory)


@pytest.fixture(scope="module")
def scan(tmp_path_factory):
    return png_scan(tmp_path_factory)


@pytest.fixture(scope="module")
def node_out(export_dir, scan, tmp_path_factory) -> Path:
    """Every reference view of ``scan`` through run.js, started in the scan with SCAN_DIR ``.``;
    returns OUT_DIR/<scan name>."""
    out = tmp_path_factory.mktemp("node-run")
    run_node(export_dir, ".", out, "--all", "--views", 5, "--threads", 2, cwd=scan)
    return out / scan.name


@pytest.fixture(scope="module")
def portable_out(export_dir, scan, tmp_path_factory) -> Path:
    """``ucs-run --portable --fuse`` of ``scan``: OUT/<scan name>."""
    out = tmp_path_factory.mktemp("portable-run")
    assert ucs_run(scan, export_dir, out, "--portable", "--fuse") == 0
    return out / scan.name


def _compare_depth(node_out: Path, py_out: Path, ref: int):
    name = f"{ref:08d}"
    for suffix in STAGE_SUFFIXES:
        py = read_pfm(py_out / "depth" / f"{name}{suffix}.pfm")
        js = read_pfm(node_out / "depth" / f"{name}{suffix}.pfm")
        assert js.shape == py.shape, f"{name}{suffix}"
        p99 = np.percentile(rel_diff(js, py), 99)
        assert p99 <= DEPTH_P99_RTOL, f"{name}{suffix}.pfm: depth p99 relative difference {p99:.3g}"


def _processed(scan: Path, vid: int):
    """The camera and 8-bit image of a view as the Python runtime processes them (default size)."""
    cam = read_cam(scan / "cams" / f"{vid:08d}_cam.txt")
    img, K = resize_for_network(load_image(find_image(scan, vid)), cam.intrinsic, 1600, 1184, 32)
    return K, np.clip(np.rint(img * 255), 0, 255).astype(np.uint8)


def _files(root: Path) -> set[str]:
    return {p.relative_to(root).as_posix() for p in root.rglob("*") if p.is_file()}


# --------------------------------------------------------------------------------------------
# Depth, cameras, images


def test_node_runner_reproduces_python_runtime_depth_for_every_view(export_dir, scan, node_out, tmp_path_factory):
    py_out = split_run(scan, export_dir, tmp_path_factory)
    refs = [ref for ref, _ in read_pair(scan / "pair.txt")]
    written = sorted(p.name for p in (node_out / "depth").iterdir())
    assert written == sorted(f"{r:08d}{s}.pfm" for r in refs for s in STAGE_SUFFIXES)
    for kind in ("confidence", "interval"):
        assert len(list((node_out / kind).glob("*.pfm"))) == len(written)
    for ref in refs:
        _compare_depth(node_out, py_out, ref)


def test_node_runner_resizes_and_scales_intrinsics_like_python(export_dir, tmp_path, tmp_path_factory):
    scan = png_scan(tmp_path_factory, *RESIZED, views=4, seed=32)
    py_out = split_run(scan, export_dir, tmp_path_factory, "--views", 3)
    ref = read_pair(scan / "pair.txt")[1][0]
    # Started in a subfolder of the scan, SCAN_DIR "..": the output is still named after the scan.
    proc = run_node(export_dir, "..", tmp_path, "--ref", ref, "--views", 3, "--threads", 2, cwd=scan / "cams")
    out = tmp_path / scan.name
    assert "160x128" in proc.stdout
    assert read_pfm(out / "depth" / f"{ref:08d}.pfm").shape == (128, 160)
    _compare_depth(out, py_out, ref)
    K, image = _processed(scan, ref)
    assert np.array_equal(read_cam(out / "cams" / f"{ref:08d}_cam.txt").intrinsic, K)
    png = np.rint(load_image(out / "images" / f"{ref:08d}.png") * 255).astype(np.int16)
    assert png.shape == image.shape == (128, 160, 3)
    # The JS bilinear resize and OpenCV's differ by ~2e-6, which can round a value the other way.
    assert np.abs(png - image).max() <= 1


def test_node_output_has_ucs_run_layout_named_after_the_scan(node_out, portable_out):
    # ucs-run's previews, resume records, fused cloud and HTML report are its own; the image is a
    # PNG, not a JPEG. Everything else is the same file set, and no temporary is left behind.
    own = ("preview/", "records/", "fused.ply", "report.html")
    expected = {re.sub(r"^images/(\d+)\.jpg$", r"images/\1.png", f)
                for f in _files(portable_out) if not f.startswith(own)}
    assert "report.json" in expected and any(f.startswith("cams/") for f in expected)
    # run.js's own: the marker that makes the folder a previous output it may replace.
    assert _files(node_out) == expected | {MARKER}


def test_node_cams_are_the_processed_cameras_ucs_run_writes_byte_for_byte(node_out, portable_out):
    cams = sorted((portable_out / "cams").iterdir())
    assert cams
    for py in cams:
        assert (node_out / "cams" / py.name).read_text() == py.read_text(), py.name


def test_node_images_are_the_processed_images_exactly(scan, node_out):
    for ref, _ in read_pair(scan / "pair.txt"):
        _, image = _processed(scan, ref)
        png = np.rint(load_image(node_out / "images" / f"{ref:08d}.png") * 255).astype(np.uint8)
        assert np.array_equal(png, image), f"images/{ref:08d}.png"


# --------------------------------------------------------------------------------------------
# Fusion and report


def _fuse_output(out: Path, pairs):
    """The Python fusion over an output folder, read with the ``formats`` readers only."""
    views = {}
    for ref, _ in pairs:
        name = f"{ref:08d}"
        cam = read_cam(out / "cams" / f"{name}_cam.txt")
        image = np.rint(load_image(find_image(out, ref)) * 255).astype(np.uint8)
        views[ref] = ViewMaps(read_pfm(out / "depth" / f"{name}.pfm"), read_pfm(out / "confidence" / f"{name}.pfm"),
                              cam.intrinsic, cam.extrinsic, image)
    points, colours, _ = fuse_views(views, {ref: [s for s, _ in sources] for ref, sources in pairs})
    return points, colours


def test_node_output_fuses_to_the_ucs_run_portable_cloud(scan, node_out, portable_out):
    pairs = read_pair(scan / "pair.txt")
    points, colours = _fuse_output(node_out, pairs)
    py_points, _ = read_ply(portable_out / "fused.ply")
    pixels = sum(read_pfm(portable_out / "depth" / f"{ref:08d}.pfm").size for ref, _ in pairs)
    assert len(py_points) > 0.005 * pixels, f"ucs-run fused {len(py_points)} of {pixels} pixels: the test is vacuous"
    same_depth = all(np.array_equal(read_pfm(node_out / "depth" / f"{ref:08d}.pfm"),
                                    read_pfm(portable_out / "depth" / f"{ref:08d}.pfm")) for ref, _ in pairs)
    if same_depth:
        # Same depth, same cameras (to the bit): the same cloud, point for point.
        assert np.array_equal(points, py_points)
    else:
        assert abs(len(points) - len(py_points)) <= POINT_COUNT_RTOL * len(py_points), (len(points), len(py_points))
    assert colours.shape == points.shape


def test_node_report_has_ucs_run_view_fields_and_its_own_backend(node_out, portable_out, scan):
    report = json.loads((node_out / "report.json").read_text())
    py = json.loads((portable_out / "report.json").read_text())
    assert report["backend"] == "onnxruntime-node" and report["scan"] == scan.name
    assert report["versions"]["node"] and report["versions"]["onnxruntime-node"]
    assert "run.js" in " ".join(report["command_line"]) and "--all" in report["command_line"]
    assert [v["id"] for v in report["views"]] == [v["id"] for v in py["views"]]
    for js, pv in zip(report["views"], py["views"]):
        for key in ("sources", "size", "depth_range"):
            assert js[key] == pv[key], (js["id"], key)
        assert set(js["latency_ms"]) == set(LATENCY_KEYS)
        assert js["latency_ms"]["total"] > 0
        # The portable graph times features and stages only as a whole, as ucs-run --portable.
        assert all((js["latency_ms"][k] is None) == (pv["latency_ms"][k] is None) for k in LATENCY_KEYS)
    # The same options, but for the turns: this runner runs every view as stored.
    assert report["options"] == {**py["options"], "turn_sources": "off", "turn_rule": None}
    assert py["options"]["turn_sources"] == "auto" and py["options"]["turn_rule"] is not None


# --------------------------------------------------------------------------------------------
# Refusals


def test_node_runner_refuses_an_export_without_portable_graph(export_dir, scan, tmp_path):
    bare = tmp_path / "export"
    shutil.copytree(export_dir, bare)
    manifest = json.loads((bare / "manifest.json").read_text())
    del manifest["portable"]
    (bare / "manifest.json").write_text(json.dumps(manifest))
    proc = run_node(bare, scan, tmp_path / "out", check=False)
    assert proc.returncode == 2
    assert "'portable'" in proc.stderr and "--portable" in proc.stderr
    assert not (tmp_path / "out").exists()


def test_node_runner_refuses_to_write_into_the_scan_it_reads(export_dir, tmp_path, tmp_path_factory):
    scan = tmp_path / "scan"
    shutil.copytree(png_scan(tmp_path_factory), scan)
    before = {f: (scan / f).read_bytes() for f in _files(scan)}
    proc = run_node(export_dir, scan, tmp_path, check=False)  # OUT_DIR/<scan name> is the scan
    assert proc.returncode == 2 and len(proc.stderr.splitlines()) == 1, proc.stderr
    assert "scan directory itself" in proc.stderr
    assert {f: (scan / f).read_bytes() for f in _files(scan)} == before


# --------------------------------------------------------------------------------------------
# The output folder: never an input, never another's folder, never a mix of two runs


@pytest.fixture
def small_scan(tmp_path, tmp_path_factory) -> Path:
    """A fresh 3-view 160x128 PNG scan named ``myscan``, the test's own to change."""
    scan = tmp_path / "scans" / "myscan"
    shutil.copytree(png_scan(tmp_path_factory, views=3), scan)
    return scan


def _snapshot(root: Path) -> dict[str, bytes]:
    return {f: (root / f).read_bytes() for f in _files(root)}


def _assert_refused(proc: subprocess.CompletedProcess, *names: str):
    """Exit 2, one line on stderr naming each of ``names``, nothing on stdout, no stack."""
    assert proc.returncode == 2, f"exited {proc.returncode}:\n{proc.stdout}\n{proc.stderr}"
    lines = proc.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and "internal" not in lines[0], proc.stderr
    assert proc.stdout == "", proc.stdout
    for name in names:
        assert str(name) in proc.stderr, f"{name!r} not in {proc.stderr!r}"


def _leftovers(out_dir: Path) -> list[str]:
    """What a run left in OUT_DIR beside its scan folders (staging folders, temporaries)."""
    return sorted(p.name for p in out_dir.iterdir() if p.name.startswith(".")) if out_dir.is_dir() else []


def test_node_runner_refuses_another_scans_folder_at_out_scan_and_leaves_it_untouched(
        export_dir, small_scan, tmp_path):
    # OUT_DIR/myscan is another copy of a scan, not the one read: it is not the runner's to write.
    orig = tmp_path / "orig" / "myscan"
    shutil.copytree(small_scan, orig)
    before = _snapshot(orig)
    proc = run_node(export_dir, small_scan, orig.parent, *FAST, check=False)
    _assert_refused(proc, orig, MARKER)
    assert _snapshot(orig) == before
    assert sorted(p.name for p in orig.parent.iterdir()) == ["myscan"]


def test_node_runner_refuses_to_replace_an_output_holding_files_it_did_not_write(export_dir, small_scan, tmp_path):
    out = tmp_path / "out"
    run_node(export_dir, small_scan, out, *FAST)
    (out / "myscan" / "notes.txt").write_text("mine\n")
    (out / "myscan" / "depth" / "edited.pfm").write_bytes(b"Pf\n1 1\n-1\n\0\0\0\0")
    before = _snapshot(out / "myscan")
    proc = run_node(export_dir, small_scan, out, *FAST, "--max-size", "320x256", check=False)
    _assert_refused(proc, out / "myscan", "notes.txt", "depth/edited.pfm")
    assert _snapshot(out / "myscan") == before and _leftovers(out) == []


@pytest.mark.parametrize("case", ["out inside the scan", "out is the export", "out inside the export"])
def test_node_runner_refuses_an_out_scan_overlapping_its_inputs(case, export_dir, small_scan, tmp_path):
    export = tmp_path / "exports" / "myscan"  # named as the scan: OUT_DIR/<scan name> can be the export
    shutil.copytree(export_dir, export)
    scan, out_dir = small_scan, {"out inside the scan": small_scan / "images",
                                 "out is the export": export.parent,
                                 "out inside the export": export}[case]
    before = (_snapshot(scan), _snapshot(export))
    proc = run_node(export, scan, out_dir, *FAST, check=False)
    _assert_refused(proc, "overlap")
    assert (_snapshot(scan), _snapshot(export)) == before


def test_node_rerun_with_other_options_leaves_exactly_the_second_runs_files(export_dir, small_scan, tmp_path):
    out = tmp_path / "out"
    run_node(export_dir, small_scan, out, *FAST, "--ref", 0, "--max-size", "160x128")
    run_node(export_dir, small_scan, out, *FAST, "--ref", 1, "--max-size", "80x64")
    alone = tmp_path / "alone"
    run_node(export_dir, small_scan, alone, *FAST, "--ref", 1, "--max-size", "80x64")
    assert _files(out / "myscan") == _files(alone / "myscan")
    assert not any("00000000" in f for f in _files(out / "myscan"))
    report = json.loads((out / "myscan" / "report.json").read_text())
    assert [v["id"] for v in report["views"]] == [1] and report["views"][0]["size"] == [64, 64]
    assert read_pfm(out / "myscan" / "depth" / "00000001.pfm").shape == (64, 64)
    assert _leftovers(out) == []


def _edit_line(path: Path, line: int, text: str):
    """Replace 1-based line ``line`` of a text file."""
    lines = path.read_text().split("\n")
    lines[line - 1] = text
    path.write_text("\n".join(lines))


def test_node_rerun_refused_for_a_bad_second_view_keeps_the_first_output_whole(export_dir, small_scan, tmp_path):
    out = tmp_path / "out"
    run_node(export_dir, small_scan, out, *FAST, "--all")
    before = _snapshot(out / "myscan")
    second = read_pair(small_scan / "pair.txt")[1][0]
    cam = small_scan / "cams" / f"{second:08d}_cam.txt"
    _edit_line(cam, 2, "2.0 0.0 0.0 0.0")
    proc = run_node(export_dir, small_scan, out, *FAST, "--all", "--max-size", "80x64", check=False)
    _assert_refused(proc, f"{cam}:2")
    assert _snapshot(out / "myscan") == before and _leftovers(out) == []


def test_node_rerun_killed_mid_way_keeps_the_first_output_whole(export_dir, small_scan, tmp_path):
    out = tmp_path / "out"
    run_node(export_dir, small_scan, out, *FAST, "--all", "--max-size", "80x64")
    before = _snapshot(out / "myscan")
    argv = [_node(), str(NODE_DIR / "run.js"), str(export_dir), str(small_scan), str(out), *map(str, FAST), "--all"]
    for sig in (signal.SIGINT, signal.SIGKILL):
        proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        try:
            first = proc.stdout.readline()  # its first view is done: written, somewhere
            assert first.startswith("view "), (first, proc.stderr.read())
            proc.send_signal(sig)
            proc.communicate(timeout=60)
        finally:
            proc.kill()
        assert _snapshot(out / "myscan") == before, f"{sig.name}: the first run's output changed"
        if sig == signal.SIGINT:  # it cleans up after itself; a SIGKILL cannot
            assert proc.returncode == 130 and _leftovers(out) == [], (proc.returncode, _leftovers(out))
    assert _leftovers(out), "a SIGKILL leaves its staging folder"
    # The next run removes what the killed one left (its process is gone), and completes.
    run_node(export_dir, small_scan, out, *FAST, "--all")
    assert _leftovers(out) == []
    report = json.loads((out / "myscan" / "report.json").read_text())
    assert [v["size"] for v in report["views"]] == [[160, 128]] * 3


def _zero_rotation(text: str, scan: Path) -> str:
    lines = text.split("\n")
    for i in (1, 2, 3):
        lines[i] = " ".join(["0", "0", "0", lines[i].split()[3]])
    return "\n".join(lines)


def _set_line(line: int, text: str):
    def edit(t: str, scan: Path) -> str:
        lines = t.split("\n")
        lines[line - 1] = text
        return "\n".join(lines)
    return edit


def _copy_extrinsic_of(view: int):
    def edit(t: str, scan: Path) -> str:
        src = (scan / "cams" / f"{view:08d}_cam.txt").read_text().split("\n")
        return "\n".join(src[:5] + t.split("\n")[5:])
    return edit


#: (case, file edited, its edit (text, scan) -> text, extra options, where the message points, what it
#: says). The
#: rules and tolerances are formats/mvsnet.py's read_pair and read_cam, formats/base.py's
#: check_geometry, check_depth_range and check_baseline.
CAMERA_CASES = [
    ("non-orthonormal rotation", "cams/00000000_cam.txt", _set_line(2, "2.0 0.0 0.0 0.0"), (), ":2", "not orthonormal"),
    ("zero source rotation", "cams/00000001_cam.txt", _zero_rotation, (), ":2", "singular"),
    ("zero reference rotation", "cams/00000000_cam.txt", _zero_rotation, (), ":2", "singular"),
    ("extrinsic last row", "cams/00000000_cam.txt", _set_line(5, "0 0 0 0"), (), ":5", "'0 0 0 1'"),
    ("zero focal length", "cams/00000000_cam.txt", _set_line(8, "0 0 0"), (), ":8", "focal"),
    ("intrinsic last row", "cams/00000000_cam.txt", _set_line(10, "0 0 0"), (), ":10", "'0 0 1'"),
    ("huge depth", "cams/00000000_cam.txt", _set_line(12, "1e308 1e308"), (), ":12", "ambiguous"),
    ("depth beyond float32", "cams/00000000_cam.txt", _set_line(12, "1e37 1e35 192 1e39"), ("--use-depth-max",),
     ":12", "float32"),
    ("depth ratio", "cams/00000000_cam.txt", _set_line(12, "0.5 0.01 192 1000"), ("--use-depth-max",), ":12",
     "spans"),
    ("empty depth range", "cams/00000000_cam.txt", _set_line(12, "500 1e-12"), (), ":12", "empty"),
    ("source at the reference's centre", "cams/00000001_cam.txt", _copy_extrinsic_of(0), (), "pair.txt:3",
     "same camera centre"),
    ("view its own source", "pair.txt", _set_line(3, "2 0 971.94 2 923.354"), (), "pair.txt:3", "own source"),
    ("source listed twice", "pair.txt", _set_line(3, "2 1 971.94 1 923.354"), (), "pair.txt:3", "twice"),
    ("count not an integer", "pair.txt", _set_line(3, "2e0 1 971.94 2 923.354"), (), "pair.txt:3",
     "expected an integer, got '2e0'"),
]


@pytest.mark.parametrize("case, name, edit, extra, at, says", CAMERA_CASES, ids=[c[0] for c in CAMERA_CASES])
def test_node_runner_checks_cameras_as_python_does(case, name, edit, extra, at, says, export_dir, small_scan,
                                                    tmp_path):
    path = small_scan / name
    path.write_text(edit(path.read_text(), small_scan))
    out = tmp_path / "out"
    proc = run_node(export_dir, small_scan, out, *FAST, *extra, check=False)
    where = f"{small_scan / 'pair.txt'}" + at[len("pair.txt"):] if at.startswith("pair.txt") else f"{path}{at}"
    _assert_refused(proc, where, says)
    assert not (out / "myscan").exists() and _leftovers(out) == []


def _intrinsic_scaled(factor):
    """The cam file's intrinsic as that of an image ``factor`` times the size (rows 1 and 2 scaled)."""
    def edit(text: str, scan: Path) -> str:
        lines = text.splitlines()
        for i in (7, 8):  # lines 8 and 9: the intrinsic's first two rows
            lines[i] = " ".join(f"{float(v) * factor!r}" for v in lines[i].split())
        return "\n".join(lines) + "\n"

    return edit


@pytest.mark.parametrize("factor", [2.0, 0.5])
def test_node_runner_refuses_an_intrinsic_of_another_image_size_as_ucs_run_does(factor, export_dir, small_scan,
                                                                                tmp_path, capsys):
    path = small_scan / "cams" / "00000001_cam.txt"
    path.write_text(_intrinsic_scaled(factor)(path.read_text(), small_scan))
    proc = run_node(export_dir, small_scan, tmp_path / "out", *FAST, check=False)
    _assert_refused(proc, path, "principal point", "resized by about")
    assert ucs_run(small_scan, export_dir, tmp_path / "py", "--views", 3) != 0
    python = capsys.readouterr().err
    said = lambda err: err[err.index("principal point"):].strip()  # noqa: E731
    assert said(proc.stderr) == said(python), (proc.stderr, python)


# --------------------------------------------------------------------------------------------
# Command line (node only: run.js parses before it loads a package)


def _help() -> str:
    proc = run_node("--help", node=_node_binary())
    assert proc.stderr == ""
    return proc.stdout


def _parse(*argvs) -> list[dict]:
    """run.js's parseArgs on each argv: ``{"ok": options}`` or ``{"error": message}``."""
    script = ("const { parseArgs } = require(process.argv[1]);"
              "console.log(JSON.stringify(JSON.parse(process.argv[2]).map((a) => {"
              "try { return { ok: parseArgs(a) }; } catch (e) { return { error: e.message }; } })));")
    proc = subprocess.run([_node_binary(), "-e", script, str(NODE_DIR / "lib" / "cli.js"), json.dumps(argvs)],
                          capture_output=True, text=True, timeout=60, check=True)
    return json.loads(proc.stdout)


#: Values to give an option, by the placeholder --help shows; the first unlike its default is used.
SAMPLE_VALUES = {"N": ["3", "4"], "ID": ["1", "2"], "WxH": ["320x256", "640x512"]}
POSITIONAL = ["export", "scan", "out"]


def test_node_help_lists_every_option_with_its_real_default():
    text = _help()
    options = re.findall(r"^  (?:-\w, )?(--[a-z][a-z-]*)(?: (\S+))?\s+(.*(?:\n {10,}.*)*)", text, re.M)
    flags = [flag for flag, _, _ in options]
    section = (NODE_DIR / "README.md").read_text().split("\n## Options\n")[1].split("\n## ")[0]
    readme = set(re.findall(r"`(--[a-z][a-z-]*)", section))
    assert set(flags) - {"--help"} == readme - {"--help"}, "README.md's Options and --help list other options"
    base = _parse(POSITIONAL)[0]["ok"]
    for flag, metavar, description in options:
        if flag == "--help":
            continue
        description = " ".join(description.split())
        stated = re.search(r"\(default: ([^)]*)\)", description)
        assert stated, f"{flag}: --help states no default"
        stated = stated.group(1)
        if not metavar:
            assert stated == "off"
            (on,) = _parse([flag, *POSITIONAL])
            assert "ok" in on and on["ok"] != base, f"{flag}: accepted but changes nothing"
            continue
        literal = re.search(r"(\d+) here$", stated)
        default = literal.group(1) if literal else stated
        value = next(v for v in SAMPLE_VALUES[metavar] if v != default)
        explicit, other = _parse([flag, default, *POSITIONAL], [flag, value, *POSITIONAL])
        assert "ok" in other and other["ok"] != base, f"{flag} {value}: {other}"
        if re.fullmatch(r"\d+|\d+x\d+", default):
            assert explicit == {"ok": base}, f"{flag}: --help says the default is {default}, it is not"


def test_node_cam_numbers_are_python_repr_for_any_float64():
    rng = np.random.default_rng(7)
    bits = rng.integers(0, 2**64, 3000, dtype=np.uint64).view(np.float64)
    values = [float(v) for v in bits if np.isfinite(v)]
    values += [float(v) for v in rng.normal(0, 1, 500) * 10.0 ** rng.integers(-8, 20, 500)]
    values += [0.0, -0.0, 1.0, 1e16, 1e-4, 9.999999999999999e-05, 5e-324, 123456789.0, 0.1 + 0.2]
    script = ("const { pythonRepr } = require(process.argv[1]);"
              "console.log(JSON.stringify(JSON.parse(process.argv[2]).map((s) => pythonRepr(Number(s)))));")
    proc = subprocess.run([_node_binary(), "-e", script, str(NODE_DIR / "lib" / "scan.js"),
                           json.dumps([repr(v) for v in values])], capture_output=True, text=True, timeout=60, check=True)
    got = json.loads(proc.stdout)
    wrong = [(repr(v), g) for v, g in zip(values, got) if g != repr(v)]
    assert not wrong, f"{len(wrong)} of {len(values)} differ, e.g. {wrong[:3]}"


@pytest.mark.parametrize("argv, names", [
    (["--bogus", *POSITIONAL], "--bogus"),
    (["only-one"], "EXPORT_DIR SCAN_DIR OUT_DIR"),
    ([], "EXPORT_DIR SCAN_DIR OUT_DIR"),
    ([*POSITIONAL, "--views"], "--views"),
    (["--views", "many", *POSITIONAL], "--views many"),
    (["--max-size", "big", *POSITIONAL], "--max-size big"),
])
def test_node_usage_errors_are_one_line_exit_2_without_stack(argv, names, tmp_path):
    proc = run_node(*argv, check=False, node=_node_binary(), cwd=tmp_path)
    assert proc.returncode == 2, proc
    assert proc.stdout == "" and len(proc.stderr.splitlines()) == 1, proc.stderr
    assert proc.stderr.startswith("error: ") and names in proc.stderr
    assert not list(tmp_path.iterdir())


def test_node_runner_says_which_sources_are_rolled_against_their_reference(export_dir, small_scan, tmp_path):
    """This runner runs every view as stored: a source stored upside down (camera turned to match)
    is named in a note of the views that use it, as the roll ucs-run --turn-sources reads it."""
    from turn_support import store_turned

    from ucsnet_deploy.formats.mvsnet import read_pair

    out = tmp_path / "out"
    run_node(export_dir, small_scan, out, *FAST, "--all")  # control: upright, no note
    assert not [n for n in json.loads((out / "myscan" / "report.json").read_text())["notes"] if "rolled" in n]
    store_turned(small_scan, 2, 2)
    proc = run_node(export_dir, small_scan, out, *FAST, "--all")
    notes = json.loads((out / "myscan" / "report.json").read_text())["notes"]
    users = [r for r, srcs in read_pair(small_scan / "pair.txt") if 2 in [s for s, _ in srcs[:2]]]
    assert users
    for r in users:
        assert (f"view {r:08d}: source 2 rolled more than 45 degrees against it, run as stored (this runner does "
                "not turn views; ucs-run --turn-sources auto does, and matches them far better)") in notes, notes
    assert "view 00000002: sources" in " ".join(notes)  # as a reference, both its upright sources are rolled
    assert "rolled more than 45 degrees" in proc.stderr
