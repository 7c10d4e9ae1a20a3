"""The portable export: ``ucsnet.onnx``, the whole network in standard ONNX operators.

The split export (``feature.onnx``, ``stage{1,2,3}.onnx``) leaves the warp, the variance and the
hypotheses to the runtime's custom operators. The portable graph holds them too, so any ONNX
runtime can run UCS-Net on its own: the consumer feeds the images, the per-stage relative
projections and the depth range, and reads depth, confidence and interval of every stage.

What stays on the host is the camera math: ONNX has no matrix inverse, so the consumer computes
``M = P_src @ inverse(P_ref)`` per stage and source view, in float64 and then rounded to float32
(the runtime computes it in float32 as the published code does, ``custom_ops.projection``: the
depths differ by about 4e-6 at p99).

Inside the graph (opset 18 operators only):
- warp: the source views are the batch of one ``GridSample`` (bilinear, zero padding,
  ``align_corners=1`` for the ``align_corners`` sampling convention, ``0`` for ``half_pixel``),
  so the number of views stays a dynamic axis (no loop over sources);
- variance: ``ReduceSum`` over that batch, ``mean(f^2) - mean(f)^2`` over all ``N`` views;
- adaptive thin volume: ``Resize`` (linear, half-pixel centres) of the previous depth and
  interval, then the planes from ``depth - min(depth, interval)`` to ``depth + interval``.

Cost: the warp holds the ``N - 1`` warped volumes at once (``(N-1) x C x D x h x w`` float32,
about 630 MB for 4 sources at 640x480 in stages 1 and 2), where the runtime's fused kernel holds
none; the price of a dynamic view count in plain ONNX. Measured at 640x480, 5 views, 2 threads
(``bench/portable_bench.py``): about 2.3x the latency of the split graphs + fast kernels and
about twice the peak memory; ``GridSample`` is half of the graph's time in onnxruntime.

Axes: views 2 to 64 and height, width multiples of 32 up to 8192 (the bounds it was exported
with); the outputs are one reference view's maps, ``(h_s, w_s)``.
"""

from __future__ import annotations

import time
from pathlib import Path

import onnx
import torch
import torch.nn as nn
from torch.export import Dim

from ucsnet_deploy.common.config import UCSNetConfig
from ucsnet_deploy.common.fsutil import sha256_file
from ucsnet_deploy.models.network import adaptive_thin_volume, plane_sweep, warp_features
from ucsnet_deploy.backends import BackendOptions, open_backend
from ucsnet_deploy.common.names import STAGE_SUFFIXES

from .graphs import export_module
from .verify import DEFAULT_CASES, DEPTH_RTOL, STAGE_OUTPUTS, errors, verification_inputs

PORTABLE_FILE = "ucsnet.onnx"
FUNCTIONS_FILE = "ucsnet_functions.onnx"


class PortableUCSNet(nn.Module):
    """``UCSNet.forward`` for one reference view, with its inputs as the portable graph takes them.

    images ``(N, 3, H, W)`` (reference first), projections ``(3, N-1, 4, 4)`` (per stage, per
    source view: ``M = P_src @ inverse(P_ref)`` at the stage's scale), depth_range ``(2,)``
    (``d_min, d_max``). Returns depth, confidence, interval ``(h_s, w_s)`` of stages 1, 2, 3.
    """

    def __init__(self, model):
        super().__init__()
        self.feature_extraction = model.feature_extraction
        self.heads = nn.ModuleList([model.stage_head(s) for s in range(3)])
        self.planes = tuple(model.config.planes)
        self.sampling = model.config.sampling

    def forward(self, images, projections, depth_range):
        feats = self.feature_extraction(images)
        outs = []
        depth = interval = None
        for s in range(3):
            f = feats[s]
            h, w = f.shape[-2:]
            if s == 0:
                hyp = plane_sweep(depth_range[0:1], depth_range[1:2], self.planes[0], h, w)
            else:
                hyp = adaptive_thin_volume(depth, interval, self.planes[s], h, w)
            cost = cost_volume(f[:1], f[1:], projections[s], hyp, self.sampling)
            depth, confidence, interval, _, _ = self.heads[s](cost, hyp)
            outs += [depth[0], confidence[0], interval[0]]
        return tuple(outs)


def cost_volume(ref, srcs, Ms, hypotheses, sampling):
    """Variance cost volume ``(1, C, D, h, w)`` with the sources warped as one batch.

    ``ref`` ``(1, C, h, w)``, ``srcs`` ``(S, C, h, w)``, ``Ms`` ``(S, 4, 4)``, ``hypotheses``
    ``(1, D, h, w)``: the sources are ``GridSample``'s batch, so ``S`` is a dynamic axis.
    """
    S = srcs.shape[0]
    warped = warp_features(srcs, Ms, hypotheses.expand(S, -1, -1, -1), sampling)  # S, C, D, h, w
    ref_volume = ref.unsqueeze(2)
    n = S + 1
    # Squares as products rather than Pow: the same rounding, and Mul is the operator every
    # runtime has a fast kernel for (in onnxruntime the two measured within noise: ~1 s of ~14 s).
    total = ref_volume + warped.sum(0, keepdim=True)
    total_sq = ref_volume * ref_volume + (warped * warped).sum(0, keepdim=True)
    mean = total / n
    return total_sq / n - mean * mean


# --------------------------------------------------------------------------------------------
# Specification: what the manifest records


def portable_spec(config: UCSNetConfig) -> dict:
    """Inputs, outputs and host-side math of ``ucsnet.onnx``."""
    m = config.size_multiple
    outputs = []
    for s, suffix in enumerate(STAGE_SUFFIXES):
        scale = config.feature_scales[s]
        hw = ["height", "width"] if scale == 1 else [f"height/{scale}", f"width/{scale}"]
        where = f"stage {s + 1} ({'full size' if scale == 1 else f'1/{scale} of the image size'})"
        outputs += [
            {"name": f"depth{suffix}", "shape": hw, "dtype": "float32", "layout": "HW",
             "units": "the cameras' depth unit (that of d_min, d_max and the extrinsics' translation)",
             "description": f"{where}: expected depth under the plane probabilities"},
            {"name": f"confidence{suffix}", "shape": hw, "dtype": "float32", "layout": "HW", "units": "probability",
             "description": f"{where}: probability mass of the four planes around the expected plane index"},
            {"name": f"interval{suffix}", "shape": hw, "dtype": "float32", "layout": "HW",
             "units": "depth unit",
             "description": f"{where}: half-width of the uncertainty interval, lambda * standard deviation"},
        ]
    return {
        "file": PORTABLE_FILE,
        "doc": "UCS-Net end to end for one reference view: feature net, plane sweep, warp + variance, "
               "3D U-Nets, depth regression and adaptive thin volumes, standard ONNX operators only",
        "inputs": [
            {"name": "images", "shape": ["views", 3, "height", "width"], "dtype": "float32", "layout": "NCHW",
             "units": "RGB in [0, 1] (8-bit value / 255, no normalisation)",
             "description": f"the reference view first, then its sources; views >= 2; height and width "
                            f"multiples of {m}, after the published resize rule"},
            {"name": "projections", "shape": [3, "views-1", 4, 4], "dtype": "float32", "layout": "stage, source, row, column",
             "units": "pixels of each stage's map per camera depth unit",
             "description": "per stage s and source view i: M = P_i @ inverse(P_ref) computed on the host "
                            "(see host_math), row-major"},
            {"name": "depth_range", "shape": [2], "dtype": "float32", "layout": "(d_min, d_max)",
             "units": "depth unit",
             "description": "the reference view's depth range; the published evaluation sets "
                            "d_max = d_min + depth_interval_factor * DEPTH_INTERVAL"},
        ],
        "outputs": outputs,
        "host_math": {
            "stage_intrinsics": "K_s = K with rows 0 and 1 divided by feature_scales[s] (4, 2, 1), "
                                "K that of the resized network input",
            "projection": "P = [[K_s, 0], [0, 1]] @ E, E the 4x4 world-to-camera extrinsic",
            "relative_projection": "M = P_src @ inverse(P_ref), in float64 then rounded to float32 (the Python "
                                   "runtime computes it in float32 with PyTorch's LU inverse, as the published "
                                   "code does: depths within about 4e-6 at p99); a reference camera farther "
                                   "than 100 depth ranges from the world's origin is made the origin first",
            "python": "ucsnet_deploy.backends.portable.portable_inputs (uses "
                      "ucsnet_deploy.custom_ops.projection.relative_projections)",
            "warp": "reference pixel (x, y) at depth d maps to q = M[:3, :3] @ (x, y, 1) * d + M[:3, 3], "
                    "sampled at (q0 / q2, q1 / q2)",
        },
        "operators": {
            "warp_variance": f"GridSample (bilinear, zeros, align_corners={int(config.sampling == 'align_corners')}) "
                             "with the source views as its batch, then ReduceSum over the views",
            "adaptive_thin_volume": "Resize (linear, half-pixel centres) of the previous depth and interval",
            "sampling": config.sampling,
        },
    }


# --------------------------------------------------------------------------------------------
# Export


def export_portable_graph(model, config: UCSNetConfig, opset: int) -> onnx.ModelProto:
    spec = portable_spec(config)
    m = config.size_multiple
    sources = Dim("sources", min=1, max=63)
    h, w = Dim("hm", min=1, max=256), Dim("wm", min=1, max=256)
    n = 3
    images = torch.rand(n, 3, 2 * m, 3 * m)
    projections = torch.eye(4).expand(3, n - 1, 4, 4).contiguous()
    depth_range = torch.tensor([2.0, 6.0])
    dyn = ({0: sources + 1, 2: m * h, 3: m * w}, {1: sources}, None)
    return export_module(PortableUCSNet(model).eval(), (images, projections, depth_range), dyn, spec, opset)


# --------------------------------------------------------------------------------------------
# Verification


def verify_portable(model, graphs, cases=DEFAULT_CASES) -> dict:
    """Errors of ``graphs`` (a :class:`~ucsnet_deploy.backends.portable.PortableGraphs`) against
    ``UCSNet.forward``, per stage and output, max over ``cases``.

    The portable graph chains all three stages, so its bound is the split export's chained one:
    the 99th percentile of the depth's relative error within ``DEPTH_RTOL``; the max is recorded.
    """
    cfg = model.config
    result = {"cases": [{"height": h, "width": w, "views": n} for h, w, n in cases],
              "depth_rtol": DEPTH_RTOL, "bound": "99th percentile of the relative depth error, every stage",
              "stages": {}}
    for ci, (h, w, n) in enumerate(cases):
        images, K, E, dmin, dmax = verification_inputs(h, w, n, cfg, seed=100 + ci)
        with torch.no_grad():
            ref = model(torch.from_numpy(images)[None], torch.from_numpy(K)[None], torch.from_numpy(E)[None],
                        torch.tensor([dmin]), torch.tensor([dmax]))
        got = graphs.infer_arrays(images, K, E, dmin, dmax)
        for s in range(3):
            acc = result["stages"].setdefault(f"stage{s + 1}", {})
            for name in STAGE_OUTPUTS:
                err = errors(got[s][name], ref[s][name][0].numpy())
                cur = acc.get(name)
                acc[name] = err if cur is None else {k: max(cur[k], v) for k, v in err.items()}
    result["worst_depth_p99_rel"] = max(v["depth"]["p99_rel"] for v in result["stages"].values())
    result["worst_depth_max_rel"] = max(v["depth"]["max_rel"] for v in result["stages"].values())
    result["passed"] = result["worst_depth_p99_rel"] <= DEPTH_RTOL
    return result


# --------------------------------------------------------------------------------------------
# Writing the portable part of an export


def _value_spec(vi) -> dict:
    t = vi.type.tensor_type
    dims = [d.dim_param if d.HasField("dim_param") else d.dim_value for d in t.shape.dim]
    return {"name": vi.name, "shape": dims, "dtype": onnx.helper.tensor_dtype_to_np_dtype(t.elem_type).name}


def write_portable(model, config: UCSNetConfig, opset: int, out_dir, manifest: dict, verify: bool = True,
                   cases=DEFAULT_CASES, threads: int | None = None, log=print, traced=None) -> dict:
    """Write ``ucsnet.onnx`` and ``ucsnet_functions.onnx`` into ``out_dir``; return the manifest's
    ``portable`` section (``manifest`` is the rest of it, for the runtime's session).

    ``traced``: ``(graph, seconds)`` where the graph was traced elsewhere (:mod:`.parallel`);
    otherwise it is traced here."""
    from ucsnet_deploy.common.errors import UcsError
    from ucsnet_deploy.custom_ops.onnx_functions import DOMAIN, functions_model

    out_dir = Path(out_dir)
    t = time.perf_counter()
    spec = portable_spec(config)
    if traced is None:
        graph = export_portable_graph(model, config, opset)
        seconds = time.perf_counter() - t
    else:
        graph, seconds = traced
    from .exporter import check_opset

    check_opset(graph, opset, spec["file"])
    path = out_dir / spec["file"]
    onnx.save_model(graph, path)
    section = {**spec, "sha256": sha256_file(path), "bytes": path.stat().st_size, "opset": int(opset)}
    log(f"exported {spec['file']} in {seconds:.1f} s")

    fpath = out_dir / FUNCTIONS_FILE
    fmodel = functions_model(config)
    onnx.save_model(fmodel, fpath)
    section["functions"] = {
        "file": FUNCTIONS_FILE, "sha256": sha256_file(fpath), "domain": DOMAIN,
        "functions": [f.name for f in fmodel.functions],
        "description": "the custom operators as ONNX functions (domain 'ucsnet'), each carrying its "
                       "definition in standard operators; the graph runs one ATV stage step: "
                       "AdaptiveThinVolume then WarpVariance (ucsnet_deploy.custom_ops.onnx_functions)",
        "inputs": [_value_spec(i) for i in fmodel.graph.input],
        "outputs": [_value_spec(o) for o in fmodel.graph.output],
        "attributes": {n.op_type: {a.name: onnx.helper.get_attribute_value(a) for a in n.attribute}
                       for n in fmodel.graph.node if n.domain == DOMAIN},
    }
    if verify:
        t = time.perf_counter()
        graphs = open_backend("portable", out_dir, BackendOptions(threads=threads), manifest={**manifest, "portable": section})
        result = verify_portable(model, graphs, cases)
        section["verification"] = result
        log(f"verified {spec['file']} against PyTorch in {time.perf_counter() - t:.1f} s: depth relative error "
            f"{result['worst_depth_p99_rel']:.2e} (99th percentile), {result['worst_depth_max_rel']:.2e} (max); "
            f"tolerance {DEPTH_RTOL:.0e} at the 99th percentile")
        if not result["passed"]:
            raise UcsError(f"{spec['file']}: portable graph does not match PyTorch: depth 99th-percentile "
                           f"relative error {result['worst_depth_p99_rel']:.3g} (tolerance {DEPTH_RTOL:g})")
    else:
        section["verification"] = None
    return section
