"""``ucs-run``: the output layout, the report, fidelity to PyTorch, fast versus reference
operators, resuming an interrupted run, fewer sources than asked, no torch, roots of scans."""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

import ucsnet_deploy.runtime.run as run_module
from ucsnet_deploy.common.config import UCSNetConfig
from ucsnet_deploy.common.fsutil import atomic_path
from ucsnet_deploy.runtime.cli import main
from ucsnet_deploy.formats.ply import read_ply
from ucsnet_deploy.formats.mvsnet import read_cam, read_pair, write_pair
from ucsnet_deploy.formats.pfm import read_pfm
from ucsnet_deploy.synth.scene import synthesize

WIDTH, HEIGHT = 160, 128
#: ``--max-size 140x128`` on a 160x128 scan, by the spec's rule: the height fits but the width
#: does not, and scaling by max_h / h = 1 still leaves 160 > 140, so the scale is 140 / 160;
#: 140x112 floored to multiples of 32 is 128x96.
MAX_SIZE = "140x128"
PROCESSED = (128, 96)  # width, height
MAPS = ("depth", "confidence", "interval")
#: Stage s's maps are 1 / STAGE_SCALES[s] of the processed image.
STAGE_SCALES = {"_stage1": 4, "_stage2": 2, "": 1}
OLD_NS = 1_000_000_000 * 1_000_000_000  # 2001-09-09: an mtime no write of this run can have


def ucs_run(scan, export, out, *extra) -> int:
    return main([str(scan), "--model", str(export), "--out", str(out), "--no-progress", *map(str, extra)])


def ref_ids(scan: Path) -> list[int]:
    return [ref for ref, _ in read_pair(scan / "pair.txt")]


def layout_files(out_scan: Path, vid: int) -> list[Path]:
    """Every file the layout promises for view ``vid``."""
    name = f"{vid:08d}"
    files = [out_scan / kind / f"{name}{suffix}.pfm" for kind in MAPS for suffix in STAGE_SCALES]
    return files + [out_scan / "cams" / f"{name}_cam.txt", out_scan / "images" / f"{name}.jpg",
                    out_scan / "preview" / f"{name}.png"]


def compared_files(out_scan: Path) -> dict:
    """Bytes of every per-view output (maps, cams, images, previews), by relative path."""
    keep = (".pfm", ".jpg", ".png", ".txt")
    return {str(p.relative_to(out_scan)): p.read_bytes() for p in sorted(out_scan.rglob("*"))
            if p.is_file() and p.suffix in keep}


def leftovers(directory: Path) -> list[Path]:
    """Temporary files or directories an atomic write would leave if it went wrong."""
    return [p for p in directory.rglob("*")
            if p.name.endswith(".tmp") or ".partial" in p.name or p.name.startswith(".write-test")
            or p.name.endswith(".old")]


def age_files(directory: Path) -> None:
    for p in directory.rglob("*"):
        if p.is_file():
            os.utime(p, ns=(OLD_NS, OLD_NS))


def view_mtimes(out_scan: Path, vid: int) -> list[int]:
    return [p.stat().st_mtime_ns for p in layout_files(out_scan, vid)]


def report_of(out_scan: Path) -> dict:
    return json.loads((out_scan / "report.json").read_text())


def copy_scan(base: Path, dest: Path, refs=None, sources=None) -> Path:
    """A copy of ``base``; ``refs``: keep only these reference views; ``sources``: ref -> count."""
    shutil.copytree(base, dest)
    if refs is not None or sources is not None:
        pairs = read_pair(dest / "pair.txt")
        if refs is not None:
            pairs = [p for p in pairs if p[0] in refs]
        if sources:
            pairs = [(r, s[:sources.get(r, len(s))]) for r, s in pairs]
        write_pair(dest / "pair.txt", pairs)
    return dest


def rel_diff(a, b):
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    return np.abs(a - b) / np.maximum(np.abs(b), 1e-6)


@pytest.fixture(scope="module")
def base_scan(tmp_path_factory) -> Path:
    scan = tmp_path_factory.mktemp("runtime-scans") / "scan"
    synthesize(scan, seed=21, views=5, width=WIDTH, height=HEIGHT)
    return scan


@pytest.fixture(scope="module")
def layout_run(base_scan, exported, tmp_path_factory):
    """One uninterrupted run with a resize and fusion: the reference for several tests."""
    out = tmp_path_factory.mktemp("runtime-layout")
    argv = [str(base_scan), "--model", str(exported), "--out", str(out), "--no-progress",
            "--max-size", MAX_SIZE, "--fuse"]
    rc = main(argv)
    return {"rc": rc, "out": out / base_scan.name, "argv": argv}


# --------------------------------------------------------------------------------------------
# Layout


def test_run_succeeds_and_writes_every_layout_file_for_every_view(layout_run, base_scan):
    assert layout_run["rc"] == 0
    out = layout_run["out"]
    missing = [str(p) for vid in ref_ids(base_scan) for p in layout_files(out, vid) if not p.is_file()]
    assert not missing
    assert (out / "report.json").is_file() and (out / "fused.ply").is_file()
    assert not leftovers(out)


def test_stage_maps_have_the_processed_size_divided_by_the_stage_scale(layout_run, base_scan):
    out = layout_run["out"]
    w, h = PROCESSED
    for vid in ref_ids(base_scan):
        for kind in MAPS:
            for suffix, scale in STAGE_SCALES.items():
                m = read_pfm(out / kind / f"{vid:08d}{suffix}.pfm")
                assert m.shape == (h // scale, w // scale), (kind, suffix)
                assert np.all(np.isfinite(m))
        assert np.all(read_pfm(out / "depth" / f"{vid:08d}.pfm") > 0)
        conf = read_pfm(out / "confidence" / f"{vid:08d}.pfm")
        assert conf.min() >= 0 and conf.max() <= 1 + 1e-6
        assert read_pfm(out / "interval" / f"{vid:08d}.pfm").min() >= 0


def test_output_images_and_previews_have_the_processed_size(layout_run, base_scan):
    out = layout_run["out"]
    w, h = PROCESSED
    for vid in ref_ids(base_scan):
        img = cv2.imread(str(out / "images" / f"{vid:08d}.jpg"), cv2.IMREAD_UNCHANGED)
        assert img.shape == (h, w, 3)
        preview = cv2.imread(str(out / "preview" / f"{vid:08d}.png"), cv2.IMREAD_UNCHANGED)
        assert preview.shape[0] == h and preview.shape[1] > 3 * w  # image | depth, bar | confidence, bar


def test_output_image_is_the_input_resized(layout_run, base_scan):
    out = layout_run["out"]
    for vid in ref_ids(base_scan):
        src = cv2.imread(str(base_scan / "images" / f"{vid:08d}.jpg")).astype(np.float32) / 255
        expected = cv2.resize(src, PROCESSED) * 255
        got = cv2.imread(str(out / "images" / f"{vid:08d}.jpg")).astype(np.float32)
        err = np.abs(got - expected).mean()
        cropped = np.abs(got - src[:PROCESSED[1], :PROCESSED[0]] * 255).mean()
        assert err < 6.0 and err < 0.25 * cropped, (err, cropped)  # JPEG re-encoding of fine texture only


def test_output_cam_has_intrinsics_scaled_by_the_resize_and_the_same_extrinsic(layout_run, base_scan):
    out = layout_run["out"]
    sx, sy = PROCESSED[0] / WIDTH, PROCESSED[1] / HEIGHT
    assert sx != sy  # the two rows scale differently: a swapped factor would show
    for vid in ref_ids(base_scan):
        cam_in = read_cam(base_scan / "cams" / f"{vid:08d}_cam.txt")
        cam_out = read_cam(out / "cams" / f"{vid:08d}_cam.txt")
        expected = cam_in.intrinsic.copy()
        expected[0] *= sx
        expected[1] *= sy
        np.testing.assert_allclose(cam_out.intrinsic, expected, rtol=1e-12, atol=1e-12)
        np.testing.assert_array_equal(cam_out.extrinsic, cam_in.extrinsic)
        assert (cam_out.depth_min, cam_out.depth_interval) == (cam_in.depth_min, cam_in.depth_interval)


def parse_ply_header(data: bytes):
    """An independent minimal PLY reader: vertex count and record size from the header."""
    sizes = {"char": 1, "uchar": 1, "int8": 1, "uint8": 1, "short": 2, "ushort": 2, "int16": 2,
             "uint16": 2, "int": 4, "uint": 4, "int32": 4, "uint32": 4, "float": 4, "float32": 4,
             "double": 8, "float64": 8}
    assert data.startswith(b"ply\n")
    end = data.find(b"end_header\n")
    assert end > 0
    lines = data[:end].decode("ascii").splitlines()
    assert "format binary_little_endian 1.0" in lines
    count, props, in_vertex = None, [], False
    for line in lines:
        tok = line.split()
        if tok[0] == "element":
            in_vertex = tok[1] == "vertex"
            if in_vertex:
                count = int(tok[2])
        elif tok[0] == "property" and in_vertex:
            props.append((tok[2], sizes[tok[1]]))
    return count, props, data[end + len(b"end_header\n"):]


def test_fused_ply_is_valid_and_its_header_counts_its_points(layout_run):
    out = layout_run["out"]
    data = (out / "fused.ply").read_bytes()
    count, props, body = parse_ply_header(data)
    assert [p for p, _ in props][:3] == ["x", "y", "z"]
    assert len(body) == count * sum(s for _, s in props)
    points, colours = read_ply(out / "fused.ply")
    assert count == len(points) == len(colours) > 0
    assert np.all(np.isfinite(points))
    assert report_of(out)["fusion"]["points"] == count
    # The fused points lie in front of the reference camera of the scan, within its depth range.
    cam = read_cam(out / "cams" / "00000000_cam.txt")
    z = (points.astype(np.float64) @ cam.extrinsic[:3, :3].T + cam.extrinsic[:3, 3])[:, 2]
    assert np.median(z) > cam.depth_min


# --------------------------------------------------------------------------------------------
# Report


def test_report_has_per_view_latency_whose_total_is_the_sum_of_its_parts(layout_run, base_scan):
    rep = report_of(layout_run["out"])
    pairs = dict(read_pair(base_scan / "pair.txt"))
    assert [v["id"] for v in rep["views"]] == sorted(pairs)
    for v in rep["views"]:
        assert v["sources"] == [s for s, _ in pairs[v["id"]][:4]]
        assert v["size"] == list(PROCESSED)
        lat = v["latency_ms"]
        assert set(lat) >= {"features", "stage1", "stage2", "stage3", "total"}
        assert all(lat[k] > 0 for k in ("features", "stage1", "stage2", "stage3"))
        assert lat["total"] == pytest.approx(lat["features"] + lat["stage1"] + lat["stage2"] + lat["stage3"],
                                             rel=1e-9)
        assert v["peak_rss_mb"] > 0


def test_report_has_summary_backend_versions_command_line_and_manifest_hash(layout_run, exported):
    rep = report_of(layout_run["out"])
    s = rep["summary"]
    assert s["views"] == len(rep["views"])
    assert s["latency_ms_total"]["total"] == pytest.approx(sum(v["latency_ms"]["total"] for v in rep["views"]))
    # The default backend is auto: the report names what it chose and why (OpenVINO is installed here).
    assert rep["requested"] == "auto" and rep["backend"] == rep["chosen"] == "openvino" and rep["why"]
    assert rep["providers"]
    assert isinstance(rep["threads"], int) and rep["threads"] >= 1
    import numpy
    import onnxruntime

    assert rep["versions"]["numpy"] == numpy.__version__
    assert rep["versions"]["onnxruntime"] == onnxruntime.__version__
    assert rep["command_line"] == ["ucs-run", *layout_run["argv"]]
    assert rep["manifest_sha256"] == hashlib.sha256((exported / "manifest.json").read_bytes()).hexdigest()
    assert rep["skipped"] == [] and rep["failed"] == [] and rep["notes"] == []


# --------------------------------------------------------------------------------------------
# Fidelity


def test_stage3_depth_equals_pytorch_on_a_640x480_scan(peaked_checkpoint, exported, tmp_path):
    import torch

    from ucsnet_deploy.models import load_model

    scan = tmp_path / "scan640"
    synthesize(scan, seed=5, views=5, width=640, height=480)
    ref, sources = read_pair(scan / "pair.txt")[0]
    write_pair(scan / "pair.txt", [(ref, sources)])  # one reference view: the runtime does only that
    assert ucs_run(scan, exported, tmp_path / "out") == 0
    out = tmp_path / "out" / scan.name

    vids = [ref] + [s for s, _ in sources[:4]]
    images = [cv2.cvtColor(cv2.imread(str(scan / "images" / f"{v:08d}.jpg")), cv2.COLOR_BGR2RGB)
              .astype(np.float32) / np.float32(255) for v in vids]
    assert images[0].shape == (480, 640, 3)
    cams = [read_cam(scan / "cams" / f"{v:08d}_cam.txt") for v in vids]
    dmin = cams[0].depth_min
    dmax = dmin + UCSNetConfig().depth_interval_factor * cams[0].depth_interval
    model = load_model(peaked_checkpoint)
    with torch.no_grad():
        res = model(torch.from_numpy(np.stack(images).transpose(0, 3, 1, 2)[None].copy()),
                    torch.from_numpy(np.stack([c.intrinsic for c in cams])[None]).float(),
                    torch.from_numpy(np.stack([c.extrinsic for c in cams])[None]).float(),
                    torch.tensor([dmin], dtype=torch.float64), torch.tensor([dmax], dtype=torch.float64))
    expected = res[2]["depth"][0].numpy()
    got = read_pfm(out / "depth" / f"{ref:08d}.pfm")
    assert got.shape == expected.shape == (480, 640)
    rel = rel_diff(got, expected)
    assert np.median(rel) <= 1e-5 and np.percentile(rel, 99) <= 1e-4, (np.median(rel), np.percentile(rel, 99))

    # The comparison means something only where the planes' probabilities are peaked (uniform
    # ones give the middle of the range whatever the warp does) and the depth varies.
    conf1 = read_pfm(out / "confidence" / f"{ref:08d}_stage1.pfm")
    assert np.median(conf1) > 0.5, "stage-1 probabilities are nearly uniform: the test is vacuous"
    lo, hi = np.percentile(expected, [10, 90])
    assert hi - lo > 0.05 * (dmax - dmin)
    np.testing.assert_allclose(conf1, res[0]["confidence"][0].numpy(), atol=1e-4)


def test_fast_and_reference_ops_give_the_same_depth_maps(layout_run, base_scan, exported, tmp_path):
    assert ucs_run(base_scan, exported, tmp_path, "--max-size", MAX_SIZE, "--ops", "reference") == 0
    out = tmp_path / base_scan.name
    assert report_of(out)["ops"] == "reference" and report_of(layout_run["out"])["ops"] == "fast"
    for vid in ref_ids(base_scan):
        for suffix in STAGE_SCALES:
            name = f"{vid:08d}{suffix}.pfm"
            rel = rel_diff(read_pfm(layout_run["out"] / "depth" / name), read_pfm(out / "depth" / name))
            assert rel.max() <= 1e-5, (name, rel.max())


def test_features_spilled_to_disk_give_the_same_depth_maps(layout_run, base_scan, exported, tmp_path, monkeypatch):
    """Past its memory budget the per-scan feature store keeps the maps (in the form the fast
    ops read) in files on disk; the depth is bit-identical and the files are gone afterwards."""
    stores = []

    class NoBudget(run_module.ScanFeatures):
        def __init__(self, backend, ops):
            super().__init__(backend, ops, budget_bytes=0)
            stores.append(self)

        def close(self):
            stores.append(self._dir)
            super().close()

    monkeypatch.setattr(run_module, "ScanFeatures", NoBudget)
    assert ucs_run(base_scan, exported, tmp_path, "--max-size", MAX_SIZE) == 0
    spill_dir = stores[-1]
    assert spill_dir is not None and not os.path.exists(spill_dir)
    out = tmp_path / base_scan.name
    for vid in ref_ids(base_scan):
        for suffix in STAGE_SCALES:
            name = f"{vid:08d}{suffix}.pfm"
            assert np.array_equal(read_pfm(layout_run["out"] / "depth" / name), read_pfm(out / "depth" / name)), name


# --------------------------------------------------------------------------------------------
# Resume


def test_interrupted_run_resumes_to_the_same_files_and_reruns_skip_or_redo_exactly(
        layout_run, base_scan, exported, tmp_path, monkeypatch):
    refs = ref_ids(base_scan)
    original = run_module.write_png
    calls = []

    def write_png_interrupted_on_third_view(path, bgr):
        calls.append(path)
        if len(calls) == 3:  # half-way through an atomic write
            with atomic_path(path) as tmp:
                tmp.write_bytes(b"half a png")
                raise KeyboardInterrupt
        original(path, bgr)

    monkeypatch.setattr(run_module, "write_png", write_png_interrupted_on_third_view)
    args = ("--max-size", MAX_SIZE, "--fuse")
    assert ucs_run(base_scan, exported, tmp_path, *args) != 0
    monkeypatch.setattr(run_module, "write_png", original)
    out = tmp_path / base_scan.name
    assert all(p.is_file() for vid in refs[:2] for p in layout_files(out, vid))
    assert not (out / "preview" / f"{refs[2]:08d}.png").exists()
    assert not leftovers(tmp_path)

    # Resumed: only the unfinished views run, and the result is the uninterrupted run's.
    age_files(out)
    assert ucs_run(base_scan, exported, tmp_path, *args) == 0
    rep = report_of(out)
    assert rep["skipped"] == refs[:2]
    # The previews of the skipped views are redrawn on the whole scan's depth scale (the last file).
    assert all(t == OLD_NS for vid in refs[:2] for t in view_mtimes(out, vid)[:-1])
    assert compared_files(out) == compared_files(layout_run["out"])
    assert (out / "fused.ply").read_bytes() == (layout_run["out"] / "fused.ply").read_bytes()

    # Nothing changed: every view is skipped, no file rewritten.
    age_files(out)
    assert ucs_run(base_scan, exported, tmp_path, *args) == 0
    rep = report_of(out)
    assert rep["skipped"] == refs and rep["summary"]["views"] == 0
    assert all(t == OLD_NS for vid in refs for t in view_mtimes(out, vid))
    assert [v["id"] for v in rep["views"]] == sorted(refs)  # earlier figures kept in the report

    # --overwrite redoes every view, to the same bytes.
    age_files(out)
    assert ucs_run(base_scan, exported, tmp_path, *args, "--overwrite") == 0
    rep = report_of(out)
    assert rep["skipped"] == [] and rep["summary"]["views"] == len(refs)
    assert all(t != OLD_NS for vid in refs for t in view_mtimes(out, vid))
    assert compared_files(out) == compared_files(layout_run["out"])

    # A deleted output: that view alone is redone.
    gone = layout_files(out, refs[3])[5]
    gone.unlink()
    age_files(out)
    assert ucs_run(base_scan, exported, tmp_path, *args) == 0
    rep = report_of(out)
    assert rep["skipped"] == [r for r in refs if r != refs[3]]
    assert gone.is_file()
    assert all(t != OLD_NS for t in view_mtimes(out, refs[3]))
    assert all(t == OLD_NS for vid in refs if vid != refs[3] for t in view_mtimes(out, vid))
    assert compared_files(out) == compared_files(layout_run["out"])
    assert not leftovers(tmp_path)


def test_rerun_with_other_options_or_other_sources_redoes_the_view(base_scan, exported, tmp_path):
    scan = copy_scan(base_scan, tmp_path / "scan", refs={0})
    assert ucs_run(scan, exported, tmp_path / "out", "--max-size", MAX_SIZE) == 0
    out = tmp_path / "out" / scan.name
    assert ucs_run(scan, exported, tmp_path / "out", "--max-size", "128x128") == 0
    assert report_of(out)["skipped"] == []
    assert read_pfm(out / "depth" / "00000000.pfm").shape == (96, 128)  # 160x128 -> 128x102 -> 128x96
    assert ucs_run(scan, exported, tmp_path / "out", "--max-size", "128x128", "--views", "3") == 0
    rep = report_of(out)
    assert rep["skipped"] == [] and len(rep["views"][0]["sources"]) == 2
    # pair.txt now names other sources first: the view's outputs are stale.
    (ref, sources), = read_pair(scan / "pair.txt")
    write_pair(scan / "pair.txt", [(ref, sources[::-1])])
    assert ucs_run(scan, exported, tmp_path / "out", "--max-size", "128x128", "--views", "3") == 0
    rep = report_of(out)
    assert rep["skipped"] == [] and rep["views"][0]["sources"] == [s for s, _ in sources[::-1][:2]]
    assert ucs_run(scan, exported, tmp_path / "out", "--max-size", "128x128", "--views", "3") == 0
    assert report_of(out)["skipped"] == [ref]


def _users_of(rep: dict, vid: int) -> set[int]:
    """The reference views whose outputs were made from view ``vid`` (itself or a source)."""
    return {v["id"] for v in rep["views"] if v["id"] == vid or vid in v["sources"]}


def test_rerun_after_an_input_changed_redoes_exactly_the_views_made_from_it(base_scan, exported, tmp_path):
    scan = copy_scan(base_scan, tmp_path / "scan", refs={0, 2, 4})
    out = tmp_path / "out" / scan.name
    args = ("--max-size", MAX_SIZE, "--views", "2")
    assert ucs_run(scan, exported, tmp_path / "out", *args) == 0
    rep = report_of(out)
    refs = sorted(v["id"] for v in rep["views"])
    assert refs == [0, 2, 4]
    # Another photo under view 1's name: only the views that read view 1 are stale.
    shutil.copyfile(base_scan / "images" / "00000003.jpg", scan / "images" / "00000001.jpg")
    stale = _users_of(rep, 1)
    assert 0 < len(stale) < len(refs), f"the scan's pairs do not tell the views apart: {rep['views']}"
    assert ucs_run(scan, exported, tmp_path / "out", *args) == 0
    rep = report_of(out)
    assert sorted(rep["skipped"]) == sorted(set(refs) - stale)
    # A camera edited (view 4's depth line, as a hand-tuned range would be): its users are redone.
    cam = scan / "cams" / "00000004_cam.txt"
    lines = cam.read_text().splitlines()
    d_min, interval = lines[11].split()[:2]
    lines[11] = f"{float(d_min) * 0.9!r} {interval}"
    cam.write_text("\n".join(lines) + "\n")
    assert ucs_run(scan, exported, tmp_path / "out", *args) == 0
    rep2 = report_of(out)
    assert sorted(rep2["skipped"]) == sorted(set(refs) - _users_of(rep, 4))
    # A new scene under the scan's name: every view is redone, none is mixed in from the old one.
    other = tmp_path / "other" / scan.name
    synthesize(other, seed=22, views=5, width=WIDTH, height=HEIGHT)
    write_pair(other / "pair.txt", [p for p in read_pair(other / "pair.txt") if p[0] in {0, 2, 4}])
    assert ucs_run(other, exported, tmp_path / "out", *args) == 0
    assert report_of(out)["skipped"] == []
    fresh = tmp_path / "fresh"
    assert ucs_run(other, exported, fresh, *args) == 0
    assert compared_files(out) == compared_files(fresh / scan.name)


# --------------------------------------------------------------------------------------------
# Sources, torch, roots of scans


def test_fewer_sources_than_views_asks_runs_with_those_and_says_so(base_scan, exported, tmp_path):
    scan = copy_scan(base_scan, tmp_path / "scan", refs={0}, sources={0: 2})
    listed = [s for s, _ in read_pair(scan / "pair.txt")[0][1]]
    assert len(listed) == 2
    assert ucs_run(scan, exported, tmp_path / "out", "--views", 5) == 0
    out = tmp_path / "out" / scan.name
    rep = report_of(out)
    assert rep["views"][0]["sources"] == listed
    assert any("00000000" in n and "fewer" in n for n in rep["notes"]), rep["notes"]
    assert all(p.is_file() for p in layout_files(out, 0))


def test_runtime_never_imports_torch(base_scan, exported, tmp_path):
    scan = copy_scan(base_scan, tmp_path / "scan", refs={1})
    argv = [str(scan), "--model", str(exported), "--out", str(tmp_path / "out"), "--no-progress", "--fuse"]
    code = ("import sys; sys.modules['torch'] = None; "
            "from ucsnet_deploy.runtime.cli import main; rc = main(%r); "
            "assert sys.modules['torch'] is None; sys.exit(rc)" % argv)
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=600,
                          cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "Traceback" not in proc.stderr
    assert all(p.is_file() for p in layout_files(tmp_path / "out" / scan.name, 1))


def test_root_of_two_scans_writes_each_under_its_name(base_scan, exported, tmp_path):
    root = tmp_path / "root"
    copy_scan(base_scan, root / "alpha", refs={0})
    copy_scan(base_scan, root / "beta", refs={1})
    (root / "not_a_scan").mkdir()
    assert ucs_run(root, exported, tmp_path / "out") == 0
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["alpha", "beta"]
    for name, vid, other in (("alpha", 0, 1), ("beta", 1, 0)):
        out = tmp_path / "out" / name
        assert all(p.is_file() for p in layout_files(out, vid))
        assert not any(p.exists() for p in layout_files(out, other))
        rep = report_of(out)
        assert rep["scan"] == name and [v["id"] for v in rep["views"]] == [vid]
