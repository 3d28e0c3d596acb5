"""Headless Chromium driven over the DevTools protocol on a pipe (``--remote-debugging-pipe``): load a page, wait
until its ``document.title`` says it is done, take a screenshot of exactly the viewport, evaluate script.

Used by the web viewer's tests and ``bench/web_fps.py``. WebGL2 comes from SwiftShader (``--use-angle=swiftshader
--enable-unsafe-swiftshader``), so no GPU or display is needed. Messages are JSON objects terminated by a NUL
byte: commands go to the browser's fd 3, replies and events come from its fd 4.
"""

from __future__ import annotations

import base64
import fcntl
import json
import os
import select
import shutil
import subprocess
import tempfile
import time

FLAGS = ("--headless=new", "--no-sandbox", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
         "--disable-gpu-sandbox", "--no-first-run", "--no-default-browser-check", "--disable-extensions",
         "--hide-scrollbars", "--mute-audio", "--force-device-scale-factor=1", "--remote-debugging-pipe")


def find_chromium() -> str | None:
    """The Chromium executable ($STRATA_CHROMIUM, or chromium / chromium-browser / google-chrome on PATH)."""
    for name in (os.environ.get("STRATA_CHROMIUM"), "chromium", "chromium-browser", "google-chrome"):
        if name and shutil.which(name):
            return shutil.which(name)
    return None


def _high(fd: int) -> int:
    """``fd`` moved above 9, so that placing the pipes at 3 and 4 in the child cannot overwrite either."""
    moved = fcntl.fcntl(fd, fcntl.F_DUPFD_CLOEXEC, 10)
    os.close(fd)
    return moved


class ChromiumError(RuntimeError):
    pass


class Chromium:
    """One headless browser with one page (a context manager)."""

    def __init__(self, executable: str | None = None, timeout: float = 60.0, extra_flags: tuple[str, ...] = ()):
        exe = executable or find_chromium()
        if exe is None:
            raise ChromiumError("chromium not found")
        self.timeout = timeout
        self.profile = tempfile.mkdtemp(prefix="strata-chromium-")
        to_browser_r, self._to_browser = (_high(fd) for fd in os.pipe())
        self._from_browser, from_browser_w = (_high(fd) for fd in os.pipe())

        def _fds() -> None:  # in the child: the pipes at fds 3 and 4
            os.dup2(to_browser_r, 3)
            os.dup2(from_browser_w, 4)

        log = None if os.environ.get("STRATA_CHROMIUM_LOG") else subprocess.DEVNULL  # set it to see the browser's
        self.process = subprocess.Popen([exe, *FLAGS, *extra_flags, f"--user-data-dir={self.profile}", "about:blank"],
                                        preexec_fn=_fds, pass_fds=(3, 4), stdout=subprocess.DEVNULL, stderr=log)
        os.close(to_browser_r)
        os.close(from_browser_w)
        self._buffer = b""
        self._next = 0
        self.session = None
        targets = self.call("Target.getTargets")["targetInfos"]
        page = next((t for t in targets if t["type"] == "page"), None)
        target = page["targetId"] if page else self.call("Target.createTarget", url="about:blank")["targetId"]
        self.session = self.call("Target.attachToTarget", targetId=target, flatten=True)["sessionId"]
        self.call("Runtime.enable")
        self.console: list[str] = []

    def __enter__(self) -> Chromium:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        try:
            self.call("Browser.close", session=False)
        except Exception:  # the browser may be gone already
            pass
        try:
            self.process.wait(10)
        except subprocess.TimeoutExpired:
            self.process.kill()
            self.process.wait()
        for fd in (self._to_browser, self._from_browser):
            try:
                os.close(fd)
            except OSError:
                pass
        shutil.rmtree(self.profile, ignore_errors=True)

    def _read_message(self, deadline: float) -> dict:
        while b"\0" not in self._buffer:
            if time.monotonic() > deadline:
                raise ChromiumError("timed out waiting for the browser")
            ready, _, _ = select.select([self._from_browser], [], [], 0.5)
            if ready:
                chunk = os.read(self._from_browser, 1 << 20)
                if not chunk:
                    raise ChromiumError("the browser closed its pipe")
                self._buffer += chunk
        message, _, self._buffer = self._buffer.partition(b"\0")
        return json.loads(message)

    def call(self, method: str, session: bool = True, **params) -> dict:
        self._next += 1
        message = {"id": self._next, "method": method, "params": params}
        if session and self.session:
            message["sessionId"] = self.session
        os.write(self._to_browser, json.dumps(message).encode() + b"\0")
        deadline = time.monotonic() + self.timeout
        while True:
            reply = self._read_message(deadline)
            if reply.get("method") == "Runtime.consoleAPICalled":
                self.console.append(" ".join(str(a.get("value", a.get("description", ""))) for a in
                                             reply["params"].get("args", [])))
            if reply.get("method") == "Runtime.exceptionThrown":
                self.console.append(str(reply["params"]["exceptionDetails"].get("exception", {}).get("description")))
            if reply.get("id") == self._next:
                if "error" in reply:
                    raise ChromiumError(f"{method}: {reply['error'].get('message')}")
                return reply.get("result", {})

    def evaluate(self, expression: str, await_promise: bool = False):
        result = self.call("Runtime.evaluate", expression=expression, returnByValue=True, awaitPromise=await_promise)
        if "exceptionDetails" in result:
            raise ChromiumError(f"{expression}: {result['exceptionDetails'].get('text')}")
        return result["result"].get("value")

    def load(self, url: str, width: int, height: int, timeout: float | None = None) -> str:
        """Open ``url`` in a ``width`` × ``height`` viewport and wait until the title starts with ``strata:``;
        the title."""
        self.call("Emulation.setDeviceMetricsOverride", width=width, height=height, deviceScaleFactor=1, mobile=False)
        self.call("Page.navigate", url=url)
        deadline = time.monotonic() + (timeout or self.timeout)
        while time.monotonic() < deadline:
            title = self.evaluate("document.title") or ""
            if title.startswith("strata:"):
                return title
            time.sleep(0.1)
        raise ChromiumError(f"{url}: the page did not finish within {timeout or self.timeout} s "
                            f"(console: {' | '.join(self.console[-5:])})")

    def screenshot(self, width: int, height: int) -> bytes:
        """A PNG of the viewport's top-left ``width`` × ``height`` CSS pixels."""
        data = self.call("Page.captureScreenshot", format="png",
                         clip={"x": 0, "y": 0, "width": width, "height": height, "scale": 1})["data"]
        return base64.b64decode(data)
