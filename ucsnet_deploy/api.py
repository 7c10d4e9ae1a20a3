"""The Python API: open an export, run a scan or one view, get arrays. Never imports torch.

    from ucsnet_deploy import api

    model = api.open_export("export", threads=2)              # backend "auto", as ucs-run
    result = model.infer_view("scan", ref=0, views=5)        # in memory, nothing written
    result.depth, result.confidence, result.interval          # (H, W) float32, stage 3
    result.stages[0]["depth"]                                 # stage 1, (H/4, W/4)
    reports = model.run("scan", out="out", fuse=True)         # what ucs-run writes, per scan

Convention: as ``ucs-run``: images RGB float32 in [0, 1] (H, W, 3) (or uint8); intrinsics (3, 3)
of the image given; extrinsics (4, 4) or (3, 4) world to camera; depth in the cameras' unit.
Images are resized by the published rule (to at most ``max_size`` and to multiples of the
export's size multiple) and the results are at the processed size, whose camera
:attr:`ViewResult.camera` gives.

Errors: every argument is checked where it comes in, before any work (a call refused for an
argument opens, reads, runs and writes nothing), and every refusal is a
:class:`~ucsnet_deploy.common.errors.UcsError` (``api.UcsError``), so ``except UcsError`` catches
whatever a caller can get wrong. An argument's error starts with its keyword (``views: ...``,
``extrinsics[2]: ...``, ``fusion.min_consistent: ...``) and says what was given and what is
expected; no message names a ``ucs-run`` flag (``--threads``) where the API's keyword is meant.

- :class:`ArrayError` (also a ``ValueError``): an array-ish argument -- ``images``,
  ``intrinsics``, ``extrinsics``, ``depth_range``, ``max_size`` -- that breaks the convention.
- :class:`ArgumentError` (also a ``ValueError``): any other argument with a value out of its range
  (``views=1``, ``threads=0``, ``ops="bogus"``, a ``ref`` that is not a reference view).
- :class:`ArgumentTypeError` (an :class:`ArgumentError`, also a ``TypeError``): an argument of
  the wrong type (``views="3"``, ``threads=1.5``, ``keep_buffers="no"``, a bool for an int), and
  a keyword :meth:`Model.run` does not take.
- What ``ucs-run`` refuses of the files (a scan, an export, an output folder) raises its own
  ``UcsError`` as there (:class:`~ucsnet_deploy.common.errors.ScanError`,
  :class:`~ucsnet_deploy.common.errors.ExportDirError`), worded with the API's keywords.
"""

from __future__ import annotations

import dataclasses
import functools
import numbers
import os

import numpy as np

from ucsnet_deploy.backends import BACKENDS, BackendOptions, backend_class, open_backend
from ucsnet_deploy.backends.args import PRECISIONS
from ucsnet_deploy.backends.base import MAX_THREADS
from ucsnet_deploy.common.errors import ArrayError, ScanError, UcsError
from ucsnet_deploy.formats import Camera, Scan, open_scan, select_sources
from ucsnet_deploy.formats.base import check_geometry, check_principal_point, check_view
from ucsnet_deploy.formats.images import DEFAULT_MAX_PIXELS, DEFAULT_MAX_SIZE, max_size_refusal, resize_for_network
from ucsnet_deploy.runtime.pipeline import (OPS, ScanFeatures, Timer, ViewInput, Workspace, check_one_batch, get_ops,
                                            load_view_input, prepare_for_size, resized_as_turned, run_view)
from ucsnet_deploy.runtime.turns import TURN_SOURCES, fitting_box, turned_size, view_turns

__all__ = ["ArgumentError", "ArgumentTypeError", "ArrayError", "Model", "UcsError", "ViewResult", "open_export",
           "open_scan"]



class ArgumentError(UcsError, ValueError):
    """An argument of the Python API (other than an array: :class:`ArrayError`) with a value it
    does not take; the message starts with the argument's keyword and says what it expects."""


class ArgumentTypeError(ArgumentError, TypeError):
    """An argument of the Python API of the wrong type (a str or a float for an int, a bool for a
    count), or a keyword :meth:`Model.run` does not take."""


@dataclasses.dataclass
class ViewResult:
    """One reference view's maps: ``stages[s]`` holds depth, confidence, interval of stage ``s``."""

    stages: list
    #: The reference camera of the processed image (the maps' resolution).
    camera: Camera
    view_ids: list
    latency_ms: dict
    #: Per source (``view_ids[1:]``) the quarter turns it ran at (``turn_sources``); all 0 where
    #: none was turned.
    source_turns: list = dataclasses.field(default_factory=list)
    #: The quarter turns the reference ran at (where most of its views are rolled against it);
    #: the maps are in its frame as given either way.
    reference_turns: int = 0

    @property
    def depth(self) -> np.ndarray:
        return self.stages[-1]["depth"]

    @property
    def confidence(self) -> np.ndarray:
        return self.stages[-1]["confidence"]

    @property
    def interval(self) -> np.ndarray:
        return self.stages[-1]["interval"]


# --- Arguments: each checked where it comes in, refused naming its keyword (see the module). ---


def _shown(value) -> str:
    """``value`` as a message shows what was given: its repr (shortened) and its type."""
    text = repr(value)
    if len(text) > 80:
        text = text[:77] + "..."
    return f"{text} ({type(value).__name__})"


def _is_int(value) -> bool:
    """An integer (Python's or numpy's), not a bool (True is no count of views)."""
    return isinstance(value, numbers.Integral) and not isinstance(value, (bool, np.bool_))


def _checked_int(value, name: str, what: str, minimum: int | None = None, maximum: int | None = None,
                 none: str | None = None) -> int | None:
    """``value`` as an int within [minimum, maximum]; None allowed where ``none`` says what it means."""
    bounds = (f" from {minimum} to {maximum}" if minimum is not None and maximum is not None
              else f" of at least {minimum}" if minimum is not None else "")
    expected = f"an int{bounds} ({what})" + (f", or None ({none})" if none else "")
    if value is None and none:
        return None
    if not _is_int(value):
        raise ArgumentTypeError(f"{name}: expected {expected}, got {_shown(value)}")
    value = int(value)
    if (minimum is not None and value < minimum) or (maximum is not None and value > maximum):
        raise ArgumentError(f"{name}: expected {expected}, got {value}")
    return value


def _checked_bool(value, name: str, none: str | None = None) -> bool | None:
    """``value`` as a bool (True or False, not a truthy string); None allowed where ``none`` says
    what it means."""
    if value is None and none:
        return None
    if not isinstance(value, (bool, np.bool_)):
        also = f", or None ({none})" if none else ""
        raise ArgumentTypeError(f"{name}: expected True or False{also}, got {_shown(value)}")
    return bool(value)


def _checked_choice(value, name: str, choices, what: str) -> str:
    listed = ", ".join(repr(c) for c in choices)
    if not isinstance(value, str):
        raise ArgumentTypeError(f"{name}: expected one of {listed} ({what}), got {_shown(value)}")
    if value not in choices:
        raise ArgumentError(f"{name}: expected one of {listed} ({what}), got {value!r}")
    return value


def _checked_turn_sources(value) -> str:
    return _checked_choice(value, "turn_sources", TURN_SOURCES, "sources turned to the reference's roll, or not")


def _checked_path(value, name: str, what: str):
    if not isinstance(value, (str, os.PathLike)):
        raise ArgumentTypeError(f"{name}: expected a path, a str or os.PathLike ({what}), got {_shown(value)}")
    return value


def _checked_views(views) -> int:
    return _checked_int(views, "views", "views per reference view: the reference and at least one source",
                        minimum=2)


def _checked_max_pixels(max_pixels) -> int | None:
    return _checked_int(max_pixels, "max_pixels", "images with more pixels are refused before decoding",
                        minimum=1, none="no limit")


def _checked_max_size(max_size, multiple: int) -> tuple[int, int]:
    """``max_size`` as ``(width, height)``: two ints, each at least the export's size ``multiple``
    (:func:`~ucsnet_deploy.formats.images.max_size_refusal`, the rule ``ucs-run --max-size``
    follows too), refused here, before any image is read."""
    expected = f"(width, height), two ints of at least {multiple} (the export's size multiple)"
    try:
        pair = tuple(max_size) if not isinstance(max_size, (str, bytes, dict)) else None
    except TypeError:
        pair = None
    if pair is None or len(pair) != 2:
        raise ArrayError(f"max_size: expected {expected}, got {_shown(max_size)}")
    for side, value in zip(("width", "height"), pair):
        if not _is_int(value):
            raise ArrayError(f"max_size: expected {expected}, got {_shown(max_size)}: the {side} is {_shown(value)}")
    width, height = int(pair[0]), int(pair[1])
    why = max_size_refusal(width, height, multiple)
    if why:
        raise ArrayError(f"max_size: expected (width, height), two ints of at least {multiple}, got "
                         f"{(width, height)}: {why}")  # why says what the multiple is
    return width, height


def _checked_providers(providers) -> tuple[str, ...] | None:
    """``providers`` as the backend takes them: one name (a str) or a list or tuple of names, in
    order; None (or an empty list) for the backend's own."""
    expected = ("onnxruntime execution providers: a name such as 'CPUExecutionProvider', or a list or tuple of "
                "names in order, or None (the backend's own)")
    if providers is None:
        return None
    if isinstance(providers, str):
        providers = (providers,)
    if not isinstance(providers, (list, tuple)):
        raise ArgumentTypeError(f"providers: expected {expected}, got {_shown(providers)}")
    for i, name in enumerate(providers):
        if not isinstance(name, str) or not name:
            raise ArgumentTypeError(f"providers[{i}]: expected {expected}, got {_shown(name)}")
    return tuple(providers) or None


def _checked_fusion(fusion, settings_type):
    """``fusion`` a :class:`~ucsnet_deploy.runtime.fusion.FusionSettings` with the values
    ``ucs-run``'s ``--fuse-*`` options take (its :meth:`check`; named by field: ``fusion.min_consistent``)."""
    from ucsnet_deploy.runtime.fusion import FusionSettingError

    if not isinstance(fusion, settings_type):
        raise ArgumentTypeError(f"fusion: expected a ucsnet_deploy.runtime.fusion.FusionSettings "
                                f"(FusionSettings(min_consistent=3), say), got {_shown(fusion)}")
    try:
        fusion.check()
    except FusionSettingError as e:
        kind, got = (ArgumentTypeError, _shown(e.value)) if e.wrong_type else (ArgumentError, repr(e.value))
        raise kind(f"fusion.{e.field}: expected {e.expected}, got {got}") from None


def _checked_run_options(options: dict, run_options, ops: str, multiple: int) -> dict:
    """:meth:`Model.run`'s keyword options as ``RunOptions`` fields, each checked as ``ucs-run``
    checks its flag (and the types a flag cannot get wrong); ``max_size`` becomes max_width and
    max_height; ``ops`` and ``progress`` default to the model's ops and False."""
    from ucsnet_deploy.runtime.fusion import FusionSettings

    fields = [f.name for f in dataclasses.fields(run_options)]
    unknown = [k for k in options if k not in fields and k != "max_size"]
    if unknown:
        raise ArgumentTypeError(f"run: no option {', '.join(unknown)}; expected keywords among {', '.join(fields)} "
                                "and max_size (the fields of ucsnet_deploy.runtime.run.RunOptions)")
    options = dict(options)
    if "max_size" in options:
        both = [k for k in ("max_width", "max_height") if k in options]
        if both:
            raise ArgumentTypeError(f"run: max_size and {' and '.join(both)} both given; give max_size=(width, "
                                    "height), or max_width and max_height")
        options["max_width"], options["max_height"] = _checked_max_size(options.pop("max_size"), multiple)
    options.setdefault("ops", ops)
    options.setdefault("progress", False)
    if "views" in options:
        options["views"] = _checked_views(options["views"])
    for side in ("max_width", "max_height"):
        if side in options:
            value = options[side] = _checked_int(options[side], side, f"the largest processed image's {side[4:]}")
            why = max_size_refusal(*((value, multiple) if side == "max_width" else (multiple, value)), multiple)
            if why:
                raise ArgumentError(f"{side}: expected an int of at least {multiple}, got {value}: {why}")
    for flag in ("use_depth_max", "overwrite", "keep_going", "fuse", "progress", "colmap_output"):
        if flag in options:
            options[flag] = _checked_bool(options[flag], flag)
    options["ops"] = _checked_choice(options["ops"], "ops", OPS, "custom-operator implementations")
    if "turn_sources" in options:
        options["turn_sources"] = _checked_turn_sources(options["turn_sources"])
    if "max_pixels" in options:
        options["max_pixels"] = _checked_max_pixels(options["max_pixels"])
    if "fusion" in options:
        _checked_fusion(options["fusion"], FusionSettings)
    return options


def _keyword(option) -> str:
    """An option a message names (:class:`~ucsnet_deploy.common.options.Option`) as the API's
    keyword: with the value where the message shows one (``threads=0``, ``precision='bf16'``,
    ``keep_buffers=False``), else the keyword alone (``out``, ``providers``)."""
    return f"{option.name}={option.value!r}" if option.shown else option.name


def _in_keywords(function):
    """``function`` with the :class:`UcsError` it raises saying the options it names as the API's
    keywords (the code underneath is ``ucs-run``'s, whose messages say its flags)."""

    @functools.wraps(function)
    def wrapper(*args, **kwargs):
        try:
            return function(*args, **kwargs)
        except UcsError as exc:
            reworded = exc.reworded(_keyword)
            if reworded is exc:
                raise
            raise reworded from None

    return wrapper


class Model:
    """An export opened in one backend (see :func:`open_export`)."""

    def __init__(self, backend, ops: str = "fast"):
        ops = _checked_choice(ops, "ops", OPS, "custom-operator implementations")
        self.backend = backend
        #: The name of the custom-operator implementation (``ops`` of :func:`open_export`); what
        #: :meth:`run` runs too unless given another.
        self.ops_name = ops
        self.ops = get_ops(ops)
        self._workspace = Workspace()
        if ops == "fast":
            from ucsnet_deploy.custom_ops.fast import set_threads

            set_threads(backend.threads)

    @property
    def config(self):
        """The export's configuration (planes, lambda, scales, depth rule), from its manifest."""
        return self.backend.config

    def _infer(self, images: dict, cameras: dict, ids, depth_range, turn_sources: str, inputs=None) -> ViewResult:
        timer = Timer()
        # The portable graph runs one batch of one size: only turns that keep it so.
        sizes = [images[v].shape[:2] for v in ids] if self.backend.end_to_end else None
        turns = view_turns([cameras[v].extrinsic for v in ids], turn_sources, sizes)
        if sizes is not None and inputs is not None:  # one batch of one size (named as this API's keyword)
            check_one_batch([inputs[vid] for vid in ids], turns=turns)
        if inputs is not None:  # a view run turned: its camera as the published rule resizes it turned
            cameras = {**cameras, **{v: resized_as_turned(inputs[v], k).camera for v, k in zip(ids, turns) if k}}
        with ScanFeatures(self.backend, self.ops) as features:
            for vid, k in zip(ids, turns):
                # views may be of several sizes: each readied once
                prepare_for_size(self.backend, self.ops, self._workspace, turned_size(images[vid].shape[:2], k))
                features.add(vid, images[vid], (k,))
            stages = run_view(self.backend, self.ops, features, ids, cameras, depth_range, timer,
                              workspace=self._workspace, turns=turns)
        return ViewResult(stages, cameras[ids[0]], list(ids), dict(timer.ms), turns[1:], turns[0])

    def infer(self, images, intrinsics, extrinsics, depth_range, max_size=DEFAULT_MAX_SIZE,
              turn_sources: str = "auto") -> ViewResult:
        """Arrays in, maps out: ``images`` (N, H, W, 3) RGB, float32 in [0, 1] or uint8, reference
        first; ``intrinsics`` (N, 3, 3) of those images; ``extrinsics`` (N, 4, 4) or (N, 3, 4),
        world to camera; ``depth_range`` (d_min, d_max); ``max_size`` (width, height), positive
        ints, each at least the export's size multiple; ``turn_sources`` as ``ucs-run
        --turn-sources`` (``"auto"``: a source rolled a quarter or half turn against the reference
        runs turned back). Arrays that break this convention, or cameras that ``ucs-run`` would
        refuse in a file, raise :class:`ArrayError` naming the argument and the view."""
        max_width, max_height = _checked_max_size(max_size, self.config.size_multiple)
        turn_sources = _checked_turn_sources(turn_sources)
        images = _checked_images(images)
        n = len(images)
        intrinsics = _checked_matrices(intrinsics, "intrinsics", n, ((3, 3),))
        extrinsics = _checked_matrices(extrinsics, "extrinsics", n, ((4, 4), (3, 4)))
        d_min, d_max = _checked_range(depth_range)
        # The cameras state the range as the published rule would read it back: d_min and the
        # DEPTH_INTERVAL that gives d_max (as a cam file written from them would).
        interval = self.config.depth_interval(d_min, d_max)
        try:
            cams = [Camera(E, K, d_min, interval, depth_max=d_max, depth_source="depth_range")
                    for K, E in zip(intrinsics, extrinsics)]
            for i, cam in enumerate(cams):
                check_geometry(cam.extrinsic, cam.intrinsic, f"extrinsics[{i}]", f"intrinsics[{i}]")
                check_principal_point(cam.intrinsic, (images.shape[2], images.shape[1]), f"images[{i}]",
                                      f"intrinsics[{i}]")
            check_view(cams[0], 0, list(enumerate(cams))[1:], (d_min, d_max), "as given",
                       lambda i: f"extrinsics[{i}]")
        except ScanError as e:
            raise ArrayError(e.phrased(_keyword)) from None
        resized = {}
        for i, (img, cam) in enumerate(zip(images, cams)):
            try:
                image, K = resize_for_network(img, cam.intrinsic, max_width, max_height, self.config.size_multiple)
            except ScanError as e:
                raise ArrayError(f"images[{i}]: {e}") from None
            resized[i] = ViewInput(image, dataclasses.replace(cam, intrinsic=K), f"images[{i}]",
                                   (images.shape[2], images.shape[1]))
        return self._infer({i: v.image for i, v in resized.items()}, {i: v.camera for i, v in resized.items()},
                           list(range(n)), (d_min, d_max), turn_sources, resized)

    @_in_keywords
    def infer_view(self, scan, ref: int, views: int = 5, max_size=DEFAULT_MAX_SIZE,
                   use_depth_max: bool = False, max_pixels: int | None = DEFAULT_MAX_PIXELS,
                   turn_sources: str = "auto") -> ViewResult:
        """Reference view ``ref`` of ``scan`` (a path or an opened :class:`Scan`) with its best
        ``views - 1`` sources (``views``: an int, at least 2), in memory; ``max_size``, the
        depth rule (``use_depth_max``), ``max_pixels`` and ``turn_sources`` as :meth:`run`'s
        options."""
        if not isinstance(scan, (Scan, str, os.PathLike)):
            raise ArgumentTypeError(f"scan: expected a scan folder (a str or os.PathLike) or a Scan of "
                                    f"ucsnet_deploy.formats.open_scan, got {_shown(scan)}")
        ref = _checked_int(ref, "ref", "a view id")
        views = _checked_views(views)
        max_size = _checked_max_size(max_size, self.config.size_multiple)
        use_depth_max = _checked_bool(use_depth_max, "use_depth_max")
        max_pixels = _checked_max_pixels(max_pixels)
        turn_sources = _checked_turn_sources(turn_sources)
        scan = scan if isinstance(scan, Scan) else open_scan(scan)
        entry = next((e for e in scan.pairs if e[0] == ref), None)
        if entry is None:
            refs = [e[0] for e in scan.pairs]
            listed = ", ".join(map(str, refs[:10])) + (f" and {len(refs) - 10} more" if len(refs) > 10 else "")
            raise ArgumentError(f"ref: view {ref} is not a reference view of {scan.root} (expected one of "
                                f"{listed or 'none: it lists no reference view'})")
        ref, sources = select_sources(entry, views)
        ids = [ref, *sources]
        planned = [0] * len(ids)
        if not self.backend.end_to_end:  # a view run turned a quarter fits the box turned (as ucs-run)
            try:
                planned = view_turns([scan.camera(v).extrinsic for v in ids], turn_sources)
            except UcsError:  # said as the view is loaded
                pass
        inputs = {vid: load_view_input(scan, vid, fitting_box(max_size, [k]), self.config, max_pixels)
                  for vid, k in zip(ids, planned)}
        cams = {vid: v.camera for vid, v in inputs.items()}
        return self._infer({vid: v.image for vid, v in inputs.items()}, cams, ids,
                           self.config.depth_range(cams[ref], use_depth_max), turn_sources, inputs)

    @_in_keywords
    def run(self, path, out, **options) -> list[dict]:
        """``ucs-run PATH --out OUT`` with this model: ``path`` and ``out`` a str or os.PathLike;
        ``options`` are :class:`~ucsnet_deploy.runtime.run.RunOptions` fields (views, max_width,
        max_height, use_depth_max, overwrite, keep_going, fuse, fusion, ops, progress, max_pixels,
        colmap_output, turn_sources), or ``max_size=(width, height)`` for max_width and max_height. ``ops``
        defaults to this model's, ``progress`` (a bar on stderr) to False. Returns the reports.
        An option of the wrong type or value, or one ``RunOptions`` has not, is refused before
        anything is read or written; what ``ucs-run`` refuses before it starts (an output
        overlapping a scan or the export, a folder that is not a run's, a fusion no view has the
        sources for) raises its :class:`~ucsnet_deploy.common.errors.UcsError` here too."""
        from ucsnet_deploy.runtime.run import RunOptions, open_scans, run_opened

        _checked_path(path, "path", "a scan, a root of scans or a COLMAP workspace")
        _checked_path(out, "out", "the output root: results go to out/<scan name>/")
        opts = RunOptions(**_checked_run_options(options, RunOptions, self.ops_name, self.config.size_multiple))
        scans, unopened = open_scans(path, opts, out, self.backend.export.export_dir)
        return run_opened(scans, unopened, self.backend, out, opts, command_line=["ucsnet_deploy.api"],
                          log=lambda m: None)


#: Float images may leave [0, 1] by this much (a cubic or Lanczos resize overshoots at edges);
#: farther out they are taken for another scale (0-255) and refused.
IMAGE_RANGE_SLACK = 0.25


def _as_array(values, name: str, expected: str) -> np.ndarray:
    """``values`` as one real-valued numpy array (lists, tuples, CPU tensors, object arrays of
    numbers), or an :class:`ArrayError` that says why not."""
    try:
        a = np.asarray(values)
        if a.dtype == object:
            a = a.astype(np.float64)
    except (TypeError, ValueError, RuntimeError) as e:
        raise ArrayError(f"{name}: expected {expected}, got values that are not one numeric array "
                         f"({str(e).splitlines()[0][:120]})") from None
    if not (np.issubdtype(a.dtype, np.floating) or np.issubdtype(a.dtype, np.integer)):
        raise ArrayError(f"{name}: expected {expected}, got dtype {a.dtype}")
    return a


def _checked_images(images) -> np.ndarray:
    """``images`` as float32 RGB in [0, 1]: uint8 divided by 255; anything else refused by name."""
    expected = "(N >= 2, H, W, 3) RGB, float32 in [0, 1] or uint8, all views one size"
    images = _as_array(images, "images", expected)
    if images.ndim != 4 or images.shape[-1] != 3 or len(images) < 2 or 0 in images.shape:
        raise ArrayError(f"images: expected {expected}, got shape {images.shape}")
    if images.dtype == np.uint8:
        return images.astype(np.float32) / np.float32(255.0)
    if np.issubdtype(images.dtype, np.integer):
        lo, hi = int(images.min()), int(images.max())
        if lo < 0 or hi > 1:
            raise ArrayError(f"images: {images.dtype} values span [{lo}, {hi}]; expected float32 in [0, 1] or "
                             "uint8 (scale 16-bit images to [0, 1] first)")
        return images.astype(np.float32)  # 0s and 1s: finite and in range
    for i, img in enumerate(images):
        bad = int(np.count_nonzero(~np.isfinite(img)))
        if bad:
            raise ArrayError(f"images[{i}]: {bad} values are NaN or infinite; expected RGB in [0, 1]")
        lo, hi = float(img.min()), float(img.max())
        if lo < -IMAGE_RANGE_SLACK or hi > 1 + IMAGE_RANGE_SLACK:
            raise ArrayError(f"images[{i}]: values span [{lo:g}, {hi:g}]; expected RGB in [0, 1] (divide 0-255 "
                             "values by 255, or pass uint8)")
    return images.astype(np.float32, copy=False)


def _checked_matrices(values, name: str, n: int, shapes) -> np.ndarray:
    """``values`` as ``n`` float64 matrices of one of ``shapes``; (3, 4) extrinsics get the row
    [0, 0, 0, 1]; a (4, 4) one must end in it (to float32 rounding). Finite entries and the
    geometry are :func:`check_geometry`'s to check."""
    expected = " or ".join(str((n, *shape)) for shape in shapes) + ", one per image"
    m = _as_array(values, name, expected).astype(np.float64)
    if m.ndim != 3 or tuple(m.shape[1:]) not in shapes or len(m) != n:
        raise ArrayError(f"{name}: expected shape {expected}, got {m.shape}")
    if m.shape[1:] == (3, 4):
        return np.concatenate([m, np.broadcast_to([[[0.0, 0.0, 0.0, 1.0]]], (n, 1, 4))], axis=1)
    if m.shape[1:] == (4, 4):
        rows = m[:, 3]
        finite = np.isfinite(rows).all(axis=1)  # a row that is not is left for check_geometry to name
        off = finite & ~np.isclose(rows, [0.0, 0.0, 0.0, 1.0], rtol=0, atol=1e-6).all(axis=1)
        if off.any():
            i = int(np.flatnonzero(off)[0])
            raise ArrayError(f"{name}[{i}]: last row is {rows[i].tolist()}; expected [0, 0, 0, 1] (a world-to-camera "
                             "rigid transform, not a projection)")
        m[finite, 3] = [0.0, 0.0, 0.0, 1.0]
    return m


def _checked_range(depth_range) -> tuple[float, float]:
    """``depth_range`` as two floats; their values are :func:`check_depth_range`'s to check."""
    r = _as_array(depth_range, "depth_range", "(d_min, d_max)").astype(np.float64)
    if r.shape != (2,):
        got = _shown(depth_range) if r.ndim == 0 else f"shape {r.shape}"
        raise ArrayError(f"depth_range: expected (d_min, d_max), got {got}")
    return float(r[0]), float(r[1])


@_in_keywords
def open_export(export_dir, backend: str = "auto", threads: int | None = None, precision: str = "fp32",
                providers=None, keep_buffers: bool | None = None, ops: str = "fast") -> Model:
    """The export at ``export_dir`` (written by ``ucs-export``; a str or os.PathLike) opened in
    ``backend`` (a name of :data:`ucsnet_deploy.backends.BACKENDS`; ``auto``, as in ``ucs-run``:
    the fastest installed backend that meets fp32 parity). ``threads``: an int from 1 to
    :data:`~ucsnet_deploy.backends.base.MAX_THREADS`, or None (all cores); ``precision``: fp32,
    bf16 or fp16 (reduced precision runs on openvino); ``providers``: onnxruntime execution
    providers, one name or a list of names in order; ``keep_buffers``: True, False or None
    (openvino's default); ``ops``: ``fast`` or ``reference``. Each is checked before the export is
    opened (see the module for the errors)."""
    _checked_path(export_dir, "export_dir", "a folder written by ucs-export")
    _checked_choice(backend, "backend", tuple(BACKENDS), "the backends of ucsnet_deploy.backends.BACKENDS")
    threads = _checked_int(threads, "threads", f"threads for the backend and the kernels; this machine has "
                           f"{os.cpu_count()} cores", minimum=1, maximum=MAX_THREADS, none="all cores")
    _checked_choice(precision, "precision", PRECISIONS, "precisions of the convolution networks")
    providers = _checked_providers(providers)
    keep_buffers = _checked_bool(keep_buffers, "keep_buffers", none="the backend's default")
    _checked_choice(ops, "ops", OPS, "custom-operator implementations")
    options = BackendOptions(providers=providers, threads=threads, precision=precision, keep_buffers=keep_buffers)
    try:  # what the backend cannot honour (bf16 on onnxruntime, keep_buffers off openvino), before opening it
        backend_class(backend).check_options(options)
    except UcsError as exc:
        raise ArgumentError(exc.phrased(_keyword)) from None
    return Model(open_backend(backend, export_dir, options), ops)
