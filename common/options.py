"""The options ``ucs-run``, ``ucs-bench`` and the Python API share, as a message names them.

An error about an option holds it as an :class:`Option` (which option, what was given) among
the parts of its message, not as a flag written into the text: each front end then says it its
own way -- ``ucs-run`` as its flag (``--release-buffers``, ``--threads 0``: :func:`run_flag`,
what ``str()`` of the error gives), the API as its keyword (``keep_buffers=False``), ``ucs-bench``
as its contender suffix (``:release``). A new front end is a new ``say`` function, never a
rewording of finished messages.
"""

from __future__ import annotations

#: ``value`` of an :class:`Option` a message names without its value (``--providers``).
NOT_SHOWN = object()


class Option:
    """An option named in a message: ``name``, the field it sets (of
    :class:`~ucsnet_deploy.backends.base.BackendOptions`, of
    :class:`~ucsnet_deploy.runtime.run.RunOptions` with ``fusion.`` for the fusion settings; ``backend``,
    ``out`` and ``export_dir`` for the backend and the run's folders), and ``value``, what was given
    (:data:`NOT_SHOWN`: the option alone)."""

    __slots__ = ("name", "value")

    def __init__(self, name: str, value=NOT_SHOWN):
        if name not in RUN_FLAGS:
            raise KeyError(f"{name}: no option of that name (expected one of {', '.join(RUN_FLAGS)})")
        self.name, self.value = name, value

    @property
    def shown(self) -> bool:
        """Whether the message shows the value (``--threads 0``), not the option alone."""
        return self.value is not NOT_SHOWN

    def __repr__(self) -> str:
        return f"Option({self.name!r}" + (f", {self.value!r})" if self.shown else ")")


#: ``ucs-run``'s flag for each option; a bool option held by two flags (on, off) maps each value to
#: its flag, a switch (``--fuse``) is said without its value.
RUN_FLAGS = {
    "backend": "--backend", "precision": "--precision", "threads": "--threads", "providers": "--providers",
    "keep_buffers": {True: "--keep-buffers", False: "--release-buffers"},
    "views": "--views", "max_size": "--max-size", "max_pixels": "--max-pixels", "use_depth_max": "--use-depth-max",
    "fuse": "--fuse", "fusion.min_consistent": "--fuse-min-views", "fusion.max_reprojection_px": "--fuse-reprojection",
    "fusion.max_relative_depth": "--fuse-relative-depth", "fusion.min_confidence": "--fuse-confidence",
    "colmap_output": "--colmap-output", "keep_going": "--keep-going", "overwrite": "--overwrite", "ops": "--ops",
    "out": "--out", "export_dir": "--model",
}


def run_flag(option: Option) -> str:
    """``option`` as ``ucs-run`` says it: ``--threads 0``, ``--release-buffers``, ``--providers``."""
    flag = RUN_FLAGS[option.name]
    if isinstance(flag, dict):
        return flag[bool(option.value)]
    if not option.shown or isinstance(option.value, bool):
        return flag
    if option.name == "max_size":
        return f"{flag} {option.value[0]}x{option.value[1]}"  # as the flag takes it: WIDTHxHEIGHT
    return f"{flag} {option.value}"

