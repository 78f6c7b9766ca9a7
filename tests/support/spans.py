"""Subspaces compared by principal angles: the tests' test of "the same span" and "in the span"."""

from __future__ import annotations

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
