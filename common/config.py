"""The configuration of the published UCS-Net weights: the one place these numbers live.

Nothing in a checkpoint records them (see the spec sheet). The exporter writes them into the
manifest, and everything downstream of an export reads them from there.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

#: Sampling conventions of the warp. ``align_corners``: the sample position is the pixel
#: coordinate itself (PyTorch 1.2 ``grid_sample``, which the published weights were trained
#: with). ``half_pixel``: what the official code computes under PyTorch >= 1.3, whose default
#: ``align_corners=False`` maps pixel coordinate ``u`` of a ``W``-wide map to
#: ``u * W / (W - 1) - 0.5``.
SAMPLING_CONVENTIONS = ("align_corners", "half_pixel")
#: The most planes a stage may have: 8 times the published stage 1 (a stage-1 cost volume of 512
#: planes at 1600x1184 already holds 7.8 GB of float32).
MAX_PLANES = 512
#: The interval scales accepted: beyond them the thin volumes are degenerate (100 standard
#: deviations span any stage's whole range; at a hundredth of one, stages 2 and 3 cannot move the
#: depth they are given).
INTERVAL_SCALE_RANGE = (0.01, 100.0)


def _finite_above_zero(x) -> bool:
    try:
        return math.isfinite(float(x)) and float(x) > 0
    except OverflowError:  # an int too large for a float
        return False


@dataclass(frozen=True)
class UCSNetConfig:
    planes: tuple[int, ...] = (64, 32, 8)
    interval_scale: float = 1.5  # the paper's lambda
    feature_base_channels: int = 8
    regularization_base_channels: tuple[int, ...] = (8, 8, 8)
    sampling: str = "align_corners"
    # Derived from the architecture, recorded for the runtime:
    feature_channels: tuple[int, ...] = field(default=(32, 16, 8))
    feature_scales: tuple[int, ...] = field(default=(4, 2, 1))  # image size / stage size
    # The published evaluation ignores DEPTH_MAX and sets d_max = d_min + factor * interval.
    depth_interval_factor: float = 1.06 * 191.5
    # Stage volumes must divide by 8 in every dimension, the first stage is at 1/4 size.
    size_multiple: int = 32

    def validate(self) -> "UCSNetConfig":
        from .errors import UcsError

        if not isinstance(self.planes, (list, tuple)) or len(self.planes) != 3:
            raise UcsError(f"planes: expected 3 values (one per stage), got {self.planes!r:.80}")
        for p in self.planes:
            if isinstance(p, bool) or not isinstance(p, int) or p < 8 or p % 8 or p > MAX_PLANES:
                raise UcsError(
                    f"planes: every stage needs a positive multiple of 8 planes "
                    f"(the 3D U-Net halves the volume three times), at most {MAX_PLANES}, got {list(self.planes)!r:.80}"
                )
        s = self.interval_scale
        try:
            in_range = INTERVAL_SCALE_RANGE[0] <= float(s) <= INTERVAL_SCALE_RANGE[1]
        except (TypeError, ValueError, OverflowError):
            in_range = False
        if isinstance(s, bool) or not isinstance(s, (int, float)) or not in_range:
            raise UcsError(f"interval_scale (lambda) must be a number from {INTERVAL_SCALE_RANGE[0]:g} to "
                           f"{INTERVAL_SCALE_RANGE[1]:g} (published: 1.5), got {s!r:.80}")
        f = self.depth_interval_factor
        if isinstance(f, bool) or not isinstance(f, (int, float)) or not _finite_above_zero(f):
            raise UcsError(f"depth_interval_factor: expected a finite number > 0 (published: 1.06 * 191.5), got {f!r}")
        m = self.size_multiple
        if isinstance(m, bool) or not isinstance(m, int) or m < 32 or m % 32:
            raise UcsError(f"size_multiple: expected a positive multiple of 32 (stage 1 is at 1/4 size and its 3D "
                           f"U-Net halves it three times), got {m!r}")
        if tuple(self.feature_scales) != (4, 2, 1):
            raise UcsError(f"feature_scales: the network's stages are at 1/4, 1/2 and full size: expected [4, 2, 1], "
                           f"got {list(self.feature_scales)}")
        b = self.feature_base_channels
        if tuple(self.feature_channels) != (4 * b, 2 * b, b):
            raise UcsError(f"feature_channels: with feature_base_channels {b} the stages' features have "
                           f"{[4 * b, 2 * b, b]} channels, got {list(self.feature_channels)}")
        if self.sampling not in SAMPLING_CONVENTIONS:
            raise UcsError(
                f"sampling: expected one of {', '.join(SAMPLING_CONVENTIONS)}, got {self.sampling!r}"
            )
        return self

    def cost_volume_shape(self, stage: int, height: int, width: int) -> tuple[int, int, int, int]:
        """``(C, D, h, w)`` of stage ``stage``'s (0-based) cost volume for ``height`` x ``width``
        processed images."""
        k = self.feature_scales[stage]
        return self.feature_channels[stage], self.planes[stage], height // k, width // k

    def depth_max(self, depth_min: float, depth_interval: float) -> float:
        """The published evaluation's ``d_max = d_min + depth_interval_factor * DEPTH_INTERVAL``."""
        return depth_min + self.depth_interval_factor * depth_interval

    def depth_interval(self, depth_min: float, depth_max: float) -> float:
        """The ``DEPTH_INTERVAL`` for which :meth:`depth_max` gives ``depth_max``."""
        return (depth_max - depth_min) / self.depth_interval_factor

    def depth_range(self, camera, use_depth_max: bool = False) -> tuple[float, float]:
        """``(d_min, d_max)`` of a view: the published rule, or with ``use_depth_max`` the
        camera's own ``depth_max`` where it states one."""
        if use_depth_max and camera.depth_max is not None:
            return camera.depth_min, camera.depth_max
        return camera.depth_min, self.depth_max(camera.depth_min, camera.depth_interval)

    def depth_rule(self, camera, use_depth_max: bool = False) -> str:
        """How :meth:`depth_range` makes the view's range, as messages say it."""
        if use_depth_max and camera.depth_max is not None:
            return "DEPTH_MAX of the cam file"
        return f"d_min + {self.depth_interval_factor:g} x DEPTH_INTERVAL"

    def to_dict(self) -> dict:
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(self).items()}

    @classmethod
    def from_dict(cls, d: dict) -> "UCSNetConfig":
        names = cls.__dataclass_fields__.keys()
        kw = {k: (tuple(v) if isinstance(v, list) else v) for k, v in d.items() if k in names}
        return cls(**kw)
