"""What a scan must provide, whatever its format: the contract the runtime reads.

A scan format is a module of this package with a :class:`Scan` subclass and a ``detect(path)``
function, named by one line of the registry in ``formats/__init__.py``. The runtime never reads a
file of a scan itself; it asks the scan.

Convention: ``Camera.extrinsic`` (4, 4) maps world to camera; ``Camera.intrinsic`` (3, 3) belongs
to the image :meth:`Scan.image_path` names, pixel (0, 0) the centre of the top-left pixel, no
distortion (a format with distorted cameras undistorts first). Depth is the camera z-coordinate,
in the cameras' unit.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np


@dataclass(eq=False)
class Camera:
    """One view's camera and depth bounds.

    ``depth_min`` and ``depth_interval`` as the MVSNet cam files give them (the published rule
    turns them into a depth range: :meth:`UCSNetConfig.depth_range`); ``depth_num`` and
    ``depth_max`` only where the source states them.
    """

    extrinsic: np.ndarray
    intrinsic: np.ndarray
    depth_min: float
    depth_interval: float
    depth_num: int | None = None
    depth_max: float | None = None

    def __eq__(self, other):
        if not isinstance(other, Camera):
            return NotImplemented
        return (np.array_equal(self.extrinsic, other.extrinsic)
                and np.array_equal(self.intrinsic, other.intrinsic)
                and (self.depth_min, self.depth_interval, self.depth_num, self.depth_max)
                == (other.depth_min, other.depth_interval, other.depth_num, other.depth_max))


@dataclass
class Scan:
    """A scan: its views, their images and cameras, and per reference view its ranked sources.

    ``pairs``: ``[(ref_id, [(source_id, score), ...]), ...]``, one entry per reference view, the
    sources best first. ``view_ids``: every view some entry names. ``missing``: views whose image
    or camera cannot be had, with the error to report (only where the scan was opened leniently).
    Subclasses implement :meth:`camera` and :meth:`image_path`.
    """

    root: Path
    name: str
    pairs: list
    view_ids: list[int]
    missing: dict = field(default_factory=dict, repr=False, compare=False)
    #: Where the reference views and their sources are listed (named in messages).
    pairs_source: Path | None = field(default=None, repr=False, compare=False)

    def camera(self, view_id: int) -> Camera:
        raise NotImplementedError

    def image_path(self, view_id: int) -> Path:
        raise NotImplementedError

    def materialize(self, out_dir: Path) -> "Scan":
        """The scan as the runtime reads it. A format whose images must first be converted
        (undistorted, say) writes them under ``out_dir`` (a folder of the run's output that
        belongs to this scan) and returns the scan there; most formats return themselves."""
        return self

    def check_view(self, view_id: int) -> None:
        """Raise the recorded error of a view that cannot be read."""
        if view_id in self.missing:
            raise self.missing[view_id]


def select_sources(pairs_entry, n_views: int) -> tuple[int, list[int]]:
    """``(ref_id, source_ids)``: the first ``n_views - 1`` sources of one entry of ``Scan.pairs``.

    Where fewer are listed, all of them (the caller decides whether to report that).
    """
    if n_views < 1:
        raise ValueError(f"n_views must be >= 1, got {n_views}")
    ref, sources = pairs_entry
    return ref, [sid for sid, _ in sources[: n_views - 1]]

