import sys
import os
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # the tests run BLAS single-threaded, as the CLI does
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

import pytest

import support


def pytest_configure(config):
    """A bad $GRASP_EXPLORER_TEST_WAIT_FACTOR stops the session before any test runs."""
    try:
        support.wait_factor()
    except ValueError as exc:
        raise pytest.UsageError(str(exc)) from None


def pytest_report_header(config):
    return f"waits: x{support.wait_factor():g} (${support.WAIT_FACTOR_ENV}, default 1)"


@pytest.hookimpl(tryfirst=True)  # before -m selects
def pytest_collection_modifyitems(config, items):
    """Every test that uses the browser is marked ``browser`` (``make test-fast`` leaves them out)."""
    for item in items:
        if "browser" in getattr(item, "fixturenames", ()):
            item.add_marker(pytest.mark.browser)


@pytest.fixture(scope="module")
def app_server(request):
    """The composed application (``build_app``) served live on a loopback port, one per test module:
    ``(app, srv)`` (a :class:`support.LiveServer`).  A module whose server differs says how in
    ``APP_SERVER``, a dict of ``build_app``'s keyword arguments (default: none, the server
    ``grasp-explorer serve`` runs)."""
    from grasp_explorer.main import build_app

    app = build_app(**getattr(request.module, "APP_SERVER", {}))
    with support.LiveServer(app) as srv:
        yield app, srv


@pytest.fixture(scope="module")
def tab():
    """A :class:`~grasp_explorer.frontend.tab.Tab` on a Viser server no browser connects to
    (:func:`support.offline_tab`), one per test module (a module may define its own ``tab``)."""
    with support.offline_tab() as tab:
        yield tab


@pytest.fixture(scope="session")
def browser():
    """Debian's Chromium driven by Playwright, headless ($GRASP_EXPLORER_CHROMIUM overrides the path),
    as a :class:`support.ScaledBrowser`."""
    from playwright.sync_api import sync_playwright

    path = os.environ.get("GRASP_EXPLORER_CHROMIUM", "/usr/bin/chromium")
    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=path, args=support.CHROMIUM_ARGS, headless=True)
        yield support.ScaledBrowser(b)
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
