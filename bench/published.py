"""The published inference path in eager PyTorch: the bench's baseline (``pytorch-published:fp32``).

Written from the spec sheet's operations (``shared/UCSNET_SPEC.md``) in the order the published
evaluation performs them, float32 throughout, with the checkpoint's own networks
(:class:`~ucsnet_deploy.models.network.UCSNet`'s feature and regularisation modules):

- the features of all ``N`` views in one batch, for every reference view;
- per stage, ``P = [[K, 0], [0, 1]] @ E`` and ``M = P_src @ inverse(P_ref)`` as float32 tensors;
- the warp: rays ``M[:3, :3] @ (x, y, 1)``, ``q = rays * d + M[:3, 3]``, the position
  ``(q0 / q2, q1 / q2)`` normalised to [-1, 1] for ``grid_sample`` (zeros outside);
- the cost volume accumulated in place, view after view: ``sum = ref`` repeated over the planes,
  ``sq = sum ** 2``, then ``sum += warped`` and ``sq += warped.pow_(2)``, and at the end
  ``sq.div_(N).sub_(sum.div_(N).pow_(2))``;
- softmax over the planes, ``depth = sum(P * L)``, ``interval = lambda * sum(P * (L - depth)^2) ** 0.5``,
  the confidence of the four planes around the expected index;
- the next stage's hypotheses: depth and interval upsampled (``F.interpolate``, bilinear,
  half-pixel), ``low = -min(depth, interval)``, ``L_j = depth + low + j * step + 1e-12``.

:meth:`UCSNet.forward` runs it: the networks and the loop over the stages are the model's, the
operators between them these (:data:`PUBLISHED_OPERATORS`). Its default operators compute the
same outputs but sum the volumes out of place (1.2-1.7x slower here) and the relative projections
in float64 (the stage-3 depth then differs from this path's by about 2e-5 at p99 on the bundled
checkpoint); the runtime's operators follow this path's float32 arithmetic exactly
(``custom_ops/float32.py``).

Convention: as :mod:`ucsnet_deploy.models.network` (images ``(B, N, 3, H, W)`` in [0, 1], reference
first; intrinsics of the full-resolution images; extrinsics world to camera).
"""

from __future__ import annotations

from types import SimpleNamespace

import torch
import torch.nn.functional as F


def stage_projections(intrinsics, extrinsics, scale):
    """``M = P_src @ inverse(P_ref)`` per source view, ``(B, N-1, 4, 4)`` float32."""
    K = intrinsics.float().clone()
    K[..., :2, :] = K[..., :2, :] / scale
    K4 = torch.zeros(*K.shape[:-2], 4, 4, dtype=torch.float32)
    K4[..., :3, :3] = K
    K4[..., 3, 3] = 1
    P = K4 @ extrinsics.float()
    ref_inv = torch.inverse(P[:, 0])
    return torch.stack([P[:, i] @ ref_inv for i in range(1, P.shape[1])], dim=1)


def warp(src, M, hypotheses, align_corners: bool):
    """Source features ``(B, C, h, w)`` on the reference's hypotheses ``(B, D, h, w)``: ``(B, C, D, h, w)``."""
    B, C, h, w = src.shape
    D = hypotheses.shape[1]
    with torch.no_grad():
        y, x = torch.meshgrid(torch.arange(h, dtype=torch.float32), torch.arange(w, dtype=torch.float32),
                              indexing="ij")
        xyz = torch.stack([x.reshape(-1), y.reshape(-1), torch.ones(h * w)]).unsqueeze(0).repeat(B, 1, 1)
        rays = torch.matmul(M[:, :3, :3], xyz)  # (B, 3, h*w)
        q = rays.unsqueeze(2) * hypotheses.reshape(B, 1, D, h * w) + M[:, :3, 3].reshape(B, 3, 1, 1)
        u = q[:, 0] / q[:, 2]
        v = q[:, 1] / q[:, 2]
        grid = torch.stack([u / ((w - 1) / 2) - 1, v / ((h - 1) / 2) - 1], dim=3)
    out = F.grid_sample(src, grid.reshape(B, D * h, w, 2), mode="bilinear", padding_mode="zeros",
                        align_corners=align_corners)
    return out.reshape(B, C, D, h, w)


def variance_cost_volume(ref, srcs, Ms, hypotheses, sampling="align_corners"):
    """The variance over all views, accumulated in place (``(B, C, D, h, w)``); ``Ms`` ``(B, N-1, 4, 4)``."""
    D = hypotheses.shape[1]
    volume_sum = ref.unsqueeze(2).repeat(1, 1, D, 1, 1)
    volume_sq_sum = volume_sum ** 2
    for i, src in enumerate(srcs):
        warped = warp(src, Ms[:, i], hypotheses, sampling == "align_corners")
        volume_sum += warped
        volume_sq_sum += warped.pow_(2)
        del warped
    n = len(srcs) + 1
    return volume_sq_sum.div_(n).sub_(volume_sum.div_(n).pow_(2))


def depth_regression(logits, hypotheses, interval_scale: float):
    """Depth, confidence, interval ``(B, h, w)`` and the probability ``(B, D, h, w)``."""
    prob = F.softmax(logits, dim=1)
    depth = torch.sum(prob * hypotheses, dim=1)
    interval = interval_scale * torch.sum((hypotheses - depth.unsqueeze(1)) ** 2 * prob, dim=1) ** 0.5
    D = prob.shape[1]
    index = torch.sum(prob * torch.arange(D, dtype=prob.dtype).reshape(1, D, 1, 1), dim=1).long().clamp(0, D - 1)
    padded = F.pad(prob, (0, 0, 0, 0, 1, 2))
    window = padded[:, 0:D] + padded[:, 1:D + 1] + padded[:, 2:D + 2] + padded[:, 3:D + 3]
    confidence = torch.gather(window, 1, index.unsqueeze(1)).squeeze(1)
    return depth, confidence, interval, prob


def plane_sweep(depth_min, depth_max, planes: int, h: int, w: int):
    """``L_j = d_min + j * (d_max - d_min) / (D - 1)`` at every pixel, ``(B, D, h, w)``."""
    j = torch.arange(planes, dtype=torch.float32).reshape(1, planes)
    L = depth_min.reshape(-1, 1) + j * (depth_max - depth_min).reshape(-1, 1) / (planes - 1)
    return L.reshape(-1, planes, 1, 1).repeat(1, 1, h, w)


def adaptive_thin_volume(depth, interval, planes: int, h: int, w: int):
    """The adaptive thin volume ``(B, D, h, w)`` from the previous stage's ``(B, h', w')`` maps."""
    depth = F.interpolate(depth.unsqueeze(1), size=(h, w), mode="bilinear", align_corners=False)
    interval = F.interpolate(interval.unsqueeze(1), size=(h, w), mode="bilinear", align_corners=False)
    low = -torch.min(depth, interval)
    step = (interval - low) / (planes - 1)
    return torch.cat([depth + low + step * j + 1e-12 for j in range(planes)], dim=1)


#: The published path's stage operators, in the form :meth:`UCSNet.forward` takes them.
PUBLISHED_OPERATORS = SimpleNamespace(plane_sweep=plane_sweep, adaptive_thin_volume=adaptive_thin_volume,
                                      stage_projections=stage_projections, variance_cost_volume=variance_cost_volume,
                                      depth_regression=depth_regression)


def published_forward(model, images, intrinsics, extrinsics, depth_min, depth_max, timer=None):
    """All three stages of ``model`` (a :class:`UCSNet`) the published way: its networks, these
    operators; the arguments and the result as :meth:`UCSNet.forward` (``timer`` spans each step)."""
    with torch.no_grad():
        return model(images, intrinsics, extrinsics, depth_min.float().reshape(-1), depth_max.float().reshape(-1),
                     timer=timer, operators=PUBLISHED_OPERATORS)
