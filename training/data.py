"""Training samples: generated scenes, scans in the published layout, or a DTU training tree.

A sample is a dict of numpy arrays: ``images`` (N, 3, H, W) float32 in [0, 1], reference first;
``intrinsics`` (N, 3, 3) and ``extrinsics`` (N, 4, 4) (world to camera) of those images;
``depth_gt`` (H, W) of the reference view; ``depth_min`` and ``depth_max`` (the published rule).
"""

from __future__ import annotations

import re
from pathlib import Path

import cv2
import numpy as np

from ucsnet_deploy.common.errors import ScanError, UcsError
from ucsnet_deploy.common.config import UCSNetConfig
from ucsnet_deploy.formats.images import load_image
from ucsnet_deploy.formats.mvsnet import read_cam, read_pair
from ucsnet_deploy.formats.pfm import read_pfm

from ucsnet_deploy.synth.seeds import WORLD_SEEDS

#: Views every generated world scene is rendered with (training pool and validation alike), and
#: every synth.scene training scene.
SCENE_VIEWS = 5


def check_scene_views(views: int, what: str = "a generated scene", scene_views: int = SCENE_VIEWS) -> None:
    """Refuse, before any scene is rendered, ``--views`` more than ``what`` has (or fewer than a
    reference and one source): sampling would fail once the scenes are rendered."""
    if not 2 <= views <= scene_views:
        raise UcsError(f"--views: {what} has {scene_views} views, so a sample has 2 to {scene_views} "
                       f"(reference included), got {views}")


def make_sample(images, K, E, depth_gt, depth_min, depth_interval):
    return {"images": np.ascontiguousarray(images, np.float32), "intrinsics": K.astype(np.float32),
            "extrinsics": E.astype(np.float32), "depth_gt": depth_gt.astype(np.float32),
            "depth_min": float(depth_min), "depth_max": float(UCSNetConfig().depth_max(depth_min, depth_interval))}


def scene_sample(scene, ref, srcs):
    """The sample of a rendered :class:`ucsnet_deploy.synth.scene.Scene` with reference ``ref``."""
    idx = [ref, *srcs]
    imgs = scene.images[idx].astype(np.float32).transpose(0, 3, 1, 2) / 255.0
    return make_sample(imgs, scene.intrinsics[idx], scene.extrinsics[idx], scene.depths[ref],
                   scene.depth_min[ref], scene.depth_interval[ref])


class SyntheticSource:
    """A pool of generated scenes; each sample a random reference view and random sources."""

    def __init__(self, seeds, views_per_scene=5, width=160, height=128, views=3, log=None):
        from ucsnet_deploy.synth.scene import render_scene

        check_scene_views(views, scene_views=views_per_scene)  # before the first scene is rendered
        self.views = views
        self.scenes = []
        for i, seed in enumerate(seeds):
            self.scenes.append(render_scene(int(seed), views=views_per_scene, width=width, height=height))
            if log and (i + 1) % 100 == 0:
                log(f"generated {i + 1}/{len(seeds)} training scenes")

    def scene_sample(self, scene, ref, srcs):
        return scene_sample(scene, ref, srcs)

    def sample(self, rng, batch):
        out = []
        for _ in range(batch):
            scene = self.scenes[rng.integers(len(self.scenes))]
            v = len(scene.images)
            ref = int(rng.integers(v))
            others = [i for i in range(v) if i != ref]
            srcs = list(rng.choice(others, size=self.views - 1, replace=False))
            out.append(self.scene_sample(scene, ref, srcs))
        return out

    def fixed_samples(self):
        """One deterministic sample per scene (reference 0, the next views as sources)."""
        return [self.scene_sample(s, 0, list(range(1, self.views))) for s in self.scenes]


def _worker_start() -> None:
    """A render worker leaves Ctrl-C to the training process, which stops it (WorldSource.close)."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _render_drawn(drawn, views: int, width: int, height: int):
    """``((scene, {ref: ranked sources}), digest)`` of a drawn scene ``(family or None, seed)``
    (None: a synth.scene ring of planes; the digest :func:`scene_digest`'s), or None where a view
    sees nothing. Top level: worker processes run it (the digest too, 65 ms at 640x480, off the
    training process where there are workers)."""
    from ucsnet_deploy.synth.scene import render_scene, view_pairs
    from ucsnet_deploy.synth.world import render_world

    family, seed = drawn
    try:
        if family is None:
            scene = render_scene(seed, views=views, width=width, height=height)
        else:
            scene = render_world(family, seed, views, width, height)
    except ValueError:  # a view that sees nothing
        return None
    return (scene, {ref: [s for s, _ in srcs] for ref, srcs in view_pairs(scene)}), scene_digest(scene)


class WorldSource:
    """Scenes of :mod:`ucsnet_deploy.synth.world` families rendered on the fly into a pool.

    The pool starts with ``pool`` scenes; each sample draws a scene from it and, with
    probability ``1 / reuse``, first replaces a random pool entry by a newly rendered scene, so
    that a scene is used about ``reuse`` times and training never sees a fixed set (rendering a
    5-view scene at 160x128 takes about 0.4 s against about 0.9 s for a training step). Sources
    are drawn from the reference's best-scored views (:func:`ucsnet_deploy.synth.scene.view_pairs`).
    ``legacy_fraction`` of the new scenes are :mod:`ucsnet_deploy.synth.scene` ring scenes of
    planes and boxes (what the demo renders). A batch holds samples with one view count
    (a stereo scene has 2 views).

    ``workers`` > 0: that many processes render (a GPU trains faster than one core renders):
    the first pool is the same scenes as without them; a replacement due while the workers are
    busy is not drawn, and one drawn enters the pool when it is ready (the training never waits
    for it), so the order of samples then depends on timing.

    :meth:`state` names the scenes in the pool (family and seed: each renders the same again), and
    ``restore`` (such names, :func:`restorable_pool`) renders that pool instead of drawing a new
    one, so that a resumed run samples what the run that was not stopped sampled.
    """

    def __init__(self, families, width=160, height=128, views=3, pool=48, reuse=4, seed=0,
                 legacy_fraction=0.1, scene_views=SCENE_VIEWS, log=None, workers=0, restore=None):
        check_scene_views(views, scene_views=scene_views)  # before the first scene is rendered
        self.families, self.width, self.height, self.views = tuple(families), width, height, views
        self.reuse, self.legacy_fraction, self.scene_views = reuse, legacy_fraction, scene_views
        self.rendered = 0
        self._executor, self._pending, self._workers = None, [], workers
        rng = np.random.default_rng([seed, 7])
        # The scenes, what each was drawn as ((family or None, seed)) and its digest (scene_digest).
        self.pool, self.keys, self.digests = [], [], []
        expected = [tuple(r)[2] if len(r) > 2 else None for r in restore or ()][:pool]
        restore = [(r[0], int(r[1])) for r in restore or ()][:pool]
        # How many of them rendered again, and how many of those not as they were (their digest).
        self.restored, self.changed = 0, 0
        if workers:
            import concurrent.futures
            import multiprocessing

            self._executor = concurrent.futures.ProcessPoolExecutor(
                workers, mp_context=multiprocessing.get_context("spawn"), initializer=_worker_start)
            try:
                todo = restore
                while len(self.pool) < pool:  # the same draws, in the same order, as one process makes
                    drawn = todo or [self._draw(rng) for _ in range(pool - len(self.pool))]
                    for key, scene in zip(drawn, self._executor.map(_render_drawn, drawn, *self._args(len(drawn)))):
                        self._add(key, scene)
                    if todo:
                        self._count_restored(restore, expected)
                        todo = []
                    if log:
                        log(f"rendered {len(self.pool)}/{pool} scenes of the pool")
                return
            except concurrent.futures.process.BrokenProcessPool as exc:
                import sys

                print(f"warning: a scene-rendering worker failed ({exc}); rendering in the training process",
                      file=sys.stderr)
                self.close()
                rng = np.random.default_rng([seed, 7])  # the same pool, drawn again from the start
                self.pool, self.keys, self.digests, self.rendered = [], [], [], 0
        # A restored scene that no longer renders (a view sees nothing: the generator changed) is
        # left out, and a new one drawn in its place.
        for i, key in enumerate(restore):
            self._add(key, _render_drawn(key, self.scene_views, self.width, self.height))
            if log and (i + 1) % 16 == 0:
                log(f"rendered {i + 1}/{len(restore)} scenes of the checkpoint's pool")
        self._count_restored(restore, expected)
        while len(self.pool) < pool:
            self._add(*self._render(rng))
            if log and len(self.pool) % 16 == 0:
                log(f"rendered {len(self.pool)}/{pool} scenes of the pool")

    def _count_restored(self, restore, expected) -> None:
        got = dict(zip(self.keys, self.digests))
        self.restored = sum(key in got for key in restore)
        self.changed = sum(key in got and d is not None and got[key] != d for key, d in zip(restore, expected))

    def _add(self, key, rendered) -> None:
        """A scene of :func:`_render_drawn` (None: none) added to the pool."""
        if rendered is not None:
            self.rendered += 1
            self.keys.append(key)
            self.pool.append(rendered[0])
            self.digests.append(rendered[1])

    def state(self) -> dict:
        """What :func:`restorable_pool` needs to render this pool again: each scene's family
        (None: a ring of planes) and seed, the size and views they were rendered with, and each
        one's :func:`scene_digest` (which tells a scene that renders otherwise since)."""
        return {"pool": [[family, seed] for family, seed in self.keys], "size": [self.width, self.height],
                "scene_views": self.scene_views, "digests": list(self.digests)}

    def _args(self, n):
        return [self.scene_views] * n, [self.width] * n, [self.height] * n

    def _draw(self, rng):
        """``(family or None, seed)`` of the next new scene."""
        seed = int(rng.integers(*WORLD_SEEDS))
        if rng.random() < self.legacy_fraction:
            return None, seed
        return self.families[int(rng.integers(len(self.families)))], seed

    def _render(self, rng):
        """``(key, rendered)`` of the next drawn scene that renders (:func:`_render_drawn`)."""
        while True:
            key = self._draw(rng)
            rendered = _render_drawn(key, self.scene_views, self.width, self.height)
            if rendered is not None:  # else a view sees nothing: draw another scene
                return key, rendered

    def _put(self, rng, key, rendered) -> None:
        """A scene of :func:`_render_drawn` in place of a random pool entry."""
        i = int(rng.integers(len(self.pool)))
        self.rendered += 1
        self.keys[i], (self.pool[i], self.digests[i]) = key, rendered

    def _replace(self, rng):
        """One pool entry replaced by a new scene (in a worker: the next one ready, if any)."""
        if self._executor is None:
            self._put(rng, *self._render(rng))
            return
        for f, key in [(f, key) for f, key in self._pending if f.done()]:
            self._pending.remove((f, key))
            try:
                scene = f.result()
            except Exception as exc:  # a worker died (killed, out of memory): render here from now on
                import sys

                print(f"warning: a scene-rendering worker failed ({type(exc).__name__}: {exc}); "
                      "rendering in the training process from now on", file=sys.stderr)
                self.close()
                self._put(rng, *self._render(rng))
                return
            if scene is not None:
                self._put(rng, key, scene)
        # A draw is queued only while the workers have room (two each): otherwise the pool keeps
        # its scenes a little longer rather than the queue growing without end.
        if len(self._pending) < 2 * self._workers:
            key = self._draw(rng)
            self._pending.append((self._executor.submit(_render_drawn, key, self.scene_views, self.width,
                                                        self.height), key))

    def close(self) -> None:
        """Stop the render workers (where there are any; a scene in hand is dropped); later
        replacements render here."""
        if self._executor is not None:
            processes = list(getattr(self._executor, "_processes", {}).values())
            self._executor.shutdown(wait=False, cancel_futures=True)
            for p in processes:  # a worker in the middle of a scene would finish it first
                if p.is_alive():
                    p.terminate()
            self._executor, self._pending = None, []

    def _sample_of(self, rng, scene, pairs):
        ref = int(rng.integers(len(scene.images)))
        best = pairs[ref][: self.views]
        n = min(self.views - 1, len(best))
        return scene_sample(scene, ref, [int(x) for x in rng.choice(best, size=n, replace=False)])

    def sample(self, rng, batch):
        out = []
        for _ in range(batch):
            if rng.random() < 1 / self.reuse:
                self._replace(rng)
            while True:
                scene, pairs = self.pool[int(rng.integers(len(self.pool)))]
                s = self._sample_of(rng, scene, pairs)
                if not out or len(s["images"]) == len(out[0]["images"]):
                    break
            out.append(s)
        return out


def scene_digest(scene) -> str:
    """A short digest of a rendered scene's images and depth maps: a pool record names each scene
    by its family and seed, and this says whether it rendered the same again."""
    import hashlib

    h = hashlib.sha256()
    for a in (scene.images, scene.depths):
        h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()[:16]


def restorable_pool(state, families, width: int, height: int, pool: int, legacy_fraction: float,
                    scene_views: int = SCENE_VIEWS):
    """``(keys, None)``: the scenes of a checkpoint's pool record (:meth:`WorldSource.state`),
    ``(family or None, seed, digest or None)``, that a run with these settings can render again
    and train on as the run that saved them did; or
    ``(None, why)`` where it cannot (no record, another size or views per scene, another pool
    count, scenes of families this run leaves out, ...), the pool then drawn afresh. ``why`` is
    one printable line whatever the record holds."""
    from ucsnet_deploy.common.fsutil import shown_names

    if state is None:
        return None, "it keeps no pool of scenes (written before ucs-train saved one, or not by --generator world)"
    keys = state.get("pool") if isinstance(state, dict) else None
    lo, hi = WORLD_SEEDS
    if not isinstance(keys, list) or not keys or not all(
            isinstance(k, (list, tuple)) and len(k) == 2 and (k[0] is None or type(k[0]) is str)
            and type(k[1]) is int and lo <= k[1] < hi for k in keys):
        return None, "its pool record is not a list of [family or null, seed] entries"
    size, views = state.get("size"), state.get("scene_views")
    if not (isinstance(size, list) and len(size) == 2 and all(type(x) is int for x in size) and type(views) is int):
        return None, "its pool record's size or views per scene are not whole numbers"
    if size != [width, height] or views != scene_views:
        return None, (f"its pool was rendered at {size[0]}x{size[1]} with {views} views a scene, this run "
                      f"renders {width}x{height} with {scene_views}")
    if len(keys) != pool:
        return None, f"its pool holds {len(keys)} scenes, --pool {pool}"
    other = sorted({k[0] for k in keys if k[0] is not None and k[0] not in families})
    if other:
        return None, f"its pool holds scenes of {shown_names(other)}, which this run does not train on (--families)"
    if legacy_fraction == 0 and any(k[0] is None for k in keys):
        return None, "its pool holds ring scenes of planes, which --legacy-fraction 0 leaves out"
    digests = state.get("digests")
    if digests is None:
        digests = [None] * len(keys)
    elif not (isinstance(digests, list) and len(digests) == len(keys) and all(type(d) is str for d in digests)):
        return None, "its pool record's digests are not one string per scene"
    return [(k[0], k[1], d) for k, d in zip(keys, digests)], None


def world_validation_samples(families, seeds, width, height, views=3, parallax=False):
    """One deterministic sample per (family, seed): reference 0 and its best-scored sources; with
    ``parallax``, each also carries ``parallax_2pct`` (:func:`parallax_2pct`)."""
    from ucsnet_deploy.synth.scene import view_pairs
    from ucsnet_deploy.synth.world import render_world

    out = []
    for family in families:
        for seed in seeds:
            scene = render_world(family, int(seed), SCENE_VIEWS, width, height)
            srcs = [s for s, _ in dict(view_pairs(scene))[0]][: views - 1]
            out.append(scene_sample(scene, 0, srcs))
            if parallax:
                out[-1]["parallax_2pct"] = parallax_2pct(scene, 0, srcs)
    return out


def parallax_2pct(scene, ref, srcs) -> np.ndarray:
    """:func:`ucsnet_deploy.runtime.depth_scores.parallax_2pct` of view ``ref`` of a rendered
    scene, with ``srcs`` as its sources."""
    from ucsnet_deploy.runtime.depth_scores import parallax_2pct as parallax

    return parallax(scene.intrinsics[ref], scene.extrinsics[ref], scene.depths[ref],
                    [(scene.intrinsics[s], scene.extrinsics[s], scene.depths[s]) for s in srcs])


class DtuSource:
    """The DTU training tree in the published layout.

    ``Cameras/train/{id:08d}_cam.txt`` (intrinsics at a quarter of the 640x512 images, as
    published: scaled by 4 here), ``Cameras/pair.txt``,
    ``Rectified/scan{N}_train/rect_{id+1:03d}_{light}_r5000.png`` and
    ``Depths/scan{N}_train/depth_map_{id:04d}.pfm``. Every file a sample can need is checked
    when the source is opened, so a missing one stops training before it starts.
    """

    def __init__(self, root, scans=None, views=3, light=3):
        root = Path(root)
        self.root, self.views, self.light = root, views, light
        for sub in ("Cameras", "Rectified", "Depths"):
            if not (root / sub).is_dir():
                raise ScanError(f"{root / sub}: missing; a DTU training tree has Cameras/, Rectified/ and Depths/")
        self.pairs = read_pair(root / "Cameras" / "pair.txt")
        if self.pairs:
            ref, fewest = min(((r, len(srcs)) for r, srcs in self.pairs), key=lambda x: x[1])
            if not 2 <= views <= fewest + 1:
                raise UcsError(f"--views: {root / 'Cameras' / 'pair.txt'} gives view {ref} {fewest} source(s), so a "
                               f"sample has 2 to {fewest + 1} views (reference included), got {views}")
        if scans is None:
            scans = sorted(int(m.group(1)) for p in (root / "Rectified").iterdir()
                           if (m := re.fullmatch(r"scan(\d+)_train", p.name)))
        if not scans:
            raise ScanError(f"{root / 'Rectified'}: no scan*_train folders")
        self.scans = list(scans)
        self.cams = {}
        vids = sorted({v for ref, srcs in self.pairs for v in [ref, *[s for s, _ in srcs]]})
        for vid in vids:
            self.cams[vid] = read_cam(root / "Cameras" / "train" / f"{vid:08d}_cam.txt")
        for scan in self.scans:
            for vid in vids:
                for p in (self._image(scan, vid), self._depth(scan, vid)):
                    if not p.is_file():
                        raise ScanError(f"{p}: missing (scan {scan}, view {vid})")

    def _image(self, scan, vid):
        return self.root / "Rectified" / f"scan{scan}_train" / f"rect_{vid + 1:03d}_{self.light}_r5000.png"

    def _depth(self, scan, vid):
        return self.root / "Depths" / f"scan{scan}_train" / f"depth_map_{vid:04d}.pfm"

    def sample(self, rng, batch):
        out = []
        for _ in range(batch):
            scan = self.scans[rng.integers(len(self.scans))]
            ref, srcs = self.pairs[rng.integers(len(self.pairs))]
            idx = [ref, *[s for s, _ in srcs[: self.views - 1]]]
            imgs = np.stack([load_image(self._image(scan, v)) for v in idx]).transpose(0, 3, 1, 2)
            h, w = imgs.shape[-2:]
            K = np.stack([self.cams[v].intrinsic for v in idx]).copy()
            K[:, :2] *= 4.0
            E = np.stack([self.cams[v].extrinsic for v in idx])
            gt = read_pfm(self._depth(scan, ref))
            if gt.shape != (h, w):
                gt = cv2.resize(gt, (w, h), interpolation=cv2.INTER_NEAREST)
            c = self.cams[ref]
            out.append(make_sample(imgs, K, E, gt, c.depth_min, c.depth_interval))
        return out
