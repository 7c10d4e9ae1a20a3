"""PyTorch to ONNX for the four graphs: ``feature.onnx`` and ``stage{1,2,3}.onnx``.

The graphs hold the convolution networks and the depth regression; the warp, the variance and
the hypotheses stay outside them, as the runtime's custom operators.

Reproducibility: one checkpoint exported twice with the same options and tools gives the same
bytes. The dynamo exporter annotates the graph, its nodes and values with tracing provenance
(``metadata_props``: stack traces with absolute source paths, FX node reprs, and the exported
program's range constraints printed from a hash-ordered dict, whose order changes with
``PYTHONHASHSEED`` from one process to the next); :func:`drop_trace_metadata` removes it.
"""

from __future__ import annotations

import contextlib
import io
import logging
import warnings

import onnx
import torch
from google.protobuf.message import Message
from torch.export import Dim

from ucsnet_deploy.common.config import UCSNetConfig

#: Oldest opset the exporter writes graphs for (the dynamo exporter's own floor).
MIN_OPSET = 18
DEFAULT_OPSET = 18

_STAGE_NAMES = ("stage1", "stage2", "stage3")


def _scaled(name: str, scale: int) -> str:
    return name if scale == 1 else f"{name}/{scale}"


def graph_specs(config: UCSNetConfig) -> dict:
    """Inputs and outputs of every graph: names, symbolic shapes, layouts, meaning."""
    specs = {
        "feature": {
            "file": "feature.onnx",
            "inputs": [{"name": "images", "shape": ["views", 3, "height", "width"], "dtype": "float32",
                        "layout": "NCHW", "description": "RGB images in [0, 1], reference view first; "
                        f"height and width multiples of {config.size_multiple}"}],
            "outputs": [
                {"name": f"features_{st}", "shape": ["views", c, _scaled("height", s), _scaled("width", s)],
                 "dtype": "float32", "layout": "NCHW",
                 "description": f"{st} features at 1/{s} of the image size" if s > 1 else f"{st} features at full size"}
                for st, c, s in zip(_STAGE_NAMES, config.feature_channels, config.feature_scales)
            ],
        }
    }
    for st, c, d in zip(_STAGE_NAMES, config.feature_channels, config.planes):
        hw = ["h", "w"]
        specs[st] = {
            "file": f"{st}.onnx",
            "inputs": [
                {"name": "cost_volume", "shape": ["batch", c, d, *hw], "dtype": "float32", "layout": "NCDHW",
                 "description": "variance over all views of the warped features (custom op warp_variance)"},
                {"name": "hypotheses", "shape": ["batch", d, *hw], "dtype": "float32", "layout": "NDHW",
                 "description": "depth of every plane at every pixel, ascending along D "
                 "(custom op plane_sweep for stage1, adaptive_thin_volume after); same unit as the cameras"},
            ],
            "outputs": [
                {"name": "depth", "shape": ["batch", *hw], "dtype": "float32", "layout": "NHW",
                 "description": "expected depth under the plane probabilities"},
                {"name": "confidence", "shape": ["batch", *hw], "dtype": "float32", "layout": "NHW",
                 "description": "probability mass of the four planes around the expected plane index"},
                {"name": "interval", "shape": ["batch", *hw], "dtype": "float32", "layout": "NHW",
                 "description": "half-width of the uncertainty interval, lambda * standard deviation"},
                {"name": "probability", "shape": ["batch", d, *hw], "dtype": "float32", "layout": "NDHW",
                 "description": "softmax over planes (optional output, for analysis)"},
                {"name": "logits", "shape": ["batch", d, *hw], "dtype": "float32", "layout": "NDHW",
                 "description": "the 3D U-Net's plane scores before the softmax; a backend that runs "
                 "the network in reduced precision regresses depth from these in fp32 "
                 "(custom op depth_regression)"},
            ],
        }
    return specs


def _rename_dims(model: onnx.ModelProto, spec: dict) -> None:
    """Give the dynamic axes the spec's names everywhere in the graph."""
    mapping = {}
    g = model.graph
    for vis, decl in ((g.input, spec["inputs"]), (g.output, spec["outputs"])):
        for vi, d in zip(vis, decl):
            for dim, want in zip(vi.type.tensor_type.shape.dim, d["shape"]):
                if isinstance(want, str) and dim.HasField("dim_param"):
                    mapping.setdefault(dim.dim_param, want)
    for vi in list(g.input) + list(g.output) + list(g.value_info):
        for dim in vi.type.tensor_type.shape.dim:
            if dim.HasField("dim_param") and dim.dim_param in mapping:
                dim.dim_param = mapping[dim.dim_param]


def drop_trace_metadata(model: onnx.ModelProto) -> None:
    """Remove the ``metadata_props`` of everything in ``model`` (graph, nodes, values,
    initializers, functions, subgraphs); the model's own ``metadata_props`` are kept.

    The fields are walked generically, so that provenance a newer exporter attaches to another
    kind of entry goes too.
    """
    for message in _child_messages(model):
        _drop_metadata(message)


def _child_messages(message):
    for field, value in message.ListFields():
        if field.message_type is not None:
            yield from ((value,) if isinstance(value, Message) else value)


def _drop_metadata(message) -> None:
    if "metadata_props" in message.DESCRIPTOR.fields_by_name:
        message.ClearField("metadata_props")
    for child in _child_messages(message):
        _drop_metadata(child)


@contextlib.contextmanager
def _quiet():
    """The dynamo exporter reports progress on stdout and warnings for absent torchvision."""
    logger = logging.getLogger("torch.onnx")
    level = logger.level
    logger.setLevel(logging.ERROR)
    try:
        with warnings.catch_warnings(), contextlib.redirect_stdout(io.StringIO()):
            warnings.simplefilter("ignore")
            yield
    finally:
        logger.setLevel(level)


def export_module(module, args, dynamic_shapes, spec, opset) -> onnx.ModelProto:
    with _quiet(), torch.no_grad():
        program = torch.onnx.export(
            module, args, dynamo=True, dynamic_shapes=dynamic_shapes, opset_version=opset,
            input_names=[i["name"] for i in spec["inputs"]],
            output_names=[o["name"] for o in spec["outputs"]],
            external_data=False, verbose=False, optimize=True,
        )
    model = program.model_proto
    drop_trace_metadata(model)
    _rename_dims(model, spec)
    model.doc_string = spec.get("doc", "")
    inferred = onnx.shape_inference.infer_shapes(model, check_type=True, strict_mode=True)
    onnx.checker.check_model(inferred, full_check=True)
    return model


def export_feature_graph(model, config: UCSNetConfig, opset: int) -> onnx.ModelProto:
    spec = graph_specs(config)["feature"]
    m = config.size_multiple
    views, h, w = Dim("views", min=1, max=256), Dim("hm", min=1, max=1024), Dim("wm", min=1, max=1024)
    x = torch.rand(3, 3, 2 * m, 3 * m)
    return export_module(model.feature_extraction, (x,), ({0: views, 2: m * h, 3: m * w},), spec, opset)


def export_stage_graph(model, config: UCSNetConfig, stage: int, opset: int) -> onnx.ModelProto:
    spec = graph_specs(config)[_STAGE_NAMES[stage]]
    c, d = config.feature_channels[stage], config.planes[stage]
    m = 8  # the 3D U-Net halves the volume three times; nothing else constrains the stage size
    batch, h, w = Dim("batch", min=1, max=64), Dim("hm", min=1, max=4096), Dim("wm", min=1, max=4096)
    cost = torch.rand(1, c, d, 2 * m, 3 * m)
    hyp = torch.sort(torch.rand(1, d, 2 * m, 3 * m) * 4 + 1, dim=1).values
    dyn = ({0: batch, 3: m * h, 4: m * w}, {0: batch, 2: m * h, 3: m * w})
    return export_module(model.stage_head(stage), (cost, hyp), dyn, spec, opset)
