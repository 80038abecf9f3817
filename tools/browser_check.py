"""Load stratopt's pages in headless Chromium with the network off; screenshot; fail on problems.

    python tools/browser_check.py [--out docs/screenshots] [--keep DIR]

What it does (issue 29, item 5):

1. writes the hexapod report (``stratopt solve configs/hexapod_constant.yaml --outputs report``)
   and builds the docs (``mkdocs build --strict``) into a temporary directory;
2. starts Chromium (Debian's ``chromium``) headless, with every host name resolving to nothing
   (``--host-resolver-rules="MAP * ~NOTFOUND"``) and a proxy to a closed loopback port, and
   drives it over the DevTools protocol on a pipe (``--remote-debugging-pipe``: JSON messages
   separated by NUL bytes on file descriptors 3 and 4; no websocket, no extra package);
3. loads ``report.html`` and three docs pages (API reference, YAML reference, Mathematics) at a
   1280 x 900 viewport, and fails on

   * a console error or an uncaught exception (``Runtime.consoleAPICalled`` of type error or
     assert, ``Runtime.exceptionThrown``, ``Log.entryAdded`` of level error),
   * a request to anything but ``file:``, ``data:``, ``about:`` or ``blob:`` URLs
     (``Network.requestWillBeSent``),
   * a page wider than its viewport (``document.documentElement.scrollWidth > innerWidth``),
   * on the report: no typeset equation (``<math>``), no interactive figure, a hover over the
     inputs figure that does not show the segment, stratum, time and state, or a wheel zoom
     that does not change the time axis;
4. writes screenshots (PNG) to ``--out``: the report's equations, its interactive inputs
   figure with the hover tooltip, the API reference, the YAML reference and the mathematics.

Exit 0 when every page passes, 1 with the problems listed, 2 when Chromium is missing.
"""

from __future__ import annotations

import argparse
import base64
import contextlib
import fcntl
import functools
import http.server
import json
import os
import queue
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
VIEWPORT = (1280, 900)
BROWSERS = ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable")
LOCAL_SCHEMES = ("file:", "data:", "about:", "blob:")
LOOPBACK = "127.0.0.1"
REPLY_TIMEOUT = 60.0
"""Seconds to wait for one DevTools reply (a hang guard, not a measurement)."""
SETTLE = 0.5
"""Seconds after the load event for late requests and script errors to arrive."""
MIN_EQUATIONS = {"report": 8, "api_reference": 5, "mathematics": 40}
"""Typeset equations (``<math>`` elements) a page must show at least."""
SCROLL_MARGIN = 260
"""Pixels left above an element scrolled to for a screenshot (its heading)."""
DOCS_PAGES = {
    "api_reference": "api_reference/index.html",
    "yaml_reference": "reference/index.html",
    "mathematics": "mathematics/index.html",
}


def find_browser() -> str | None:
    """The Chromium executable on PATH, or None."""
    for name in BROWSERS:
        path = shutil.which(name)
        if path:
            return path
    return None


FIRST_HIGH_FD = 10
"""Pipe ends are moved to descriptors from here on, clear of 3 and 4 where the child needs
them."""


def _high(fd: int) -> int:
    """``fd`` moved to a descriptor >= :data:`FIRST_HIGH_FD` (close-on-exec, as pipes are)."""
    moved = fcntl.fcntl(fd, fcntl.F_DUPFD_CLOEXEC, FIRST_HIGH_FD)
    os.close(fd)
    return moved


class DevTools:
    """A DevTools-protocol client over Chromium's ``--remote-debugging-pipe``."""

    def __init__(self, browser: str, profile: Path) -> None:
        to_browser_r, self._to_browser = (_high(fd) for fd in os.pipe())
        self._from_browser, from_browser_w = (_high(fd) for fd in os.pipe())

        def plumb() -> None:  # in the child: fd 3 reads commands, fd 4 writes replies
            os.dup2(to_browser_r, 3)  # dup2's copies are inheritable; the pipes' ends are not
            os.dup2(from_browser_w, 4)

        args = [
            browser,
            "--headless",
            "--remote-debugging-pipe",
            "--disable-gpu",
            "--no-first-run",
            "--no-default-browser-check",
            "--disable-extensions",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            "--hide-scrollbars",
            # no host name resolves (the loopback address of the docs' server excepted)
            f"--host-resolver-rules=MAP * ~NOTFOUND, EXCLUDE {LOOPBACK}",
            "--proxy-server=127.0.0.1:9",
            f"--user-data-dir={profile}",
            f"--window-size={VIEWPORT[0]},{VIEWPORT[1]}",
        ]
        if os.geteuid() == 0:
            args.append("--no-sandbox")  # Chromium refuses to run its sandbox as root
        self.process = subprocess.Popen(
            [*args, "about:blank"],
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            close_fds=False,
            preexec_fn=plumb,
        )
        os.close(to_browser_r)
        os.close(from_browser_w)
        self._next = 0
        self._replies: dict[int, dict] = {}
        self.events: queue.Queue[dict] = queue.Queue()
        self._cond = threading.Condition()
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        buffer = b""
        while True:
            chunk = os.read(self._from_browser, 1 << 16)
            if not chunk:
                with self._cond:
                    self._cond.notify_all()
                return
            buffer += chunk
            while b"\0" in buffer:
                raw, buffer = buffer.split(b"\0", 1)
                message = json.loads(raw)
                if "id" in message:
                    with self._cond:
                        self._replies[message["id"]] = message
                        self._cond.notify_all()
                else:
                    self.events.put(message)

    def send(self, method: str, params: dict | None = None, session: str | None = None) -> dict:
        """Send a command and wait for its reply; raise on an error reply."""
        self._next += 1
        ident = self._next
        message: dict[str, Any] = {"id": ident, "method": method, "params": params or {}}
        if session:
            message["sessionId"] = session
        os.write(self._to_browser, json.dumps(message).encode() + b"\0")
        deadline = time.monotonic() + REPLY_TIMEOUT
        with self._cond:
            while ident not in self._replies:
                left = deadline - time.monotonic()
                if left <= 0 or self.process.poll() is not None:
                    raise RuntimeError(f"no reply from Chromium to {method}")
                self._cond.wait(left)
            reply = self._replies.pop(ident)
        if "error" in reply:
            raise RuntimeError(f"{method}: {reply['error']}")
        return reply.get("result", {})

    def drain(self) -> list[dict]:
        out = []
        while True:
            try:
                out.append(self.events.get_nowait())
            except queue.Empty:
                return out

    def wait_event(self, method: str, session: str, timeout: float = REPLY_TIMEOUT) -> list[dict]:
        """Events until ``method`` arrives for ``session`` (all of them, that one last)."""
        seen = []
        deadline = time.monotonic() + timeout
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                raise RuntimeError(f"no {method} from Chromium")
            try:
                event = self.events.get(timeout=left)
            except queue.Empty:
                continue
            seen.append(event)
            if event.get("method") == method and event.get("sessionId") == session:
                return seen

    def close(self) -> None:
        with contextlib.suppress(RuntimeError, OSError):
            self.send("Browser.close")
        try:
            self.process.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self.process.kill()
            self.process.wait()
        os.close(self._to_browser)


@dataclass
class PageResult:
    """What one page did: requests, errors, sizes, and the problems found."""

    name: str
    url: str
    requests: list[str] = field(default_factory=list)
    errors: list[str] = field(default_factory=list)
    metrics: dict[str, Any] = field(default_factory=dict)
    problems: list[str] = field(default_factory=list)
    screenshots: list[Path] = field(default_factory=list)


def _problems_of(events: list[dict], result: PageResult, local: tuple[str, ...]) -> None:
    for event in events:
        method, params = event.get("method"), event.get("params", {})
        if method == "Network.requestWillBeSent":
            url = params.get("request", {}).get("url", "")
            result.requests.append(url)
            if not url.startswith(local):
                result.problems.append(f"request to a remote URL: {url}")
        elif method == "Network.loadingFailed" and not params.get("canceled"):
            result.problems.append(f"a load failed: {params.get('errorText')}")
        elif method == "Runtime.consoleAPICalled" and params.get("type") in ("error", "assert"):
            text = " ".join(str(a.get("value", a.get("description", ""))) for a in params["args"])
            result.errors.append(text)
            result.problems.append(f"console error: {text}")
        elif method == "Runtime.exceptionThrown":
            details = params.get("exceptionDetails", {})
            text = details.get("exception", {}).get("description") or details.get("text", "")
            result.errors.append(text)
            result.problems.append(f"uncaught exception: {text}")
        elif method == "Log.entryAdded" and params.get("entry", {}).get("level") == "error":
            text = params["entry"].get("text", "")
            result.errors.append(text)
            result.problems.append(f"console error: {text}")


def _evaluate(tools: DevTools, session: str, expression: str) -> Any:
    reply = tools.send(
        "Runtime.evaluate",
        {"expression": expression, "returnByValue": True, "awaitPromise": True},
        session,
    )
    if "exceptionDetails" in reply:
        raise RuntimeError(f"evaluate failed: {reply['exceptionDetails'].get('text')}")
    return reply["result"].get("value")


def _screenshot(tools: DevTools, session: str, path: Path) -> Path:
    data = tools.send("Page.captureScreenshot", {"format": "png"}, session)["data"]
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(base64.b64decode(data))
    return path


SIZES = """JSON.stringify({scrollWidth: document.documentElement.scrollWidth,
  innerWidth: window.innerWidth, math: document.querySelectorAll('math').length,
  figures: document.querySelectorAll('.so-fig svg').length,
  wide: Array.from(document.querySelectorAll('body *')).filter(function (e) {
    var r = e.getBoundingClientRect(); return r.right > window.innerWidth + 1 && r.width > 0
      && getComputedStyle(e).position !== 'fixed' && !e.closest('[style*=overflow], pre, .so-table, math');
  }).slice(0, 5).map(function (e) { return e.tagName + '.' + e.className; })})"""


def check_page(
    tools: DevTools,
    name: str,
    url: str,
    out: Path,
    shots: dict[str, str],
    local: tuple[str, ...] = LOCAL_SCHEMES,
) -> PageResult:
    """Load ``url`` in a new tab and check it; ``shots`` maps a screenshot name to a CSS
    selector scrolled to the top first (``""``: the top of the page); a request to a URL that
    starts with none of ``local`` is a problem."""
    result = PageResult(name, url)
    target = tools.send("Target.createTarget", {"url": "about:blank"})["targetId"]
    session = tools.send("Target.attachToTarget", {"targetId": target, "flatten": True})[
        "sessionId"
    ]
    for domain in ("Page", "Runtime", "Log", "Network"):
        tools.send(f"{domain}.enable", {}, session)
    tools.send(
        "Emulation.setDeviceMetricsOverride",
        {"width": VIEWPORT[0], "height": VIEWPORT[1], "deviceScaleFactor": 1, "mobile": False},
        session,
    )
    tools.drain()
    tools.send("Page.navigate", {"url": url}, session)
    events = tools.wait_event("Page.loadEventFired", session)
    time.sleep(SETTLE)
    events += tools.drain()
    sizes = json.loads(_evaluate(tools, session, SIZES))
    result.metrics.update(sizes)
    where = _evaluate(tools, session, "document.URL")
    if not str(where).startswith(url.split("#")[0]):
        result.problems.append(f"the page did not load: the tab shows {where}")
    least = MIN_EQUATIONS.get(name, 0)
    if sizes["math"] < least:
        result.problems.append(f"{sizes['math']} typeset equations (<math>), expected >= {least}")
    if sizes["scrollWidth"] > sizes["innerWidth"]:
        result.problems.append(
            f"page wider than its viewport: scrollWidth {sizes['scrollWidth']} > "
            f"{sizes['innerWidth']} ({', '.join(sizes['wide']) or 'no element found'})"
        )
    if name == "report":
        _check_report(tools, session, result, out)
    for shot, selector in shots.items():
        scroll = (
            f"document.querySelector({json.dumps(selector)}).scrollIntoView(); "
            f"window.scrollBy(0, -{SCROLL_MARGIN})"
            if selector
            else "window.scrollTo(0, 0)"
        )
        _evaluate(tools, session, scroll)
        time.sleep(0.1)
        result.screenshots.append(_screenshot(tools, session, out / f"{shot}.png"))
    events += tools.drain()
    _problems_of(events, result, local)
    tools.send("Target.closeTarget", {"targetId": target})
    return result


def _check_report(tools: DevTools, session: str, result: PageResult, out: Path) -> None:
    """Interactive figures, hover and zoom on the inputs figure."""
    if result.metrics["figures"] < 5:
        result.problems.append(f"only {result.metrics['figures']} interactive figures")
        return
    _evaluate(tools, session, "document.getElementById('so-inputs').scrollIntoView()")
    time.sleep(0.1)
    box = json.loads(
        _evaluate(
            tools,
            session,
            "JSON.stringify(document.querySelector('#so-inputs svg').getBoundingClientRect())",
        )
    )
    ticks = (
        "Array.from(document.querySelectorAll('#so-inputs svg text'))"
        ".map(function (t) { return t.textContent; }).join('|')"
    )
    before = _evaluate(tools, session, ticks)
    x, y = box["left"] + 0.42 * box["width"], box["top"] + 0.5 * box["height"]
    tools.send(
        "Input.dispatchMouseEvent",
        {"type": "mouseWheel", "x": x, "y": y, "deltaX": 0, "deltaY": -400},
        session,
    )
    time.sleep(0.1)
    after = _evaluate(tools, session, ticks)
    if after == before:
        result.problems.append("a wheel over the inputs figure did not zoom (same time axis)")
    tools.send("Input.dispatchMouseEvent", {"type": "mouseMoved", "x": x, "y": y}, session)
    time.sleep(0.1)
    tip = json.loads(
        _evaluate(
            tools,
            session,
            "JSON.stringify({text: document.querySelector('.so-tip').innerText, display: "
            "getComputedStyle(document.querySelector('.so-tip')).display})",
        )
    )
    result.metrics["hover"] = tip["text"]
    needed = ("t = ", "segment", "stratum", "u1", "x")
    if tip["display"] == "none" or not all(word in tip["text"] for word in needed):
        result.problems.append(
            f"hover over the inputs figure shows no segment/stratum/state: {tip}"
        )
    result.screenshots.append(_screenshot(tools, session, out / "report_interactive.png"))
    tools.send("Input.dispatchMouseEvent", {"type": "mouseMoved", "x": 2, "y": 2}, session)


def _run(args: list[str], what: str) -> None:
    done = subprocess.run(args, cwd=ROOT, capture_output=True, text=True, check=False)
    if done.returncode not in (0, 5):  # 5: the hexapod's prescribed timing breaks its limits
        raise RuntimeError(f"{what} failed (exit {done.returncode}):\n{done.stderr[-3000:]}")


def build_pages(work: Path) -> dict[str, Path]:
    """The hexapod report and the docs site in ``work``: name -> HTML file."""
    report = work / "hexapod"
    _run(
        [sys.executable, "-m", "stratopt", "solve", str(ROOT / "configs" / "hexapod_constant.yaml")]
        + ["-o", str(report), "-q", "--outputs", "report", "--force"],
        "stratopt solve",
    )
    site = work / "site"
    _run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "-q", "-f", str(ROOT / "mkdocs.yml")]
        + ["-d", str(site)],
        "mkdocs build --strict",
    )
    return {"report": report / "report.html", "site": site}


SCREENSHOTS = {
    "report": {"report_equations": "div.equation"},
    "api_reference": {"api_reference": ""},
    "yaml_reference": {"yaml_reference": "table"},
    "mathematics": {"mathematics": ""},
}
"""Screenshots per page: name -> the element scrolled to the top (``""``: the page's top)."""


class _Quiet(http.server.SimpleHTTPRequestHandler):
    def log_message(self, format: str, *args: Any) -> None:
        pass


@contextlib.contextmanager
def serve(directory: Path):
    """The docs site over HTTP on the loopback interface (a random free port), as ``mkdocs
    serve`` or a web server shows it: its search runs in a Web Worker, which a ``file:`` page may
    not start. Yields the base URL."""
    handler = functools.partial(_Quiet, directory=str(directory))
    server = http.server.ThreadingHTTPServer((LOOPBACK, 0), handler)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        yield f"http://{LOOPBACK}:{server.server_address[1]}/"
    finally:
        server.shutdown()
        server.server_close()
        thread.join()


def check_all(out: Path, work: Path, browser: str) -> list[PageResult]:
    """Build the pages in ``work``, check them in ``browser``, screenshots to ``out``."""
    pages = build_pages(work)
    tools = DevTools(browser, work / "profile")
    try:
        results = [
            check_page(
                tools, "report", pages["report"].resolve().as_uri(), out, SCREENSHOTS["report"]
            )
        ]
        with serve(work / "site") as base:
            local = (*LOCAL_SCHEMES, base)
            for name, rel in DOCS_PAGES.items():
                url = base + rel.removesuffix("index.html")
                results.append(check_page(tools, name, url, out, SCREENSHOTS[name], local))
        return results
    finally:
        tools.close()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", type=Path, default=ROOT / "docs" / "screenshots")
    parser.add_argument("--keep", type=Path, help="build the pages here (default: a temp dir)")
    opts = parser.parse_args(argv)
    browser = find_browser()
    if browser is None:
        print("browser_check: no Chromium on PATH (apt-get install chromium)", file=sys.stderr)
        return 2
    with tempfile.TemporaryDirectory(prefix="stratopt-browser-") as tmp:
        work = opts.keep or Path(tmp)
        results = check_all(opts.out, work, browser)
    failed = False
    for r in results:
        print(
            f"{r.name} ({r.url}): {len(r.requests)} requests, {len(r.errors)} console "
            f"errors, scrollWidth {r.metrics.get('scrollWidth')} / viewport "
            f"{r.metrics.get('innerWidth')}, {r.metrics.get('math')} equations"
            + (f", {r.metrics.get('figures')} interactive figures" if r.name == "report" else "")
        )
        for shot in r.screenshots:
            print(f"  screenshot {shot}")
        for problem in r.problems:
            failed = True
            print(f"  FAIL {problem}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
