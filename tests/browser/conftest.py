"""Fixtures of the browser tests: a real ``idopt serve`` per module, headless Chromium (Debian's
``/usr/bin/chromium``, driven by Python Playwright with ``executable_path``), and a guarded page
that records every JavaScript error and every URL the page asks for.

Without Chromium (or Playwright) the tests skip with the reason; with ``IDOPT_REQUIRE_BROWSER=1``
(CI) they fail instead. Screenshots go to ``artifacts/screenshots/`` at the repository root.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from urllib.parse import urlsplit

import httpx
import pytest

from tests.api.conftest import SUBSEA_QUICK
from tests.api.server import Server

REPO = Path(__file__).resolve().parents[2]
SCREENSHOTS = REPO / "artifacts" / "screenshots"
CHROMIUM = Path(os.environ.get("IDOPT_CHROMIUM", "/usr/bin/chromium"))
CHROMIUM_ARGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
    "--disable-dev-shm-usage",
]
LOCAL_HOSTS = {"127.0.0.1"}
#: schemes that never leave the browser
INTERNAL_SCHEMES = {"data", "blob", "about", "chrome", "chrome-error"}


def _unavailable(reason: str):
    if os.environ.get("IDOPT_REQUIRE_BROWSER") == "1":
        pytest.fail(f"{reason} (IDOPT_REQUIRE_BROWSER=1)")
    pytest.skip(reason)


@pytest.fixture(scope="session")
def chromium_path() -> Path:
    if not CHROMIUM.is_file():
        _unavailable(
            f"Chromium not found at {CHROMIUM}: install Debian's chromium (apt-get install chromium) "
            f"or set IDOPT_CHROMIUM"
        )
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        _unavailable("the Python package playwright is not installed (pip install playwright)")
    return CHROMIUM


@pytest.fixture(scope="session")
def chromium(chromium_path):
    from playwright.sync_api import sync_playwright

    pw = sync_playwright().start()
    try:
        browser = pw.chromium.launch(executable_path=str(chromium_path), args=CHROMIUM_ARGS, headless=True)
    except Exception:
        pw.stop()
        raise
    try:
        yield browser
    finally:
        browser.close()
        pw.stop()


def upload_scenario(url: str, text: str) -> None:
    with httpx.Client(base_url=url, timeout=30) as client:
        r = client.post("/api/scenarios", content=text, headers={"content-type": "application/yaml"})
        assert r.status_code == 201, r.text


@pytest.fixture(scope="module")
def server(tmp_path_factory, chromium_path):
    """One real service per test module, on a free loopback port, with subsea_quick uploaded."""
    srv = Server(tmp_path_factory.mktemp("browser") / "data").start()
    try:
        upload_scenario(srv.url, SUBSEA_QUICK)
        yield srv
    finally:
        srv.stop()


@dataclass
class Guard:
    """Everything the page did that a test must check: JS errors and the URLs it asked for."""

    errors: list[str] = field(default_factory=list)
    urls: list[str] = field(default_factory=list)
    blocked: list[str] = field(default_factory=list)
    allowed: list[re.Pattern] = field(default_factory=list)

    def allow(self, pattern: str) -> None:
        """Console errors matching ``pattern`` are expected in this test (e.g. Chromium's own line for
        an HTTP 422 the test provokes)."""
        self.allowed.append(re.compile(pattern))

    def attach(self, page) -> None:
        page.on("pageerror", lambda exc: self.errors.append(f"pageerror: {exc}"))
        page.on("console", self._console)
        page.on("request", lambda req: self.urls.append(req.url))
        page.on("websocket", lambda ws: self.urls.append(ws.url))
        page.route("**/*", self._route)

    def _console(self, msg) -> None:
        if msg.type == "error":
            self.errors.append(f"console.error: {msg.text} ({msg.location.get('url', '')})")

    @staticmethod
    def local(url: str) -> bool:
        parts = urlsplit(url)
        if parts.scheme in INTERNAL_SCHEMES:
            return True
        return parts.hostname in LOCAL_HOSTS

    def _route(self, route) -> None:
        if self.local(route.request.url):
            route.continue_()
        else:
            self.blocked.append(route.request.url)
            route.abort()

    def check(self) -> None:
        errors = [e for e in self.errors if not any(p.search(e) for p in self.allowed)]
        assert not errors, "JavaScript errors on the page:\n" + "\n".join(errors)
        foreign = sorted({u for u in self.urls if not self.local(u)} | set(self.blocked))
        assert not foreign, f"the page asked for URLs outside 127.0.0.1: {foreign}"
        assert self.urls, "no request was recorded at all"


@dataclass
class UI:
    page: object
    guard: Guard
    server: Server

    def state(self) -> dict:
        return self.page.evaluate("window.idoptPage.state()")

    def screenshot(self, name: str) -> Path:
        SCREENSHOTS.mkdir(parents=True, exist_ok=True)
        path = SCREENSHOTS / f"{name}.png"
        self.page.screenshot(path=str(path), full_page=True)
        return path


def new_ui(browser, server: Server):
    """A fresh browser context with a guarded page (returns the context, to close, and the UI)."""
    context = browser.new_context(viewport={"width": 1440, "height": 1000}, reduced_motion="no-preference")
    context.set_default_timeout(30_000)
    page = context.new_page()
    guard = Guard()
    guard.attach(page)
    return context, UI(page, guard, server)


@pytest.fixture
def ui(chromium, server):
    context, ui = new_ui(chromium, server)
    try:
        yield ui
        ui.guard.check()  # a JS error or a foreign URL fails the test even after its last assert
    finally:
        context.close()
