import sys
import os
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # the tests run BLAS single-threaded, as the CLI does
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

import socket
import threading
import time

import pytest

import helpers


def pytest_configure(config):
    """A bad $GRASP_EXPLORER_TEST_WAIT_FACTOR stops the session before any test runs."""
    try:
        helpers.wait_factor()
    except ValueError as exc:
        raise pytest.UsageError(str(exc)) from None


def pytest_report_header(config):
    return f"waits: x{helpers.wait_factor():g} (${helpers.WAIT_FACTOR_ENV}, default 1)"


class LiveServer:
    """The composed application served by uvicorn on a free loopback port, in a thread."""

    def __init__(self, app):
        import uvicorn

        self.sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self.sock.bind(("127.0.0.1", 0))
        self.port = self.sock.getsockname()[1]
        self.url = f"http://127.0.0.1:{self.port}"
        self.server = uvicorn.Server(uvicorn.Config(app, log_level="warning", lifespan="off"))
        self.thread = threading.Thread(target=self.server.run, kwargs={"sockets": [self.sock]}, daemon=True)

    def __enter__(self):
        self.thread.start()
        deadline = time.monotonic() + helpers.wait_s(20)
        while not self.server.started:
            if time.monotonic() > deadline or not self.thread.is_alive():
                raise RuntimeError("the test server did not start")
            time.sleep(0.02)
        return self

    def __exit__(self, *exc):
        self.server.should_exit = True
        self.thread.join(timeout=helpers.wait_s(10))
        self.sock.close()


@pytest.fixture(scope="session")
def live_server():
    from grasp_explorer.main import build_app

    with LiveServer(build_app()) as srv:
        yield srv


CHROMIUM_ARGS = ["--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                 "--disable-background-networking", "--disable-component-update", "--disable-sync"]
ARTIFACTS = Path(__file__).resolve().parents[1] / "tests" / "artifacts"


class ScaledBrowser:
    """A Playwright Browser whose new contexts and pages wait ``helpers.wait_ms(30 s)`` by default
    (Playwright's 30 s times the wait factor) for actions and navigations; everything else is the
    Browser's."""

    def __init__(self, browser) -> None:
        self._browser = browser

    def __getattr__(self, name):
        return getattr(self._browser, name)

    def new_context(self, *args, **kwargs):
        context = self._browser.new_context(*args, **kwargs)
        helpers.scale_default_timeouts(context)
        return context

    def new_page(self, *args, **kwargs):
        page = self._browser.new_page(*args, **kwargs)
        helpers.scale_default_timeouts(page.context)
        helpers.scale_default_timeouts(page)
        return page


@pytest.fixture(scope="session")
def browser():
    """Debian's Chromium driven by Playwright, headless ($GRASP_EXPLORER_CHROMIUM overrides the path),
    as a :class:`ScaledBrowser`."""
    import os

    from playwright.sync_api import sync_playwright

    path = os.environ.get("GRASP_EXPLORER_CHROMIUM", "/usr/bin/chromium")
    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=path, args=CHROMIUM_ARGS, headless=True)
        yield ScaledBrowser(b)
        b.close()


def pytest_sessionfinish(session, exitstatus):
    """Fail the run if anything imported a second copy of the package through the repository root
    (``server.engine`` next to ``grasp_explorer.engine``): see tests/test_packaging.py."""
    folders = [(ROOT / f).resolve() for f in ("server", "frontend", "models")]
    copies = []
    for name, module in list(sys.modules.items()):
        file = getattr(module, "__file__", None)
        if file and name.split(".")[0] != "grasp_explorer" and any(
                Path(file).resolve().is_relative_to(f) for f in folders):
            copies.append(name)
    if copies:
        print(f"\nERROR: a second copy of the package was imported: {sorted(copies)}", file=sys.stderr)
        session.exitstatus = 1
