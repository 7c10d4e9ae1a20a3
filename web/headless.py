"""Headless Chromium driven over the DevTools protocol on a pipe: pages opened, waited on, read
and photographed from Python, with no package beyond the standard library.

``chromium --remote-debugging-pipe`` reads protocol messages on its file descriptor 3 and writes
them on 4, each one JSON text ended by a NUL byte. That avoids both a WebSocket client and the
guesswork of ``--virtual-time-budget`` (virtual time does not wait for WebAssembly compiles or
for a graph to run): a caller waits for a condition the page states, then reads it.

Used by the browser tests and to take the screenshots in ``docs/screenshots/``.

Convention: window sizes are CSS pixels at device scale factor 1; screenshots are PNG.
"""

from __future__ import annotations

import base64
import fcntl
import json
import os
import shutil
import subprocess
import tempfile
import threading
import time
from pathlib import Path

from ucsnet_deploy.common.errors import UcsError

CHROMIUM_NAMES = ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable")

#: WebGL without a GPU: ANGLE on SwiftShader, which Chromium enables only when asked to.
WEBGL_FLAGS = ("--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--ignore-gpu-blocklist")


def find_chromium() -> str | None:
    """The path of a Chromium (or Chrome) executable, ``$UCSNET_CHROMIUM`` first; None if none."""
    env = os.environ.get("UCSNET_CHROMIUM")
    if env:
        return env if Path(env).is_file() else None
    for name in CHROMIUM_NAMES:
        found = shutil.which(name)
        if found:
            return found
    return None


class BrowserError(UcsError):
    """The browser could not be started, or a page did not reach the state waited for."""


class Chromium:
    """One headless Chromium process; ``with Chromium() as browser: page = browser.open(url)``."""

    def __init__(self, executable: str | None = None, extra_flags=()):
        self.executable = executable or find_chromium()
        if self.executable is None:
            raise BrowserError("no Chromium found (looked for " + ", ".join(CHROMIUM_NAMES) +
                               "); install it with scripts/ensure_chromium.sh or set UCSNET_CHROMIUM")
        self.extra_flags = tuple(extra_flags)
        self._next_id = 0
        self._lock = threading.Lock()
        self._replies: dict[int, dict] = {}
        self._events: list[dict] = []
        self._cond = threading.Condition()

    def __enter__(self) -> "Chromium":
        self._profile = tempfile.mkdtemp(prefix="ucs-chromium-")
        to_child_r, self._to_child = os.pipe()
        self._from_child, from_child_w = os.pipe()
        # The child reads our commands on its fd 3 and answers on its fd 4. The ends it gets are
        # first moved above 4, so that placing one cannot overwrite the other.
        high_r = fcntl.fcntl(to_child_r, fcntl.F_DUPFD, 10)
        high_w = fcntl.fcntl(from_child_w, fcntl.F_DUPFD, 10)
        for fd in (to_child_r, from_child_w):
            os.close(fd)

        def wire():
            os.dup2(high_r, 3)
            os.dup2(high_w, 4)

        flags = ["--headless", "--no-sandbox", "--remote-debugging-pipe", f"--user-data-dir={self._profile}",
                 "--no-first-run", "--no-default-browser-check", "--disable-extensions", "--mute-audio",
                 "--hide-scrollbars", "--disable-background-timer-throttling",
                 "--disable-renderer-backgrounding", *WEBGL_FLAGS, *self.extra_flags, "about:blank"]
        self._stderr = tempfile.TemporaryFile()
        self.process = subprocess.Popen([self.executable, *flags], preexec_fn=wire, stdin=subprocess.DEVNULL,
                                        stdout=subprocess.DEVNULL, stderr=self._stderr, close_fds=False)
        os.close(high_r)
        os.close(high_w)
        self._reader = threading.Thread(target=self._read_loop, daemon=True)
        self._reader.start()
        return self

    def __exit__(self, *exc):
        try:
            self.send("Browser.close", timeout=5)
        except BrowserError:
            pass
        try:
            self.process.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self.process.kill()
            self.process.wait()
        for fd in (self._to_child, self._from_child):
            try:
                os.close(fd)
            except OSError:
                pass
        self._stderr.close()
        shutil.rmtree(self._profile, ignore_errors=True)

    def _read_loop(self):
        buf = b""
        while True:
            try:
                chunk = os.read(self._from_child, 1 << 20)
            except OSError:
                chunk = b""
            if not chunk:
                with self._cond:
                    self._closed = True
                    self._cond.notify_all()
                return
            buf += chunk
            *messages, buf = buf.split(b"\0")
            with self._cond:
                for raw in messages:
                    msg = json.loads(raw)
                    if "id" in msg:
                        self._replies[msg["id"]] = msg
                    else:
                        self._events.append(msg)
                self._cond.notify_all()

    def stderr_tail(self, n: int = 2000) -> str:
        self._stderr.seek(0)
        return self._stderr.read().decode("utf-8", "replace")[-n:]

    def send(self, method: str, params: dict | None = None, session: str | None = None, timeout: float = 60):
        """One protocol command; its ``result``, or :class:`BrowserError` with the protocol's error."""
        with self._lock:
            self._next_id += 1
            mid = self._next_id
        msg = {"id": mid, "method": method, "params": params or {}}
        if session:
            msg["sessionId"] = session
        try:
            os.write(self._to_child, json.dumps(msg).encode() + b"\0")
        except OSError as exc:
            raise BrowserError(f"chromium: cannot send {method} ({exc.strerror}); "
                               f"stderr: {self.stderr_tail()}") from None
        deadline = time.monotonic() + timeout
        with self._cond:
            while mid not in self._replies:
                left = deadline - time.monotonic()
                if left <= 0 or getattr(self, "_closed", False):
                    raise BrowserError(f"chromium: no answer to {method} within {timeout:.0f} s; "
                                       f"stderr: {self.stderr_tail()}")
                self._cond.wait(left)
            reply = self._replies.pop(mid)
        if "error" in reply:
            raise BrowserError(f"chromium: {method}: {reply['error'].get('message')}")
        return reply.get("result", {})

    def events(self, method: str, session: str | None = None) -> list[dict]:
        with self._cond:
            return [e for e in self._events if e.get("method") == method
                    and (session is None or e.get("sessionId") == session)]

    def open(self, url: str, width: int = 1400, height: int = 900, mobile: bool = False) -> "Page":
        """A new tab at ``width`` x ``height`` showing ``url`` (returns once it has loaded)."""
        target = self.send("Target.createTarget", {"url": "about:blank"})["targetId"]
        session = self.send("Target.attachToTarget", {"targetId": target, "flatten": True})["sessionId"]
        page = Page(self, session)
        page.send("Page.enable")
        page.send("Runtime.enable")
        page.send("Emulation.setDeviceMetricsOverride",
                  {"width": width, "height": height, "deviceScaleFactor": 1, "mobile": mobile})
        page.navigate(url)
        return page


class Page:
    """One tab of :class:`Chromium`."""

    def __init__(self, browser: Chromium, session: str):
        self.browser, self.session = browser, session

    def send(self, method: str, params: dict | None = None, timeout: float = 60):
        return self.browser.send(method, params, session=self.session, timeout=timeout)

    def navigate(self, url: str, timeout: float = 60):
        loads_before = len(self.browser.events("Page.loadEventFired", self.session))
        res = self.send("Page.navigate", {"url": url}, timeout=timeout)
        if res.get("errorText"):
            raise BrowserError(f"{url}: cannot be opened ({res['errorText']})")
        deadline = time.monotonic() + timeout
        while len(self.browser.events("Page.loadEventFired", self.session)) <= loads_before:
            if time.monotonic() > deadline:
                raise BrowserError(f"{url}: did not finish loading within {timeout:.0f} s")
            time.sleep(0.05)

    def evaluate(self, expression: str, timeout: float = 60):
        """The JSON value of ``expression`` (awaited when it is a promise)."""
        res = self.send("Runtime.evaluate", {"expression": expression, "returnByValue": True,
                                             "awaitPromise": True}, timeout=timeout)
        if "exceptionDetails" in res:
            detail = res["exceptionDetails"]
            text = detail.get("exception", {}).get("description") or detail.get("text")
            raise BrowserError(f"page script failed: {text}")
        return res["result"].get("value")

    def wait_for(self, expression: str, timeout: float = 60, poll: float = 0.2):
        """Poll ``expression`` until it is truthy; returns its value."""
        deadline = time.monotonic() + timeout
        while True:
            value = self.evaluate(expression)
            if value:
                return value
            if time.monotonic() > deadline:
                raise BrowserError(f"the page did not reach {expression!r} within {timeout:.0f} s")
            time.sleep(poll)

    def console_messages(self) -> list[str]:
        out = []
        for e in self.browser.events("Runtime.consoleAPICalled", self.session):
            args = e["params"].get("args", [])
            out.append(" ".join(str(a.get("value", a.get("description", ""))) for a in args))
        for e in self.browser.events("Runtime.exceptionThrown", self.session):
            out.append(e["params"]["exceptionDetails"].get("exception", {}).get("description", "exception"))
        return out

    def screenshot(self, path=None, full_page: bool = False) -> bytes:
        """PNG of the viewport (or the whole page); written atomically to ``path`` where given."""
        params = {"format": "png", "captureBeyondViewport": full_page}
        if full_page:
            metrics = self.send("Page.getLayoutMetrics")
            size = metrics.get("cssContentSize") or metrics["contentSize"]
            params["clip"] = {"x": 0, "y": 0, "width": size["width"], "height": size["height"], "scale": 1}
        png = base64.b64decode(self.send("Page.captureScreenshot", params, timeout=120)["data"])
        if path is not None:
            from ucsnet_deploy.common.fsutil import write_bytes_atomic

            write_bytes_atomic(path, png)
        return png
