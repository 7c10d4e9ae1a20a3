"""``ucs-web``: the static site runs the portable graph in headless Chromium (served from
127.0.0.1 with cross-origin isolation by this test) and reproduces ``ucs-run --portable``'s depth on
a PNG scan at 320x256; bad input (a missing cam file, an image that does not decode, a graph too
large for the page's memory) is a message on the page, not a blank screen.

Skipped, with the reason, where no Chromium is installed (``scripts/ensure_chromium.sh``).
"""

from __future__ import annotations

import base64
import json
import shutil
import threading
import urllib.request

import cv2
import numpy as np
import pytest
from browser_support import require_chromium
from exif_support import jpeg_with_orientation, png_with_orientation
from portable_support import DEPTH_P99_RTOL, png_scan, portable_export, rel_diff, ucs_run

from ucsnet_deploy.formats.mvsnet import read_pair
from ucsnet_deploy.formats.pfm import read_pfm
from ucsnet_deploy.web.cli import main as web_main
from ucsnet_deploy.web.headless import Chromium
from ucsnet_deploy.web.serve import ISOLATION_HEADERS, make_server, serve_in_thread, url_of
from ucsnet_deploy.web.site import build_site

WIDTH, HEIGHT, VIEWS = 320, 256, 3
#: The server of a test that hangs stops by itself after this long.
SERVER_LIFETIME_S = 900
PAGE_TIMEOUT_S = 300


@pytest.fixture(scope="module")
def export_dir(peaked_checkpoint, tmp_path_factory):
    return portable_export(peaked_checkpoint, tmp_path_factory)


@pytest.fixture(scope="module")
def scan_and_run(export_dir, tmp_path_factory):
    """A PNG scan at 320x256 and OUT/<scan> of ``ucs-run --portable`` on it."""
    require_chromium("ucs-web")  # skip before the run costs anything
    scan = png_scan(tmp_path_factory, WIDTH, HEIGHT, views=VIEWS, seed=31)
    out = tmp_path_factory.mktemp("web-portable-run")
    assert ucs_run(scan, export_dir, out, "--portable", "--views", VIEWS) == 0
    return scan, out / scan.name


@pytest.fixture(scope="module")
def scan(scan_and_run):
    return scan_and_run[0]


@pytest.fixture(scope="module")
def portable_out(scan_and_run):
    return scan_and_run[1]


@pytest.fixture(scope="module")
def site(export_dir, scan, tmp_path_factory):
    """The site, with the scan and two broken copies of it as samples."""
    work = tmp_path_factory.mktemp("web-samples")
    missing_cam, corrupt = work / "missing-cam", work / "corrupt-image"
    turned_png, turned_jpeg = work / "exif-png", work / "exif-jpeg"
    for copy in (missing_cam, corrupt, turned_png, turned_jpeg):
        shutil.copytree(scan, copy)
    (missing_cam / "cams" / "00000001_cam.txt").unlink()
    (corrupt / "images" / "00000001.png").write_bytes(b"\x89PNG\r\n\x1a\n but not really an image")
    # Stored turned (EXIF orientation), which a browser would undo against the cam file.
    png = turned_png / "images" / "00000001.png"
    png.write_bytes(png_with_orientation(png.read_bytes(), 6))
    png = turned_jpeg / "images" / "00000001.png"
    _, jpeg = cv2.imencode(".jpg", cv2.imread(str(png)))
    (turned_jpeg / "images" / "00000001.jpg").write_bytes(jpeg_with_orientation(jpeg.tobytes(), 3, ">"))
    png.unlink()
    return build_site(export_dir, tmp_path_factory.mktemp("web") / "site",
                      [scan, missing_cam, corrupt, turned_png, turned_jpeg])


def running_server(site, lifetime: float = SERVER_LIFETIME_S):
    """A fixture's body: ``site`` served on 127.0.0.1 in a thread, stopped after the test (or by
    itself after ``lifetime`` seconds, should a test hang)."""
    srv = make_server(site, verbose=False)
    serve_in_thread(srv)
    watchdog = threading.Timer(lifetime, srv.shutdown)
    watchdog.daemon = True
    watchdog.start()
    yield srv
    watchdog.cancel()
    srv.shutdown()
    srv.server_close()


@pytest.fixture(scope="module")
def server(site):
    yield from running_server(site)


@pytest.fixture(scope="module")
def browser(server):
    with Chromium() as b:
        yield b


def run_page(browser, server, query: str):
    """Open the site with ``query`` and wait until the page says it is done or failed."""
    page = browser.open(url_of(server, f"index.html?{query}"), 1400, 900)
    state = page.wait_for("['done', 'error'].includes(document.body.dataset.state) && document.body.dataset.state",
                          timeout=PAGE_TIMEOUT_S, poll=0.5)
    return page, state


def test_server_sends_cross_origin_isolation_headers_from_loopback_only(server):
    assert server.server_address[0] == "127.0.0.1"
    with urllib.request.urlopen(url_of(server, "index.html"), timeout=10) as res:
        headers = dict(res.headers)
    for key, value in ISOLATION_HEADERS.items():
        assert headers.get(key) == value, key
    with urllib.request.urlopen(url_of(server, "vendor/ort-wasm-simd-threaded.jsep.wasm"), timeout=10) as res:
        assert res.headers["Content-Type"] == "application/wasm"


def test_browser_depth_matches_ucs_run_portable_and_reports_time_per_view(browser, server, scan, portable_out):
    ref = read_pair(scan / "pair.txt")[0][0]
    page, state = run_page(browser, server, f"autorun=1&sample={scan.name}&views={VIEWS}&refs=1&ep=wasm")
    message = page.evaluate("document.getElementById('message').textContent")
    assert state == "done", f"the page failed: {message} {page.console_messages()}"
    assert page.evaluate("self.crossOriginIsolated") is True
    view = page.evaluate(f"Object.assign({{}}, document.getElementById('view-{ref:08d}').dataset)")
    assert (int(view["width"]), int(view["height"])) == (WIDTH, HEIGHT)
    depth = np.frombuffer(base64.b64decode(view["depth"]), "<f4").reshape(HEIGHT, WIDTH)
    expected = read_pfm(portable_out / "depth" / f"{ref:08d}.pfm")
    assert np.isfinite(depth).all()
    assert depth.std() > 1e-3 * np.abs(expected).mean(), "the depth map is flat: the comparison is vacuous"
    p99 = np.percentile(rel_diff(depth, expected), 99)
    assert p99 <= DEPTH_P99_RTOL, f"browser depth vs ucs-run --portable: p99 relative difference {p99:.3g}"
    results = page.evaluate("window.ucsResults")
    assert [r["id"] for r in results] == [ref]
    assert results[0]["ms"] > 0 and results[0]["graph_ms"] > 0
    python = json.loads((portable_out / "report.json").read_text())
    python_ms = next(v["latency_ms"]["total"] for v in python["views"] if v["id"] == ref)
    print(f"\ntime per view at {WIDTH}x{HEIGHT}, {VIEWS} views: browser (onnxruntime-web, wasm) {results[0]['ms']:.0f} ms "
          f"(graph {results[0]['graph_ms']:.0f} ms); Python ucs-run --portable {python_ms:.0f} ms")
    heading = page.evaluate(f"document.querySelector('#view-{ref:08d} h2').textContent")
    assert f"{results[0]['ms']:.0f} ms" in heading
    links = page.evaluate(f"[...document.querySelectorAll('#view-{ref:08d} .downloads a')].map(a => a.download)")
    assert f"{ref:08d}.pfm" in links and f"{ref:08d}.ply" in links
    # The PFM offered for download is the map shown, in the layout ucs-run writes.
    pfm = page.evaluate(f"fetch(document.querySelector('#view-{ref:08d} .downloads a').href)"
                        ".then(r => r.arrayBuffer()).then(b => { const u = new Uint8Array(b); let s = '';"
                        " for (let i = 0; i < u.length; i += 32768) s += String.fromCharCode(...u.subarray(i, i + 32768));"
                        " return btoa(s); })")
    tmp = portable_out.parent / "downloaded.pfm"
    tmp.write_bytes(base64.b64decode(pfm))
    assert np.array_equal(read_pfm(tmp), depth)


@pytest.mark.parametrize("sample, expected", [
    ("missing-cam", "missing-cam/cams/00000001_cam.txt: missing"),
    ("corrupt-image", "corrupt-image/images/00000001.png: not a readable image"),
    ("exif-png", "exif-png/images/00000001.png: EXIF orientation 6"),
    ("exif-jpeg", "exif-jpeg/images/00000001.jpg: EXIF orientation 3"),
])
def test_bad_scan_input_is_a_message_on_the_page_naming_the_file(browser, server, sample, expected):
    page, state = run_page(browser, server, f"autorun=1&sample={sample}&views={VIEWS}&ep=wasm")
    message = page.evaluate("document.getElementById('message').textContent")
    assert state == "error" and expected in message, message
    assert page.evaluate("document.getElementById('message').hidden") is False


def test_graph_too_large_for_the_page_memory_is_a_message_not_a_blank_page(browser, server, scan):
    page, state = run_page(browser, server, f"autorun=1&sample={scan.name}&views={VIEWS}&ep=wasm&memory_limit_mb=64")
    message = page.evaluate("document.getElementById('message').textContent")
    assert state == "error" and "too large for this browser's memory" in message, message
    assert f"{WIDTH}x{HEIGHT}" in message


def test_ucs_web_refuses_an_export_without_portable_graph(exported, tmp_path, capsys):
    # A split-graph export (ucs-export without --portable): its manifest has no 'portable' section.
    assert "portable" not in json.loads((exported / "manifest.json").read_text())
    assert web_main([str(exported), "--out", str(tmp_path / "site")]) == 2
    err = capsys.readouterr().err
    assert "manifest.json: key 'portable': missing" in err and "Traceback" not in err
    assert not (tmp_path / "site").exists()


def test_ucs_web_never_replaces_a_folder_that_is_not_an_earlier_site(export_dir, tmp_path, capsys):
    precious = tmp_path / "precious"
    precious.mkdir()
    (precious / "notes.txt").write_text("keep me")
    assert web_main([str(export_dir), "--out", str(precious)]) == 2
    assert "refusing to replace it" in capsys.readouterr().err
    assert (precious / "notes.txt").read_text() == "keep me"


def test_ucs_web_replaces_its_own_site_and_not_one_the_user_added_to(export_dir, tmp_path, capsys):
    out = tmp_path / "site"
    assert web_main([str(export_dir), "--out", str(out)]) == 0
    first = out.stat().st_ino
    assert web_main([str(export_dir), "--out", str(out)]) == 0  # an earlier site of its own is replaced
    assert out.stat().st_ino != first
    capsys.readouterr()
    (out / "CNAME").write_text("depth.example.org\n")  # what a user adds to publish the site
    assert web_main([str(export_dir), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert str(out) in err and "CNAME" in err and "not a previous output" in err and "Traceback" not in err
    assert (out / "CNAME").read_text() == "depth.example.org\n"
    assert (out / "index.html").is_file()


@pytest.mark.parametrize("written", ["sub/..", "."])
def test_a_sample_goes_by_its_folder_s_own_name_however_the_path_is_written(written, export_dir, scan, tmp_path,
                                                                            monkeypatch):
    work = tmp_path / "work"
    shutil.copytree(scan, work / "garden")
    (work / "garden" / "sub").mkdir()
    monkeypatch.chdir(work / "garden" if written == "." else work)
    sample = written if written == "." else f"garden/{written}"
    assert web_main([str(export_dir), "--out", str(tmp_path / "site"), "--sample", sample]) == 0
    index = json.loads((tmp_path / "site" / "samples" / "index.json").read_text())
    assert [entry["name"] for entry in index] == ["garden"]
    assert (tmp_path / "site" / "samples" / "garden" / "pair.txt").is_file()
    assert not (tmp_path / "site" / "pair.txt").exists()


def test_a_sample_whose_folder_name_is_not_utf8_is_refused_naming_it(export_dir, scan, tmp_path, capsys):
    import os

    odd = tmp_path / os.fsdecode(b"scan\xff")
    shutil.copytree(scan, odd)
    assert web_main([str(export_dir), "--out", str(tmp_path / "site"), "--sample", str(odd)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "--sample" in err and "not UTF-8" in err, err
    assert not (tmp_path / "site").exists()
