"""Argument types shared by the command-line tools."""

from __future__ import annotations

import argparse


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
