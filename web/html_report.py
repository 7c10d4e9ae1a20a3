"""``report.html``: one self-contained page per output scan, beside its ``report.json``.

Everything the page shows travels inside it (styles, scripts, images as ``data:`` URIs, three.js
as a ``data:`` module in an import map), so it opens offline from a file or a mail attachment.
It shows, per reference view, the processed input image and per stage the depth, confidence and
interval maps (and the relative error against ground truth where ``ucs-eval`` wrote
``eval.json``); the latency of each view per stage as an inline SVG chart, peak memory, backend,
precision, versions and the command line; the metric table of ``eval.json``; and a WebGL viewer
of ``fused.ply`` (subsampled to :data:`MAX_VIEWER_POINTS`) with the cameras' frusta.

Convention: maps are colour-mapped on one scale per scan (all views and stages together), so a
colour means the same depth everywhere on the page; depth and interval are in the cameras' unit
("scene units", or the unit ``eval.json`` records where ``ucs-eval --units`` named one), near
depths warm, as ``preview/`` draws them. Non-finite pixels are black.
Point and frustum coordinates are world coordinates minus the cloud's centre (float32 in WebGL
loses millimetres at DTU's distances otherwise); the viewer's camera starts at the first view's
camera (OpenCV axes: x right, y down, z forward; extrinsics map world to camera).
"""

from __future__ import annotations

import base64
import html
import json
import math
import shlex
from importlib import resources
from pathlib import Path

import cv2
import numpy as np

from ucsnet_deploy.common.errors import UcsError
from ucsnet_deploy.common.fsutil import write_bytes_atomic
from ucsnet_deploy.formats.mvsnet import read_cam
from ucsnet_deploy.formats.pfm import read_pfm
from ucsnet_deploy.formats.ply import read_ply
from ucsnet_deploy.runtime.preview import colourise, preview_scale

#: The page stays responsive on a phone with this many points (WebGL draws them in one call).
MAX_VIEWER_POINTS = 200_000
#: The viewer starts this many median depths behind the first camera.
START_BACKOFF = 0.5
#: Maps and images wider than this are shrunk for the page (the PFMs keep full resolution).
MAX_IMAGE_WIDTH = 640
#: Quality of a map shown as JPEG (see :func:`_map_uri`).
MAP_JPEG_QUALITY = 90
#: Robust range of a scan's maps: these percentiles of all finite values.
SCALE_PERCENTILES = (1.0, 99.0)
#: Error maps are scaled from 0 to this percentile of the scan's relative errors.
ERROR_PERCENTILES = (0.0, 98.0)
#: Values per map that the scan's scales are estimated from.
SCALE_SAMPLE = 200_000
#: Frusta are drawn this fraction of the view's median depth deep.
FRUSTUM_DEPTH_FRACTION = 0.12

STAGES = (("stage1", "_stage1"), ("stage2", "_stage2"), ("stage3", ""))
LATENCY_PARTS = ("features", "stage1", "stage2", "stage3")
#: The map kinds drawn, in the order of their colour bars (colours: ``runtime.preview.LUTS``).
KINDS = ("depth", "confidence", "interval", "error")
LABELS = {"depth": "depth [{unit}]", "confidence": "confidence", "interval": "interval half-width [{unit}]",
          "error": "relative error vs ground truth"}
#: The depth unit where nothing names it (ucs-run records none; ``ucs-eval --units`` does).
SCENE_UNITS = "scene units"
#: eval.json's per-stage metrics: key, column head, formatter.
EVAL_COLUMNS = (("median_rel", "median rel", lambda v: f"{v:.3%}"), ("mean_rel", "mean rel", lambda v: f"{v:.3%}"),
                ("median_abs", "median abs", lambda v: f"{v:.4g}"), ("mean_abs", "mean abs", lambda v: f"{v:.4g}"),
                ("within_1pct", "< 1 %", lambda v: f"{v:.1%}"), ("within_2pct", "< 2 %", lambda v: f"{v:.1%}"),
                ("within_5pct", "< 5 %", lambda v: f"{v:.1%}"), ("interval_coverage", "interval covers gt",
                                                                  lambda v: f"{v:.1%}"),
                ("interval_mean_length", "interval length", lambda v: f"{v:.4g}"))


def _asset(name: str) -> str:
    return resources.files("ucsnet_deploy.web").joinpath(name).read_text(encoding="utf-8")


def _asset_bytes(name: str) -> bytes:
    return resources.files("ucsnet_deploy.web").joinpath(name).read_bytes()


def _read_json(path: Path, required: bool):
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        if required:
            raise UcsError(f"{path}: missing; expected the report.json that ucs-run writes into each "
                           "output scan directory") from None
        return None
    except (OSError, ValueError) as exc:
        raise UcsError(f"{path}: cannot be read as JSON ({exc})") from None


def _data_uri(mime: str, data: bytes) -> str:
    return f"data:{mime};base64,{base64.b64encode(data).decode('ascii')}"


def _png_uri(bgr: np.ndarray) -> str:
    ok, buf = cv2.imencode(".png", bgr)
    if not ok:
        raise RuntimeError("PNG encoding failed")
    return _data_uri("image/png", buf.tobytes())


def _map_uri(bgr: np.ndarray) -> str:
    """The smaller of PNG and JPEG: noisy maps (stage 1 at its 1/4 size, or an untrained model's)
    compress several times better as JPEG, smooth ones as PNG (measured: 110 kB PNG against
    25 kB JPEG for a noisy 320x256 map), and a scan of 49 views must stay mailable."""
    png = _png_uri(bgr)
    ok, buf = cv2.imencode(".jpg", bgr, [cv2.IMWRITE_JPEG_QUALITY, MAP_JPEG_QUALITY])
    jpg = _data_uri("image/jpeg", buf.tobytes()) if ok else png
    return jpg if len(jpg) < len(png) else png


def _shrink(bgr: np.ndarray) -> np.ndarray:
    h, w = bgr.shape[:2]
    if w <= MAX_IMAGE_WIDTH:
        return bgr
    return cv2.resize(bgr, (MAX_IMAGE_WIDTH, round(h * MAX_IMAGE_WIDTH / w)), interpolation=cv2.INTER_AREA)


def robust_range(maps, percentiles=SCALE_PERCENTILES, sample: int = 4_000_000) -> tuple[float, float]:
    """``(lo, hi)``: percentiles of the finite values of all ``maps`` together (one scale per scan)."""
    values = np.concatenate([np.asarray(m, np.float32)[np.isfinite(m)].ravel() for m in maps] or [np.zeros(0)])
    if values.size == 0:
        return 0.0, 1.0
    if values.size > sample:  # percentiles of a strided sample: the same to a fraction of a bin
        values = values[:: values.size // sample]
    lo, hi = (float(v) for v in np.percentile(values, percentiles))
    return (lo, hi) if hi > lo else (lo, lo + max(abs(lo), 1.0) * 1e-3)


def _ticks(lo: float, hi: float, n: int = 5) -> list[float]:
    return [lo + (hi - lo) * i / (n - 1) for i in range(n)]


def _num(v: float) -> str:
    return f"{v:.4g}"


def depth_unit(evaluation: dict | None) -> str:
    """The depth unit ``eval.json`` records (``units``: ``mm`` for ``ucs-eval --units mm`` or
    ``--dtu``), else :data:`SCENE_UNITS`."""
    units = (evaluation or {}).get("units")
    return units if isinstance(units, str) and units.strip() else SCENE_UNITS


def colour_bar_html(kind: str, lo: float, hi: float, percent: bool = False, unit: str = SCENE_UNITS) -> str:
    """A labelled colour bar: the gradient drawn by the maps' own :func:`colourise`, ticks in the
    map's unit (``unit``: the depth unit, for depth and interval)."""
    gradient = colourise(np.linspace(lo, hi, 256, dtype=np.float64)[None].repeat(8, 0), lo, hi, kind)
    ticks = "".join(f'<span data-value="{t!r}">{html.escape(f"{t:.1%}" if percent else _num(t))}</span>'
                    for t in _ticks(lo, hi))
    return (f'<figure class="bar" data-kind="{kind}" data-lo="{lo!r}" data-hi="{hi!r}">'
            f'<figcaption>{html.escape(LABELS[kind].format(unit=unit))}</figcaption>'
            f'<img alt="{kind} colour scale" src="{_png_uri(gradient)}"><div class="ticks">{ticks}</div></figure>')


# --------------------------------------------------------------------------------------------
# Reading an output scan directory


def _stage_maps(out: Path, vid: int) -> dict:
    """``{kind: {stage: (h, w) float32}}`` of one view."""
    name = f"{vid:08d}"
    return {kind: {stage: read_pfm(out / kind / f"{name}{suffix}.pfm") for stage, suffix in STAGES}
            for kind in ("depth", "confidence", "interval")}


def _relative_error(depth: np.ndarray, gt: np.ndarray) -> np.ndarray:
    """|depth - gt| / gt, NaN where there is no ground truth; ``gt`` brought to the map's size by
    nearest sampling, as ``ucs-eval`` compares them."""
    if gt.shape != depth.shape:
        gt = cv2.resize(gt, (depth.shape[1], depth.shape[0]), interpolation=cv2.INTER_NEAREST)
    valid = np.isfinite(gt) & (gt > 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(valid, np.abs(depth - gt) / np.where(valid, gt, 1.0), np.nan).astype(np.float32)


def alignment_scale(evaluation: dict | None) -> float:
    """The factor ``ucs-eval --align`` found from the run's depth unit to the ground truth's (1
    without an alignment): the error maps compare the run's depths times it, as the table does."""
    a = (evaluation or {}).get("alignment")
    return float(a["scale"]) if a else 1.0


def _ground_truth(evaluation: dict | None, vid: int):
    """The ground-truth depth ``ucs-eval`` used for view ``vid``, or None where it is not at hand."""
    if not evaluation or not evaluation.get("ground_truth"):
        return None
    path = Path(evaluation["ground_truth"]) / f"{vid:08d}.pfm"
    if not path.is_file():
        return None
    gt = read_pfm(path)
    return gt if gt.ndim == 2 else None


def read_fused_points(path: Path):
    """``(points (P, 3) float32, colours (P, 3) uint8)`` of a fused.ply, or None without one."""
    if not path.is_file():
        return None
    try:
        got = read_ply(path)
    except (OSError, ValueError, StopIteration) as exc:
        raise UcsError(f"{path}: not a PLY point cloud that ucs-run writes ({exc})") from None
    # read_ply gives (points, colours); a reader that returns named properties works too.
    if isinstance(got, tuple):
        points, colours = got[0], got[1]
    else:
        fields = got if isinstance(got, dict) else vars(got)
        points, colours = fields["points"], fields.get("colours")
    points = np.asarray(points, np.float32)
    colours = np.full_like(points, 200, dtype=np.uint8) if colours is None else np.asarray(colours, np.uint8)
    return points, colours


def subsample(n: int, limit: int = MAX_VIEWER_POINTS, seed: int = 0) -> np.ndarray:
    """Indices of at most ``limit`` of ``n`` points, chosen at random (fixed seed), in order."""
    if n <= limit:
        return np.arange(n)
    return np.sort(np.random.default_rng(seed).choice(n, limit, replace=False))


def frustum_lines(intrinsic, extrinsic, width: int, height: int, depth: float) -> np.ndarray:
    """(16, 3) world-space end points of the 8 segments of a camera's frustum (apex to the four
    image corners at ``depth``, and the rectangle between them).

    Convention: pixel (0, 0) the centre of the top-left pixel, so the corners are at -0.5 and
    ``size - 0.5``; ``extrinsic`` maps world to camera."""
    K, E = np.asarray(intrinsic, np.float64), np.asarray(extrinsic, np.float64)
    corners = np.array([[-0.5, -0.5, 1], [width - 0.5, -0.5, 1], [width - 0.5, height - 0.5, 1],
                        [-0.5, height - 0.5, 1]])
    cam_pts = (np.linalg.inv(K) @ corners.T).T * depth  # rays with z = 1, scaled to z = depth
    R, t = E[:3, :3], E[:3, 3]
    world = (cam_pts - t) @ R  # R^T (x - t), row-wise
    apex = -R.T @ t
    segs = []
    for i in range(4):
        segs += [apex, world[i], world[i], world[(i + 1) % 4]]
    return np.array(segs)


def _viewer_data(out: Path, views: list[dict], depth_medians: dict) -> dict:
    fused = read_fused_points(out / "fused.ply")
    cams = {}
    for v in views:
        path = out / "cams" / f"{v['id']:08d}_cam.txt"
        if path.is_file():
            cams[v["id"]] = read_cam(path)
    if fused is not None and len(fused[0]):
        centre = np.median(fused[0], axis=0).astype(np.float64)
    elif cams:
        centre = np.mean([-c.extrinsic[:3, :3].T @ c.extrinsic[:3, 3] for c in cams.values()], axis=0)
    else:
        centre = np.zeros(3)
    data = {"centre": centre.tolist(), "points_total": 0, "points_shown": 0}
    if fused is not None:
        points, colours = fused
        keep = subsample(len(points))
        data["points_total"], data["points_shown"] = int(len(points)), int(len(keep))
        data["positions"] = base64.b64encode(np.ascontiguousarray(points[keep] - centre, "<f4")).decode()
        data["colours"] = base64.b64encode(np.ascontiguousarray(colours[keep], np.uint8)).decode()
    frusta, first = [], None
    for v in views:
        cam = cams.get(v["id"])
        if cam is None:
            continue
        w, h = v["size"]
        depth = FRUSTUM_DEPTH_FRACTION * depth_medians.get(v["id"], v["depth_range"][0])
        frusta.append(frustum_lines(cam.intrinsic, cam.extrinsic, w, h, depth) - centre)
        if first is None:
            R, t = cam.extrinsic[:3, :3], cam.extrinsic[:3, 3]
            # Start behind the first camera, looking along its axis at its median depth: the
            # cloud as that view saw it, with the frusta of the others in sight.
            median = depth_medians.get(v["id"], 1.0)
            apex = -R.T @ t
            axis = R.T @ np.array([0.0, 0.0, 1.0])
            first = {"eye": (apex - START_BACKOFF * median * axis - centre).tolist(),
                     "target": (apex + median * axis - centre).tolist(),
                     "up": (-R.T @ np.array([0.0, 1.0, 0.0])).tolist()}
    if frusta:
        data["frusta"] = base64.b64encode(np.ascontiguousarray(np.concatenate(frusta), "<f4")).decode()
    data["start"] = first
    return data


# --------------------------------------------------------------------------------------------
# The page


def _esc(v) -> str:
    return html.escape(str(v))


def _ms(v) -> str:
    return "-" if v is None else f"{v:.1f}"


def _value_cell(v, text: str | None = None, cls: str = "num") -> str:
    shown = text if text is not None else ("-" if v is None else _esc(v))
    attr = "" if v is None else f' data-value="{_esc(repr(v) if isinstance(v, float) else v)}"'
    return f'<td class="{cls}"{attr}>{shown}</td>'


def latency_chart_svg(views: list[dict]) -> str:
    """Horizontal bars, one per view: features and stages stacked (ms), or the whole graph's
    total where a backend does not time the steps on their own (None, as ``--portable``)."""
    rows = []
    for v in views:
        lat = v.get("latency_ms") or {}
        parts = [(k, lat[k]) for k in LATENCY_PARTS if lat.get(k) is not None]
        if not parts and lat.get("total") is not None:
            parts = [("total", lat["total"])]
        rows.append((v["id"], parts, lat.get("total")))
    longest = max([sum(ms for _, ms in parts) for _, parts, _ in rows] + [1e-9])
    bar_h, gap, left, width = 18, 8, 92, 640
    plot_w = width - left - 70
    height = len(rows) * (bar_h + gap) + 46
    out = [f'<svg class="chart" viewBox="0 0 {width} {height}" role="img" '
           f'aria-label="latency per view and stage, milliseconds" xmlns="http://www.w3.org/2000/svg">']
    for i, (vid, parts, total) in enumerate(rows):
        y = 10 + i * (bar_h + gap)
        out.append(f'<text x="{left - 8}" y="{y + bar_h * 0.75}" text-anchor="end">{vid:08d}</text>')
        x = float(left)
        for key, ms in parts:
            w = plot_w * ms / longest
            out.append(f'<rect class="seg-{key}" data-view="{vid}" data-part="{key}" data-ms="{ms!r}" x="{x:.2f}" '
                       f'y="{y}" width="{max(w, 0.5):.2f}" height="{bar_h}"><title>{vid:08d} {key}: {ms:.1f} ms'
                       f'</title></rect>')
            x += w
        if total is not None:
            out.append(f'<text x="{x + 6:.2f}" y="{y + bar_h * 0.75}">{total:.0f} ms</text>')
    legend_y = height - 14
    keys = [k for k in (*LATENCY_PARTS, "total") if any(k == p for _, parts, _ in rows for p, _ in parts)]
    for j, key in enumerate(keys):
        x = left + j * 110
        out.append(f'<rect class="seg-{key}" x="{x}" y="{legend_y - 10}" width="12" height="12"></rect>'
                   f'<text x="{x + 18}" y="{legend_y}">{key}</text>')
    out.append("</svg>")
    return "".join(out)


def _run_section(report: dict) -> str:
    s = report.get("summary", {})
    rows = [("backend", report.get("backend")), ("precision", report.get("precision")),
            ("providers", ", ".join(report.get("providers") or []) or None), ("threads", report.get("threads")),
            ("operators", report.get("ops")), ("views run", s.get("views")),
            ("skipped as complete", len(report.get("skipped", []))), ("failed", len(report.get("failed", []))),
            ("peak memory (views) [MB]", s.get("peak_rss_mb")), ("peak memory (process) [MB]",
                                                               s.get("peak_rss_mb_process")),
            ("export", report.get("export")), ("manifest sha256", report.get("manifest_sha256"))]
    body = "".join(f'<tr><th>{_esc(k)}</th>{_value_cell(v, _esc(f"{v:.0f}") if isinstance(v, float) else None, "txt")}</tr>'
                   for k, v in rows if v is not None)
    cmd = report.get("command_line") or []
    cmd_text = shlex.join(map(str, cmd)) if isinstance(cmd, list) else str(cmd)
    versions = "".join(f"<tr><th>{_esc(k)}</th><td>{_esc(v if v is not None else 'not installed')}</td></tr>"
                       for k, v in (report.get("versions") or {}).items())
    notes = "".join(f"<li>{_esc(n)}</li>" for n in report.get("notes", []))
    failed = "".join(f"<li>{_esc(f.get('id', f.get('scan')))}: {_esc(f.get('error'))}</li>"
                     for f in report.get("failed", []))
    return (f'<section id="run"><h2>Run</h2><div class="cols"><div class="scroll"><table class="kv" id="run-table">'
            f'{body}</table></div><div class="scroll"><table class="kv" id="versions">{versions}</table></div></div>'
            f'<h3>Command line</h3><pre id="command-line">{_esc(cmd_text)}</pre>'
            + (f"<h3>Notes</h3><ul>{notes}</ul>" if notes else "")
            + (f'<h3>Failed</h3><ul class="failed">{failed}</ul>' if failed else "") + "</section>")


def _latency_section(report: dict) -> str:
    views = report.get("views", [])
    head = "".join(f"<th>{k} [ms]</th>" for k in (*LATENCY_PARTS, "total")) + "<th>peak memory [MB]</th>"
    rows = []
    for v in views:
        lat = v.get("latency_ms") or {}
        cells = "".join(_value_cell(lat.get(k), _ms(lat.get(k))) for k in (*LATENCY_PARTS, "total"))
        rss = v.get("peak_rss_mb")
        earlier = ' class="earlier" title="from an earlier run"' if v.get("from_earlier_run") else ""
        rows.append(f'<tr data-view-id="{v["id"]}"{earlier}><th>{v["id"]:08d}</th>{cells}'
                    f'{_value_cell(rss, "-" if rss is None else f"{rss:.0f}")}</tr>')
    s = report.get("summary", {})
    summary = ""
    for label, key in (("mean", "latency_ms_mean"), ("median", "latency_ms_median")):
        if s.get(key):
            cells = "".join(_value_cell(s[key].get(k), _ms(s[key].get(k))) for k in (*LATENCY_PARTS, "total"))
            summary += f'<tr class="summary" data-summary="{key}"><th>{label}</th>{cells}<td></td></tr>'
    return (f'<section id="latency"><h2>Latency per view</h2>{latency_chart_svg(views) if views else ""}'
            f'<div class="scroll"><table class="grid" id="latency-table"><thead><tr><th>view</th>{head}</tr></thead>'
            f'<tbody>{"".join(rows)}{summary}</tbody></table></div></section>')


def _eval_section(evaluation: dict | None) -> str:
    if not evaluation:
        return ""
    head = "".join(f"<th>{_esc(h)}</th>" for _, h, _ in EVAL_COLUMNS)
    rows = []
    for stage, m in (evaluation.get("stages") or {}).items():
        if not m.get("pixels"):
            rows.append(f'<tr data-stage="{_esc(stage)}"><th>{_esc(stage)}</th>'
                        f'<td colspan="{len(EVAL_COLUMNS)}">no pixels with ground truth</td></tr>')
            continue
        cells = "".join(_value_cell(m.get(k), fmt(m[k]) if m.get(k) is not None else "-") for k, _, fmt in EVAL_COLUMNS)
        rows.append(f'<tr data-stage="{_esc(stage)}"><th>{_esc(stage)}</th>{cells}</tr>')
    return (f'<section id="evaluation"><h2>Evaluation against ground truth</h2>'
            f'<p class="muted">{_esc(evaluation.get("ground_truth", ""))}; absolute errors and lengths in '
            f'<span id="eval-units">{_esc(depth_unit(evaluation))}</span>{_aligned_note(evaluation)}</p>'
            f'<div class="scroll"><table class="grid" id="eval-table"><thead><tr><th>stage</th>{head}</tr></thead>'
            f'<tbody>{"".join(rows)}</tbody></table></div></section>')


def _figure(kind: str, stage: str, uri: str, pixelated: bool) -> str:
    cls = ' class="px"' if pixelated else ""
    return (f'<figure data-kind="{kind}" data-stage="{stage}"><img{cls} alt="{kind} {stage}" src="{uri}">'
            f'<figcaption>{kind} {stage}</figcaption></figure>')


def _sample(values: np.ndarray, limit: int = SCALE_SAMPLE) -> np.ndarray:
    flat = values.ravel()
    return flat[:: max(1, flat.size // limit)]


def _depth_scale(report: dict, depth_maps, confidence_maps) -> tuple[float, float]:
    """The depth scale of the scan's previews (``report.json``'s ``preview_depth_range``, which
    ``ucs-run`` drew them on), so that a colour is the same depth on the page and in
    ``preview/``; computed the previews' way from the stage-3 maps where the report has none."""
    stated = report.get("preview_depth_range")
    if isinstance(stated, list) and len(stated) == 2 and all(isinstance(v, (int, float)) for v in stated) \
            and np.isfinite(stated).all() and stated[1] > stated[0]:
        return float(stated[0]), float(stated[1])
    return preview_scale(depth_maps, confidence_maps)


def _scan_scales(out: Path, report: dict, evaluation: dict | None) -> dict:
    """Per map kind the scan's ``(lo, hi)``, from a strided sample of every view's maps (a scan of
    49 views at 1600x1184 holds 3 GB of maps: they are read twice rather than held)."""
    samples = {"depth": [], "confidence": [], "interval": [], "error": []}
    for v in report.get("views", []):
        maps = _stage_maps(out, v["id"])
        gt = _ground_truth(evaluation, v["id"])
        samples["depth"].append(_sample(maps["depth"]["stage3"]))
        samples["confidence"].append(_sample(maps["confidence"]["stage3"]))
        for stage, _ in STAGES:
            samples["interval"].append(_sample(maps["interval"][stage]))
            if gt is not None:
                samples["error"].append(_sample(_relative_error(maps["depth"][stage] * alignment_scale(evaluation), gt)))
    scales = {"depth": _depth_scale(report, samples["depth"], samples["confidence"]), "confidence": (0.0, 1.0),
              "interval": robust_range(samples["interval"])}
    if samples["error"]:
        scales["error"] = (0.0, robust_range(samples["error"], ERROR_PERCENTILES)[1])
    return scales


def _view_block(out: Path, v: dict, scales: dict, evaluation: dict | None) -> tuple[str, float]:
    """One view's HTML and its median stage-3 depth (for its frustum)."""
    vid = v["id"]
    maps = _stage_maps(out, vid)
    gt = _ground_truth(evaluation, vid) if "error" in scales else None
    d3 = maps["depth"]["stage3"]
    finite = d3[np.isfinite(d3)]
    median = float(np.median(finite)) if finite.size else float(v["depth_range"][0])
    image_path = out / "images" / f"{vid:08d}.jpg"
    figures = []
    if image_path.is_file():
        figures.append(f'<figure data-kind="image"><img alt="input {vid:08d}" src="'
                       f'{_data_uri("image/jpeg", image_path.read_bytes())}"><figcaption>input</figcaption></figure>')
    rows = []
    for stage, _ in STAGES:
        shown = {kind: maps[kind][stage] for kind in ("depth", "confidence", "interval")}
        if gt is not None:
            shown["error"] = _relative_error(maps["depth"][stage] * alignment_scale(evaluation), gt)
        cells = [_figure(kind, stage, _map_uri(_shrink(colourise(values, *scales[kind], kind))), stage != "stage3")
                 for kind, values in shown.items()]
        rows.append(f'<div class="stage" data-stage="{stage}"><h4>{stage}</h4><div class="maps">'
                    f'{"".join(cells)}</div></div>')
    lat = v.get("latency_ms") or {}
    sources = " ".join(f"{s:08d}" for s in v.get("sources", []))
    facts = (f'<dl class="facts"><dt>sources</dt><dd class="sources">{_esc(sources)}</dd>'
             f'<dt>size</dt><dd>{v["size"][0]}x{v["size"][1]}</dd><dt>depth range</dt>'
             f'<dd>{_num(v["depth_range"][0])} - {_num(v["depth_range"][1])}</dd>'
             f'<dt>total</dt><dd class="total" data-value="{lat.get("total")!r}">{_ms(lat.get("total"))} ms</dd>'
             f'<dt>peak memory</dt><dd>{v.get("peak_rss_mb", 0):.0f} MB</dd></dl>')
    return (f'<section class="view" id="view-{vid:08d}" data-view-id="{vid}"><h3>view {vid:08d}</h3>'
            f'{facts}<div class="maps">{"".join(figures)}</div>{"".join(rows)}</section>'), median


def _views_section(out: Path, report: dict, evaluation: dict | None):
    """The per-view HTML and each view's median stage-3 depth (for the frusta)."""
    views = report.get("views", [])
    scales = _scan_scales(out, report, evaluation)
    unit = depth_unit(evaluation)
    bars = [colour_bar_html(kind, *scales[kind], percent=kind == "error", unit=unit)
            for kind in KINDS if kind in scales]
    medians, blocks = {}, []
    for v in views:
        block, medians[v["id"]] = _view_block(out, v, scales, evaluation)
        blocks.append(block)
    legend = f'<div class="bars" id="scales">{"".join(bars)}</div>'
    body = (f'<section id="views"><h2>Views</h2><p class="muted">one colour scale per scan, shared by all views and '
            f'stages; stage 1 and 2 maps are 1/4 and 1/2 size, drawn enlarged</p>{legend}{"".join(blocks)}</section>')
    return body, medians


def _viewer_section(data: dict) -> str:
    if data.get("points_total"):
        what = (f'{data["points_shown"]:,} of {data["points_total"]:,} points of fused.ply'
                + (" (a random subset)" if data["points_shown"] < data["points_total"] else ""))
    else:
        what = "no fused.ply in this run (ucs-run --fuse writes one): cameras only"
    return (f'<section id="cloud"><h2>Point cloud</h2><p class="muted" id="cloud-caption">{_esc(what)}; '
            f'drag to orbit, scroll to zoom, right-drag to pan</p><div id="viewer"><canvas id="viewer-canvas">'
            f'</canvas><p id="viewer-message" hidden></p></div></section>')


def _is_int(v) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _ms_table(v) -> bool:
    return v is None or (isinstance(v, dict) and all(x is None or _is_number(x) for x in v.values()))


#: What the page reads of each view of report.json, and what each must be (absent: allowed, but
#: for the first three).
_VIEW_KEYS = {
    "id": ("a view number (an integer >= 0)", lambda v: _is_int(v) and v >= 0),
    "size": ("[width, height] in pixels", lambda v: isinstance(v, list) and len(v) == 2
             and all(_is_int(x) and x > 0 for x in v)),
    "depth_range": ("[near, far] (two numbers)", lambda v: isinstance(v, list) and len(v) == 2
                    and all(_is_number(x) for x in v)),
    "sources": ("a list of view numbers", lambda v: isinstance(v, list) and all(_is_int(x) and x >= 0 for x in v)),
    "latency_ms": ("milliseconds per part (numbers or null)", _ms_table),
    "peak_rss_mb": ("a number of MB", lambda v: v is None or _is_number(v)),
}
_REPORT_KEYS = {
    "views": ("a list of views", lambda v: isinstance(v, list) and all(isinstance(x, dict) for x in v)),
    "summary": ("an object", lambda v: isinstance(v, dict) and all(_ms_table(v.get(k)) for k in
                                                                    ("latency_ms_mean", "latency_ms_median"))),
    "versions": ("an object", lambda v: v is None or isinstance(v, dict)),
    **{key: ("a list", lambda v: v is None or isinstance(v, list))
       for key in ("providers", "command_line", "notes", "skipped", "failed")},
}


def check_report(report, path: Path) -> None:
    """Refuse a report.json the page cannot be drawn from (another tool's file, a hand edit, an
    older layout), naming the key and what it must be."""
    if not isinstance(report, dict):
        raise UcsError(f"{path}: expected a JSON object (the report ucs-run writes), got {type(report).__name__}")
    for key, (what, ok) in _REPORT_KEYS.items():
        if key in report and not ok(report[key]):
            raise UcsError(f"{path}: key {key!r}: expected {what}")
    for i, view in enumerate(report.get("views", [])):
        for key, (what, ok) in _VIEW_KEYS.items():
            if key not in view:
                if key in ("id", "size", "depth_range"):
                    raise UcsError(f"{path}: views[{i}]: key {key!r} missing; expected {what}")
            elif not ok(view[key]):
                raise UcsError(f"{path}: views[{i}].{key}: expected {what}, got {json.dumps(view[key])[:80]}")


def read_report(out_scan_dir) -> dict:
    """``OUT/<scan>/report.json``, refused (naming the key) where the page cannot be drawn from it."""
    path = Path(out_scan_dir) / "report.json"
    report = _read_json(path, required=True)
    check_report(report, path)
    return report


def _aligned_note(evaluation: dict) -> str:
    if not evaluation.get("alignment"):
        return ""
    return (f'; <span id="eval-aligned">aligned to the ground truth\'s frame (ucs-eval --align): the run\'s depths '
            f'times {_esc(f"{alignment_scale(evaluation):.6g}")} are compared, here and in the error maps; the depth and '
            "interval maps and the cloud are in the run's own unit</span>")


def render_html(out_scan_dir) -> str:
    """The page of :func:`write_html_report`, as text."""
    out = Path(out_scan_dir)
    report = read_report(out)
    evaluation = _read_json(out / "eval.json", required=False)
    if evaluation is not None and not (isinstance(evaluation, dict)
                                       and isinstance(evaluation.get("stages", {}), dict)
                                       and all(isinstance(m, dict) for m in evaluation.get("stages", {}).values())
                                       and isinstance(evaluation.get("ground_truth", ""), (str, type(None)))):
        raise UcsError(f"{out / 'eval.json'}: not the metrics file ucs-eval writes (an object whose 'stages' "
                       "holds one object per stage)")
    aligned = (evaluation or {}).get("alignment")
    scale = aligned.get("scale") if isinstance(aligned, dict) else None
    if aligned is not None and not (isinstance(scale, (int, float)) and not isinstance(scale, bool)
                                    and math.isfinite(scale) and scale > 0):
        raise UcsError(f"{out / 'eval.json'}: key 'alignment': expected ucs-eval --align's record, whose 'scale' is a "
                       f"positive number, got {json.dumps(evaluation['alignment'])[:80]}")
    if evaluation is not None and not isinstance(evaluation.get("units"), (str, type(None))):
        raise UcsError(f"{out / 'eval.json'}: key 'units': expected the depth unit as a string (such as \"mm\") "
                       f"or null, got {json.dumps(evaluation['units'])[:80]}")
    views_html, medians = _views_section(out, report, evaluation)
    viewer = _viewer_data(out, report.get("views", []), medians)
    three = _data_uri("text/javascript", _asset_bytes("vendor/three/three.module.min.js"))
    orbit = _data_uri("text/javascript", _asset_bytes("vendor/three/OrbitControls.js"))
    import_map = json.dumps({"imports": {"three": three, "three/addons/controls/OrbitControls.js": orbit}})
    nav = "".join(f'<a href="#view-{v["id"]:08d}">{v["id"]:08d}</a>' for v in report.get("views", []))
    page = _asset("templates/report.html")
    fills = {
        "TITLE": _esc(f"UCS-Net run: {report.get('scan', out.name)}"),
        "STYLE": _asset("templates/report.css"),
        "SCAN": _esc(report.get("scan", out.name)),
        "SUBTITLE": _esc(f"{len(report.get('views', []))} views, {report.get('backend')} {report.get('precision')}"),
        "NAV": nav,
        "BODY": _run_section(report) + _latency_section(report) + _eval_section(evaluation) + views_html
                + _viewer_section(viewer),
        "IMPORTMAP": import_map.replace("</", "<\\/"),
        "VIEWER_DATA": json.dumps(viewer).replace("</", "<\\/"),
        "VIEWER_SCRIPT": _asset("templates/viewer.js"),
    }
    for key, value in fills.items():
        page = page.replace(f"@@{key}@@", value)
    return page


def write_html_report(out_scan_dir, report: dict | None = None) -> Path:
    """Write ``report.html`` beside ``report.json`` in ``out_scan_dir`` (``OUT/<scan>``), atomically.

    ``report``: the run's report as just written (a writer of ``REPORT_WRITERS``); the page reads
    ``report.json`` itself either way.

    Reads ``report.json``, ``eval.json`` where ``ucs-eval`` wrote one, the views' maps, images and
    cams, and ``fused.ply`` where there is one (README "Output layout"). Returns the page's path.
    """
    out = Path(out_scan_dir)
    if not out.is_dir():
        raise UcsError(f"{out}: no such directory; expected an output scan directory OUT/<scan> of ucs-run")
    path = out / "report.html"
    # A name that is not UTF-8 on disk (a folder named in another encoding) reaches the page as
    # lone surrogates: shown as their escapes, not refused.
    write_bytes_atomic(path, render_html(out).encode("utf-8", "backslashreplace"))
    return path
