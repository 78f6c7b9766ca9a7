"""The tests' waits: one factor ($GRASP_EXPLORER_TEST_WAIT_FACTOR) that makes every timeout longer on a
busy machine, and :func:`wait_for`, the one poll of a condition under a deadline."""

from __future__ import annotations

import math
import os
import time
from typing import Callable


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


def wait_for(predicate: Callable[[], object], timeout: float = 15.0, interval: float = 0.02) -> bool:
    """Poll ``predicate`` every ``interval`` seconds until it is true (True) or ``wait_s(timeout)`` passes
    (then it is asked once more: True if it holds at the deadline, else False)."""
    deadline = time.monotonic() + wait_s(timeout)
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(interval)
    return bool(predicate())
