"""UCS-Net in PyTorch (Cheng et al., CVPR 2020), laid out to load the official checkpoint.

Convention (the one place it is said for the PyTorch side):
- Images are ``(B, N, 3, H, W)`` RGB in ``[0, 1]``, the reference view first.
- Extrinsics ``(B, N, 4, 4)`` map world to camera; intrinsics ``(B, N, 3, 3)`` are those of the
  full-resolution image. Stage ``s`` uses ``K`` with rows 0 and 1 divided by its scale.
- Pixel ``(0, 0)`` is the centre of the top-left pixel; column ``x`` first, row ``y`` second.
- The warp samples corner-aligned by default (PyTorch 1.2 ``grid_sample``, the convention the
  published weights were trained under); ``sampling="half_pixel"`` reproduces the official code
  under later PyTorch.
- Module and parameter names follow ``ucsnet_official_keys.tsv`` exactly.
"""

from __future__ import annotations

import contextlib
from types import SimpleNamespace

import torch
import torch.nn as nn
import torch.nn.functional as F

from ucsnet_deploy.common.config import UCSNetConfig


class Unit(nn.Module):
    """Conv (no bias), BatchNorm, ReLU; ``transposed`` for the decoder's upsampling."""

    def __init__(self, cin, cout, k=3, s=1, p=1, dims=2, transposed=False):
        super().__init__()
        conv = {(2, False): nn.Conv2d, (3, False): nn.Conv3d,
                (2, True): nn.ConvTranspose2d, (3, True): nn.ConvTranspose3d}[(dims, transposed)]
        extra = {"output_padding": 1} if transposed else {}
        self.conv = conv(cin, cout, k, stride=s, padding=p, bias=False, **extra)
        self.bn = (nn.BatchNorm2d if dims == 2 else nn.BatchNorm3d)(cout)

    def forward(self, x):
        return F.relu(self.bn(self.conv(x)), inplace=True)


class UpConcat(nn.Module):
    """Transposed-conv upsampling to twice the size, concatenated with the skip, then a Unit."""

    def __init__(self, cin, cout):
        super().__init__()
        self.deconv = Unit(cin, cout, 3, 2, 1, transposed=True)
        self.conv = Unit(2 * cout, cout, 3, 1, 1)

    def forward(self, x, skip):
        y = self.deconv(x)
        y = y[:, :, : 2 * x.shape[2], : 2 * x.shape[3]]
        return self.conv(torch.cat([y, skip], dim=1))


class FeatureNet(nn.Module):
    """2D U-Net: one image batch ``(N, 3, H, W)`` to features at 1/4, 1/2 and full size."""

    def __init__(self, base=8):
        super().__init__()
        b = base
        self.conv0 = nn.Sequential(Unit(3, b), Unit(b, b))
        self.conv1 = nn.Sequential(Unit(b, 2 * b, 5, 2, 2), Unit(2 * b, 2 * b), Unit(2 * b, 2 * b))
        self.conv2 = nn.Sequential(Unit(2 * b, 4 * b, 5, 2, 2), Unit(4 * b, 4 * b), Unit(4 * b, 4 * b))
        self.out1 = nn.Conv2d(4 * b, 4 * b, 1, bias=False)
        self.deconv1 = UpConcat(4 * b, 2 * b)
        self.out2 = nn.Conv2d(2 * b, 2 * b, 1, bias=False)
        self.deconv2 = UpConcat(2 * b, b)
        self.out3 = nn.Conv2d(b, b, 1, bias=False)

    def forward(self, x):
        c0 = self.conv0(x)
        c1 = self.conv1(c0)
        c2 = self.conv2(c1)
        f1 = self.out1(c2)
        u1 = self.deconv1(c2, c1)
        f2 = self.out2(u1)
        f3 = self.out3(self.deconv2(u1, c0))
        return f1, f2, f3


class CostRegNet(nn.Module):
    """3D U-Net: cost volume ``(B, C, D, h, w)`` to plane logits ``(B, D, h, w)``."""

    def __init__(self, cin, base=8):
        super().__init__()
        b = base
        u = lambda i, o, s=1: Unit(i, o, 3, s, 1, dims=3)  # noqa: E731
        t = lambda i, o: Unit(i, o, 3, 2, 1, dims=3, transposed=True)  # noqa: E731
        self.conv0 = u(cin, b)
        self.conv1, self.conv2 = u(b, 2 * b, 2), u(2 * b, 2 * b)
        self.conv3, self.conv4 = u(2 * b, 4 * b, 2), u(4 * b, 4 * b)
        self.conv5, self.conv6 = u(4 * b, 8 * b, 2), u(8 * b, 8 * b)
        self.deconv7, self.deconv8, self.deconv9 = t(8 * b, 4 * b), t(4 * b, 2 * b), t(2 * b, b)
        self.prob = nn.Conv3d(b, 1, 3, padding=1, bias=False)

    def forward(self, x):
        c0 = self.conv0(x)
        c2 = self.conv2(self.conv1(c0))
        c4 = self.conv4(self.conv3(c2))
        y = self.conv6(self.conv5(c4))
        y = c4 + self.deconv7(y)
        y = c2 + self.deconv8(y)
        y = c0 + self.deconv9(y)
        return self.prob(y).squeeze(1)


# --------------------------------------------------------------------------- stage operators


def stage_projections(intrinsics, extrinsics, scale):
    """``M = P_src @ inverse(P_ref)`` per source view, ``(B, N-1, 4, 4)`` float32.

    Computed in float64 like the runtime's host-side math, so both sides warp with the same M.
    """
    K = intrinsics.double().clone()
    K[..., :2, :] = K[..., :2, :] / scale
    B, N = K.shape[:2]
    P = extrinsics.double().clone()
    P[..., :3, :4] = K @ extrinsics.double()[..., :3, :4]
    return (P[:, 1:] @ torch.linalg.inv(P[:, :1])).float()


def warp_features(src, M, hypotheses, sampling="align_corners"):
    """Sample source features ``(B, C, h, w)`` on the reference view's hypotheses.

    ``M`` is ``(B, 4, 4)``, ``hypotheses`` ``(B, D, h, w)``; returns ``(B, C, D, h, w)``.
    Taps outside the source map count as 0.
    """
    B, C, h, w = src.shape
    D = hypotheses.shape[1]
    y, x = torch.meshgrid(
        torch.arange(h, dtype=torch.float32, device=src.device),
        torch.arange(w, dtype=torch.float32, device=src.device),
        indexing="ij",
    )
    xyz = torch.stack([x.reshape(-1), y.reshape(-1), torch.ones_like(x).reshape(-1)])  # 3, hw
    rot_xyz = M[:, :3, :3] @ xyz  # B, 3, hw
    q = rot_xyz.unsqueeze(2) * hypotheses.reshape(B, 1, D, h * w) + M[:, :3, 3].reshape(B, 3, 1, 1)
    u = q[:, 0] / q[:, 2]
    v = q[:, 1] / q[:, 2]
    grid = torch.stack([u / ((w - 1) / 2) - 1, v / ((h - 1) / 2) - 1], dim=-1)  # B, D, hw, 2
    out = F.grid_sample(
        src, grid.reshape(B, D * h, w, 2), mode="bilinear", padding_mode="zeros",
        align_corners=(sampling == "align_corners"),
    )
    return out.reshape(B, C, D, h, w)


def variance_cost_volume(ref, srcs, Ms, hypotheses, sampling="align_corners"):
    """Variance over the ``N`` views of the warped features, ``(B, C, D, h, w)``."""
    D = hypotheses.shape[1]
    ref_volume = ref.unsqueeze(2).expand(-1, -1, D, -1, -1)
    total = ref_volume.clone()
    total_sq = ref_volume ** 2
    for i, src in enumerate(srcs):
        warped = warp_features(src, Ms[:, i], hypotheses, sampling)
        total = total + warped
        total_sq = total_sq + warped ** 2
    n = len(srcs) + 1
    return total_sq / n - (total / n) ** 2


def plane_sweep(depth_min, depth_max, planes, h, w):
    """Stage-1 hypotheses ``(B, D, h, w)``: ``D`` planes evenly from ``d_min`` to ``d_max``."""
    j = torch.arange(planes, dtype=torch.float32, device=depth_min.device)
    step = (depth_max - depth_min) / (planes - 1)
    d = depth_min.reshape(-1, 1) + j.reshape(1, -1) * step.reshape(-1, 1)
    return d.reshape(-1, planes, 1, 1).expand(-1, -1, h, w).contiguous()


def adaptive_thin_volume(depth, interval, planes, h, w):
    """Hypotheses ``(B, D, h, w)`` from the previous stage's depth and interval ``(B, h', w')``.

    Both are upsampled bilinearly with half-pixel centres, then ``D`` planes span
    ``[depth - min(depth, interval), depth + interval]`` so no hypothesis is negative.
    """
    depth = F.interpolate(depth.unsqueeze(1), size=(h, w), mode="bilinear", align_corners=False)
    interval = F.interpolate(interval.unsqueeze(1), size=(h, w), mode="bilinear", align_corners=False)
    low = -torch.minimum(depth, interval)
    step = (interval - low) / (planes - 1)
    j = torch.arange(planes, dtype=torch.float32, device=depth.device).reshape(1, -1, 1, 1)
    return depth + low + j * step + 1e-12


def depth_regression(logits, hypotheses, interval_scale):
    """Softmax over planes, then depth, confidence and uncertainty interval, each ``(B, h, w)``."""
    prob = torch.softmax(logits, dim=1)
    depth = (prob * hypotheses).sum(1)
    sigma = torch.sqrt((prob * (hypotheses - depth.unsqueeze(1)) ** 2).sum(1))
    interval = interval_scale * sigma
    D = prob.shape[1]
    # Mass of the four planes around the expected plane index, as the official evaluation does.
    j = torch.arange(D, dtype=prob.dtype, device=prob.device).reshape(1, -1, 1, 1)
    k = (prob * j).sum(1, keepdim=True).floor().clamp(0, D - 1).long()
    padded = F.pad(prob, (0, 0, 0, 0, 1, 2))
    sum4 = padded[:, 0:D] + padded[:, 1:D + 1] + padded[:, 2:D + 2] + padded[:, 3:D + 3]
    confidence = torch.gather(sum4, 1, k).squeeze(1)
    return depth, confidence, interval, prob


#: The operators between the networks as :meth:`UCSNet.forward` runs them by default; the bench's
#: published path (``bench/published.py``) passes its own, in the published code's operation order.
STAGE_OPERATORS = SimpleNamespace(plane_sweep=plane_sweep, adaptive_thin_volume=adaptive_thin_volume,
                                  stage_projections=stage_projections, variance_cost_volume=variance_cost_volume,
                                  depth_regression=depth_regression)


class StageHead(nn.Module):
    """One stage's network: cost volume and hypotheses to depth, confidence, interval, probability
    and the plane logits.

    This is what ``stage{1,2,3}.onnx`` holds; everything before it (warp, variance, hypotheses)
    runs as the runtime's custom operators.
    """

    def __init__(self, regularization, interval_scale):
        super().__init__()
        self.regularization = regularization
        self.interval_scale = float(interval_scale)

    def forward(self, cost_volume, hypotheses):
        logits = self.regularization(cost_volume).float()
        # The logits are an output too: a reduced-precision backend runs the network alone and
        # does the regression in fp32 (custom op depth_regression).
        return (*depth_regression(logits, hypotheses, self.interval_scale), logits)


class UCSNet(nn.Module):
    """The full three-stage network."""

    def __init__(self, config: UCSNetConfig | None = None):
        super().__init__()
        self.config = (config or UCSNetConfig()).validate()
        c = self.config
        self.feature_extraction = FeatureNet(c.feature_base_channels)
        self.cost_regularization = nn.ModuleList(
            [CostRegNet(ch, base) for ch, base in zip(c.feature_channels, c.regularization_base_channels)]
        )
        # Reduced precision, when set, covers the convolution networks only: the warp, the
        # variance and the regression stay fp32 (bf16 there moved depth by 2 % median).
        self.autocast_dtype = None
        # Stages whose 3D U-Net stays fp32 under autocast: training sets those whose bf16
        # backward it finds wrong (training/bf16_check.py; torch 2.13's CPU Conv3d backward
        # gives stage 3's conv4, 2 planes deep, garbage weight gradients).
        self.fp32_stages: set[int] = set()

    def _networks(self, stage: int | None = None):
        if self.autocast_dtype is None or stage in self.fp32_stages:
            return contextlib.nullcontext()
        return torch.autocast(next(self.parameters()).device.type, dtype=self.autocast_dtype)

    def stage_head(self, stage: int) -> StageHead:
        return StageHead(self.cost_regularization[stage], self.config.interval_scale)

    def forward(self, images, intrinsics, extrinsics, depth_min, depth_max, return_cost_volume=False,
                timer=None, operators=None):
        """Run all three stages.

        images ``(B, N, 3, H, W)``, intrinsics ``(B, N, 3, 3)``, extrinsics ``(B, N, 4, 4)``,
        depth_min / depth_max ``(B,)``. Returns a list of three dicts with ``depth``,
        ``confidence``, ``interval`` ``(B, h, w)`` and ``hypotheses``, ``probability``
        ``(B, D, h, w)`` (and ``cost_volume`` with ``return_cost_volume``). ``timer``, when given, is
        called as a context manager around each step (``features``, ``stageN.hypotheses``,
        ``stageN.cost_volume``, ``stageN.network``): the bench times this very pass.
        ``operators``: the stage operators (default :data:`STAGE_OPERATORS`).
        """
        c = self.config
        ops = operators or STAGE_OPERATORS
        span = timer or (lambda name: contextlib.nullcontext())
        B, N, _, H, W = images.shape
        with span("features"), self._networks():
            feats = self.feature_extraction(images.reshape(B * N, 3, H, W))
        feats = [f.float().reshape(B, N, *f.shape[1:]) for f in feats]
        outputs = []
        depth = interval = None
        for s in range(3):
            f = feats[s]
            h, w = f.shape[-2:]
            name = f"stage{s + 1}"
            with span(f"{name}.hypotheses"):
                if s == 0:
                    hyp = ops.plane_sweep(depth_min.float(), depth_max.float(), c.planes[0], h, w)
                else:
                    # The published training detaches the ATV construction.
                    hyp = ops.adaptive_thin_volume(depth.detach(), interval.detach(), c.planes[s], h, w)
            with span(f"{name}.cost_volume"):
                Ms = ops.stage_projections(intrinsics, extrinsics, c.feature_scales[s])
                cost = ops.variance_cost_volume(f[:, 0], [f[:, i] for i in range(1, N)], Ms, hyp, c.sampling)
            with span(f"{name}.network"):
                with self._networks(s):
                    logits = self.cost_regularization[s](cost)
                if not return_cost_volume:
                    del cost  # not held through the regression
                depth, confidence, interval, prob = ops.depth_regression(logits.float(), hyp, c.interval_scale)
            outputs.append({"depth": depth, "confidence": confidence, "interval": interval,
                            "hypotheses": hyp, "probability": prob})
            if return_cost_volume:
                outputs[-1]["cost_volume"] = cost
        return outputs
