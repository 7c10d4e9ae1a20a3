"""Argument types shared by the command-line tools."""

from __future__ import annotations

import argparse
import math


def size_type(multiple: int = 1):
    """An argparse type for ``WIDTHxHEIGHT``, each side positive and a multiple of ``multiple``."""

    def parse(text: str) -> tuple[int, int]:
        try:
            w, h = (int(x) for x in text.lower().split("x"))
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected WIDTHxHEIGHT such as 640x480, got {text!r}") from None
        if w <= 0 or h <= 0 or w % multiple or h % multiple:
            need = "positive" + (f" multiples of {multiple}" if multiple > 1 else "")
            raise argparse.ArgumentTypeError(f"{text}: both sides must be {need}")
        return w, h

    return parse


class _DefaultsFormatter(argparse.HelpFormatter):
    """Every option's help ends with its default, unless it states it already or has none."""

    def _get_help_string(self, action):
        text = action.help or ""
        if "default" in text or any(action.default is v for v in (None, False, argparse.SUPPRESS)) or not action.option_strings:
            return text
        default = action.default
        if isinstance(default, tuple) and len(default) == 2 and all(isinstance(v, int) for v in default):
            default = f"{default[0]}x{default[1]}"  # a WIDTHxHEIGHT size
        elif isinstance(default, (tuple, list)):
            default = ",".join(map(str, default))
        return f"{text} (default: {default})".strip()


class _RawDefaultsFormatter(argparse.RawDescriptionHelpFormatter, _DefaultsFormatter):
    """Defaults shown, description and epilog kept as written (for texts laid out by hand)."""


def make_parser(prog: str, description: str, epilog: str | None = None, raw: bool = False) -> argparse.ArgumentParser:
    """The parser every ``ucs-*`` tool starts from: defaults shown, ``--version``; ``raw``: the
    description and epilog keep their line breaks."""
    from ucsnet_deploy import __version__

    p = argparse.ArgumentParser(prog=prog, description=description, epilog=epilog,
                                formatter_class=_RawDefaultsFormatter if raw else _DefaultsFormatter)
    p.add_argument("--version", action="version", version=f"%(prog)s (ucsnet-deploy) {__version__}")
    return p


def number_type(kind=float, minimum=None, maximum=None, above=None):
    """An argparse type for a finite number of ``kind`` within bounds (``above``: strictly greater)."""

    def parse(text: str):
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {'an integer' if kind is int else 'a number'}, got {text!r}") from None
        if kind is float and not math.isfinite(value):
            raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")
        if minimum is not None and value < minimum:
            raise argparse.ArgumentTypeError(f"expected at least {minimum}, got {text}")
        if above is not None and value <= above:
            raise argparse.ArgumentTypeError(f"expected more than {above}, got {text}")
        if maximum is not None and value > maximum:
            raise argparse.ArgumentTypeError(f"expected at most {maximum}, got {text}")
        return value

    return parse
