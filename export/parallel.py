"""Tracing the graphs in processes of their own, several at once (``ucs-export --jobs``).

Tracing a graph (``torch.onnx.export``'s capture, decomposition and optimisation) is a Python
computation of 6-12 s on one core for each of the four split graphs and 40-50 s for the portable
one; in one process they run one after the other. Here each graph is traced in a child process
(started fresh, ``spawn``: PyTorch's thread pools do not survive ``fork``) or in the exporting
process itself, ``jobs`` at once, from the very network the parent verifies (the module is sent to the child, not read again
from the checkpoint, which may have changed since). A graph traced in a child is byte for byte the
one traced in the parent (``tests/test_export_reproducible.py`` compares the two), so ``--jobs``
changes the time an export takes, not what it writes.

Children ignore SIGINT (Ctrl-C interrupts the parent, which stops them) and, on Linux, die with
the parent; a child that ends without a graph (killed, out of memory) is an error naming the
graph, and no partial export is left (the exporter writes into a temporary folder).
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import queue
import signal
import threading
import time

from ucsnet_deploy.common.errors import UcsError

#: The most graphs traced at once by default: five graphs at most, and each child process holds a
#: PyTorch of its own (about 0.5-1 GB while it traces).
MAX_DEFAULT_JOBS = 5


def default_jobs() -> int:
    """The cores this process may run on (at most :data:`MAX_DEFAULT_JOBS`)."""
    from ucsnet_deploy.common.versions import usable_cores

    return max(1, min(usable_cores(), MAX_DEFAULT_JOBS))


def _die_with_parent(parent: int) -> None:
    """Linux: the kernel sends this process SIGTERM when its parent ends (PR_SET_PDEATHSIG), so a
    parent killed outright leaves no child tracing on; a parent gone already ends it now."""
    try:
        import ctypes

        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGTERM)  # 1: PR_SET_PDEATHSIG
    except (OSError, AttributeError, TypeError):
        pass
    if os.getppid() != parent:
        os._exit(1)


def trace(task, model, config, opset):
    """The ONNX graph of ``task``: ``("feature", None)``, ``("stage", s)`` or ``("portable", None)``."""
    kind, stage = task
    if kind == "portable":
        from .portable import export_portable_graph

        return export_portable_graph(model, config, opset)
    from . import graphs

    if kind == "feature":
        return graphs.export_feature_graph(model, config, opset)
    return graphs.export_stage_graph(model, config, stage, opset)


def _ask(conn):
    """The index of the child's next task from the parent; None when none is left or the parent is
    gone (or stopped listening)."""
    try:
        conn.send(("want", None, None, 0.0))
        return conn.recv()
    except (EOFError, OSError):
        return None


def _child(conn, parent, tasks, model, config, opset) -> None:
    """A child's lane: asks the parent for the next task not yet taken (an index, or None when every
    task is taken), traces it and sends the graph back, until none is left.

    The tasks are handed out by the parent over each child's own pipe rather than taken from a
    counter the processes share: a child killed while it held a shared lock would leave the
    parent waiting on that lock for ever, and the lock's semaphore to be reported as leaked."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # it came blocked (_sigint_held); the parent stops it
    _die_with_parent(parent)
    import torch

    torch.set_num_threads(1)  # tracing computes next to nothing; the other lanes have the other cores
    try:
        while (index := _ask(conn)) is not None:
            t = time.perf_counter()
            data = trace(tasks[index], model, config, opset).SerializeToString()
            conn.send(("graph", index, data, time.perf_counter() - t))
    except BaseException as exc:  # sent to the parent, which raises it as a serial export would
        try:
            conn.send(("error", None, exc, 0.0))
        except Exception:
            try:
                conn.send(("error", None, RuntimeError(f"{type(exc).__name__}: {exc}"), 0.0))
            except Exception:
                pass  # the parent is gone
    finally:
        conn.close()


@contextlib.contextmanager
def _sigint_held():
    """SIGINT held while the block runs: one that arrives meanwhile waits, and is taken (by the
    handler in place, as KeyboardInterrupt by default) when the block ends.

    It is blocked in this thread, so a child started meanwhile inherits the blocked signal (the
    signal mask survives fork and exec) and never takes it, from its first instruction on: Ctrl-C,
    which the terminal sends to every process of the group, interrupts the parent alone, which
    stops the children, instead of each child printing a traceback of its own. The kernel may still
    hand the signal to another thread of this process (a reader thread, PyTorch's), whereupon
    Python would run the handler here, inside the child's start: so a Python handler in place is
    replaced for the block by one that notes the signal, which is raised again after it. Where
    signal masks are not offered, nothing is held."""
    if not hasattr(signal, "pthread_sigmask"):
        yield
        return
    arrived = []
    handler = None
    if threading.current_thread() is threading.main_thread():
        handler = signal.getsignal(signal.SIGINT)
        if callable(handler):
            signal.signal(signal.SIGINT, lambda signum, frame: arrived.append(signum))
        else:
            handler = None  # ignored, or the default action: nothing Python runs
    before = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        yield
    finally:
        if handler is not None:
            signal.signal(signal.SIGINT, handler)
        signal.pthread_sigmask(signal.SIG_SETMASK, before)  # one pending here is taken now
        if arrived:
            signal.raise_signal(signal.SIGINT)  # one another thread took meanwhile


def _start_resource_tracker() -> None:
    """multiprocessing's resource tracker (POSIX: the process that ``spawn`` children report to)
    running now, outside :func:`_sigint_held`, where it would otherwise start (or, had it died,
    start again) within a child's start.

    It blocks SIGINT and SIGTERM for its own start and then unblocks them (Python 3.11), which
    inside :func:`_sigint_held` would let the child start with SIGINT no longer blocked (a Ctrl-C
    then printed that child's traceback of an interrupted import); this thread's signal mask is
    kept as it was."""
    if os.name != "posix" or not hasattr(signal, "pthread_sigmask"):
        return
    from multiprocessing import resource_tracker

    before = signal.pthread_sigmask(signal.SIG_BLOCK, set())
    try:
        resource_tracker.ensure_running()
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, before)


#: Set by :func:`interrupts_win`'s handler when SIGINT arrives.
_INTERRUPTED = threading.Event()


@contextlib.contextmanager
def interrupts_win():
    """An error raised after a Ctrl-C (SIGINT) arrived is the interrupt, raised as such; and
    :func:`raise_if_interrupted` raises it where code that swallowed it returned.

    PyTorch's exporter imports modules lazily and wraps what goes wrong in its own errors, so a
    KeyboardInterrupt that lands in one of those imports surfaces as an internal "failed to
    export" (a half-imported module's missing attribute), or not at all; the user pressed Ctrl-C,
    and is told so. Only where this process takes SIGINT as Python's KeyboardInterrupt (in the
    main thread)."""
    if threading.current_thread() is not threading.main_thread() or \
            signal.getsignal(signal.SIGINT) is not signal.default_int_handler:
        yield
        return
    _INTERRUPTED.clear()

    def interrupted(signum, frame):
        _INTERRUPTED.set()
        raise KeyboardInterrupt

    signal.signal(signal.SIGINT, interrupted)
    try:
        yield
    except Exception:
        if _INTERRUPTED.is_set():
            raise KeyboardInterrupt from None
        raise
    finally:
        signal.signal(signal.SIGINT, signal.default_int_handler)
        _INTERRUPTED.clear()


def raise_if_interrupted() -> None:
    """KeyboardInterrupt where a Ctrl-C arrived and the code it landed in swallowed it."""
    if _INTERRUPTED.is_set():
        raise KeyboardInterrupt


class ParallelTracer:
    """``tasks`` traced in ``jobs`` lanes: this process and ``jobs - 1`` child processes, each
    handed by this process the next task not yet taken (put the longest first). :meth:`get` returns a task's
    ``(onnx.ModelProto, seconds)``, tracing here the next task not yet taken while the one asked
    for is not back.

    This process is one of the lanes because a child first spends about 9 s of its own (PyTorch's
    and the exporter's imports, the first trace's set-up) that this one has spent already. Use as
    a context manager: leaving it (an error, an interrupt) stops every child still running.
    """

    def __init__(self, model, config, opset, tasks, jobs: int, names: dict):
        self._model, self._config, self._opset = model, config, opset
        self._tasks = list(tasks)
        self._children = max(0, min(int(jobs), len(self._tasks)) - 1)
        self._names = names  # task: the file it makes, for messages
        self._context = multiprocessing.get_context("spawn")
        self._next, self._lock = 0, threading.Lock()  # the next task not yet taken by any lane
        self._processes, self._readers = [], []  # child: its process, the thread reading its pipe
        self._inbox = queue.Queue()  # (kind, child, task index, payload, seconds) from the reader threads
        self._working = {}  # child: the task index it traces
        self._done = {}

    def __enter__(self):
        try:
            for child in range(self._children):
                here, there = self._context.Pipe(duplex=True)
                process = self._context.Process(
                    target=_child, args=(there, os.getpid(), self._tasks, self._model, self._config, self._opset),
                    daemon=True, name=f"ucs-export tracer {child + 1}")
                try:
                    _start_resource_tracker()
                    with _sigint_held():
                        process.start()
                        self._processes.append(process)
                finally:
                    there.close()
                reader = threading.Thread(target=self._read, args=(child, here), daemon=True)
                reader.start()
                self._readers.append(reader)
        except BaseException:  # a child that could not start, or Ctrl-C: none is left running
            self.stop()
            raise
        return self

    def __exit__(self, *exc):
        self.stop()
        return False

    def stop(self) -> None:
        for process in self._processes:
            if process.is_alive():
                process.terminate()
        for process in self._processes:
            process.join(10)
            if process.is_alive():
                process.kill()
                process.join()
        self._processes.clear()

    def _take(self):
        """The index of the next task not yet taken by any lane (``None`` when all are)."""
        with self._lock:
            if self._next >= len(self._tasks):
                return None
            self._next += 1
            return self._next - 1

    def _read(self, child: int, conn) -> None:
        """A reader thread: answers the child's asking for a task and puts its messages into the
        inbox as they come, so that a child is never held up waiting for this process's main thread
        (which traces too); ``died`` when its pipe closes."""
        try:
            while True:
                kind, index, payload, seconds = conn.recv()
                if kind == "want":
                    index = self._take()
                    if index is not None:  # recorded before the child can die with it
                        self._inbox.put(("start", child, index, None, 0.0))
                    conn.send(index)
                    continue
                self._inbox.put((kind, child, index, payload, seconds))
        except (EOFError, OSError):
            self._inbox.put(("died", child, None, None, 0.0))
        except Exception as exc:  # a message that does not unpickle here (an exception class of its own)
            self._inbox.put(("error", child, None, RuntimeError(f"a tracing process's message: {exc!r}"), 0.0))
        finally:
            conn.close()

    def _handle(self, message) -> None:
        kind, child, index, payload, seconds = message
        if kind == "start":
            self._working[child] = index
        elif kind == "graph":
            import onnx

            self._working.pop(child, None)
            self._done[self._tasks[index]] = (onnx.load_from_string(payload), seconds)
        elif kind == "error":
            raise payload
        elif child in self._working:  # died with a task: killed, out of memory
            process = self._processes[child]
            process.join(10)
            task = self._tasks[self._working.pop(child)]
            raise UcsError(f"tracing {self._names[task]}: its process ended without a graph (exit code "
                           f"{process.exitcode}; out of memory?); run again with --jobs 1 to trace in one process")

    def get(self, task):
        while task not in self._done:
            while not self._inbox.empty():
                self._handle(self._inbox.get())
            if task in self._done:
                break
            index = self._take()
            if index is not None:  # this lane's next task
                t = time.perf_counter()
                graph = trace(self._tasks[index], self._model, self._config, self._opset)
                raise_if_interrupted()
                self._done[self._tasks[index]] = (graph, time.perf_counter() - t)
            else:  # every task is taken: the one asked for is being traced by a child
                try:
                    self._handle(self._inbox.get(timeout=1.0))
                except queue.Empty:
                    # A reader thread ends only after putting its child's last message.
                    if self._inbox.empty() and not any(r.is_alive() for r in self._readers):
                        raise UcsError(f"tracing {self._names[task]}: the processes tracing the graphs ended "
                                       "without it; run again with --jobs 1 to trace in one process") from None
        return self._done.pop(task)
