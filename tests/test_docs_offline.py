"""/docs and /redoc work offline (issue 16, part): their scripts and styles come from the installed
fastapi-offline package, not a CDN.  A real browser opens them with every request that is not to the
server itself blocked, and must render the API's operations."""

from __future__ import annotations

from urllib.parse import urlparse

from support import ARTIFACTS, LiveServer
from grasp_explorer.main import build_app
from support import wait_ms


def _block_all_but_loopback(page, blocked: list[tuple[str, str]]) -> None:
    def route(r):
        host = urlparse(r.request.url).hostname
        if host in ("127.0.0.1", "localhost"):
            r.continue_()
        else:
            blocked.append((r.request.resource_type, r.request.url))
            r.abort()
    page.route("**/*", route)


def test_docs_and_redoc_render_with_the_network_blocked(browser):
    with LiveServer(build_app(explorer=False)) as srv:
        page = browser.new_page(viewport={"width": 1920, "height": 1080})
        blocked: list[tuple[str, str]] = []
        _block_all_but_loopback(page, blocked)
        page.goto(f"{srv.url}/docs")
        page.locator(".opblock-summary-path", has_text="/api/decompose").first.wait_for(timeout=wait_ms(30_000))
        assert page.locator(".opblock").count() >= 8
        page.screenshot(path=str(ARTIFACTS / "docs_offline.png"))
        page.goto(f"{srv.url}/redoc")
        page.get_by_text("/api/decompose").first.wait_for(timeout=wait_ms(30_000))
        page.close()
        # Nothing the pages need came from outside (ReDoc still asks for its own logo from its CDN: an
        # image that is not shown blocked, harmless).
        assert not [u for kind, u in blocked if kind in ("script", "stylesheet", "fetch", "xhr")], blocked
