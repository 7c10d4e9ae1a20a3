"""Chaining the graphs and the custom operators: the three stages of one reference view.

:func:`run_view` is the one per-view step: ``ucs-run`` calls it for every reference view of a scan,
``ucs-bench`` for the view it times, the Python API for arrays in memory. :class:`ScanFeatures`
holds each view's features, computed once per scan; :func:`load_view_input` reads and resizes a
view as the published evaluation does.
"""

from __future__ import annotations

import dataclasses
import os
import shutil
import tempfile
import time
from types import SimpleNamespace

import numpy as np

from ucsnet_deploy.common.errors import ScanError
from ucsnet_deploy.formats.images import (DEFAULT_MAX_PIXELS, check_pixels, image_size, load_image, network_size,
                                          reduction_for, resize_for_network)

from ucsnet_deploy.custom_ops import adaptive_thin_volume, plane_sweep, warp_variance
from ucsnet_deploy.custom_ops.depth_regression import depth_regression
from ucsnet_deploy.custom_ops.projection import recentred, relative_projections

from ucsnet_deploy.runtime.turns import turn_camera, turn_image, turn_matrices, turned_size

#: The NumPy reference operators: the specification, slow.
REFERENCE_OPS = SimpleNamespace(name="reference", plane_sweep=plane_sweep, adaptive_thin_volume=adaptive_thin_volume,
                                warp_variance=warp_variance, depth_regression=depth_regression,
                                prepare_features=lambda f: f)


#: The custom-operator implementations :func:`get_ops` knows (``ucs-run --ops``, the API's ``ops``).
OPS = ("fast", "reference")


def get_ops(name: str):
    if name == "reference":
        return REFERENCE_OPS
    if name == "fast":
        from ucsnet_deploy.custom_ops import fast

        return fast.FAST_OPS
    raise ValueError(f"unknown custom-op implementation {name!r}")


class Timer:
    """Accumulates wall time per named step, in milliseconds."""

    def __init__(self):
        self.ms = {}

    def __call__(self, name):
        timer = self

        class _Span:
            def __enter__(self):
                self.t = time.perf_counter()

            def __exit__(self, *exc):
                timer.ms[name] = timer.ms.get(name, 0.0) + (time.perf_counter() - self.t) * 1e3

        return _Span()


class Workspace:
    """One float32 buffer reused for every stage's cost volume, view after view.

    The three stage volumes are about the same size (the planes shrink as the maps grow), and a
    fresh 157 MB array per stage costs its page faults every time: measured at 640x480 on two
    cores, stage 1's warp took 304 ms into a new array and 190 ms into a reused one.
    """

    def __init__(self):
        self._flat = np.empty(0, np.float32)
        self.prepared = set()  # the image sizes prepare_for_size has readied this workspace for

    def volume(self, shape) -> np.ndarray:
        n = int(np.prod(shape))
        if self._flat.size < n:
            self._flat = np.empty(n, np.float32)
        return self._flat[:n].reshape(shape)

    def reserve(self, shapes, itemsize: int = 4) -> None:
        """Make the buffer big enough for the largest of ``shapes`` (float32 elements) and resident
        now, in the scan's start-up rather than in its first view: the first ``itemsize`` bytes
        per element are touched (2 for a bfloat16 volume, which uses only that part)."""
        n = max((int(np.prod(s)) for s in shapes), default=0)
        self.volume((n,))
        touched = self._flat[:n].view(np.uint8)[: n * int(itemsize)]
        touched[::4096] = 0  # one write per page faults it in


def prepare_for_size(backend, ops, workspace: Workspace, size) -> None:
    """``backend`` readied for processed images of ``size`` (h, w) and ``workspace`` made resident
    at the size of the largest stage volume: what a process that runs views does once it knows a
    scan's size, before its first features, so that the first view costs what a later one does.
    Once per size and workspace: later calls (every view of the Python API or a Ray worker) return
    at once."""
    h, w = (int(x) for x in size)
    if (h, w) in workspace.prepared:
        return
    workspace.prepared.add((h, w))
    backend.prepare(h, w)
    if backend.end_to_end or not getattr(ops, "reuses_output", False):
        return
    shapes = [backend.config.cost_volume_shape(s, h, w) for s in range(len(backend.config.planes))]
    workspace.reserve(shapes, np.dtype(backend.volume_formats()[0][1]).itemsize)


def infer_view(graphs, ops, features, views, intrinsics, extrinsics, depth_min, depth_max,
               timer: Timer | None = None, with_probability=False, workspace: Workspace | None = None):
    """Depth, confidence and interval of every stage for reference ``views[0]``.

    ``features``: per stage, the features of all views of the scan: a (V, C_s, h_s, w_s) array or a
    sequence of V (C_s, h_s, w_s) maps, each an array or what ``ops.prepare_features`` made of one
    (the form the ops read without a copy, made once per view and scan);
    ``views``: indices into them, reference first; ``intrinsics`` (V, 3, 3) and ``extrinsics``
    (V, 4, 4) of the full-resolution images. Returns a list of three dicts of (h_s, w_s) arrays.
    """
    cfg = graphs.config
    timer = timer or Timer()
    views = list(views)
    K, E = np.asarray(intrinsics)[views], np.asarray(extrinsics)[views]
    out = []
    for s in range(3):
        feats = features[s]
        h, w = feats[views[0]].shape[-2:]
        name = f"stage{s + 1}"
        with timer(f"{name}.hypotheses"):
            if s == 0:
                hyp = ops.plane_sweep(depth_min, depth_max, cfg.planes[0], h, w)
            else:
                hyp = ops.adaptive_thin_volume(out[-1]["depth"], out[-1]["interval"], cfg.planes[s], h, w)
        with timer(f"{name}.cost_volume"):
            Ms = relative_projections(K, E, cfg.feature_scales[s])
            extra = {}
            if workspace is not None and getattr(ops, "reuses_output", False):
                extra["out"] = workspace.volume((feats[views[0]].shape[0], len(hyp), h, w))
            cost = ops.warp_variance(feats[views[0]], [feats[i] for i in views[1:]], Ms, hyp, cfg.sampling, **extra)
        with timer(f"{name}.network"):
            res = graphs.stage(s, cost[None], hyp[None], with_probability)
        del cost
        r = {"depth": res[0][0], "confidence": res[1][0], "interval": res[2][0], "hypotheses": hyp}
        if with_probability:
            r["probability"] = res[3][0]
        out.append(r)
    return out


@dataclasses.dataclass
class ViewInput:
    """One view as the network reads it (see :func:`load_view_input`)."""

    image: np.ndarray  # (H, W, 3) RGB float32 in [0, 1], resized
    camera: object  # formats.base.Camera, intrinsic of the resized image
    path: object  # the image file
    original_size: tuple[int, int]  # (width, height) of the file's image


def load_view_input(scan, view_id: int, max_size, config, max_pixels: int | None = DEFAULT_MAX_PIXELS) -> ViewInput:
    """One view as the network reads it: the image resized by the published rule to at most
    ``max_size`` (width, height) and to multiples of the export's ``config.size_multiple``, the
    camera with its intrinsic scaled to match.

    An image far larger than that (twice or more on both sides) is decoded at a reduced size
    (JPEG scales while decoding), so that memory follows ``max_size`` rather than the file;
    images above ``max_pixels`` are refused from their header, before decoding."""
    cam = scan.camera(view_id)
    path = scan.image_path(view_id)
    header = size = image_size(path)
    reduce = 1
    if header is not None:
        check_pixels(path, size, max_pixels)
        reduce = reduction_for(size, network_size(*size, max_size[0], max_size[1], config.size_multiple, path))
        scan.check_camera_fits(view_id, cam.intrinsic, size, path)  # before decoding
    img = load_image(path, max_pixels, reduce)
    if reduce == 1:
        size = (int(img.shape[1]), int(img.shape[0]))
    if header is None:  # no header said the size: checked on the decoded image
        scan.check_camera_fits(view_id, cam.intrinsic, size, path)
    img, K = resize_for_network(img, cam.intrinsic, max_size[0], max_size[1], config.size_multiple, source=path,
                                original_size=size)
    return ViewInput(img, dataclasses.replace(cam, intrinsic=K), path, size)


def resized_as_turned(view: ViewInput, k: int) -> ViewInput:
    """``view`` with its camera resized as the published rule resizes the image turned ``k`` times:
    the rule scales an intrinsic's rows (no half-pixel shift), which is not the same in a turned
    frame (a principal point on an axis the turn flips moves by 1 - scale pixels), so a view that
    runs turned ``k`` times gets, turned, the camera its upright self would have. The image is
    unchanged (a bilinear resize and a turn commute); so is the view where nothing was resized."""
    k %= 4
    h, w = view.image.shape[:2]
    W0, H0 = view.original_size
    if not k or (w, h) == (W0, H0):
        return view
    cam = view.camera
    K = np.array(cam.intrinsic, np.float64)
    K[0] /= w / W0
    K[1] /= h / H0  # the intrinsic of the file's image
    K_t, E_t = turn_matrices(K, cam.extrinsic, k, (H0, W0))
    (th0, tw0), (th, tw) = turned_size((H0, W0), k), turned_size((h, w), k)
    K_t[0] *= tw / tw0
    K_t[1] *= th / th0  # the rule, in the turned frame
    K_back, _ = turn_matrices(K_t, E_t, -k % 4, (th, tw))
    camera = dataclasses.replace(cam, intrinsic=K_back.astype(np.asarray(cam.intrinsic).dtype, copy=False))
    return dataclasses.replace(view, camera=camera)


def check_one_batch(views, why=None, turns=None) -> None:
    """The portable graph runs a reference's views as one batch: every :class:`ViewInput` of
    ``views``, turned by its ``turns`` (quarter turns per view; None: none), must be processed to
    the size the first was; a :class:`ScanError` naming the first that is not, and the first.
    ``why``: the message's parts after the sizes, for another batch than the portable graph's."""
    from ucsnet_deploy.common.options import Option

    turns = [0] * len(views) if turns is None else list(turns)
    shapes = [turned_size(v.image.shape[:2], k) for v, k in zip(views, turns)]

    def said(i):
        v, (h, w) = views[i], shapes[i]
        stored_h, stored_w = v.image.shape[:2]
        text = f"{v.original_size[0]}x{v.original_size[1]}"
        if tuple(v.original_size) != (stored_w, stored_h):
            text += f", processed to {stored_w}x{stored_h}"
        if turns[i] % 2:
            text += f", turned to {w}x{h} to its reference's roll"
        return text

    why = why or (Option("backend", "portable"), " runs a reference's views as one batch of one size: run views of "
                  "several sizes with the split graphs (", Option("backend", "onnxruntime"), " or openvino), which "
                  "take each view at its own size")
    for i in range(1, len(views)):
        if shapes[i] != shapes[0]:
            raise ScanError(f"{views[i].path}: image is {said(i)}, but {views[0].path} is {said(0)}; ", *why)


class ScanFeatures:
    """Each view's three feature maps in the form the backend reads, computed once per scan (and
    once per turn a source is run at: :mod:`~ucsnet_deploy.runtime.turns`); spilled to
    memory-mapped files past a budget. ``maps`` is keyed by ``(view id, turns)``."""

    def __init__(self, backend, ops, budget_bytes=2 << 30):
        self.backend, self.ops = backend, ops
        self.budget, self.used, self.maps, self._dir = budget_bytes, 0, {}, None
        self.sizes = {}  # view id: (height, width) of its processed image, as stored

    def add(self, view_id, image, turns=(0,)) -> float:
        """Compute view ``view_id``'s features from its (H, W, 3) image at each of ``turns``
        (quarter turns; 0: as stored); returns their milliseconds, all turns together."""
        self.sizes[view_id] = tuple(int(x) for x in image.shape[:2])
        t = time.perf_counter()
        for k in sorted({int(t) % 4 for t in turns}):
            turned = np.ascontiguousarray(turn_image(image, k).transpose(2, 0, 1)[None])
            feats = self.backend.features(turned)
            self._put((view_id, k), [self.backend.prepare_features(f[0], self.ops) for f in feats])
        return (time.perf_counter() - t) * 1e3

    def _put(self, key, feats):
        size = sum(f.nbytes for f in feats)
        if self.used + size > self.budget:
            if self._dir is None:
                self._dir = tempfile.mkdtemp(prefix="ucs-features-")
            stored = []
            for s, f in enumerate(feats):
                # A map prepared by the ops (not an ndarray) keeps its array in ``data``.
                arr = f if isinstance(f, np.ndarray) else f.data
                name = f"{key[0]}_{key[1]}_{s}.npy"
                mm = np.lib.format.open_memmap(os.path.join(self._dir, name), "w+", arr.dtype, arr.shape)
                mm[...] = arr
                stored.append(mm if isinstance(f, np.ndarray) else type(f)(mm))
            feats = stored
        else:
            self.used += size
        self.maps[key] = feats

    def stages(self, view_ids, turns=None):
        """Per stage the maps of ``view_ids`` (views, not copies), each at its ``turns`` (a turn per
        view; None: all as stored)."""
        turns = [0] * len(view_ids) if turns is None else list(turns)
        keys = list(zip(view_ids, turns))
        n = len(next(iter(self.maps.values()))) if self.maps else 0
        return [[self.maps[key][s] for key in keys] for s in range(n)]

    def close(self):
        self.maps.clear()
        if self._dir:
            shutil.rmtree(self._dir, ignore_errors=True)
            self._dir = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def run_view(backend, ops, features: ScanFeatures, view_ids, cameras, depth_range, timer: Timer | None = None,
             workspace: Workspace | None = None, with_probability=False, turns=None):
    """The three stages of reference view ``view_ids[0]`` with sources ``view_ids[1:]``.

    ``cameras``: view id to its :class:`~ucsnet_deploy.formats.base.Camera` of the processed image
    (as :func:`load_view_input` returns it); ``depth_range``: ``(d_min, d_max)``; ``turns``: per
    view, reference first, the quarter turns it is run at
    (:func:`~ucsnet_deploy.runtime.turns.view_turns`; ``features`` must hold them), None: all as
    stored. Returns per stage a dict of (h_s, w_s) maps in the reference's frame as stored (a
    turned reference's maps are turned back): depth, confidence, interval (and hypotheses,
    probability where the backend gives them).
    """
    turns = [0] * len(view_ids) if turns is None else [int(k) % 4 for k in turns]
    cams = [turn_camera(cameras[v], k, features.sizes[v]) if k else cameras[v] for v, k in zip(view_ids, turns)]
    K = np.stack([c.intrinsic for c in cams])
    # Far from the world's origin, the origin moved to the reference camera (float64) first.
    E = recentred(np.stack([c.extrinsic for c in cams]), depth_range[1])
    stages = backend.infer_view(features.stages(view_ids, turns), K, E, depth_range[0], depth_range[1], ops,
                                timer=timer, workspace=workspace, with_probability=with_probability)
    if turns[0]:
        full = np.shape(stages[-1]["depth"])
        stages = [turned_back(stage, turns[0], full) for stage in stages]
    size = tuple(np.shape(stages[-1]["depth"]))
    backend.warm_up = size not in backend.sizes_run
    backend.sizes_run.add(size)
    return stages


def turned_back(stage: dict, k: int, full_size) -> dict:
    """A stage's maps (each (..., h, w)) computed for a reference turned ``k`` times, whose full
    resolution (stage 3's) is ``full_size`` (height, width, turned), in the reference's frame as
    stored: each stored sample takes the turned map's sample nearest its position. At full
    resolution that is the exact permutation; at 1/s of it (stages 1 and 2, samples at s times
    their index, ``UCSNET_SPEC.md``) the turned image's samples fall between the stored one's, so
    a map is on the stored grid within one full-resolution pixel (stage 1's first row or column
    on an axis the turn flips: three, the turned map having no sample nearer)."""
    out, samples = {}, {}
    for name, m in stage.items():
        m = np.asarray(m)
        shape = m.shape[-2:]
        if shape == tuple(full_size):  # full resolution: the turn undone (a permutation)
            out[name] = np.ascontiguousarray(np.rot90(m, k, axes=(-2, -1)))
            continue
        if shape not in samples:  # once per resolution, for all of the stage's maps
            samples[shape] = _turned_samples(*shape, k, full_size)
        rows, cols = samples[shape]
        out[name] = np.ascontiguousarray(m[..., rows, cols])
    return out


def _turned_samples(h_t, w_t, k, full_size):
    """For a (h_t, w_t) map of an image turned ``k`` times (full size ``full_size``, turned):
    per sample of the map turned back, the (row, column) of the turned map's nearest sample."""
    H_t, W_t = (int(x) for x in full_size)
    s_y, s_x = H_t / h_t, W_t / w_t
    H, W = (W_t, H_t) if k % 2 else (H_t, W_t)  # the stored full size
    h, w = (w_t, h_t) if k % 2 else (h_t, w_t)
    scale_y, scale_x = (s_x, s_y) if k % 2 else (s_y, s_x)
    v, u = np.mgrid[0:h, 0:w].astype(np.float64)
    v, u = v * scale_y, u * scale_x  # stored pixel coordinates of the stored grid's samples
    for _ in range(k % 4):  # a clockwise turn: pixel (u, v) of a W x H image to (H - 1 - v, u)
        u, v = H - 1 - v, u
        H, W = W, H
    rows = np.clip(np.floor(v / s_y + 0.5), 0, h_t - 1).astype(np.intp)
    cols = np.clip(np.floor(u / s_x + 0.5), 0, w_t - 1).astype(np.intp)
    return rows, cols
