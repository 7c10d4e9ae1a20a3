"""``report.html``: written beside ``report.json`` of a real ``ucs-run --fuse`` + ``ucs-eval`` output,
self-contained, and in headless Chromium: every view listed, the numbers those of report.json and
eval.json, a point cloud drawn (not a blank canvas), no sideways scrolling on a phone.

Skipped, with the reason, where no Chromium is installed (``scripts/ensure_chromium.sh``).
"""

from __future__ import annotations

import json
import shlex
import shutil
from html.parser import HTMLParser
from pathlib import Path

import cv2
import numpy as np
import pytest
from browser_support import require_chromium
from portable_support import png_scan, portable_export, split_run

from ucsnet_deploy.common.errors import UcsError
from ucsnet_deploy.formats.mvsnet import read_cam
from ucsnet_deploy.formats.pfm import read_pfm
from ucsnet_deploy.formats.ply import write_ply
from ucsnet_deploy.runtime.eval_cli import main as eval_main
from ucsnet_deploy.web.headless import Chromium
from ucsnet_deploy.web.html_report import (MAX_VIEWER_POINTS, frustum_lines, read_fused_points, render_html,
                                           subsample, write_html_report)

LATENCY_KEYS = ("features", "stage1", "stage2", "stage3", "total")


class _Page(HTMLParser):
    """Every element's tag, attributes and own text, in document order."""

    def __init__(self):
        super().__init__()
        self.elements, self._open = [], []

    def handle_starttag(self, tag, attrs):
        el = {"tag": tag, "attrs": dict(attrs), "text": "", "parents": [e["attrs"].get("id") for e in self._open]}
        self.elements.append(el)
        if tag not in ("img", "meta", "br", "input", "link"):
            self._open.append(el)

    def handle_endtag(self, tag):
        while self._open:
            if self._open.pop()["tag"] == tag:
                break

    def handle_data(self, data):
        if self._open:
            self._open[-1]["text"] += data

    def find(self, tag=None, **attrs):
        return [e for e in self.elements if (tag is None or e["tag"] == tag)
                and all(e["attrs"].get(k.replace("_", "-")) == v for k, v in attrs.items())]


def parse(text: str) -> _Page:
    page = _Page()
    page.feed(text)
    return page


@pytest.fixture(scope="module")
def run_dir(peaked_checkpoint, tmp_path_factory):
    """OUT/<scan> of a real split-graph ``ucs-run --fuse`` and ``ucs-eval``, with report.html written.

    The export is the portable one that test_web.py, test_portable.py and test_node.py share (it
    holds the split graphs too): one export for all of them in a session."""
    export = portable_export(peaked_checkpoint, tmp_path_factory)
    scan = png_scan(tmp_path_factory)
    out = tmp_path_factory.mktemp("html-report") / scan.name
    shutil.copytree(split_run(scan, export, tmp_path_factory, "--fuse"), out)
    assert eval_main([str(out), "--gt", str(scan)]) == 0
    write_html_report(out)
    return out


@pytest.fixture(scope="module")
def report(run_dir):
    return json.loads((run_dir / "report.json").read_text())


@pytest.fixture(scope="module")
def evaluation(run_dir):
    return json.loads((run_dir / "eval.json").read_text())


@pytest.fixture(scope="module")
def browser_page(run_dir):
    """``(outerHTML after the scripts ran, PNG of the viewer's canvas, viewer state)`` at 1400 px."""
    require_chromium("report.html")
    with Chromium() as browser:
        page = browser.open((run_dir / "report.html").as_uri(), 1400, 1000)
        state = page.wait_for("document.body.dataset.viewer", timeout=60)
        dom = page.evaluate("document.documentElement.outerHTML")
        page.evaluate("document.getElementById('viewer').scrollIntoView()")
        # The clip is in page coordinates: the canvas's viewport box plus the scroll offset.
        rect = page.evaluate("(() => { const r = document.getElementById('viewer-canvas').getBoundingClientRect();"
                             " return {x: r.x + scrollX, y: r.y + scrollY, width: r.width, height: r.height}; })()")
        png = page.send("Page.captureScreenshot", {"format": "png", "clip": {**rect, "scale": 1}})["data"]
        messages = page.console_messages()
    import base64

    return parse(dom), cv2.imdecode(np.frombuffer(base64.b64decode(png), np.uint8), cv2.IMREAD_COLOR), state, messages


def test_report_html_is_written_beside_report_json_and_loads_nothing_from_outside(run_dir):
    page = parse((run_dir / "report.html").read_text(encoding="utf-8"))
    assert not list(run_dir.glob(".report.html.*")), "a temporary file of the atomic write was left"
    external = [(e["tag"], k, v) for e in page.elements for k, v in e["attrs"].items()
                if k in ("src", "href") and v and not (v.startswith("data:") or v.startswith("#"))]
    assert not external, f"report.html refers to files or sites outside itself: {external[:5]}"
    images = page.find("img")
    assert images and all(e["attrs"]["src"].startswith("data:image/") for e in images)
    import_map = json.loads(page.find("script", type="importmap")[0]["text"])
    assert all(v.startswith("data:text/javascript;base64,") for v in import_map["imports"].values())


def test_report_lists_every_view_with_its_input_and_each_stage_maps(run_dir, report):
    page = parse((run_dir / "report.html").read_text(encoding="utf-8"))
    ids = [v["id"] for v in report["views"]]
    assert len(ids) >= 3
    sections = page.find("section", **{"class": "view"})
    assert [int(s["attrs"]["data-view-id"]) for s in sections] == ids
    for vid in ids:
        figures = [e for e in page.find("figure") if f"view-{vid:08d}" in e["parents"]]
        shown = {(f["attrs"].get("data-kind"), f["attrs"].get("data-stage")) for f in figures}
        expected = {(k, s) for k in ("depth", "confidence", "interval", "error") for s in ("stage1", "stage2", "stage3")}
        assert expected <= shown, f"view {vid:08d} lacks {sorted(expected - shown)}"
        assert ("image", None) in shown


def test_depth_colours_on_the_page_are_those_of_the_previews(run_dir, report):
    """The page's depth bar spans the previews' scale (report.json's preview_depth_range) in the
    previews' colours, so that a colour is one depth on the page and in preview/."""
    import base64

    from ucsnet_deploy.runtime.preview import LUTS

    page = parse((run_dir / "report.html").read_text(encoding="utf-8"))
    bar = next(e for e in page.find("figure") if e["attrs"].get("class") == "bar" and e["attrs"].get("data-kind") == "depth")
    lo, hi = report["preview_depth_range"]
    assert float(bar["attrs"]["data-lo"]) == pytest.approx(lo, rel=1e-12)
    assert float(bar["attrs"]["data-hi"]) == pytest.approx(hi, rel=1e-12)
    img = next(e for e in page.find("img") if e["attrs"].get("alt") == "depth colour scale")
    gradient = cv2.imdecode(np.frombuffer(base64.b64decode(img["attrs"]["src"].split(",", 1)[1]), np.uint8),
                            cv2.IMREAD_COLOR)[0].astype(int)
    # The bar samples the scale at 256 steps: each of its colours is the preview's colour there.
    assert np.abs(gradient - LUTS["depth"].astype(int)).max() <= 1
    # And the preview of that view draws its depth with those colours on that scale.
    vid = report["views"][0]["id"]
    depth = read_pfm(run_dir / "depth" / f"{vid:08d}.pfm")
    preview = cv2.imread(str(run_dir / "preview" / f"{vid:08d}.png")).astype(int)
    h, w = depth.shape
    idx = np.rint(np.clip((depth - lo) / (hi - lo), 0, 1) * 255).astype(int)
    drawn = preview[:h, w:2 * w]
    assert np.abs(drawn - LUTS["depth"][idx].astype(int)).max() <= 3


def test_report_in_chromium_shows_the_numbers_of_report_json_and_eval_json(browser_page, report, evaluation):
    page, _, _, messages = browser_page
    rows = {int(r["attrs"]["data-view-id"]): r for r in page.find("tr") if "data-view-id" in r["attrs"]
            and "latency-table" in r["parents"]}
    assert sorted(rows) == sorted(v["id"] for v in report["views"])
    for v in report["views"]:
        cells = cells_of(page, rows[v["id"]])
        values = [float(c["attrs"]["data-value"]) for c in cells if "data-value" in c["attrs"]]
        expected = [v["latency_ms"][k] for k in LATENCY_KEYS if v["latency_ms"][k] is not None] + [v["peak_rss_mb"]]
        assert values == expected, f"view {v['id']:08d}: page shows {values}, report.json has {expected}"
        assert f"{v['latency_ms']['total']:.1f}" in "".join(c["text"] for c in cells)
    for stage, metrics in evaluation["stages"].items():
        row = page.find("tr", data_stage=stage)[0]
        cells = cells_of(page, row)
        shown = {float(c["attrs"]["data-value"]) for c in cells}
        assert {metrics["median_rel"], metrics["mean_abs"], metrics["interval_coverage"]} <= shown, stage
    command = page.find("pre", id="command-line")[0]["text"]
    assert command == shlex.join(report["command_line"])
    run_table = "".join(e["text"] for e in page.elements if "run-table" in e["parents"])
    assert report["backend"] in run_table and report["precision"] in run_table
    assert f"{report['summary']['peak_rss_mb']:.0f}" in run_table
    assert not [m for m in messages if "rror" in m], messages


def cells_of(page: _Page, row: dict) -> list[dict]:
    """The <td> elements of ``row`` (those after it in document order, up to the next <tr>)."""
    at = next(i for i, e in enumerate(page.elements) if e is row)
    out = []
    for e in page.elements[at + 1:]:
        if e["tag"] == "tr":
            break
        if e["tag"] == "td":
            out.append(e)
    return out


def test_point_cloud_viewer_draws_the_cloud_not_a_blank_canvas(browser_page, run_dir):
    _, shot, state, messages = browser_page
    assert state == "ready", f"viewer state {state!r}: {messages}"
    assert shot is not None and shot.shape[0] > 200 and shot.shape[1] > 200
    pixels = shot.reshape(-1, 3)
    # The background is one colour: a canvas that drew nothing has a single distinct pixel value.
    distinct = len(np.unique(pixels, axis=0))
    assert distinct > 50 and pixels.std() > 3, f"the canvas looks blank ({distinct} colours, std {pixels.std():.2f})"
    points, _ = read_fused_points(run_dir / "fused.ply")
    assert len(points) > 100, "fused.ply has too few points: the test is vacuous"


def test_report_fits_a_phone_screen_without_sideways_scrolling(run_dir):
    require_chromium("report.html")
    with Chromium() as browser:
        page = browser.open((run_dir / "report.html").as_uri(), 390, 844, mobile=True)
        page.wait_for("document.body.dataset.viewer", timeout=60)
        width = page.evaluate("document.documentElement.scrollWidth")
    assert width <= 390, f"the page is {width} px wide on a 390 px screen"


def test_viewer_subsample_keeps_at_most_the_limit_of_distinct_points_in_order():
    keep = subsample(3 * MAX_VIEWER_POINTS)
    assert len(keep) == MAX_VIEWER_POINTS and len(np.unique(keep)) == len(keep) and np.all(np.diff(keep) > 0)
    assert np.array_equal(subsample(1000), np.arange(1000))


def test_large_fused_cloud_is_subsampled_into_the_page(run_dir, tmp_path):
    out = tmp_path / run_dir.name
    shutil.copytree(run_dir, out)
    n = MAX_VIEWER_POINTS + 12345
    rng = np.random.default_rng(3)
    write_ply(out / "fused.ply", rng.normal(size=(n, 3)).astype(np.float32) * 100,
              rng.integers(0, 255, (n, 3), dtype=np.uint8))
    page = parse(render_html(out))
    data = json.loads(page.find("script", id="viewer-data")[0]["text"])
    assert data["points_total"] == n and data["points_shown"] == MAX_VIEWER_POINTS
    import base64

    assert len(base64.b64decode(data["positions"])) == MAX_VIEWER_POINTS * 3 * 4


def test_frustum_corners_project_onto_the_image_corners_at_the_frustum_depth(run_dir, report):
    v = report["views"][1]
    cam = read_cam(run_dir / "cams" / f"{v['id']:08d}_cam.txt")
    w, h = v["size"]
    lines = frustum_lines(cam.intrinsic, cam.extrinsic, w, h, depth=50.0)
    apex = lines[0]
    assert np.allclose(cam.extrinsic[:3, :3] @ apex + cam.extrinsic[:3, 3], 0, atol=1e-6)
    corners = lines[1::4]
    cam_pts = corners @ cam.extrinsic[:3, :3].T + cam.extrinsic[:3, 3]
    assert np.allclose(cam_pts[:, 2], 50.0)
    pix = cam_pts @ np.asarray(cam.intrinsic).T
    pix = pix[:, :2] / pix[:, 2:]
    assert np.allclose(pix, [[-0.5, -0.5], [w - 0.5, -0.5], [w - 0.5, h - 0.5], [-0.5, h - 0.5]], atol=1e-6)


def test_missing_report_json_is_a_user_error_naming_the_file(tmp_path):
    with pytest.raises(UcsError, match=r"report\.json: missing"):
        write_html_report(tmp_path)
    (tmp_path / "report.json").write_text("{not json")
    with pytest.raises(UcsError, match=r"report\.json: cannot be read as JSON"):
        write_html_report(tmp_path)
    assert not (tmp_path / "report.html").exists()


@pytest.mark.parametrize("edit, needle", [
    (lambda r: r.__setitem__("views", {"0": r["views"][0]}), "'views'"),
    (lambda r: r["views"][0].pop("id"), "views[0]: key 'id' missing"),
    (lambda r: r["views"][0].__setitem__("id", "00000000"), "views[0].id"),
    (lambda r: r["views"][0].__setitem__("size", [320]), "views[0].size"),
    (lambda r: r["views"][0].__setitem__("depth_range", ["near", 5]), "views[0].depth_range"),
    (lambda r: r["views"][0].__setitem__("sources", [1.5]), "views[0].sources"),
    (lambda r: r["views"][0].__setitem__("latency_ms", {"total": "fast"}), "views[0].latency_ms"),
    (lambda r: r.__setitem__("summary", []), "'summary'"),
    (lambda r: r.__setitem__("notes", "one note"), "'notes'"),
    (lambda r: r.clear() or r.update({"layout": "other"}) or None, None),  # nothing the page needs: drawn
])
def test_ucs_eval_on_a_run_whose_report_json_the_page_cannot_be_drawn_from(run_dir, tmp_path, tmp_path_factory, capsys,
                                                                          edit, needle):
    """An older layout or a hand edit of report.json: ucs-eval refuses before any work (it would
    redraw the page from it), naming report.json's key; nothing is written, the old page is kept."""
    out = tmp_path / run_dir.name
    shutil.copytree(run_dir, out)
    report = json.loads((out / "report.json").read_text())
    edit(report)
    (out / "report.json").write_text(json.dumps(report))
    before = (out / "report.html").read_bytes()
    (out / "eval.json").unlink()
    capsys.readouterr()
    rc = eval_main([str(out), "--gt", str(png_scan(tmp_path_factory))])
    err = capsys.readouterr().err
    if needle is None:
        assert rc == 0, err
        assert "stages" in json.loads((out / "eval.json").read_text())
        assert "UCS-Net run" in (out / "report.html").read_text()
        return
    assert rc == 2 and "Traceback" not in err and "internal error" not in err, err
    assert str(out / "report.json") in err and needle in err, err
    assert not (out / "eval.json").exists() and (out / "report.html").read_bytes() == before


def test_a_hand_made_eval_json_is_refused_by_the_page_naming_it(run_dir, tmp_path):
    out = tmp_path / run_dir.name
    shutil.copytree(run_dir, out)
    (out / "eval.json").write_text(json.dumps({"stages": [1, 2, 3]}))
    with pytest.raises(UcsError, match=r"eval\.json: not the metrics file"):
        write_html_report(out)
