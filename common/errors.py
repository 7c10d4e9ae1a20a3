"""Errors a user can cause.

Every such error is a :class:`UcsError` whose message names the file (and line or key) and what
was expected. The command-line layer catches it once and prints it without a traceback.
"""

from __future__ import annotations

import copy
import functools
import sys

from .options import Option, run_flag


class UcsError(Exception):
    """An error caused by the user's input: bad file, bad option, unwritable directory.

    A message that names an option holds it as an :class:`~.options.Option` among its parts
    (``UcsError(Option("threads", 0), ": expected 1 to 1024")``): ``str()`` says it as ``ucs-run``'s
    flag (``--threads 0: ...``), :meth:`phrased` and :meth:`reworded` as another front end says it,
    and ``option`` names the option the error concerns (the first one named; None where none is).
    """

    def __init__(self, *parts):
        self.parts = parts
        self.option = next((p.name for p in parts if isinstance(p, Option)), None)
        # One message however many parts it was built of (a plain one of several is joined too).
        super().__init__(*((self.phrased(run_flag),) if self.option is not None or len(parts) > 1 else parts))

    def phrased(self, say) -> str:
        """The message with each option it names said by ``say(option)``."""
        if self.option is None and len(self.parts) <= 1:
            return str(self)
        return "".join(say(p) if isinstance(p, Option) else str(p) for p in self.parts)

    def reworded(self, say) -> "UcsError":
        """This error, of its own type, with its options said by ``say`` (itself where it names none)."""
        if self.option is None:
            return self
        other = copy.copy(self)
        other.args = (self.phrased(say),)
        return other


class CheckpointError(UcsError):
    """A checkpoint that cannot be loaded into the network."""


class ScanError(UcsError):
    """A scan directory whose images, cameras or pair file are not as expected."""


class ExportDirError(UcsError):
    """An export directory that is incomplete or inconsistent with its manifest."""


class ArrayError(UcsError, ValueError):
    """Arrays handed to the Python API (images, cameras, a depth range) that are not as its
    convention states; the message names the argument and the view (``extrinsics[2]``)."""


def where(path, line: int | None = None) -> str:
    """``path`` or ``path:line`` (1-based) for messages."""
    return f"{path}:{line}" if line is not None else f"{path}"


def _write_crash_log(prog: str) -> str | None:
    """The current exception's traceback in a log file; its path (None if none can be written)."""
    import datetime
    import os
    import tempfile
    import traceback

    folder = os.environ.get("UCSNET_LOG_DIR") or os.path.join(tempfile.gettempdir(), "ucsnet-deploy-logs")
    stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
    path = os.path.join(folder, f"{prog}-{stamp}-{os.getpid()}.log")
    try:
        os.makedirs(folder, exist_ok=True)
        with open(path, "w", encoding="utf-8", errors="backslashreplace") as f:
            f.write(f"{prog} {' '.join(sys.argv[1:])}\n\n{traceback.format_exc()}")
    except OSError:
        return None
    return path


def _printable_streams() -> None:
    """Let stdout and stderr print any path: a file name that is not valid in the terminal's
    encoding (bytes of another encoding, which Python holds as lone surrogates) is printed as its
    escape instead of failing the command."""
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.reconfigure(errors="backslashreplace")
        except (AttributeError, ValueError, OSError):  # not a text stream that can be reconfigured
            pass


def _stdout_closed() -> bool:
    """Whether stdout is a pipe whose reader has gone (poll reports an error on its write end): a
    broken pipe elsewhere (a socket, a child's pipe) is an error to report, not this."""
    import select

    try:
        poller = select.poll()
        poller.register(sys.stdout.fileno(), select.POLLOUT)
        return any(ev & (select.POLLERR | select.POLLHUP) for _, ev in poller.poll(0))
    except (OSError, ValueError, AttributeError):
        return False


def _reader_went_away() -> int:
    """stdout's reader closed the pipe (``ucs-... | head``): what was written stays written; stop
    quietly, as command-line tools do, with the shell's status for SIGPIPE."""
    import os

    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())  # the interpreter's final flush then goes nowhere
        os.close(devnull)
    except (OSError, ValueError, AttributeError):
        pass
    return 141


#: What to make smaller where memory runs out, per tool whose options say it (tools with advice
#: of their own, ucs-eval's and ucs-train's, catch MemoryError first).
MEMORY_ADVICE = {"ucs-run": "use a smaller --max-size or fewer --views",
                 "ucs-bench": "use a smaller --size or fewer --views",
                 "ucs-demo": "use a smaller --size or fewer --views",
                 "ucs-synth": "use a smaller --size or fewer --views"}


def _memory_advice() -> str:
    import os

    tool = os.path.basename(sys.argv[0]) if sys.argv and sys.argv[0] else ""
    return MEMORY_ADVICE.get(tool, "give smaller images or fewer views (see --help for this tool's options)")


def cli_entry(main):
    """Wrap a command-line ``main`` so that no traceback reaches the user: user errors print one
    line and exit 2; a file-system error names its path (exit 1); anything unexpected prints one
    line and the path of a log file holding the traceback (exit 1)."""

    @functools.wraps(main)
    def wrapper(argv=None):
        prog = main.__module__.rsplit(".", 2)[-2] if "." in main.__module__ else "ucsnet-deploy"
        _printable_streams()
        try:
            rc = main(argv)
            sys.stdout.flush()  # here, where a closed pipe is caught, not at the interpreter's exit
            return rc
        except UcsError as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
        except OSError as exc:  # a full disk, a missing permission, a vanished file
            if isinstance(exc, BrokenPipeError) and _stdout_closed():
                return _reader_went_away()
            name = exc.filename or "a file"
            hint = " (the disk is full: free space and run again; finished views are kept)" if exc.errno == 28 else ""
            print(f"error: {name}: {exc.strerror or exc}{hint}", file=sys.stderr)
            return 1
        except MemoryError:
            print(f"error: out of memory; {_memory_advice()}", file=sys.stderr)
            return 1
        except KeyboardInterrupt:
            print("interrupted", file=sys.stderr)
            return 130
        except SystemExit as exc:  # argparse's usage errors (2), --help and --version (0)
            return exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 2)
        except Exception as exc:  # a bug of ours: one line for the user, the traceback in a log
            log = _write_crash_log(prog)
            where = f"; the traceback is in {log}" if log else ""
            print(f"error: internal error ({type(exc).__name__}: {str(exc)[:200]}){where}; please report it",
                  file=sys.stderr)
            return 1

    return wrapper
