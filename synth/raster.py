"""Z-buffered triangle rasterization (numba): which triangle each pixel sees, at what depth.

Every shape of :mod:`ucsnet_deploy.synth.shapes` is a triangle mesh, so one rasterizer serves
planes, boxes, spheres, cylinders, height fields and thin rods alike, and the ground-truth depth
is that of the very triangles the image is rendered from.

Convention: OpenCV cameras (x right, y down, z forward); vertices are given in the camera frame
(millimetres); pixel (0, 0) is the centre of the top-left pixel and a pixel is covered when its
centre lies inside the projected triangle. Depth is the camera z of the surface point hit by the
ray through the pixel centre: exact, because 1/z is affine in pixel coordinates over a planar
triangle. Barycentrics are perspective-correct (weights of the triangle's 3D vertices).
Triangles are clipped by the plane z = ``near`` (what lies nearer is not drawn): a ground
triangle reaching under the camera still covers the pixels that look down on it, however tall
the image (dropping such triangles left holes in the ground of tall views).
"""

from __future__ import annotations

import numba
import numpy as np


@numba.njit(cache=True, nogil=True)
def _raster_triangle(P, Wt, f, fx, fy, cx, cy, width, height, depth, tri, bary):
    """Rasterize the triangle ``P`` (3, 3), camera frame, every z > 0, as triangle ``f``;
    ``Wt`` (3, 3): each corner's weights of the mesh triangle's vertices (rows of the identity
    for a whole triangle, convex combinations for one clipped out of it)."""
    z0, z1, z2 = P[0, 2], P[1, 2], P[2, 2]
    x0 = fx * P[0, 0] / z0 + cx
    y0 = fy * P[0, 1] / z0 + cy
    x1 = fx * P[1, 0] / z1 + cx
    y1 = fy * P[1, 1] / z1 + cy
    x2 = fx * P[2, 0] / z2 + cx
    y2 = fy * P[2, 1] / z2 + cy
    area = (x1 - x0) * (y2 - y0) - (x2 - x0) * (y1 - y0)
    if abs(area) < 1e-12:
        return
    c0 = max(int(np.ceil(min(x0, x1, x2))), 0)
    c1 = min(int(np.floor(max(x0, x1, x2))), width - 1)
    r0 = max(int(np.ceil(min(y0, y1, y2))), 0)
    r1 = min(int(np.floor(max(y0, y1, y2))), height - 1)
    if c0 > c1 or r0 > r1:
        return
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
                l0, l1, l2 = w0 * iz0 * z, w1 * iz1 * z, w2 * iz2 * z  # perspective-correct
                bary[r, c, 0] = l0 * Wt[0, 1] + l1 * Wt[1, 1] + l2 * Wt[2, 1]
                bary[r, c, 1] = l0 * Wt[0, 2] + l1 * Wt[1, 2] + l2 * Wt[2, 2]


@numba.njit(cache=True, nogil=True)
def _rasterize(verts, faces, fx, fy, cx, cy, width, height, near, depth, tri, bary):
    P = np.empty((3, 3))
    Wt = np.empty((3, 3))  # a clipped piece's corner weights
    whole = np.eye(3)  # a whole triangle's: its corners are the mesh vertices
    poly = np.empty((4, 3))  # a triangle clipped by the plane z = near: at most 4 corners
    polyw = np.empty((4, 3))
    for f in range(faces.shape[0]):
        n_in = 0
        for k in range(3):
            if verts[faces[f, k], 2] >= near:
                n_in += 1
        if n_in == 0:
            continue
        if n_in == 3:
            for k in range(3):
                for j in range(3):
                    P[k, j] = verts[faces[f, k], j]
            _raster_triangle(P, whole, f, fx, fy, cx, cy, width, height, depth, tri, bary)
            continue
        # Sutherland-Hodgman against z >= near: each edge keeps its near-side start and adds
        # its crossing; corners carry their weights of the three mesh vertices.
        m = 0
        for k in range(3):
            a, b = faces[f, k], faces[f, (k + 1) % 3]
            za, zb = verts[a, 2], verts[b, 2]
            if za >= near:
                for j in range(3):
                    poly[m, j] = verts[a, j]
                    polyw[m, j] = 1.0 if j == k else 0.0
                m += 1
            if (za >= near) != (zb >= near):
                t = (near - za) / (zb - za)
                for j in range(3):
                    poly[m, j] = verts[a, j] + t * (verts[b, j] - verts[a, j])
                    polyw[m, j] = (1.0 - t) * (1.0 if j == k else 0.0) + t * (1.0 if j == (k + 1) % 3 else 0.0)
                m += 1
        for s in range(1, m - 1):  # a fan from the first corner
            for j in range(3):
                P[0, j], Wt[0, j] = poly[0, j], polyw[0, j]
                P[1, j], Wt[1, j] = poly[s, j], polyw[s, j]
                P[2, j], Wt[2, j] = poly[s + 1, j], polyw[s + 1, j]
            _raster_triangle(P, Wt, f, fx, fy, cx, cy, width, height, depth, tri, bary)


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
