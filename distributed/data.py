"""Depth maps in a Ray Data pipeline: :class:`DepthPredictor`, a callable class for ``map_batches``.

For the README (Ray Data users; needs ``pip install 'ucsnet-deploy[distributed]' 'ray[data]'``)::

    import ray
    from ucsnet_deploy.distributed.data import DepthPredictor, scan_rows

    rows = scan_rows("scans/scan9", "export", views=5)   # one row per reference view
    maps = ray.data.from_items(rows).map_batches(
        DepthPredictor, fn_constructor_kwargs={"export_dir": "export", "threads": 2},
        batch_size=4, compute=ray.data.ActorPoolStrategy(size=2), num_cpus=2)  # 2 actors of 2 cores
    for row in maps.iter_rows():
        row["scan"], row["id"], row["depth"].shape        # (H, W) float32, stage 3

Each actor opens the export once, in ``__init__``; ``__call__`` takes a batch of views and returns
their maps. Any rows will do that have the four input columns below: :func:`scan_rows` makes them
from a scan on disk as ``ucs-run`` reads it, but they may come from anywhere (a Parquet table of
captures, another stage of the pipeline).

*Convention* (as :mod:`ucsnet_deploy.api`): per row, ``images`` (N, H, W, 3) RGB, float32 in
[0, 1] or uint8, the reference view first; ``intrinsics`` (N, 3, 3) of those images, pixel (0, 0)
the centre of the top-left pixel; ``extrinsics`` (N, 4, 4) or (N, 3, 4) world to camera;
``depth_range`` (2,) ``d_min, d_max`` in the cameras' unit. Images are resized by the published rule (to at most
``max_size`` and to multiples of the export's size multiple); out come ``depth``, ``confidence``,
``interval`` (h, w) float32 of the processed image and ``intrinsic`` (3, 3), that image's camera,
and ``source_turns`` (N - 1,) and ``reference_turns`` (), the quarter turns the views ran at
(``turn_sources``, as ``ucs-run --turn-sources``: views rolled against each other turned to one
roll, the maps in the reference's frame as given). The input columns are dropped; every other
column (an id, a scan name) passes through.
"""

from __future__ import annotations

import numpy as np

from ucsnet_deploy.common.errors import ArrayError, UcsError

#: The columns every row must have (see the module's convention).
INPUT_COLUMNS = ("images", "intrinsics", "extrinsics", "depth_range")
OUTPUT_COLUMNS = ("depth", "confidence", "interval", "intrinsic", "source_turns", "reference_turns")


def _column(values: list) -> np.ndarray:
    """One output column: stacked where the rows' maps are one size, else an object array."""
    if len({v.shape for v in values}) == 1:
        return np.stack(values)
    column = np.empty(len(values), object)
    column[:] = values
    return column


class DepthPredictor:
    """``ray.data.Dataset.map_batches(DepthPredictor, fn_constructor_kwargs={"export_dir": ...})``:
    the export opened once per actor, a batch of views per call (see the module docstring)."""

    def __init__(self, export_dir, backend: str = "onnxruntime", threads: int | None = None,
                 precision: str = "fp32", ops: str = "fast", max_size=(1600, 1184), turn_sources: str = "auto"):
        from ucsnet_deploy import api

        self.model = api.open_export(export_dir, backend=backend, threads=threads, precision=precision, ops=ops)
        self.max_size = tuple(int(v) for v in max_size)
        self.turn_sources = api._checked_turn_sources(turn_sources)

    def __call__(self, batch: dict) -> dict:
        missing = [c for c in INPUT_COLUMNS if c not in batch]
        if missing:
            raise UcsError(f"DepthPredictor: the batch has no column {', '.join(missing)} (it has "
                           f"{', '.join(batch) or 'none'}); each row needs {', '.join(INPUT_COLUMNS)}")
        out = {c: [] for c in OUTPUT_COLUMNS}
        passed = {k: v for k, v in batch.items() if k not in INPUT_COLUMNS}
        for j, (images, K, E, depth_range) in enumerate(zip(*(batch[c] for c in INPUT_COLUMNS))):
            try:
                result = self.model.infer(images, K, E, depth_range, self.max_size, self.turn_sources)
            except ArrayError as e:
                row = ", ".join(f"{k} {v[j]}" for k, v in passed.items() if np.ndim(v[j]) == 0)
                raise ArrayError(f"DepthPredictor: row {j} of the batch ({row or 'no other columns'}): {e}") from None
            for c, value in zip(OUTPUT_COLUMNS, (result.depth, result.confidence, result.interval,
                                                 result.camera.intrinsic)):
                out[c].append(np.asarray(value, np.float32))
            out["source_turns"].append(np.asarray(result.source_turns, np.int64))
            out["reference_turns"].append(np.asarray(result.reference_turns, np.int64))
        return {**passed, **{c: _column(v) for c, v in out.items()}}


def scan_rows(scan, export_dir, views: int = 5, max_size=(1600, 1184), use_depth_max: bool = False) -> list[dict]:
    """One row per reference view of ``scan`` (a path or an opened scan), as ``ucs-run`` reads it:
    its images resized by the published rule, their cameras, the depth range by the export's rule
    (the configuration read from ``export_dir``'s manifest). Columns: ``scan``, ``id`` and the
    inputs of :class:`DepthPredictor`."""
    from ucsnet_deploy.backends.export_dir import read_export
    from ucsnet_deploy.formats import Scan, open_scan, select_sources
    from ucsnet_deploy.runtime.pipeline import check_one_batch, load_view_input

    config = read_export(export_dir).config
    scan = scan if isinstance(scan, Scan) else open_scan(scan)
    loaded, rows = {}, []
    for entry in scan.pairs:
        ref, sources = select_sources(entry, views)
        ids = [ref, *sources]
        for vid in ids:
            if vid not in loaded:
                loaded[vid] = load_view_input(scan, vid, max_size, config)
        check_one_batch([loaded[v] for v in ids], ("a row holds a reference's views as one (N, H, W, 3) array, of "
                                                  "one size: run views of several sizes with ucs-run (or ucs-run "
                                                  "--ray), which takes each view at its own size",))
        cams = [loaded[v].camera for v in ids]
        rows.append({"scan": scan.name, "id": int(ref),
                     "images": np.stack([loaded[v].image for v in ids]).astype(np.float32),
                     "intrinsics": np.stack([c.intrinsic for c in cams]).astype(np.float64),
                     "extrinsics": np.stack([c.extrinsic for c in cams]).astype(np.float64),
                     "depth_range": np.asarray(config.depth_range(cams[0], use_depth_max), np.float64)})
    return rows
