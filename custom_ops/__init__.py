"""The operators between the graphs: reference NumPy versions (the specification) and fast kernels."""

from .adaptive_thin_volume import adaptive_thin_volume, upsample_bilinear
from .plane_sweep import plane_sweep
from .projection import projection, relative_projections, stage_intrinsics
from .warp_variance import warp, warp_variance

__all__ = ["adaptive_thin_volume", "upsample_bilinear", "plane_sweep", "projection",
           "relative_projections", "stage_intrinsics", "warp", "warp_variance"]
