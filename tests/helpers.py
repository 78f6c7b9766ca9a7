"""Shared test helpers: subspace comparison by principal angles, polling for a condition, and the
waits of the browser tests, all scaled by one factor ($GRASP_EXPLORER_TEST_WAIT_FACTOR)."""

from __future__ import annotations

import math
import os
import sys
import time
import warnings
from typing import Callable

import numpy as np
from scipy.linalg import subspace_angles


def max_angle(a: np.ndarray, b: np.ndarray) -> float:
    """Largest principal angle (rad) between range(a) and range(b); both must be non-empty."""
    return float(np.max(subspace_angles(np.asarray(a, float), np.asarray(b, float))))


def _full_column_rank(m: np.ndarray, rtol: float = 1e-9) -> bool:
    """Independent columns, decided on the unit-scaled columns against ``rtol`` (not numpy's
    rounding-level default, which takes columns dependent to 1e-13 for independent ones)."""
    if m.shape[1] == 0:
        return True
    norms = np.linalg.norm(m, axis=0)
    if not np.all(norms > 0):
        return False
    s = np.linalg.svd(m / norms, compute_uv=False)
    return bool(s[-1] > rtol * s[0]) and len(s) == m.shape[1]


def assert_same_span(a: np.ndarray, b: np.ndarray, tol: float = 1e-7) -> None:
    """range(a) == range(b): same dimension (columns of independent bases) and all principal angles < tol."""
    a = np.asarray(a, float)
    b = np.asarray(b, float)
    assert _full_column_rank(a), "first basis is not of full column rank"
    assert _full_column_rank(b), "second basis is not of full column rank"
    assert a.shape[1] == b.shape[1], f"dimensions differ: {a.shape[1]} != {b.shape[1]}"
    if a.shape[1]:
        assert max_angle(a, b) < tol, f"largest principal angle {max_angle(a, b):.3g} rad"


def assert_in_span(vectors: np.ndarray, basis: np.ndarray, tol: float = 1e-7) -> None:
    """Every column of ``vectors`` lies in range(basis) (relative residual of the projection < tol)."""
    vectors = np.asarray(vectors, float)
    q, _ = np.linalg.qr(basis)
    resid = vectors - q @ (q.T @ vectors)
    rel = np.linalg.norm(resid, axis=0) / np.linalg.norm(vectors, axis=0)
    assert np.all(rel < tol), f"relative residuals {rel}"


#: How many times longer every wait of the tests lasts (a float >= 1, default 1): set it on a busy or
#: slow machine.  It scales timeouts only, never what a test asserts about a duration.
WAIT_FACTOR_ENV = "GRASP_EXPLORER_TEST_WAIT_FACTOR"

#: Playwright's own default timeout (ms); the session's pages and contexts get ``wait_ms`` of it.
PLAYWRIGHT_DEFAULT_MS = 30_000.0


def wait_factor() -> float:
    """The factor of $GRASP_EXPLORER_TEST_WAIT_FACTOR (1 when unset); ValueError unless a finite float >= 1."""
    raw = os.environ.get(WAIT_FACTOR_ENV, "").strip()
    if not raw:
        return 1.0
    try:
        factor = float(raw)
    except ValueError:
        factor = math.nan
    if not (math.isfinite(factor) and factor >= 1.0):
        raise ValueError(f"{WAIT_FACTOR_ENV}={raw!r} is not a number >= 1 (the factor by which the tests' "
                         f"waits are made longer on a busy machine; unset means 1)")
    return factor


def wait_s(seconds: float) -> float:
    """A wait of ``seconds`` (a timeout, a polling deadline) scaled by the wait factor."""
    return seconds * wait_factor()


def wait_ms(ms: float) -> float:
    """A Playwright timeout of ``ms`` milliseconds scaled by the wait factor."""
    return ms * wait_factor()


def scale_default_timeouts(target) -> None:
    """Give a Playwright BrowserContext or Page the scaled default timeouts (actions and navigation)."""
    target.set_default_timeout(wait_ms(PLAYWRIGHT_DEFAULT_MS))
    target.set_default_navigation_timeout(wait_ms(PLAYWRIGHT_DEFAULT_MS))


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


def wait_for(predicate: Callable[[], object], timeout: float = 10.0, interval: float = 0.01) -> bool:
    """Poll ``predicate`` every ``interval`` seconds until it is true (True) or ``wait_s(timeout)`` passes (False)."""
    deadline = time.monotonic() + wait_s(timeout)
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(interval)
    return False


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
