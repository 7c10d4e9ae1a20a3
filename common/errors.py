"""Errors a user can cause.

Every such error is a :class:`UcsError` whose message names the file (and line or key) and what
was expected. The command-line layer catches it once and prints it without a traceback.
"""

from __future__ import annotations

import functools
import sys


class UcsError(Exception):
    """An error caused by the user's input: bad file, bad option, unwritable directory."""


class CheckpointError(UcsError):
    """A checkpoint that cannot be loaded into the network."""


class ScanError(UcsError):
    """A scan directory whose images, cameras or pair file are not as expected."""


class ExportDirError(UcsError):
    """An export directory that is incomplete or inconsistent with its manifest."""


def where(path, line: int | None = None) -> str:
    """``path`` or ``path:line`` (1-based) for messages."""
    return f"{path}:{line}" if line is not None else f"{path}"


def cli_entry(main):
    """Wrap a command-line ``main`` so user errors print one line and exit non-zero."""

    @functools.wraps(main)
    def wrapper(argv=None):
        try:
            return main(argv)
        except UcsError as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
        except KeyboardInterrupt:
            print("interrupted", file=sys.stderr)
            return 130
        except SystemExit as exc:  # argparse's usage errors (2), --help and --version (0)
            return exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 2)

    return wrapper
