"""Rank-revealing linear algebra with explicit, scale-aware tolerances.

Every rank decision in the engine goes through this module.  A singular value
``sigma`` of a matrix ``M`` counts as non-zero when ``sigma > rtol * scale``,
where ``scale`` is the norm of the matrices that *produced* ``M`` (for an input
matrix its own spectral norm; for a product ``X @ Y`` the product of the
factors' norms), never only the largest singular value of ``M`` itself: a
product that is zero up to rounding must come out with rank 0, not with a
"full" rank relative to its own rounding noise.

Bases are returned *canonicalised*: orthonormal columns that depend only on the
subspace (not on the algorithm or the LAPACK build that found it).  Column ``k``
is the normalised projection onto the subspace of the coordinate axis with the
largest remaining projection (pivoted QR of the orthogonal projector), with the
sign that makes that coordinate positive.  So the same model always gives the
same basis, and each basis vector is "anchored" to one entry of the vector it
lives in (reported as ``pivots``).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import scipy.linalg as sla
from scipy.linalg import lapack

#: Default relative tolerance of rank decisions (see module docstring).
DEFAULT_RTOL = 1e-9


def matrix_norm(m: np.ndarray) -> float:
    """Frobenius norm of ``m`` (0 for an empty matrix): the scale of rank decisions.

    It bounds the spectral norm from above (within a factor ``sqrt(rank)``) and
    costs no factorisation.
    """
    if m.size == 0:
        return 0.0
    flat = m.ravel()
    return float(np.sqrt(flat @ flat))


class RankInfo(NamedTuple):
    """Outcome of one rank decision, kept for reports and tests."""

    rank: int
    tol: float
    singular_values: np.ndarray

    @property
    def gap(self) -> float:
        """Ratio of the smallest kept to the largest dropped singular value (inf if none dropped)."""
        s = self.singular_values
        if self.rank == 0 or self.rank >= s.size:
            return float("inf")
        return float(s[self.rank - 1] / max(s[self.rank], np.finfo(float).tiny))


def svd_rank(m: np.ndarray, scale: float, rtol: float = DEFAULT_RTOL, full: bool = True):
    """SVD of ``m`` (``full``: square ``U`` and ``Vt``) and its numerical rank against ``rtol * scale``.

    Returns ``(U, s, Vt, RankInfo)``.  ``scale`` must be the norm of what
    produced ``m`` (see the module docstring).
    """
    rows, cols = m.shape
    if rows == 0 or cols == 0:
        k = rows if full else 0
        return (np.eye(rows, k if not full else rows), np.zeros(0),
                np.eye(cols if full else 0, cols), RankInfo(0, 0.0, np.zeros(0)))
    u, s, vt, info = lapack.dgesdd(m, compute_uv=1, full_matrices=int(full))
    if info != 0:  # pragma: no cover - LAPACK failed to converge; fall back to the robust driver
        u, s, vt = np.linalg.svd(m, full_matrices=full)
    tol = rtol * scale
    rank = int(np.count_nonzero(s > tol))
    return u, s, vt, RankInfo(rank, tol, s)


def pivoted_range(m: np.ndarray, scale: float, rtol: float = DEFAULT_RTOL):
    """Orthonormal basis of ``range(m)`` by QR with column pivoting (rank-revealing).

    A column counts when its ``|R_kk|`` exceeds ``rtol * scale``.  Cheaper than
    an SVD and rank-revealing in practice; used for the x-block of an
    orthonormal null-space basis, whose singular values are O(1) or rounding.
    """
    rows, cols = m.shape
    if rows == 0 or cols == 0:
        return np.zeros((rows, 0))
    qr_, jpvt, tau, _, info = lapack.dgeqp3(m)
    diag = np.abs(np.diag(qr_))
    rank = int(np.count_nonzero(diag > rtol * scale))
    if rank == 0:
        return np.zeros((rows, 0))
    k = min(rows, cols)
    q = lapack.dorgqr(qr_[:, :k], tau[:k])[0]
    return q[:, :rank].copy()


def null_space(m: np.ndarray, scale: float, rtol: float = DEFAULT_RTOL):
    """Orthonormal basis (columns) of ker ``m`` and the rank decision made."""
    _, _, vt, info = svd_rank(m, scale, rtol)
    return vt[info.rank:].T.copy(), info


def range_space(m: np.ndarray, scale: float, rtol: float = DEFAULT_RTOL):
    """Orthonormal basis (columns) of range ``m`` and the rank decision made."""
    u, _, _, info = svd_rank(m, scale, rtol)
    return u[:, : info.rank].copy(), info


def canonical_basis(v: np.ndarray):
    """Canonical orthonormal basis of ``range(v)`` for ``v`` with orthonormal columns.

    Pivoted QR of ``v.T`` picks, one after another, the coordinate axes whose
    projections onto the subspace are largest (pivots ``k_1, k_2, ...``); the
    basis is the Gram-Schmidt orthonormalisation of those projections
    ``W = Pi [e_k1, e_k2, ...]`` with ``Pi = v v^T``, so each vector's pivot
    entry is positive.  The result depends only on the subspace (and, for
    exactly tied pivots, on the order of the coordinates).  Computed as
    ``v (L^-1 v[piv])^T`` with ``L L^T = v[piv] v[piv]^T = W^T W``.
    Returns ``(basis, pivots)``.
    """
    n, r = v.shape
    if r == 0:
        return np.zeros((n, 0)), np.zeros(0, dtype=int)
    _, jpvt, _, _, _ = lapack.dgeqp3(v.T)
    piv = jpvt[:r] - 1
    m = v[piv]
    chol, info = lapack.dpotrf(m @ m.T, lower=1, clean=1)
    if info == 0:
        x, info = lapack.dtrtrs(chol, m, lower=1)
    if info != 0:  # pragma: no cover - only for a v without orthonormal columns
        q, rr = np.linalg.qr(v @ m.T)
        return q * np.where(np.diag(rr) < 0, -1.0, 1.0), piv
    return v @ x.T, piv


def pinv(m: np.ndarray, scale: float, rtol: float = DEFAULT_RTOL) -> np.ndarray:
    """Moore-Penrose pseudo-inverse truncated at ``rtol * scale``."""
    rows, cols = m.shape
    if rows == 0 or cols == 0:
        return np.zeros((cols, rows))
    u, s, vt = np.linalg.svd(m, full_matrices=False)
    keep = s > rtol * scale
    return (vt[keep].T / s[keep]) @ u[:, keep].T


def principal_angles(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Principal angles (radians, ascending) between ``range(a)`` and ``range(b)``."""
    if a.shape[1] == 0 or b.shape[1] == 0:
        return np.zeros(0)
    return np.sort(sla.subspace_angles(a, b))


def numerical_rank(m: np.ndarray, scale: float, rtol: float = DEFAULT_RTOL) -> int:
    """Number of singular values of ``m`` above ``rtol * scale`` (``scale``: the norm of what produced ``m``)."""
    if m.size == 0 or scale == 0.0:
        return 0
    return int(np.count_nonzero(np.linalg.svd(m, compute_uv=False) > rtol * scale))


def same_span(a: np.ndarray, b: np.ndarray, atol: float = 1e-6) -> bool:
    """True when ``a`` and ``b`` span the same subspace (all principal angles below ``atol``).

    Ranks are decided against each basis's own norm (the bases are the inputs, not products)."""
    ra = numerical_rank(a, matrix_norm(a))
    rb = numerical_rank(b, matrix_norm(b))
    if ra != rb:
        return False
    if ra == 0:
        return True
    return bool(np.max(principal_angles(a, b)) < atol)
