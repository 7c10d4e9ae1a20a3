"""Reading files, and numbers out of text files, with the file and 1-based line in every message.

Shared by the formats (MVSNet cam files and pair.txt, PFM, COLMAP's models and dense arrays): a
file that cannot be read, or a value a user can get wrong, is a :class:`ScanError` naming where
it is and what was expected.
"""

from __future__ import annotations

import math
from pathlib import Path

from ucsnet_deploy.common.errors import ScanError, where


def read_bytes(path) -> bytes:
    """The file's bytes; a missing or unreadable file is a :class:`ScanError` naming it."""
    path = Path(path)
    try:
        return path.read_bytes()
    except FileNotFoundError:
        raise ScanError(f"{path}: no such file") from None
    except OSError as exc:
        raise ScanError(f"{path}: cannot read ({exc.strerror})") from None


def read_lines(path) -> list[str]:
    """The file's lines. A UTF-8 byte-order mark (as Notepad writes one) is dropped."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8-sig")
    except FileNotFoundError:
        raise ScanError(f"{path}: no such file") from None
    except UnicodeDecodeError:
        raise ScanError(f"{path}: not a text file") from None
    except OSError as exc:
        raise ScanError(f"{path}: cannot read ({exc.strerror})") from None
    return text.splitlines()


def _plain_number(token: str) -> bool:
    """Whether ``token`` could be a number in a C program's text: ASCII, no ``_`` (Python's
    ``int``/``float`` also read ``1_000`` and other scripts' digits)."""
    return token.isascii() and "_" not in token


def parse_int(token: str, path, line: int, what: str) -> int:
    """A non-negative integer (in ASCII digits, without Python's ``1_000`` grouping)."""
    try:
        if not _plain_number(token):
            raise ValueError
        value = int(token)
    except ValueError:
        raise ScanError(f"{where(path, line)}: {what}: expected an integer, got {token!r}") from None
    if value < 0:
        raise ScanError(f"{where(path, line)}: {what}: expected a non-negative integer, got {value}")
    return value


def parse_float(token: str, path, line: int, what: str) -> float:
    """A finite number (as C's strtod reads it: Python's ``1_000`` grouping is not one)."""
    try:
        if not _plain_number(token):
            raise ValueError
        value = float(token)
    except ValueError:
        raise ScanError(f"{where(path, line)}: {what}: expected a number, got {token!r}") from None
    if not math.isfinite(value):
        raise ScanError(f"{where(path, line)}: {what}: expected a finite number, got {token!r}")
    return value
