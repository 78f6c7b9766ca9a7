"""The browser tests' helpers (Playwright driving Debian's Chromium): the session's browser
(:class:`ScaledBrowser`, its waits scaled by the wait factor), opening a tab of the explorer and finding
its server-side Tab, the panel's rows and inputs, and screenshots in tests/artifacts/ (:func:`shot`,
:func:`settled_screenshot`)."""

from __future__ import annotations

import sys
import time
import warnings
from pathlib import Path

import numpy as np

from .waits import WAIT_FACTOR_ENV, scale_default_timeouts, wait_factor, wait_for, wait_ms, wait_s

CHROMIUM_ARGS = ["--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                 "--disable-background-networking", "--disable-component-update", "--disable-sync"]
#: Where the screenshots go (a person looks at them).
ARTIFACTS = Path(__file__).resolve().parents[1] / "artifacts"


class ScaledBrowser:
    """A Playwright Browser whose new contexts and pages wait ``wait_ms(30 s)`` by default
    (Playwright's 30 s times the wait factor) for actions and navigations; everything else is the
    Browser's."""

    def __init__(self, browser) -> None:
        self._browser = browser

    def __getattr__(self, name):
        return getattr(self._browser, name)

    def new_context(self, *args, **kwargs):
        context = self._browser.new_context(*args, **kwargs)
        scale_default_timeouts(context)
        return context

    def new_page(self, *args, **kwargs):
        page = self._browser.new_page(*args, **kwargs)
        scale_default_timeouts(page.context)
        scale_default_timeouts(page)
        return page


class SlowPageWarning(UserWarning):
    """A page did not show viser's "Connected" in time and was reloaded once."""


def wait_connected(page, timeout: float = 30.0, wait_until: str = "load") -> None:
    """Wait until ``page`` shows viser's "Connected", for ``wait_s(timeout)`` seconds.

    A page that is slow to connect (a busy machine) is not failed at once: it is reported (a
    :class:`SlowPageWarning` and a line on stderr), reloaded once (``page.reload(wait_until=...)``)
    and waited for again; only then the test fails, saying that it was retried."""
    from playwright.sync_api import TimeoutError as PlaywrightTimeoutError

    limit = wait_s(timeout)
    connected = page.get_by_text("Connected").first
    try:
        connected.wait_for(timeout=1000.0 * limit)
        return
    except PlaywrightTimeoutError:
        url = page.url
    message = f"page at {url} not connected after {limit:g} s; reloading once"
    print(message, file=sys.stderr)
    warnings.warn(message, SlowPageWarning, stacklevel=2)
    try:
        page.reload(wait_until=wait_until)
        connected.wait_for(timeout=1000.0 * limit)
    except PlaywrightTimeoutError as exc:
        raise AssertionError(f"page at {url} not connected after {limit:g} s, nor within {limit:g} s of "
                             f"one reload ({WAIT_FACTOR_ENV}={wait_factor():g})") from exc


def settled_screenshot(page, path, timeout: float = 10.0, interval: float = 0.3) -> None:
    """Save a screenshot of ``page`` at ``path`` once the picture has stopped changing: two screenshots
    ``interval`` seconds apart alike (a fixed sleep is too short when the renderer lags on a busy
    machine).  After ``wait_s(timeout)`` the last one is kept, settled or not."""
    deadline = time.monotonic() + wait_s(timeout)
    last = page.screenshot()
    while True:
        time.sleep(interval)
        image = page.screenshot()
        if image == last or time.monotonic() > deadline:
            break
        last = image
    with open(path, "wb") as out:
        out.write(image)


def scroll_to(locator, timeout: float = 10.0) -> None:
    """Scroll the element of a Playwright ``locator`` into view, again if it is re-rendered meanwhile.

    ``Locator.scroll_into_view_if_needed`` resolves the element once and fails with "Element is not
    attached to the DOM" when React replaces it while Playwright waits for it to be stable (a uPlot
    chart is rebuilt when its folder opens and when its data changes). The locator is resolved afresh
    on each try, so a replaced element is simply found again.  ``timeout`` is scaled by :func:`wait_s`.
    """
    deadline = time.monotonic() + wait_s(timeout)
    while True:
        left = deadline - time.monotonic()
        try:
            locator.scroll_into_view_if_needed(timeout=max(100.0, min(wait_ms(2000.0), 1000.0 * left)))
            return
        except Exception as exc:  # playwright's Error and TimeoutError; re-raised once time is up
            if time.monotonic() >= deadline or not _replaced_or_waiting(exc):
                raise
            time.sleep(0.05)


def _replaced_or_waiting(exc: Exception) -> bool:
    text = str(exc)
    return "not attached" in text or "Timeout" in type(exc).__name__ or "Timeout" in text


def dims_text(pid: str) -> str:
    """The dimensions line the explorer shows for preset ``pid``."""
    from grasp_explorer.engine import decompose, load_model
    from grasp_explorer.presets import preset_path

    d = decompose(load_model(preset_path(pid))).dims
    return f"dims: t={d['t']} q={d['q']} h={d['h']} e={d['e']} p={d['p']}"


def open_tab(browser, url, size: tuple[int, int] = (1920, 1080), shows: str = "dims: t="):
    """A new page on ``url``, connected and showing ``shows``, with the "software WebGL" notice closed.
    ``browser``: a Browser (``size`` is the viewport; 1920×1080 is a classroom projector) or a
    BrowserContext (its own viewport).  A page slow to connect is reloaded once
    (:func:`wait_connected`)."""
    if hasattr(browser, "new_context"):
        page = browser.new_page(viewport={"width": size[0], "height": size[1]})
    else:
        page = browser.new_page()
    page.goto(url)
    wait_connected(page)
    page.get_by_text(shows).first.wait_for(timeout=wait_ms(30_000))
    # Close the "software WebGL" notice headless Chromium gets, so the screenshots show the scene.
    notice = page.locator(".mantine-Notification-closeButton")
    if notice.count():
        notice.first.click()
    return page


def opened_tab(app, open_page):
    """``open_page()`` (a page that opens a tab) and the server-side Tab it opened: ``(page, tab)``."""
    tabs = app.state.explorer.tabs
    before = set(tabs)
    page = open_page()
    # One new Tab (the session of a first load that was reloaded by open_tab is freed meanwhile).
    assert wait_for(lambda: len(set(tabs) - before) == 1, 15), set(tabs) - before
    (cid,) = set(tabs) - before
    return page, tabs[cid]


#: Two animation frames, or a second if the page draws none (a page in the background gets no frame).
_TWO_FRAMES = """() => Promise.race([
    new Promise(done => requestAnimationFrame(() => requestAnimationFrame(() => done(true)))),
    new Promise(done => setTimeout(() => done(false), 1000))])"""


def painted(page) -> bool:
    """Wait until ``page`` has run two more animation frames (``requestAnimationFrame`` twice): the frame
    that draws what the page has received and one after it, so a screenshot shows the last update.
    False if no frame came within a second (a page that draws nothing)."""
    return bool(page.evaluate(_TWO_FRAMES))


def shot(page, name: str, moving: bool = False) -> None:
    """Save a screenshot of ``page`` as tests/artifacts/``name``.png (a person looks at them), once the
    page has painted (:func:`painted`) and, unless the picture is ``moving`` (an animation caught
    midway), once it has stopped changing: Viser's camera glides to a new view over a few frames, and a
    picture taken during the glide shows a view the user never rests on (:func:`settled_screenshot`,
    at most 3 s, scaled by the wait factor)."""
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    painted(page)
    if moving:
        page.screenshot(path=str(ARTIFACTS / f"{name}.png"))
    else:
        settled_screenshot(page, ARTIFACTS / f"{name}.png", timeout=3.0, interval=0.15)


def choose(page, label: str, option: str) -> None:
    page.get_by_label(label, exact=True).first.click()
    page.get_by_role("option", name=option, exact=True).click()


def row_of(page, label: str):
    """The panel row (label and control) whose label text starts with ``label``."""
    lab = page.get_by_text(label, exact=False).first
    return lab.locator("xpath=ancestor::div[contains(@class,'mantine-Flex-root')][1]")


def row_input(page, label: str):
    """The number input of a slider or number field whose label text starts with ``label``."""
    return row_of(page, label).locator("input.mantine-NumberInput-input").first


def table_cell(page, contact: str, column: int):
    """Text of a cell of the contact-force table (columns: contact, model, normal, tangential, …)."""
    row = page.get_by_role("row").filter(has=page.get_by_role("cell", name=contact, exact=True)).first
    return row.get_by_role("cell").nth(column)


def tab_of(app, page_index: int = -1):
    tabs = list(app.state.explorer.tabs.values())
    return tabs[page_index]


def open_on_preset(browser, app, srv, pid: str):
    """A new tab showing preset ``pid``: (page, its server-side Tab)."""
    page = open_tab(browser, srv.url)
    tab = tab_of(app)
    choose(page, "Preset", pid)
    page.get_by_text(dims_text(pid)).first.wait_for(timeout=wait_ms(15_000))
    return page, tab


def screen_point(tab, bb: dict, point) -> tuple[float, float]:
    """Where ``point`` (display units) appears on the canvas ``bb``, from the client's camera."""
    cam = tab.client.camera
    pos, target = np.asarray(cam.position, float), np.asarray(cam.look_at, float)
    f = (target - pos) / np.linalg.norm(target - pos)
    right = np.cross(f, np.asarray(cam.up_direction, float))
    right /= np.linalg.norm(right)
    up = np.cross(right, f)
    rel = np.asarray(point, float) - pos
    focal = 0.5 * bb["height"] / np.tan(0.5 * float(cam.fov))
    depth = rel @ f
    return (bb["x"] + bb["width"] / 2 + focal * (rel @ right) / depth,
            bb["y"] + bb["height"] / 2 - focal * (rel @ up) / depth)
