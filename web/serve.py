"""A static file server for the ``ucs-web`` site with cross-origin isolation, bound to 127.0.0.1.

onnxruntime-web runs its WebAssembly on several threads only where the page is cross-origin
isolated (``self.crossOriginIsolated``), which needs SharedArrayBuffer, which browsers grant only
to a page served with both headers

    Cross-Origin-Opener-Policy: same-origin
    Cross-Origin-Embedder-Policy: require-corp

(and ``Cross-Origin-Resource-Policy: same-origin`` on what it loads). Any static server that sets
them will do; this one is Python's ``http.server`` with them added, for ``ucs-web --serve PORT``.
It listens on the loopback interface only: it is for a person's own browser, not a network.

What it serves: only a folder ucs-web wrote (its marker, ``site.MARKER``), and from it neither a
hidden file or folder (a name with ``.`` first, at any depth: 404), nor a folder's listing (404
unless it holds ``index.html``), nor anything a link leads to outside the site (404); and it
answers only requests whose ``Host`` is ``127.0.0.1:PORT`` or ``localhost:PORT`` (403 otherwise),
so that a page of another site whose name a DNS server points at 127.0.0.1 (DNS rebinding) reads
nothing.
"""

from __future__ import annotations

import functools
import http.server
import threading
import urllib.parse
from http import HTTPStatus
from pathlib import Path

from ucsnet_deploy.common.errors import UcsError

ISOLATION_HEADERS = {
    "Cross-Origin-Opener-Policy": "same-origin",
    "Cross-Origin-Embedder-Policy": "require-corp",
    "Cross-Origin-Resource-Policy": "same-origin",
}
HOST = "127.0.0.1"
#: The names a request's ``Host`` may give (with the server's port).
HOST_NAMES = (HOST, "localhost")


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

    def _host_allowed(self) -> bool:
        port = self.server.server_address[1]
        host = (self.headers.get("Host") or "").strip().lower()
        name, _, given = host.rpartition(":") if ":" in host else (host, "", "")
        return name in HOST_NAMES and (given == str(port) or (not given and port == 80))

    def _hidden(self) -> bool:
        """Whether the request's path is one this server does not serve: a hidden name, a folder
        without ``index.html``, a link out of the site, or a path that names no file of it (bytes
        that are not UTF-8, such as ``%ff`` or the overlong ``%c0%ae``; a name too long for the
        file system)."""
        try:
            path = urllib.parse.unquote(self.path.split("?", 1)[0].split("#", 1)[0], errors="strict")
        except UnicodeDecodeError:  # the site's names are UTF-8 (ucs-web refuses others)
            return True
        if any(part.startswith(".") for part in path.split("/")):  # also '.' and '..'
            return True
        try:
            root = Path(self.directory).resolve()
            real = Path(self.translate_path(self.path)).resolve()
            inside = real.relative_to(root)
            if any(part.startswith(".") for part in inside.parts):  # a link to a hidden file of the site
                return True
            return real.is_dir() and not (real / "index.html").is_file()
        except (OSError, ValueError, RuntimeError):  # a link loop, a path out of the site, ENAMETOOLONG
            return True

    def send_head(self):
        if not self._host_allowed():
            self.send_error(HTTPStatus.FORBIDDEN, "Host not served",
                            f"this server answers only http://{HOST}:{self.server.server_address[1]}/ "
                            f"and http://localhost:{self.server.server_address[1]}/")
            return None
        if self._hidden():
            self.send_error(HTTPStatus.NOT_FOUND, "File not found")
            return None
        return super().send_head()

    def list_directory(self, path):
        self.send_error(HTTPStatus.NOT_FOUND, "File not found")  # no listings, whatever the folder holds
        return None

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

    Not started: call ``serve_forever`` (or use :func:`serve_in_thread`). Refused: a folder that is
    not a site ucs-web wrote (no marker or no ``index.html``).
    """
    from .site import MARKER

    site = Path(site_dir)
    if not site.is_dir():
        raise UcsError(f"--out {site}: no such directory; expected a site written by ucs-web EXPORT --out DIR")
    marked = (site / MARKER).is_file() and not (site / MARKER).is_symlink()
    if not marked or not (site / "index.html").is_file():
        missing = "index.html" if marked else MARKER
        raise UcsError(f"--out {site}: not a site ucs-web wrote (no {missing}); ucs-web --serve serves only "
                       "a folder written by ucs-web EXPORT --out DIR")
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
