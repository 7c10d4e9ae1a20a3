"""Which stages' 3D U-Nets the installed torch trains soundly under bf16 autocast.

torch 2.13's CPU bf16 Conv3d backward (stride 1, 3x3x3, padding 1) returns a wrong weight
gradient, often garbage from uninitialised memory (values of 1e30 and more, or NaN), where the
volume is two planes deep and has 16 channels or more: in UCS-Net that is stage 3's ``conv4``
(8 planes halved twice, 32 channels), on a Xeon without AVX512-BF16 and AMX as on one with AMX
(where the same backward crashed at 320x256). Such a gradient trains that layer on noise, or
leaves Adam's moments infinite. Rather than know which builds and CPUs are affected, training
checks each stage's network once before it starts: forward and backward of a small volume of
the stage's depth and channels, through the network in fp32 to find the shape each 3D
convolution gets (the feature network likewise on a small image), then each convolution (a copy) backward under bf16 and in fp32 on random
inputs of that shape. A stage with a convolution whose bf16 gradients differ from fp32's by far
more than bf16's rounding (0.3-0.5 % of the largest here) trains in fp32; a defect in the feature
network, which has no fp32 switch of its own, turns bf16 off for the run.
"""

from __future__ import annotations

import copy
import math

import torch

#: Largest relative difference (to the largest fp32 value of the tensor) accepted between a
#: convolution's bf16 and fp32 gradients (of its weight and of its input); with the random inputs
#: of the probe bf16's 8-bit mantissa gives 0.003-0.005, the defect 1 or far more.
TOLERANCE = 0.05
#: The probe volume's height and width (the depth is the stage's planes): small, so the check
#: costs well under a second, and large enough for every level of the U-Net (three halvings).
PROBE_HW = (8, 16)
#: Passes per layer: the defect reads memory left by earlier work, so one pass could be lucky.
PASSES = 2
_CONVS = (torch.nn.Conv2d, torch.nn.ConvTranspose2d, torch.nn.Conv3d, torch.nn.ConvTranspose3d)


def _layer_inputs(net, volume):
    """Each convolution of ``net`` with the shape of the input it gets from ``volume``."""
    seen = []
    hooks = [m.register_forward_pre_hook(lambda m, args: seen.append((m, tuple(args[0].shape))))
             for m in net.modules() if isinstance(m, _CONVS)]
    try:
        with torch.no_grad():
            net(volume)
    finally:
        for h in hooks:
            h.remove()
    return seen


def _gradients(conv, x, upstream, dtype):
    conv.zero_grad(set_to_none=True)
    x = x.clone().requires_grad_(True)
    with torch.autocast(x.device.type, dtype=dtype or torch.bfloat16, enabled=dtype is not None):
        y = conv(x)
    y.float().backward(upstream)
    return {"weight": conv.weight.grad.detach().float().clone(), "input": x.grad.detach().float().clone()}


def _difference(conv, x, upstream, dtype) -> tuple[float, str]:
    """The worst relative difference between ``conv``'s gradients under ``dtype`` and fp32."""
    ref = _gradients(conv, x, upstream, None)
    worst = (0.0, "")
    for _ in range(PASSES):
        low = _gradients(conv, x, upstream, dtype)
        for key, g in ref.items():
            scale = float(g.abs().max())
            diff = float((low[key] - g).abs().max())
            rel = diff / scale if scale > 0 else (0.0 if diff == 0 else math.inf)
            rel = rel if math.isfinite(rel) else math.inf
            if rel > worst[0]:
                worst = (rel, key)
    return worst


def _network_defect(net, shape, dtype, gen) -> str | None:
    """The worst convolution of ``net`` (fed an input of ``shape``) whose gradients under
    ``dtype`` autocast are not fp32's, described; None where every one is within TOLERANCE.
    Copies of the layers are probed with random inputs (``net`` is untouched)."""
    device = next(net.parameters()).device
    net = copy.deepcopy(net).eval()  # shapes only: no statistics move
    names = {m: n for n, m in net.named_modules()}
    worst = (0.0, "", "", ())
    for conv, in_shape in _layer_inputs(net, torch.zeros(shape, device=device)):
        probe = conv.float()
        x = torch.randn(in_shape, generator=gen).to(device)
        with torch.no_grad():
            upstream = torch.randn(probe(x).shape, generator=gen).to(device)
        rel, key = _difference(probe, x, upstream, dtype)
        if rel > worst[0]:
            worst = (rel, names[conv], key, in_shape)
    if worst[0] <= TOLERANCE:
        return None
    rel, name, key, in_shape = worst
    off = "non-finite or unbounded" if not math.isfinite(rel) else f"off by {rel:.3g} of its largest value"
    where = (f"{in_shape[2]} planes deep" if len(in_shape) == 5 else f"{in_shape[-1]}x{in_shape[-2]}")
    return f"{name}'s {key} gradient {off} for an input of {in_shape[1]} channels, {where}"


def stage_defects(model, stages=None, dtype=torch.bfloat16, seed: int = 0) -> dict[int, str]:
    """For each 0-based stage in ``stages`` (default: all) with a 3D convolution whose gradients
    under ``dtype`` autocast are not fp32's, at the input shape the stage gives it: a description
    of the worst (``model`` is untouched)."""
    cfg = model.config
    gen = torch.Generator(device="cpu").manual_seed(seed)
    found = {}
    for s in (range(len(cfg.planes)) if stages is None else stages):
        shape = (1, cfg.feature_channels[s], cfg.planes[s], *PROBE_HW)
        why = _network_defect(model.cost_regularization[s], shape, dtype, gen)
        if why is not None:
            found[s] = why
    return found


def feature_defect(model, dtype=torch.bfloat16, seed: int = 0) -> str | None:
    """As :func:`stage_defects` for the 2D feature network (which has no fp32 switch of its own),
    on an image of a few times the size multiple; None where it is sound."""
    m = model.config.size_multiple
    gen = torch.Generator(device="cpu").manual_seed(seed)
    return _network_defect(model.feature_extraction, (1, 3, m, 2 * m), dtype, gen)
