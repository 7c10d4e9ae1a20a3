"""A static file server for the ``ucs-web`` site with cross-origin isolation, bound to 127.0.0.1.

onnxruntime-web runs its WebAssembly on several threads only where the page is cross-origin
isolated (``self.crossOriginIsolated``), which needs SharedArrayBuffer, which browsers grant only
to a page served with both headers

    Cross-Origin-Opener-Policy: same-origin
    Cross-Origin-Embedder-Policy: require-corp

(and ``Cross-Origin-Resource-Policy: same-origin`` on what it loads). Any static server that sets
them will do; this one is Python's ``http.server`` with them added, for ``ucs-web --serve PORT``.
It listens on the loopback interface only: it is for a person's own browser, not a network.
"""

from __future__ import annotations

import functools
import http.server
import threading
from pathlib import Path

from ucsnet_deploy.common.errors import UcsError

ISOLATION_HEADERS = {
    "Cross-Origin-Opener-Policy": "same-origin",
    "Cross-Origin-Embedder-Policy": "require-corp",
    "Cross-Origin-Resource-Policy": "same-origin",
}
HOST = "127.0.0.1"


class IsolatedHandler(http.server.SimpleHTTPRequestHandler):
    """Static files with the cross-origin isolation headers, no caching, and ``.mjs``/``.wasm``
    served with the types browsers require for modules and streaming compilation."""

    extensions_map = {**http.server.SimpleHTTPRequestHandler.extensions_map,
                      ".mjs": "text/javascript", ".js": "text/javascript", ".wasm": "application/wasm",
                      ".onnx": "application/octet-stream", ".pfm": "application/octet-stream"}

    def end_headers(self):
        for key, value in ISOLATION_HEADERS.items():
            self.send_header(key, value)
        # A rebuilt site must not run a cached graph or script of the previous one.
        self.send_header("Cache-Control", "no-store")
        super().end_headers()

    def log_message(self, format, *args):  # noqa: A002 (the base class's name)
        if getattr(self.server, "verbose", True):
            super().log_message(format, *args)


class _Server(http.server.ThreadingHTTPServer):
    daemon_threads = True

    def handle_error(self, request, client_address):
        # A browser that closes a tab mid-download is not an error of the server.
        import sys

        if not isinstance(sys.exc_info()[1], ConnectionError):
            super().handle_error(request, client_address)


def make_server(site_dir, port: int = 0, handler=IsolatedHandler, verbose: bool = True):
    """An ``http.server.ThreadingHTTPServer`` for ``site_dir`` on 127.0.0.1:``port`` (0: any free).

    Not started: call ``serve_forever`` (or use :func:`serve_in_thread`).
    """
    site = Path(site_dir)
    if not (site / "index.html").is_file():
        raise UcsError(f"{site / 'index.html'}: missing; expected a site written by ucs-web EXPORT --out DIR")
    try:
        server = _Server((HOST, port), functools.partial(handler, directory=str(site)))
    except OSError as exc:
        raise UcsError(f"--serve {port}: cannot listen on {HOST}:{port} ({exc.strerror})") from None
    server.verbose = verbose
    return server


def serve_in_thread(server) -> threading.Thread:
    """Serve ``server`` on a daemon thread; stop it with ``server.shutdown()``."""
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    return thread


def url_of(server, path: str = "") -> str:
    host, port = server.server_address[:2]
    return f"http://{host}:{port}/{path.lstrip('/')}"
