"""Z-buffered triangle rasterization (numba): which triangle each pixel sees, at what depth.

Every shape of :mod:`ucsnet_deploy.synth.shapes` is a triangle mesh, so one rasterizer serves
planes, boxes, spheres, cylinders, height fields and thin rods alike, and the ground-truth depth
is that of the very triangles the image is rendered from.

Convention: OpenCV cameras (x right, y down, z forward); vertices are given in the camera frame
(millimetres); pixel (0, 0) is the centre of the top-left pixel and a pixel is covered when its
centre lies inside the projected triangle. Depth is the camera z of the surface point hit by the
ray through the pixel centre: exact, because 1/z is affine in pixel coordinates over a planar
triangle. Barycentrics are perspective-correct (weights of the triangle's 3D vertices).
Triangles with a vertex nearer than ``near`` are dropped rather than clipped: scenes tessellate
large surfaces finely enough that the hole this leaves is outside the image or negligible.
"""

from __future__ import annotations

import numba
import numpy as np


@numba.njit(cache=True, nogil=True)
def _rasterize(verts, faces, fx, fy, cx, cy, width, height, near, depth, tri, bary):
    for f in range(faces.shape[0]):
        i0, i1, i2 = faces[f, 0], faces[f, 1], faces[f, 2]
        z0, z1, z2 = verts[i0, 2], verts[i1, 2], verts[i2, 2]
        if z0 < near or z1 < near or z2 < near:
            continue
        x0 = fx * verts[i0, 0] / z0 + cx
        y0 = fy * verts[i0, 1] / z0 + cy
        x1 = fx * verts[i1, 0] / z1 + cx
        y1 = fy * verts[i1, 1] / z1 + cy
        x2 = fx * verts[i2, 0] / z2 + cx
        y2 = fy * verts[i2, 1] / z2 + cy
        area = (x1 - x0) * (y2 - y0) - (x2 - x0) * (y1 - y0)
        if abs(area) < 1e-12:
            continue
        c0 = max(int(np.ceil(min(x0, x1, x2))), 0)
        c1 = min(int(np.floor(max(x0, x1, x2))), width - 1)
        r0 = max(int(np.ceil(min(y0, y1, y2))), 0)
        r1 = min(int(np.floor(max(y0, y1, y2))), height - 1)
        if c0 > c1 or r0 > r1:
            continue
        inv_area = 1.0 / area
        iz0, iz1, iz2 = 1.0 / z0, 1.0 / z1, 1.0 / z2
        for r in range(r0, r1 + 1):
            py = float(r)
            for c in range(c0, c1 + 1):
                px = float(c)
                # screen-space barycentrics, signed by the winding so either winding is covered
                w0 = ((x1 - px) * (y2 - py) - (x2 - px) * (y1 - py)) * inv_area
                w1 = ((x2 - px) * (y0 - py) - (x0 - px) * (y2 - py)) * inv_area
                w2 = 1.0 - w0 - w1
                if w0 < 0.0 or w1 < 0.0 or w2 < 0.0:
                    continue
                iz = w0 * iz0 + w1 * iz1 + w2 * iz2
                z = 1.0 / iz
                if z < depth[r, c]:
                    depth[r, c] = z
                    tri[r, c] = f
                    bary[r, c, 0] = w1 * iz1 * z
                    bary[r, c, 1] = w2 * iz2 * z


def rasterize(vertices_cam, faces, K, width: int, height: int, near: float):
    """Nearest triangle per pixel.

    ``vertices_cam`` (n, 3) float64 in the camera frame, ``faces`` (m, 3) int32, ``K`` (3, 3)
    with zero skew. Returns ``depth`` (H, W) float64 (inf: no hit), ``tri`` (H, W) int32 (-1: no
    hit) and ``bary`` (H, W, 2): the perspective-correct weights of vertices 1 and 2 of the hit
    triangle (vertex 0 gets ``1 - b1 - b2``).
    """
    depth = np.full((height, width), np.inf)
    tri = np.full((height, width), -1, np.int32)
    bary = np.zeros((height, width, 2))
    _rasterize(np.ascontiguousarray(vertices_cam, np.float64), np.ascontiguousarray(faces, np.int32),
               float(K[0, 0]), float(K[1, 1]), float(K[0, 2]), float(K[1, 2]), int(width), int(height),
               float(near), depth, tri, bary)
    return depth, tri, bary
