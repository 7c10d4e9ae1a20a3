"""Scene families that cover what real captures contain, rendered with exact depth.

A family composes shapes (:mod:`.shapes`) with materials (:mod:`.textures`) and a rig
(:mod:`.rigs`) at a scale drawn log-uniformly over two orders of magnitude (a typical object
distance of 0.3 m to 30 m), renders every view with Lambertian shading under one light, and
applies per-view camera effects (:mod:`.photometric`). The result is a
:class:`ucsnet_deploy.synth.scene.Scene`, written by :func:`ucsnet_deploy.synth.scene.write_scan`
in the MVSNet layout with ``depth_gt/``; its cams follow the published depth rule.

Families: ``tabletop`` (objects on a table before walls, DTU's arc), ``ring`` (an object cluster
in a room, cameras round it), ``street`` (ground, facades and clutter, a forward-moving camera),
``stereo`` (front-facing clutter, a rectified pair) and ``garden`` (terrain, rocks, trees and a
fence, a hand-held cluster, held-out photographs): ``garden`` is the held-out family that
training never renders.

Convention: OpenCV cameras (x right, y down, z forward); extrinsics map world to camera; world
"up" is -y and the ground, where there is one, is the plane y = 0 (objects at y < 0); pixel
(0, 0) the centre of the top-left pixel; depth the camera z of the surface point seen through a
pixel's centre, 0 where nothing is hit; millimetres.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import rigs
from .photometric import ViewEffects, apply_effects
from .raster import rasterize
from .scene import SUPERSAMPLE, Scene, _supersampled_intrinsics, view_depth_range
from .shapes import (Mesh, box, cylinder, fbm_heights, height_field, merge, plane, random_rotation,
                     rotation, sphere)
from .textures import random_material

FAMILIES = ("tabletop", "ring", "street", "stereo", "garden")
TRAIN_FAMILIES = ("tabletop", "ring", "street", "stereo")
HELD_OUT_FAMILIES = ("garden",)
#: Typical object distance, mm: log-uniform over two orders of magnitude.
DISTANCE_RANGE = (300.0, 30_000.0)
#: Near plane as a fraction of the typical distance (triangles nearer are dropped).
NEAR_FRACTION = 0.02


@dataclass
class World:
    """Shapes, their materials, a light and the rig of one scene (before rendering)."""

    meshes: list
    materials: list
    K: np.ndarray  # (V, 3, 3)
    E: np.ndarray  # (V, 4, 4)
    light: np.ndarray  # unit vector towards the light
    ambient: float
    distance: float
    held_out: bool = False


class _Builder:
    """Collects meshes, each with a fresh material sized for the scene's pixel footprint."""

    def __init__(self, rng, distance, f, held_out):
        self.rng, self.distance, self.held_out = rng, distance, held_out
        self.footprint = distance / f
        self.meshes, self.materials = [], []

    def add(self, mesh: Mesh, flat_ok=True, footprint_scale=1.0):
        mesh.material = len(self.materials)
        self.materials.append(random_material(self.rng, self.footprint * footprint_scale, self.held_out, flat_ok))
        self.meshes.append(mesh)
        return mesh


def _resting_object(b: _Builder, x, z, size, ground_y=0.0):
    """One random object of about ``size`` standing on the ground at (x, z)."""
    rng = b.rng
    kind = rng.choice(["box", "sphere", "rock", "cylinder", "rods", "panel", "bump"],
                      p=[0.25, 0.12, 0.13, 0.15, 0.1, 0.13, 0.12])
    if kind == "box":
        half = size * rng.uniform(0.25, 0.7, 3)
        rot = rotation([0, 1, 0], rng.uniform(0, np.pi))
        if rng.random() < 0.3:
            rot = random_rotation(rng)
        b.add(box([x, ground_y - half[1] * rng.uniform(0.6, 1.0), z], rot, half))
    elif kind in ("sphere", "rock"):
        r = size * rng.uniform(0.25, 0.55)
        rough = 0.0 if kind == "sphere" else rng.uniform(0.1, 0.3)
        stretch = (1.0, 1.0, 1.0) if kind == "sphere" else tuple(rng.uniform(0.6, 1.3, 3))
        b.add(sphere([x, ground_y - r * rng.uniform(0.5, 1.0), z], r, rng, rough, stretch=stretch,
                     rot=random_rotation(rng)))
    elif kind == "cylinder":
        r, hgt = size * rng.uniform(0.12, 0.4), size * rng.uniform(0.5, 1.6)
        axis = [0, -1, 0] if rng.random() < 0.7 else [rng.normal(), -0.2, rng.normal()]
        b.add(cylinder([x, ground_y, z], axis, r, hgt))
    elif kind == "rods":  # thin structures: poles, a few pixels wide or less
        for _ in range(int(rng.integers(2, 6))):
            r = size * rng.uniform(0.01, 0.04)
            tilt = rng.normal(0, 0.25, 3)
            axis = np.array([tilt[0], -1.0, tilt[2]])
            b.add(cylinder([x + rng.uniform(-0.5, 0.5) * size, ground_y, z + rng.uniform(-0.5, 0.5) * size],
                           axis, r, size * rng.uniform(0.8, 2.0), n=12), flat_ok=False)
    elif kind == "panel":
        half = size * rng.uniform(0.3, 0.9, 2)
        rot = rotation([0, 1, 0], rng.uniform(0, np.pi)) @ rotation([1, 0, 0], np.radians(rng.uniform(-30, 30)))
        b.add(plane([x, ground_y - half[1] * rng.uniform(0.8, 1.4), z], rot, half, cells=4))
    else:  # a bumpy mound: a height field whose heights point up (-y)
        half = size * rng.uniform(0.4, 0.9, 2)
        hts = np.abs(fbm_heights(rng, (17, 17), size * rng.uniform(0.1, 0.3), octaves=2))
        ys, xs = np.mgrid[-1:1:17j, -1:1:17j]
        hts *= np.clip(1.2 - np.hypot(xs, ys), 0, 1)  # fall to the ground at the rim
        rot = np.column_stack([[1, 0, 0], [0, 0, 1], [0, -1, 0]]) @ rotation([0, 0, 1], rng.uniform(0, np.pi))
        b.add(height_field([x, ground_y, z], rot, half, hts))


def _ground(b: _Builder, half_x, z0, z1, cells=24, y=0.0, heights=None):
    """The plane y = ``y`` over |x| <= half_x, z0 <= z <= z1 (optionally a height field)."""
    rot = np.column_stack([[1, 0, 0], [0, 0, 1], [0, -1, 0]])
    hts = np.zeros((cells + 1, cells + 1)) if heights is None else heights
    b.add(height_field([0.0, y, (z0 + z1) / 2], rot, (half_x, (z1 - z0) / 2), hts), flat_ok=b.rng.random() < 0.5)


def _wall(b: _Builder, centre, yaw_deg, half):
    """A vertical wall facing -z rotated by ``yaw_deg`` about the vertical."""
    rot = rotation([0, 1, 0], np.radians(yaw_deg))
    b.add(plane(centre, rot, half, cells=8))


def _tabletop(rng, b, D):
    _ground(b, 2.0 * D, -1.5 * D, 2.0 * D)
    zw = rng.uniform(0.5, 1.2) * D
    _wall(b, [0, -D, zw], rng.uniform(-25, 25), (3 * D, 2 * D))
    if rng.random() < 0.5:
        _wall(b, [rng.choice([-1, 1]) * rng.uniform(0.6, 1.0) * D, -D, 0], 90 + rng.uniform(-20, 20), (2 * D, 2 * D))
    for _ in range(int(rng.integers(4, 10))):
        _resting_object(b, rng.uniform(-0.4, 0.4) * D, rng.uniform(-0.3, 0.4) * D, rng.uniform(0.08, 0.3) * D)
    target = np.array([0.0, -0.05 * D, 0.0])
    return lambda K, V: rigs.arc(rng, K, target, D, V, rng.uniform(4, 12), rng.uniform(15, 45))


def _ring(rng, b, D):
    room = rng.uniform(1.8, 3.0) * D
    _ground(b, room, -room, room, cells=32)
    for yaw in (0, 90, 180, 270):
        c = rotation([0, 1, 0], np.radians(yaw)) @ np.array([0, -room / 2, room])
        _wall(b, c, yaw, (room, room / 2))
    for _ in range(int(rng.integers(3, 7))):
        a, r = rng.uniform(0, 2 * np.pi), rng.uniform(0, 0.3) * D
        _resting_object(b, r * np.cos(a), r * np.sin(a), rng.uniform(0.1, 0.35) * D)
    for _ in range(int(rng.integers(2, 6))):  # clutter further out, in the background
        a, r = rng.uniform(0, 2 * np.pi), rng.uniform(1.3, 0.9 * room / D) * D
        _resting_object(b, r * np.cos(a), r * np.sin(a), rng.uniform(0.2, 0.5) * D)
    target = np.array([0.0, -0.1 * D, 0.0])
    return lambda K, V: rigs.ring(rng, K, target, D, V, rng.uniform(6, 16), rng.uniform(8, 35))


def _street(rng, b, D):
    far = rng.uniform(2.0, 4.0) * D
    width = rng.uniform(0.5, 1.2) * D
    _ground(b, 2 * width, -0.5 * D, far + D, cells=40)
    b.add(plane([0, -D, far], np.eye(3), (3 * width, 1.5 * D), cells=8))
    for side in (-1, 1):
        z = -0.5 * D
        while z < far:  # facades: boxes of random depth and width along each side
            w_ = rng.uniform(0.3, 1.0) * D
            half = np.array([rng.uniform(0.1, 0.4) * D, rng.uniform(0.3, 1.2) * D, w_ / 2])
            b.add(box([side * (width + half[0]), -half[1], z + w_ / 2], np.eye(3), half))
            z += w_ + rng.uniform(0, 0.2) * D
    for _ in range(int(rng.integers(4, 10))):
        _resting_object(b, rng.uniform(-0.8, 0.8) * width, rng.uniform(0.4 * D, far), rng.uniform(0.05, 0.25) * D)
    h_cam = rng.uniform(0.12, 0.35) * D
    step = rng.uniform(0.02, 0.07) * D
    direction = np.array([rng.normal(0, 0.05), rng.uniform(0.0, 0.12), 1.0])  # slightly down
    return lambda K, V: rigs.forward(rng, K, [rng.uniform(-0.3, 0.3) * width, -h_cam, -step * V / 2],
                                     direction, step, V)


def _stereo(rng, b, D):
    y_ground = rng.uniform(0.3, 0.7) * D
    zw = rng.uniform(1.3, 2.5) * D
    _ground(b, 3 * D, 0.3 * D, zw + D, y=y_ground)
    _wall(b, [0, y_ground - D, zw], rng.uniform(-20, 20), (3 * D, 1.5 * D))
    for _ in range(int(rng.integers(4, 10))):
        z = rng.uniform(0.6, 0.95) * zw
        _resting_object(b, rng.uniform(-0.5, 0.5) * z, z, rng.uniform(0.1, 0.35) * D, ground_y=y_ground)
    for _ in range(int(rng.integers(0, 3))):  # floating panels nearer the camera
        z = rng.uniform(0.6, 1.0) * D
        b.add(plane([rng.uniform(-0.4, 0.4) * z, rng.uniform(-0.3, 0.3) * z, z], random_rotation(rng) @ np.diag([1, 1, 1]),
                    rng.uniform(0.05, 0.2, 2) * D, cells=2))
    baseline = rng.uniform(0.03, 0.15) * D
    pitch = rng.uniform(-0.1, 0.15)

    def rig(K, V):
        doffs = rng.uniform(-0.02, 0.08) * 2 * K[0, 2]
        return rigs.stereo(rng, K, [0, 0, 0], [0, pitch * D, D], baseline, doffs)
    return rig


def _garden(rng, b, D):
    hts = fbm_heights(rng, (41, 41), rng.uniform(0.02, 0.06) * D)
    _ground(b, 2.5 * D, -1.5 * D, 2.5 * D, cells=40, heights=hts)
    _wall(b, [0, -D, rng.uniform(0.9, 1.5) * D], rng.uniform(-20, 20), (4 * D, 2 * D))
    for _ in range(int(rng.integers(3, 7))):  # rocks
        r = rng.uniform(0.05, 0.15) * D
        b.add(sphere([rng.uniform(-0.6, 0.6) * D, -0.3 * r, rng.uniform(-0.1, 0.8) * D], r, rng,
                     rng.uniform(0.15, 0.35), stretch=tuple(rng.uniform(0.6, 1.2, 3)), rot=random_rotation(rng)))
    for _ in range(int(rng.integers(1, 4))):  # trees: a trunk and a crown
        x, z = rng.uniform(-0.8, 0.8) * D, rng.uniform(0.2, 1.0) * D
        hgt = rng.uniform(0.3, 0.7) * D
        b.add(cylinder([x, 0.02 * D, z], [0, -1, 0], rng.uniform(0.01, 0.03) * D, hgt, n=16))
        b.add(sphere([x, -hgt, z], rng.uniform(0.1, 0.25) * D, rng, 0.2, stretch=(1, 0.8, 1)))
    # a fence: thin posts and rails
    z_f, x0, n_posts = rng.uniform(0.1, 0.6) * D, rng.uniform(-0.8, -0.2) * D, int(rng.integers(4, 9))
    gap = rng.uniform(0.08, 0.15) * D
    for i in range(n_posts):
        b.add(cylinder([x0 + i * gap, 0.02 * D, z_f], [0, -1, 0], 0.008 * D, 0.2 * D, n=10), flat_ok=False)
    for yr in (0.08, 0.16):
        b.add(box([x0 + (n_posts - 1) * gap / 2, -yr * D, z_f], np.eye(3),
                  [(n_posts - 1) * gap / 2 + 0.01 * D, 0.006 * D, 0.004 * D]), flat_ok=False)
    target = np.array([0.0, -0.05 * D, 0.3 * D])
    return lambda K, V: rigs.handheld(rng, K, target, D, V, rng.uniform(0.04, 0.1) * D)


_COMPOSERS = {"tabletop": _tabletop, "ring": _ring, "street": _street, "stereo": _stereo, "garden": _garden}


def compose(family: str, seed: int, views: int, width: int, height: int) -> World:
    """The shapes, materials, light and cameras of scene ``seed`` of ``family`` (deterministic)."""
    if family not in _COMPOSERS:
        raise ValueError(f"unknown scene family {family!r}; expected one of {', '.join(FAMILIES)}")
    rng = np.random.default_rng([FAMILIES.index(family), int(seed)])
    D = float(np.exp(rng.uniform(*np.log(DISTANCE_RANGE))))
    K = rigs.random_intrinsics(rng, width, height)
    b = _Builder(rng, D, K[0, 0], held_out=family in HELD_OUT_FAMILIES)
    rig = _COMPOSERS[family](rng, b, D)
    K, E = rig(K, 2 if family == "stereo" else views)
    light = rng.normal(0, 1, 3) + np.array([0, -1.5, -0.5])
    return World(b.meshes, b.materials, K, E, light / np.linalg.norm(light), float(rng.uniform(0.25, 0.6)), D,
                 b.held_out)


def _scene_mesh(world: World):
    """All meshes as one: vertices, faces, and per face its material and two-sidedness."""
    m = merge(world.meshes)
    per_face_material = np.concatenate([np.full(len(x.faces), x.material) for x in world.meshes])
    two_sided = np.concatenate([np.full(len(x.faces), not x.closed) for x in world.meshes])
    return m, per_face_material, two_sided


def _to_camera(vertices, E):
    return vertices @ E[:3, :3].T + E[:3, 3]


def render_depth(world: World, view: int, width: int, height: int, mesh=None) -> np.ndarray:
    """The depth (H, W) float32 of one view (0 where nothing is hit)."""
    mesh = mesh or merge(world.meshes)
    depth, _, _ = rasterize(_to_camera(mesh.vertices, world.E[view]), mesh.faces, world.K[view], width,
                            height, NEAR_FRACTION * world.distance)
    return np.where(np.isfinite(depth), depth, 0.0).astype(np.float32)


def render_radiance(world: World, view: int, width: int, height: int, parts=None) -> np.ndarray:
    """The noise-free image (H, W, 3) float32 in [0, 1]: rendered ``SUPERSAMPLE`` times larger
    and area-averaged; Lambertian under ``world.light`` (view-independent, so a surface point
    has the same radiance in every view)."""
    mesh, face_mat, two_sided = parts or _scene_mesh(world)
    f = SUPERSAMPLE
    K = _supersampled_intrinsics(world.K[view], f)
    depth, tri, bary = rasterize(_to_camera(mesh.vertices, world.E[view]), mesh.faces, K, width * f,
                                 height * f, NEAR_FRACTION * world.distance)
    img = np.zeros((height * f * width * f, 3), np.float32)
    hit = tri.ravel() >= 0
    t = tri.ravel()[hit]
    b = bary.reshape(-1, 2)[hit]
    w = np.column_stack([1 - b.sum(1), b])
    vid = mesh.faces[t]
    uv = np.einsum("nk,nkc->nc", w, mesh.uv[vid])
    normal = np.einsum("nk,nkc->nc", w, mesh.normals[vid])
    normal /= np.maximum(np.linalg.norm(normal, axis=1, keepdims=True), 1e-9)
    c = normal @ world.light
    shade = np.where(two_sided[t], np.abs(c), np.maximum(c, 0.0))
    shade = world.ambient + (1 - world.ambient) * shade
    colour = np.zeros((len(t), 3), np.float32)
    mats = face_mat[t]
    z = depth.ravel()[hit]
    order = np.argsort(mats, kind="stable")
    bounds = np.searchsorted(mats[order], np.arange(len(world.materials) + 1))
    for k, material in enumerate(world.materials):
        sel = order[bounds[k]:bounds[k + 1]]
        if sel.size:
            # sampling distance on the surface: a subsample's footprint at the median depth
            footprint = float(np.median(z[sel])) / K[0, 0]
            colour[sel] = material.sample(uv[sel], footprint)
    img[hit] = colour * shade[:, None].astype(np.float32)
    img[~hit] = 0.5  # nothing hit (rare: scenes are enclosed): plain grey, depth 0
    return img.reshape(height, f, width, f, 3).mean((1, 3))


def render_world(family: str, seed: int, views: int = 5, width: int = 640, height: int = 480,
                 effects: float = 1.0) -> Scene:
    """Render scene ``seed`` of ``family``: ``views`` cameras (2 for ``stereo``), images with
    camera effects of ``effects`` strength (0: none), exact depths, cams by the published rule."""
    world = compose(family, seed, views, width, height)
    parts = _scene_mesh(world)
    rng = np.random.default_rng([FAMILIES.index(family), int(seed), 1])
    images, depths = [], []
    for v in range(len(world.E)):
        radiance = render_radiance(world, v, width, height, parts)
        images.append(apply_effects(radiance, world.K[v], ViewEffects.draw(rng, effects), rng))
        depths.append(render_depth(world, v, width, height, parts[0]))
    ranges = np.array([view_depth_range(d) for d in depths])
    return Scene(np.stack(images), np.stack(depths), world.K.copy(), world.E.copy(), ranges[:, 0], ranges[:, 1],
                 world.meshes)
