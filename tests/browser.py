"""A headless Chromium driven over the DevTools protocol on a pipe (``--remote-debugging-pipe``:
JSON messages separated by NUL on file descriptors 3 and 4), no websocket, no extra package.

Used by tests/test_browser.py: open a page, collect what its console reports (errors,
uncaught exceptions, failed loads), evaluate JavaScript and take screenshots."""

from __future__ import annotations

import base64
import fcntl
import json
import os
import shutil
import subprocess
import tempfile
import time

#: the Chromium binaries looked for (Debian's package installs ``chromium``)
CANDIDATES = ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable")


def _above(fd: int, low: int) -> int:
    """`fd` moved to a number >= low (the old one closed)."""
    new = fcntl.fcntl(fd, fcntl.F_DUPFD, low)
    os.close(fd)
    return new


def find_chromium() -> str | None:
    for name in CANDIDATES:
        path = shutil.which(name)
        if path:
            return path
    return None


class Browser:
    """One headless Chromium with one page (target) attached; `events` collects what the
    console and the runtime report."""

    def __init__(self, binary: str, width: int = 1000, height: int = 700):
        self.profile = tempfile.mkdtemp(prefix="cdp-profile-")
        r_cmd, w_cmd = os.pipe()        # we write commands, chromium reads (its fd 3)
        r_ev, w_ev = os.pipe()          # chromium writes (its fd 4), we read
        # the child's ends above 4, so that moving them to 3 and 4 clobbers neither
        r_cmd, w_ev = (_above(fd, 10) for fd in (r_cmd, w_ev))
        args = [binary, "--headless", "--remote-debugging-pipe", "--no-first-run",
                "--no-default-browser-check", "--disable-gpu-sandbox", "--no-sandbox",
                "--enable-unsafe-swiftshader", "--use-angle=swiftshader",
                "--allow-file-access-from-files", f"--user-data-dir={self.profile}",
                f"--window-size={width},{height}", "about:blank"]

        def fds():
            os.dup2(r_cmd, 3)
            os.dup2(w_ev, 4)

        # close_fds=False: the fds dup2 makes (3 and 4) are inheritable and stay open; every
        # other fd of this process is non-inheritable (PEP 446) and closes at exec
        self.proc = subprocess.Popen(args, preexec_fn=fds, close_fds=False,
                                     stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        os.close(r_cmd)
        os.close(w_ev)
        self.w, self.r = os.fdopen(w_cmd, "wb", buffering=0), os.fdopen(r_ev, "rb", buffering=0)
        self.buf, self.next_id, self.events, self.session = b"", 0, [], None
        self.width, self.height = width, height
        targets = self.call("Target.getTargets")["targetInfos"]
        page = next(t for t in targets if t["type"] == "page")
        self.session = self.call("Target.attachToTarget", targetId=page["targetId"],
                                 flatten=True, session=None)["sessionId"]
        for domain in ("Page", "Runtime", "Log"):
            self.call(f"{domain}.enable")
        self.call("Emulation.setDeviceMetricsOverride", width=width, height=height,
                  deviceScaleFactor=1, mobile=False)

    # ---- protocol ----
    def _read(self, timeout: float) -> dict:
        end = time.monotonic() + timeout
        while b"\0" not in self.buf:
            if time.monotonic() > end or self.proc.poll() is not None:
                raise TimeoutError("no answer from chromium")
            chunk = os.read(self.r.fileno(), 1 << 20)
            if not chunk:
                raise RuntimeError("chromium closed the pipe")
            self.buf += chunk
        msg, self.buf = self.buf.split(b"\0", 1)
        return json.loads(msg)

    def call(self, method: str, timeout: float = 60.0, session=..., **params) -> dict:
        """Send a command (to the page's session unless ``session=None``) and wait for its
        answer; events that arrive meanwhile go to `events`."""
        self.next_id += 1
        msg = {"id": self.next_id, "method": method, "params": params}
        sid = self.session if session is ... else session
        if sid:
            msg["sessionId"] = sid
        self.w.write(json.dumps(msg).encode() + b"\0")
        while True:
            m = self._read(timeout)
            if m.get("id") == self.next_id:
                if "error" in m:
                    raise RuntimeError(f"{method}: {m['error']}")
                return m.get("result", {})
            if "method" in m:
                self.events.append(m)

    # ---- page ----
    def open(self, url: str, settle: float = 1.5) -> None:
        """Navigate and wait for the load event, then `settle` seconds for rendering."""
        self.call("Page.navigate", url=url)
        end = time.monotonic() + 60
        while not any(e["method"] == "Page.loadEventFired" for e in self.events):
            if time.monotonic() > end:
                raise TimeoutError(f"{url} did not load")
            self.events.append(self._read(60))
        self.wait(settle)

    def wait(self, seconds: float) -> None:
        """Let the page run (answering nothing) for `seconds`, collecting its events."""
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.eval("0")
            time.sleep(0.05)

    def eval(self, expr: str):
        """The value of a JavaScript expression (awaited if a promise); raises on a JS error."""
        r = self.call("Runtime.evaluate", expression=expr, returnByValue=True,
                      awaitPromise=True)
        if "exceptionDetails" in r:
            raise RuntimeError(f"JS error in {expr!r}: {r['exceptionDetails']}")
        return r["result"].get("value")

    def screenshot(self) -> bytes:
        """A PNG of the viewport."""
        return base64.b64decode(self.call("Page.captureScreenshot", format="png")["data"])

    def problems(self) -> list[str]:
        """What the console reported as errors: console.error/assert, uncaught exceptions and
        log entries of level error (failed loads among them)."""
        out = []
        for e in self.events:
            p = e.get("params", {})
            if e["method"] == "Runtime.exceptionThrown":
                out.append(json.dumps(p.get("exceptionDetails", {}))[:500])
            elif e["method"] == "Runtime.consoleAPICalled" and p.get("type") in ("error",
                                                                                 "assert"):
                out.append(" ".join(str(a.get("value", a.get("description", "")))
                                    for a in p.get("args", [])))
            elif e["method"] == "Log.entryAdded" and p.get("entry", {}).get("level") == "error":
                out.append(f"{p['entry'].get('text')} {p['entry'].get('url', '')}")
        return out

    def close(self) -> None:
        try:
            self.call("Browser.close", session=None, timeout=10)
        except (RuntimeError, TimeoutError, OSError):
            pass
        try:
            self.proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        self.w.close()
        self.r.close()
        shutil.rmtree(self.profile, ignore_errors=True)
