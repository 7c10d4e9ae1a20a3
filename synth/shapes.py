"""Triangle meshes of the shapes real captures contain: planes, boxes, spheres and rocks,
cylinders, height fields and thin rods.

Convention: world units are millimetres; a mesh's ``uv`` are surface coordinates in millimetres
(so a texture has a physical size, the same in every view); ``normals`` are unit vertex normals
used for shading only (the geometry, and so the depth, is the flat triangles). ``closed`` meshes
are shaded on their outside only, open ones (planes, height fields) on both sides.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class Mesh:
    vertices: np.ndarray  # (n, 3) float64, world
    faces: np.ndarray  # (m, 3) int32
    uv: np.ndarray  # (n, 2) float64, mm along the surface
    normals: np.ndarray  # (n, 3) float64
    material: int = 0  # index into the scene's materials
    closed: bool = False


def rotation(axis, angle) -> np.ndarray:
    """Rotation matrix of ``angle`` radians about ``axis`` (Rodrigues)."""
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * k @ k


def random_rotation(rng) -> np.ndarray:
    return rotation(rng.standard_normal(3), rng.uniform(0, np.pi))


def _grid_faces(nu: int, nv: int, offset: int = 0) -> np.ndarray:
    """Two triangles per cell of an (nv + 1) x (nu + 1) vertex grid, row-major."""
    i, j = np.meshgrid(np.arange(nu), np.arange(nv))
    a = (j * (nu + 1) + i).ravel() + offset
    b, c, d = a + 1, a + nu + 1, a + nu + 2
    return np.concatenate([np.stack([a, b, d], 1), np.stack([a, d, c], 1)]).astype(np.int32)


def _normalize(v):
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-12)


def grid_normals(vertices: np.ndarray, nu: int, nv: int) -> np.ndarray:
    """Vertex normals of a row-major vertex grid from central differences."""
    p = vertices.reshape(nv + 1, nu + 1, 3)
    du = np.gradient(p, axis=1)
    dv = np.gradient(p, axis=0)
    return _normalize(np.cross(du, dv)).reshape(-1, 3)


def height_field(centre, rot, half, heights: np.ndarray, material=0) -> Mesh:
    """Surface ``centre + s * rot[:, 0] + t * rot[:, 1] + h(s, t) * rot[:, 2]`` over
    ``|s| <= half[0]``, ``|t| <= half[1]``; ``heights`` (nv + 1, nu + 1) samples ``h`` on a
    regular grid (all zeros: a plane)."""
    nv, nu = heights.shape[0] - 1, heights.shape[1] - 1
    s, t = np.meshgrid(np.linspace(-half[0], half[0], nu + 1), np.linspace(-half[1], half[1], nv + 1))
    local = np.stack([s, t, heights], -1).reshape(-1, 3)
    verts = np.asarray(centre, float) + local @ np.asarray(rot, float).T
    normals = grid_normals(verts, nu, nv)
    return Mesh(verts, _grid_faces(nu, nv), np.stack([s.ravel(), t.ravel()], 1), normals, material)


def plane(centre, rot, half, cells: int = 12, material=0) -> Mesh:
    """A rectangle in the plane of ``rot``'s first two columns, tessellated into ``cells`` x
    ``cells`` quads (so that a camera close to it loses only small triangles at the near plane)."""
    return height_field(centre, rot, half, np.zeros((cells + 1, cells + 1)), material)


def box(centre, rot, half, material=0) -> Mesh:
    """A closed box with half sizes ``half`` along ``rot``'s columns."""
    rot = np.asarray(rot, float)
    parts = []
    for i in range(3):
        j, k = (i + 1) % 3, (i + 2) % 3
        for sign in (1.0, -1.0):
            axes = np.column_stack([rot[:, j] * sign, rot[:, k], sign * rot[:, i]])
            parts.append(plane(np.asarray(centre) + sign * half[i] * rot[:, i], axes,
                               (half[j], half[k]), cells=2, material=material))
    out = merge(parts)
    out.closed = True
    return out


def sphere(centre, radius, rng=None, roughness: float = 0.0, n_lon: int = 48, n_lat: int = 24,
           material=0, stretch=(1.0, 1.0, 1.0), rot=None) -> Mesh:
    """A closed (ellipsoidal) sphere; ``roughness`` > 0 displaces it radially by smooth noise of
    that relative amplitude (a rock)."""
    lon, lat = np.meshgrid(np.linspace(0, 2 * np.pi, n_lon + 1), np.linspace(-np.pi / 2, np.pi / 2, n_lat + 1))
    d = np.stack([np.cos(lat) * np.cos(lon), np.sin(lat), np.cos(lat) * np.sin(lon)], -1)
    r = np.ones(lon.shape)
    if roughness > 0 and rng is not None:
        # a few random low-order lobes: smooth, closed (periodic in longitude by construction)
        for _ in range(6):
            k = rng.standard_normal(3)
            k /= np.linalg.norm(k)
            r += roughness * rng.uniform(0.3, 1.0) * np.cos(rng.uniform(1, 4) * (d @ k) + rng.uniform(0, 6.3))
    p = d * (r[..., None] * radius * np.asarray(stretch))
    rot = np.eye(3) if rot is None else np.asarray(rot, float)
    verts = np.asarray(centre, float) + p.reshape(-1, 3) @ rot.T
    normals = grid_normals(verts, n_lon, n_lat)
    # outwards, and radial at the poles where the grid's differences degenerate
    radial = verts - np.asarray(centre, float)
    normals *= np.sign((normals * radial).sum(1, keepdims=True) + 1e-12)
    bad = np.linalg.norm(normals, axis=1) < 0.5
    normals[bad] = _normalize(radial[bad])
    uv = np.stack([lon.ravel() * radius, lat.ravel() * radius], 1)
    return Mesh(verts, _grid_faces(n_lon, n_lat), uv, normals, material, closed=True)


def cylinder(base, axis, radius, height, n: int = 40, caps: bool = True, material=0) -> Mesh:
    """A closed cylinder from ``base`` along unit ``axis``; with a small radius, a thin rod."""
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    helper = np.array([1.0, 0, 0]) if abs(axis[0]) < 0.9 else np.array([0, 1.0, 0])
    e1 = _normalize(np.cross(axis, helper))
    e2 = np.cross(axis, e1)
    ang, h = np.meshgrid(np.linspace(0, 2 * np.pi, n + 1), np.array([0.0, height]))
    radial = np.cos(ang)[..., None] * e1 + np.sin(ang)[..., None] * e2
    verts = np.asarray(base, float) + radius * radial + h[..., None] * axis
    side = Mesh(verts.reshape(-1, 3), _grid_faces(n, 1), np.stack([ang.ravel() * radius, h.ravel()], 1),
                radial.reshape(-1, 3), material)
    parts = [side]
    if caps:
        for z, sgn in ((0.0, -1.0), (height, 1.0)):
            rim = np.asarray(base, float) + z * axis + radius * radial[0]
            verts = np.vstack([np.asarray(base, float) + z * axis, rim])
            faces = np.stack([np.zeros(n, int), np.arange(1, n + 1), np.arange(2, n + 2)], 1)
            uv = np.vstack([[0.0, 0.0], radius * np.stack([np.cos(ang[0]), np.sin(ang[0])], 1)])
            parts.append(Mesh(verts, np.minimum(faces, n + 1).astype(np.int32), uv,
                              np.repeat(sgn * axis[None], n + 2, 0), material))
    out = merge(parts)
    out.closed = True
    return out


def merge(meshes) -> Mesh:
    """One mesh of several (the first one's material and closedness)."""
    offsets = np.cumsum([0] + [len(m.vertices) for m in meshes])
    return Mesh(np.vstack([m.vertices for m in meshes]),
                np.vstack([m.faces + o for m, o in zip(meshes, offsets)]).astype(np.int32),
                np.vstack([m.uv for m in meshes]), np.vstack([m.normals for m in meshes]),
                meshes[0].material, meshes[0].closed)


def fbm_heights(rng, shape, amplitude: float, octaves: int = 4) -> np.ndarray:
    """Smooth random heights (sum of upsampled random lattices), zero mean, std ``amplitude``."""
    import cv2

    h = np.zeros(shape)
    for o in range(octaves):
        n = 2 ** (o + 2)
        lattice = rng.standard_normal((n + 1, n + 1))
        h += cv2.resize(lattice, (shape[1], shape[0]), interpolation=cv2.INTER_CUBIC) * 0.55 ** o
    h -= h.mean()
    return h * (amplitude / (h.std() + 1e-12))
