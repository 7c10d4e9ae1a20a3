"""Reaching a Ray cluster for ``ucs-run --ray``: Ray itself, the address, how many workers.

*Convention*: a **worker** is one Ray actor (one process) holding one opened backend; it runs one
task at a time on ``threads`` cores (onnxruntime's intra-op threads and numba's), and asks Ray for
``num_cpus=threads``, so that Ray places no more workers on a node than its cores hold.
``--ray local`` starts a Ray on this machine for the run (``--workers`` of them, by default
``cores // threads``); ``--ray HOST:PORT`` (or ``auto``, or ``ray://HOST:PORT`` for Ray Client)
joins a running cluster and uses every node's cores (``--workers`` caps it).
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
import socket
import threading

from ucsnet_deploy.common.errors import UcsError
from ucsnet_deploy.common.versions import usable_cores

#: The extra that brings Ray (pyproject ``[project.optional-dependencies]``).
EXTRA = "distributed"
#: How long ``--ray HOST:PORT`` waits for the cluster to answer before giving up. Ray's own
#: connection retries for minutes (a blackholed address measured: still waiting after 5 min),
#: so the address is tried first with a plain TCP connection bounded by this.
CONNECT_TIMEOUT_S = 10.0
#: How long the workers may take to start and open the export (Ray waits for free CPUs forever).
WORKER_START_TIMEOUT_S = 300.0
#: Threads per worker where neither --threads nor --workers says: one thread per worker gave
#: the most views per minute here (see the package docstring: 2 workers x 1 thread against
#: 1 worker x 2 threads) and several workers share the cores without oversubscribing them.
DEFAULT_THREADS = 1
#: How often a view whose worker died (killed, out of memory, its node lost) is run again.
DEFAULT_RETRIES = 3
#: ``--ray-writes``: ``auto``: workers that see --out (a marker file the driver writes) write
#: there; ``driver``: every view's maps come back to the driver, which writes them.
WRITE_MODES = ("auto", "driver")


def require_ray():
    """The ``ray`` module, or a one-line :class:`UcsError` naming the extra to install."""
    try:
        import ray
    except ImportError:
        raise UcsError(f"--ray: Ray is not installed; install the extra: pip install 'ucsnet-deploy[{EXTRA}]'") \
            from None
    return ray


@dataclasses.dataclass(frozen=True)
class RayOptions:
    """How a run is spread over Ray (``ucs-run --ray``)."""

    address: str = "local"
    #: Workers to start (None: as many as the cluster's cores hold at ``threads`` each).
    workers: int | None = None
    #: Threads per worker (None: --threads's own default, see :func:`worker_threads`).
    threads: int | None = None
    writes: str = "auto"
    retries: int = DEFAULT_RETRIES
    #: ``--ray local`` only: the object store's size in bytes (None: Ray's default, 30 % of memory).
    object_store_bytes: int | None = None
    connect_timeout_s: float = CONNECT_TIMEOUT_S


def worker_threads(options: RayOptions, cores: int) -> int:
    """``--threads``, or with ``--workers N`` alone the cores shared among N, else the default."""
    if options.threads:
        return int(options.threads)
    if options.workers:
        return max(1, cores // int(options.workers))
    return DEFAULT_THREADS


def host_port(address: str):
    """``(host, port)`` of an address that names one (``HOST:PORT``, ``ray://HOST:PORT``); None
    for ``local`` and ``auto`` (which Ray resolves itself)."""
    if address in ("local", "auto"):
        return None
    rest = address.split("://", 1)[1] if "://" in address else address
    host, sep, port = rest.rstrip("/").rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise UcsError(f"--ray {address}: expected local, auto, HOST:PORT or ray://HOST:PORT")
    return host.strip("[]"), int(port)


def check_reachable(address: str, timeout_s: float = CONNECT_TIMEOUT_S) -> None:
    """Refuse, in one line and within ``timeout_s``, an address where no Ray cluster answers:
    first a TCP connection, then (a GCS address) the cluster's id asked of its GCS, since a
    proxy or another server may well accept the connection (this machine's network accepts any)."""
    target = host_port(address)
    if target is None:
        return
    try:
        with socket.create_connection(target, timeout=timeout_s):
            pass
    except socket.timeout:
        raise UcsError(f"--ray {address}: no Ray cluster answered within {timeout_s:g} s; start one there "
                       "(ray start --head) or use --ray local") from None
    except OSError as exc:
        raise UcsError(f"--ray {address}: cannot reach a Ray cluster there ({exc.strerror or exc}); start one "
                       "(ray start --head) or use --ray local") from None
    if "://" not in address:  # ray:// is Ray Client's server, not a GCS
        _ask_gcs(address, f"{target[0]}:{target[1]}", timeout_s)


def _ask_gcs(address: str, gcs: str, timeout_s: float) -> None:
    try:
        from ray._raylet import GcsClient  # not public API: where it is missing, Ray's own init decides
    except ImportError:
        return
    outcome = {}

    def ask():
        try:
            outcome["id"] = GcsClient(address=gcs).cluster_id
        except Exception as exc:  # Ray's RPC errors are untyped
            outcome["error"] = exc

    # Ray's C++ client logs each failed attempt to stderr; the outcome is said here, in one line.
    saved, devnull = os.dup(2), os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 2)
        thread = threading.Thread(target=ask, daemon=True)
        thread.start()
        thread.join(timeout_s)
    finally:
        os.dup2(saved, 2)
        os.close(saved)
        os.close(devnull)
    if "id" in outcome:
        return
    if "error" not in outcome:
        raise UcsError(f"--ray {address}: no Ray cluster answered within {timeout_s:g} s; start one there "
                       "(ray start --head) or use --ray local")
    first = (str(outcome["error"]).strip().splitlines() or [type(outcome["error"]).__name__])[0][:300]
    raise UcsError(f"--ray {address}: not a Ray cluster's address ({first}); give the head's GCS address "
                   "(ray start --head prints it) or use --ray local")


@contextlib.contextmanager
def ray_session(options: RayOptions, threads: int):
    """Ray, connected for the run and shut down after it. A Ray this process has already
    initialised (a Python user's, a notebook's) is used as it is and left running."""
    ray = require_ray()
    if ray.is_initialized():
        yield ray
        return
    kwargs = dict(include_dashboard=False, logging_level="ERROR", log_to_driver=False,
                  configure_logging=True)
    if options.address == "local":
        workers = options.workers or max(1, usable_cores() // threads)
        kwargs.update(num_cpus=workers * threads, object_store_memory=options.object_store_bytes)
    else:
        check_reachable(options.address, options.connect_timeout_s)
        kwargs["address"] = options.address
        # Only a local Ray has these to choose: a running cluster has its own.
        kwargs.pop("include_dashboard")
    try:
        ray.init(**kwargs)
    except (ConnectionError, RuntimeError, ValueError) as exc:
        first = (str(exc).strip().splitlines() or [type(exc).__name__])[0][:200]
        raise UcsError(f"--ray {options.address}: Ray could not start or connect ({first})") from None
    try:
        yield ray
    finally:
        ray.shutdown()


def worker_slots(ray, threads: int) -> int:
    """How many workers of ``threads`` cores the cluster's alive nodes hold (an error naming the
    largest node where none holds one)."""
    cpus = [float(n.get("Resources", {}).get("CPU", 0)) for n in ray.nodes() if n.get("Alive")]
    slots = sum(int(c // threads) for c in cpus)
    if slots == 0:
        raise UcsError(f"--threads {threads}: no node of the Ray cluster has {threads} CPUs "
                       f"(the largest has {max(cpus, default=0):g}); use fewer --threads")
    return slots
