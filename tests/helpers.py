"""Shared test helpers: subspace comparison by principal angles, polling for a condition."""

from __future__ import annotations

import time
from typing import Callable

import numpy as np
from scipy.linalg import subspace_angles


def max_angle(a: np.ndarray, b: np.ndarray) -> float:
    """Largest principal angle (rad) between range(a) and range(b); both must be non-empty."""
    return float(np.max(subspace_angles(np.asarray(a, float), np.asarray(b, float))))


def assert_same_span(a: np.ndarray, b: np.ndarray, tol: float = 1e-7) -> None:
    """range(a) == range(b): same dimension (columns of independent bases) and all principal angles < tol."""
    a = np.asarray(a, float)
    b = np.asarray(b, float)
    assert np.linalg.matrix_rank(a) == a.shape[1], "first basis is not of full column rank"
    assert np.linalg.matrix_rank(b) == b.shape[1], "second basis is not of full column rank"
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


def wait_for(predicate: Callable[[], object], timeout: float = 10.0, interval: float = 0.01) -> bool:
    """Poll ``predicate`` every ``interval`` seconds until it is true (True) or ``timeout`` passes (False)."""
    deadline = time.monotonic() + timeout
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
    on each try, so a replaced element is simply found again.
    """
    deadline = time.monotonic() + timeout
    while True:
        left = deadline - time.monotonic()
        try:
            locator.scroll_into_view_if_needed(timeout=max(100.0, min(2000.0, 1000.0 * left)))
            return
        except Exception as exc:  # playwright's Error and TimeoutError; re-raised once time is up
            if time.monotonic() >= deadline or not _replaced_or_waiting(exc):
                raise
            time.sleep(0.05)


def _replaced_or_waiting(exc: Exception) -> bool:
    text = str(exc)
    return "not attached" in text or "Timeout" in type(exc).__name__ or "Timeout" in text
