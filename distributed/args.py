"""``ucs-run``'s options about Ray (``--ray``, ``--workers``, ...): one definition, read into :class:`RayOptions`."""

from __future__ import annotations

from ucsnet_deploy.common.cliargs import number_type
from ucsnet_deploy.common.errors import UcsError

from .cluster import CONNECT_TIMEOUT_S, DEFAULT_RETRIES, DEFAULT_THREADS, EXTRA, WRITE_MODES, RayOptions


def add_ray_arguments(parser) -> None:
    g = parser.add_argument_group("distributed (Ray)")
    g.add_argument("--ray", metavar="local|ADDRESS", default=None,
                   help="spread the scans' views over Ray workers: local (a Ray started on this machine for the "
                        "run) or a running cluster's HOST:PORT (also auto, ray://HOST:PORT; an address that does "
                        f"not answer within {CONNECT_TIMEOUT_S:g} s is refused). Needs the {EXTRA} extra. "
                        f"--threads is then per worker (default {DEFAULT_THREADS}, or the cores shared by --workers)")
    g.add_argument("--workers", type=number_type(int, minimum=1), default=None,
                   help="with --ray: workers to start (default: as many as the cores hold at --threads each; "
                        "on a cluster, all its nodes' cores)")
    g.add_argument("--ray-writes", choices=WRITE_MODES, default="auto",
                   help="with --ray: auto: a worker that sees --out (a shared filesystem: it reads the driver's "
                        "marker file there) writes its views' files, the others send the maps to the driver; "
                        "driver: the driver writes every view (default: auto)")
    g.add_argument("--ray-retries", type=number_type(int, minimum=0), default=DEFAULT_RETRIES,
                   help="with --ray: times a view runs again after its worker died; past that its scan fails")


def ray_options(args) -> RayOptions | None:
    """The :class:`RayOptions` of ``ucs-run``'s arguments; None without ``--ray`` (whose companions
    are then refused, naming the flag)."""
    if args.ray is None:
        given = [flag for flag, value, default in (("--workers", args.workers, None),
                                                   ("--ray-writes", args.ray_writes, "auto"),
                                                   ("--ray-retries", args.ray_retries, DEFAULT_RETRIES))
                 if value != default]
        if given:
            raise UcsError(f"{given[0]}: only with --ray")
        return None
    return RayOptions(address=args.ray, workers=args.workers, threads=args.threads, writes=args.ray_writes,
                      retries=args.ray_retries)
