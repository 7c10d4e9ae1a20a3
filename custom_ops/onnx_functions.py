"""The custom operators as ONNX functions in the ``ucsnet`` domain: a definition a graph carries.

Each function is a ``FunctionProto`` whose body is standard opset-18 operators, so a model that
calls ``ucsnet.WarpVariance`` (say) holds the operator's definition with it and needs no
plug-in: a runtime without a kernel of that name expands the body. Same contracts as the NumPy
references beside this file (one reference view, channels first, no batch axis):

- ``PlaneSweep(depth_range[2], size[2] int64) <planes>`` -> hypotheses ``(D, h, w)``;
  :func:`~ucsnet_deploy.custom_ops.plane_sweep.plane_sweep`.
- ``AdaptiveThinVolume(depth[h', w'], interval[h', w'], size[2] int64) <planes>`` -> hypotheses
  ``(D, h, w)``; :func:`~ucsnet_deploy.custom_ops.adaptive_thin_volume.adaptive_thin_volume`.
  ``Resize`` (linear, ``half_pixel``) is PyTorch's ``align_corners=False`` bilinear, negative
  source coordinates clamped to 0.
- ``WarpVariance(reference[C, h, w], sources[S, C, hs, ws], projections[S, 4, 4],
  hypotheses[D, h, w]) <align_corners>`` -> cost volume ``(C, D, h, w)``;
  :func:`~ucsnet_deploy.custom_ops.warp_variance.warp_variance` with the sources stacked.
  ``align_corners=1`` is the ``align_corners`` sampling convention, ``0`` ``half_pixel``:
  ``GridSample`` does the conversion, the grid is normalised by ``(w - 1) / 2`` in both as the
  official code does. The sources are ``GridSample``'s batch, so ``S`` stays dynamic.

Which runtimes expand model-local functions (checked here, or from their trackers):
- onnxruntime: yes, it inlines a model-local function that has no kernel when the session is
  created (since 1.9; ``tests/test_portable.py`` runs ``ucsnet_functions.onnx`` in it), and so
  does onnxruntime-node / -web, the same core.
- OpenVINO's ONNX frontend (2026.4, checked here): no; ``read_model`` fails with "No conversion
  rule found for operations: ucsnet.AdaptiveThinVolume, ucsnet.WarpVariance". The inlined model
  (below) reads, compiles and matches onnxruntime (``tests/test_portable.py`` checks that when
  OpenVINO is installed).
- TensorRT's ONNX parser imports local functions by expanding their body (onnx-tensorrt's
  ``LocalFunctionImporter``; NVIDIA/TensorRT#4113 discusses it), not verified here.
- Anything else: ``onnx.inliner.inline_local_functions(model)`` writes the same model with the
  calls replaced by their bodies, plain opset-18 for any runtime.

>>> import onnx
>>> model = functions_model(planes=32, align_corners=1)
>>> onnx.checker.check_model(model, full_check=True)
>>> sorted(f.name for f in model.functions)
['AdaptiveThinVolume', 'PlaneSweep', 'WarpVariance']
"""

from __future__ import annotations

import onnx
from onnx import TensorProto, helper
from onnxscript import FLOAT, INT64, script
from onnxscript import opset18 as op
from onnxscript.values import Opset

DOMAIN = "ucsnet"
DOMAIN_VERSION = 1
OPSET = 18

ucsnet = Opset(DOMAIN, DOMAIN_VERSION)


@script(ucsnet, default_opset=op)
def PlaneSweep(depth_range: FLOAT[2], size: INT64[2], planes: int) -> FLOAT["D", "h", "w"]:
    n = op.Constant(value_int=planes)
    j = op.Cast(op.Range(op.Constant(value_int=0), n, op.Constant(value_int=1)), to=TensorProto.FLOAT)
    dmin = op.Slice(depth_range, [0], [1])
    dmax = op.Slice(depth_range, [1], [2])
    step = (dmax - dmin) / op.Cast(n - 1, to=TensorProto.FLOAT)
    d = dmin + j * step
    return op.Expand(op.Reshape(d, [-1, 1, 1]), op.Concat(op.Reshape(n, [1]), size, axis=0))


@script(ucsnet, default_opset=op)
def AdaptiveThinVolume(depth: FLOAT["hp", "wp"], interval: FLOAT["hp", "wp"], size: INT64[2],
                       planes: int) -> FLOAT["D", "h", "w"]:
    sizes = op.Concat(op.Constant(value_ints=[1, 1]), size, axis=0)
    d = op.Resize(op.Unsqueeze(depth, [0, 1]), None, None, sizes, mode="linear",
                  coordinate_transformation_mode="half_pixel")
    iv = op.Resize(op.Unsqueeze(interval, [0, 1]), None, None, sizes, mode="linear",
                   coordinate_transformation_mode="half_pixel")
    d = op.Reshape(d, size)
    iv = op.Reshape(iv, size)
    low = op.Neg(op.Min(d, iv))
    n = op.Constant(value_int=planes)
    step = (iv - low) / op.Cast(n - 1, to=TensorProto.FLOAT)
    j = op.Cast(op.Range(op.Constant(value_int=0), n, op.Constant(value_int=1)), to=TensorProto.FLOAT)
    j = op.Reshape(j, [-1, 1, 1])
    eps = op.Constant(value_float=1e-12)
    return d + low + j * step + eps


@script(ucsnet, default_opset=op)
def WarpVariance(reference: FLOAT["C", "h", "w"], sources: FLOAT["S", "C", "hs", "ws"],
                 projections: FLOAT["S", 4, 4], hypotheses: FLOAT["D", "h", "w"],
                 align_corners: int) -> FLOAT["C", "D", "h", "w"]:
    hyp_shape = op.Shape(hypotheses)
    D = op.Slice(hyp_shape, [0], [1])
    h = op.Slice(hyp_shape, [1], [2])
    w = op.Slice(hyp_shape, [2], [3])
    src_shape = op.Shape(sources)
    S = op.Slice(src_shape, [0], [1])
    C = op.Slice(src_shape, [1], [2])
    hs = op.Cast(op.Slice(src_shape, [2], [3]), to=TensorProto.FLOAT)
    ws = op.Cast(op.Slice(src_shape, [3], [4]), to=TensorProto.FLOAT)
    zero = op.Constant(value_float=0.0)
    one = op.Constant(value_float=1.0)
    two = op.Constant(value_float=2.0)
    # Reference pixel coordinates: column x, row y, pixel (0, 0) at 0.
    xs = op.Range(zero, op.Cast(op.Squeeze(w, [0]), to=TensorProto.FLOAT), one)
    ys = op.Range(zero, op.Cast(op.Squeeze(h, [0]), to=TensorProto.FLOAT), one)
    hw = op.Concat(h, w, axis=0)
    x = op.Reshape(op.Expand(op.Unsqueeze(xs, [0]), hw), [1, -1])
    y = op.Reshape(op.Expand(op.Unsqueeze(ys, [1]), hw), [1, -1])
    xyz = op.Concat(x, y, op.Expand(one, op.Shape(x)), axis=0)  # 3, hw
    rotation = op.Slice(projections, [0, 0], [3, 3], [1, 2])  # S, 3, 3
    translation = op.Unsqueeze(op.Slice(projections, [0, 3], [3, 4], [1, 2]), [3])  # S, 3, 1, 1
    rays = op.Unsqueeze(op.MatMul(rotation, xyz), [2])  # S, 3, 1, hw
    q = rays * op.Reshape(hypotheses, op.Concat(op.Constant(value_ints=[1, 1]), D, op.Constant(value_ints=[-1]), axis=0)) \
        + translation  # S, 3, D, hw
    q0 = op.Gather(q, op.Constant(value_int=0), axis=1)
    q1 = op.Gather(q, op.Constant(value_int=1), axis=1)
    q2 = op.Gather(q, op.Constant(value_int=2), axis=1)
    gx = (q0 / q2) / ((ws - one) / two) - one
    gy = (q1 / q2) / ((hs - one) / two) - one
    grid = op.Concat(op.Unsqueeze(gx, [3]), op.Unsqueeze(gy, [3]), axis=3)  # S, D, hw, 2
    grid = op.Reshape(grid, op.Concat(S, op.Constant(value_ints=[-1]), w, op.Constant(value_ints=[2]), axis=0))
    warped = op.GridSample(sources, grid, align_corners=align_corners, mode="bilinear", padding_mode="zeros")
    volume = op.Concat(C, D, h, w, axis=0)
    total = op.Reshape(op.ReduceSum(warped, [0], keepdims=0), volume) + op.Unsqueeze(reference, [1])
    total_sq = op.Reshape(op.ReduceSum(warped * warped, [0], keepdims=0), volume) \
        + op.Unsqueeze(reference * reference, [1])
    n = op.Cast(S + op.Constant(value_ints=[1]), to=TensorProto.FLOAT)
    mean = total / n
    return total_sq / n - mean * mean


FUNCTIONS = {"PlaneSweep": PlaneSweep, "AdaptiveThinVolume": AdaptiveThinVolume, "WarpVariance": WarpVariance}


def function_protos() -> list[onnx.FunctionProto]:
    return [f.to_function_proto() for f in FUNCTIONS.values()]


def _model(graph: onnx.GraphProto) -> onnx.ModelProto:
    model = helper.make_model(
        graph, functions=function_protos(), producer_name="ucsnet-deploy",
        opset_imports=[helper.make_opsetid("", OPSET), helper.make_opsetid(DOMAIN, DOMAIN_VERSION)])
    model.ir_version = 10
    return model


def functions_model(config=None, planes: int | None = None, align_corners: int | None = None) -> onnx.ModelProto:
    """``ucsnet_functions.onnx``: the three functions and a graph that calls two of them.

    The graph is one stage step of the adaptive thin volume: from the previous stage's
    ``depth_previous`` and ``interval_previous`` (h/2, w/2) it builds ``hypotheses`` (D, h, w)
    at the size of ``reference`` (C, h, w), then the ``cost_volume`` (C, D, h, w) of the
    reference over ``sources`` (S, C, h, w) warped by ``projections`` (S, 4, 4).
    ``planes`` defaults to stage 2's of ``config``, ``align_corners`` to its sampling convention.
    """
    if config is not None:
        planes = config.planes[1] if planes is None else planes
        align_corners = int(config.sampling == "align_corners") if align_corners is None else align_corners
    planes = 32 if planes is None else int(planes)
    align_corners = 1 if align_corners is None else int(align_corners)
    f = TensorProto.FLOAT
    nodes = [
        helper.make_node("Shape", ["reference"], ["size"], start=1),
        helper.make_node("AdaptiveThinVolume", ["depth_previous", "interval_previous", "size"], ["hypotheses"],
                         domain=DOMAIN, planes=planes),
        helper.make_node("WarpVariance", ["reference", "sources", "projections", "hypotheses"], ["cost_volume"],
                         domain=DOMAIN, align_corners=align_corners),
    ]
    graph = helper.make_graph(
        nodes, "ucsnet_atv_stage_step",
        [helper.make_tensor_value_info("reference", f, ["C", "h", "w"]),
         helper.make_tensor_value_info("sources", f, ["S", "C", "h", "w"]),
         helper.make_tensor_value_info("projections", f, ["S", 4, 4]),
         helper.make_tensor_value_info("depth_previous", f, ["hp", "wp"]),
         helper.make_tensor_value_info("interval_previous", f, ["hp", "wp"])],
        [helper.make_tensor_value_info("hypotheses", f, [planes, "h", "w"]),
         helper.make_tensor_value_info("cost_volume", f, ["C", planes, "h", "w"])])
    graph.doc_string = ("One stage step of UCS-Net's adaptive thin volume, by the ucsnet-domain functions: "
                        "AdaptiveThinVolume, then WarpVariance")
    return _model(graph)


#: Symbolic shapes of the functions' inputs and outputs, by parameter name.
SHAPES = {"depth_range": [2], "size": [2], "depth": ["hp", "wp"], "interval": ["hp", "wp"],
          "reference": ["C", "h", "w"], "sources": ["S", "C", "hs", "ws"], "projections": ["S", 4, 4],
          "hypotheses": ["D", "h", "w"]}
OUTPUT_SHAPES = {"PlaneSweep": ["D", "h", "w"], "AdaptiveThinVolume": ["D", "h", "w"],
                 "WarpVariance": ["C", "D", "h", "w"]}


def single_function_model(name: str, **attributes) -> onnx.ModelProto:
    """A model whose graph is one call of function ``name``: inputs named as its parameters,
    output ``output``; ``attributes`` are the call's (``planes=``, ``align_corners=``)."""
    proto = FUNCTIONS[name].to_function_proto()
    f = TensorProto.FLOAT
    inputs = [helper.make_tensor_value_info(i, TensorProto.INT64 if i == "size" else f, SHAPES[i])
              for i in proto.input]
    outputs = [helper.make_tensor_value_info("output", f, OUTPUT_SHAPES[name])]
    node = helper.make_node(name, list(proto.input), ["output"], domain=DOMAIN, **attributes)
    return _model(helper.make_graph([node], f"ucsnet_{name}", inputs, outputs))
