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
largest remaining projection (a greedy pivoted Gram-Schmidt of the orthogonal
projector), with the sign that makes that coordinate positive; projections
within ``PIVOT_RTOL`` of the largest are a tie, won by the first coordinate in
the model's order, so rounding never picks a pivot.  So the same model always gives the
same basis, and each basis vector is "anchored" to one entry of the vector it
lives in (reported as ``pivots``).

Column equilibration (:func:`equilibrate_columns`) is the other rule here: a
matrix's columns scaled to unit norm (those zero up to rounding set to 0)
before a rank decision, so that the decision does not depend on each column's
units; the decomposition (Bicchi eq. 25, 27), its checks and the batched path
all use it.

>>> m = np.array([[1.0, 0.0], [0.0, 1e-20]])
>>> svd_rank(m, matrix_norm(m)).info.rank, null_space(m, matrix_norm(m)).basis.shape
(1, (2, 1))
"""

from __future__ import annotations

from typing import NamedTuple, Optional, Union

import numpy as np
import scipy.linalg as sla
from scipy.linalg import lapack

#: Default relative tolerance of rank decisions (see module docstring).
DEFAULT_RTOL = 1e-9


def matrix_norm(m: np.ndarray) -> float:
    """Frobenius norm of ``m`` (0 for an empty matrix): the scale of rank decisions.

    ``||m||_F = sqrt(sum m_ij^2)`` bounds the spectral norm from above (within a
    factor ``sqrt(rank)``) and costs no factorisation.  E.g. ``||G||`` is the scale of the rank
    decision on ``G`` behind ``ker G`` (Bicchi eq. 2).

    >>> matrix_norm(np.array([[3.0, 0.0], [0.0, 4.0]]))
    5.0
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


class SVD(NamedTuple):
    """A singular value decomposition ``m = U diag(s) Vt`` and the rank decision made on it."""

    U: np.ndarray
    s: np.ndarray
    Vt: np.ndarray
    info: RankInfo


class Subspace(NamedTuple):
    """An orthonormal basis (columns) of a subspace and the rank decision that sized it."""

    basis: np.ndarray
    info: RankInfo


class CanonicalBasis(NamedTuple):
    """A canonical orthonormal basis (columns) and, per column, the coordinate it is anchored to."""

    basis: np.ndarray
    pivots: np.ndarray


class Equilibrated(NamedTuple):
    """A matrix with unit columns (see :func:`equilibrate_columns`)."""

    #: The columns scaled to unit norm, those zero up to rounding set to 0.
    scaled: np.ndarray
    #: ``sqrt(number of non-zero columns)``: the Frobenius norm of ``scaled``, the scale of rank decisions on it.
    norm: Union[float, np.ndarray]
    #: The norm of each column of the input (1 for the zeroed ones): ``scaled = m / norms``.
    norms: np.ndarray


def svd_rank(m: np.ndarray, scale: float, rtol: float = DEFAULT_RTOL, full: bool = True) -> SVD:
    """SVD of ``m`` (``full``: square ``U`` and ``Vt``) and its numerical rank against ``rtol * scale``.

    ``rank m = #{sigma_i > rtol * scale}``; ``scale`` must be the norm of what
    produced ``m`` (see the module docstring).  The rank decision behind every
    basis of the papers (Bicchi eq. 2, 25, 27; Prattichizzo & Bicchi eq. 4).

    >>> svd = svd_rank(np.diag([2.0, 1e-12]), 2.0)
    >>> svd.info.rank, svd.U.shape
    (1, (2, 2))
    """
    rows, cols = m.shape
    if rows == 0 or cols == 0:
        k = rows if full else 0
        return SVD(np.eye(rows, k if not full else rows), np.zeros(0),
                   np.eye(cols if full else 0, cols), RankInfo(0, 0.0, np.zeros(0)))
    u, s, vt, info = lapack.dgesdd(m, compute_uv=1, full_matrices=int(full))
    if info != 0:  # pragma: no cover - LAPACK failed to converge; fall back to the robust driver
        u, s, vt = np.linalg.svd(m, full_matrices=full)
    tol = rtol * scale
    rank = int(np.count_nonzero(s > tol))
    return SVD(u, s, vt, RankInfo(rank, tol, s))


def null_space(m: np.ndarray, scale: float, rtol: float = DEFAULT_RTOL) -> Subspace:
    """Orthonormal basis (columns) of ``ker m = {x : m x = 0}`` and the rank decision made.

    The kernels of the papers: internal forces ``ker G`` (Bicchi eq. 2), rigid-body
    motions ``ker [J, -G^T]`` (Prattichizzo & Bicchi eq. 4).

    >>> null_space(np.array([[1.0, 1.0]]), 1.0).basis.shape
    (2, 1)
    """
    _, _, vt, info = svd_rank(m, scale, rtol)
    return Subspace(vt[info.rank:].T.copy(), info)


def range_space(m: np.ndarray, scale: float, rtol: float = DEFAULT_RTOL) -> Subspace:
    """Orthonormal basis (columns) of ``R(m) = {m x}`` and the rank decision made.

    The ranges of the papers: e.g. the reproducible object motions ``U_r``
    (Prattichizzo & Bicchi eq. 3).

    >>> sub = range_space(np.array([[1.0, 2.0], [2.0, 4.0]]), 5.0)
    >>> sub.basis.shape, sub.info.rank
    ((2, 1), 1)
    """
    u, _, _, info = svd_rank(m, scale, rtol)
    return Subspace(u[:, : info.rank].copy(), info)


def zero_columns(m: np.ndarray, rtol: float = DEFAULT_RTOL) -> np.ndarray:
    """Which columns of ``m`` (or of each matrix of a stack ``(..., r, c)``) are zero up to rounding:
    ``||m_j||^2 <= rtol^2 ||m||_F^2`` (a joint that moves no contact: a zero column of ``J``, Bicchi eq. 6).

    >>> zero_columns(np.array([[1.0, 1e-12, 0.0]])).tolist()
    [False, True, True]
    """
    col2 = (m * m).sum(axis=-2)
    return col2 <= _zero_threshold(col2, rtol)


def _zero_threshold(col2: np.ndarray, rtol: float):
    """``rtol^2 ||m||_F^2`` from the squared column norms ``col2`` (``(c,)`` or a stack ``(B, c)``)."""
    return (rtol * rtol) * (col2.sum() if col2.ndim == 1 else col2.sum(axis=-1, keepdims=True))


def equilibrate_columns(m: np.ndarray, rtol: float = DEFAULT_RTOL,
                        zero: Optional[np.ndarray] = None) -> Equilibrated:
    """``m`` with unit columns, those flagged ``zero`` (default: :func:`zero_columns` of ``m``) set to 0.

    ``M D`` with ``D = diag(1 / ||m_j||)`` has the range of ``M`` and the null
    space ``ker(M D) = D^-1 ker M``, but its rank decisions do not depend on the
    units of each column: the equilibration of ``J`` (and ``K J``, ``K G^T``)
    before the rank decisions of Bicchi eq. (23), (25) and (27).  ``m`` may be a
    stack ``(B, r, c)`` (then ``norm`` is ``(B,)``); pass ``zero`` to flag the
    columns after another matrix (``K J``'s after ``J``'s: ``K`` is invertible).

    >>> eq = equilibrate_columns(np.array([[3.0, 0.0], [4.0, 1e-20]]))
    >>> eq.scaled.tolist(), float(eq.norm), eq.norms.tolist()
    ([[0.6, 0.0], [0.8, 0.0]], 1.0, [5.0, 1.0])
    """
    col2 = (m * m).sum(axis=-2)
    cols = m.shape[-1]
    if zero is None:
        threshold = _zero_threshold(col2, rtol)
        if m.ndim == 2 and cols and col2.min() > threshold:  # the usual case: no zero column
            norms = np.sqrt(col2)
            return Equilibrated(m / norms, float(np.sqrt(cols)), norms)
        zero = col2 <= threshold
    if not zero.any():
        norms = np.sqrt(col2)
        return Equilibrated(m / norms[..., None, :], float(np.sqrt(cols)) if m.ndim == 2
                            else np.full(m.shape[:-2], np.sqrt(cols)), norms)
    norms = np.sqrt(np.where(zero, 1.0, col2))
    scaled = np.where(zero[..., None, :], 0.0, m / norms[..., None, :])
    n_zero = zero.sum(axis=-1)
    norm = np.sqrt(cols - n_zero)
    return Equilibrated(scaled, float(norm) if m.ndim == 2 else norm.astype(float), norms)


#: Machine epsilon of double precision (the unit of rounding in the positive-definiteness checks).
EPS = float(np.finfo(float).eps)


class Definiteness(NamedTuple):
    """The verdict of :func:`definiteness` on a symmetric matrix."""

    #: ``"positive definite"``, ``"singular"`` (an eigenvalue zero to rounding) or ``"indefinite"``.
    verdict: str
    lam_min: float
    lam_max: float
    #: Eigenvalues within ``tol`` of 0 are zero to rounding.
    tol: float

    @property
    def condition(self) -> float:
        """``lam_max / lam_min`` (inf unless positive definite and ``lam_min`` resolved above 0)."""
        ok = self.verdict == "positive definite" and self.lam_min > 0
        return self.lam_max / self.lam_min if ok else float("inf")

    def describe(self) -> str:
        """``"eigenvalues from a to b"``."""
        return f"eigenvalues from {self.lam_min:.3g} to {self.lam_max:.3g}"


def definiteness(m: np.ndarray, scale: Optional[float] = None) -> Definiteness:
    """Whether the symmetric ``m`` (``n x n``) is positive definite, judged against rounding, not
    against its condition number.

    Positive definite when its equilibrated Cholesky factorisation succeeds
    (:func:`equilibrated_cholesky`: independent of the scale of each row, so a diagonal stiffness of
    1e-12 beside 1e6 passes).  Otherwise *indefinite* when an eigenvalue is negative beyond
    ``tol = n eps scale`` (``scale``: the norm of what produced ``m``, by default its spectral norm
    ``max |lambda|``: the error of the eigenvalues of a symmetric matrix computed in floating point),
    else *singular* (an eigenvalue that cannot be told from 0).  The check behind a stiffness ``K``
    (Bicchi eq. 11).

    >>> definiteness(np.array([[1.0, 1.0], [1.0, 1.0 + 1e-13]])).verdict, definiteness(np.diag([1.0, 1e-20])).verdict
    ('positive definite', 'positive definite')
    >>> definiteness(np.array([[1.0, 1.0], [1.0, 1.0]])).verdict, definiteness(np.diag([1.0, -1e-3])).verdict
    ('singular', 'indefinite')
    """
    n = m.shape[0]
    if n == 0:
        return Definiteness("positive definite", float("inf"), 0.0, 0.0)
    sym = 0.5 * (m + m.T)
    lam = np.linalg.eigvalsh(sym)
    top = float(max(abs(lam[0]), abs(lam[-1])))
    tol = n * EPS * (top if scale is None else max(float(scale), top))
    lo = float(lam[0])
    if equilibrated_cholesky(sym) is not None:
        verdict = "positive definite"
    else:
        verdict = "indefinite" if lo < -tol else "singular"
    return Definiteness(verdict, lo, float(lam[-1]), tol)


def equilibrated_cholesky(m: np.ndarray) -> Optional[np.ndarray]:
    """``R`` (upper triangular) with ``m = R^T R``, or None when ``m`` is not numerically positive definite.

    The Cholesky factorisation is of the equilibrated ``D^-1 m D^-1`` (``D = diag(sqrt m_ii)``, unit
    diagonal), so it does not depend on the units of each row: a diagonal ``m`` spanning 24 orders
    of magnitude factors exactly.  The factor of ``C_s`` behind the stiffness (Bicchi eq. 11).  A pivot whose square is at or below ``n eps`` (of the unit
    diagonal) counts as zero: ``m`` is then singular to rounding (or indefinite).

    >>> R = equilibrated_cholesky(np.array([[4.0, 2.0], [2.0, 2.0]]))
    >>> np.round(R, 12).tolist(), equilibrated_cholesky(np.array([[1.0, 1.0], [1.0, 1.0]])) is None
    ([[2.0, 1.0], [0.0, 1.0]], True)
    """
    n = m.shape[0]
    if n == 0:
        return np.zeros((0, 0))
    diag = np.diag(m)
    if not np.all(diag > 0) or not np.all(np.isfinite(m)):
        return None
    d = np.sqrt(diag)
    me = m / d[:, None] / d[None, :]
    u, info = lapack.dpotrf(0.5 * (me + me.T), lower=0, clean=1)
    if info != 0 or float(np.min(np.abs(np.diag(u)))) ** 2 <= n * EPS:
        return None
    return u * d[None, :]


def solve_equilibrated(m: np.ndarray, rhs: np.ndarray, refine: int = 2) -> np.ndarray:
    """``m^-1 rhs`` for a square ``m`` whose rows and columns have very different scales (the
    equilibrium equations of contact springs and joint servos, Bicchi eq. 11 and 18).

    LU with partial pivoting of the symmetrically equilibrated ``D m D`` (``d_i = max_j |m_ij|^-1/2``),
    then ``refine`` steps of iterative refinement in working precision, which make the solution
    accurate entry by entry where the equations' scales differ by many orders of magnitude.
    Raises :class:`numpy.linalg.LinAlgError` when ``m`` is singular.

    >>> solve_equilibrated(np.array([[1e-12, 1.0], [1.0, 2e12]]), np.array([[1.0], [0.0]])).round(6).tolist()
    [[2000000000000.0], [-1.0]]
    """
    scale = np.abs(m).max(axis=1)
    if not np.all(scale > 0):
        raise np.linalg.LinAlgError("singular matrix (a zero row)")
    d = 1.0 / np.sqrt(scale)
    lu, piv = sla.lu_factor(d[:, None] * m * d[None, :], check_finite=False)
    if not np.all(np.diag(lu)):
        raise np.linalg.LinAlgError("singular matrix")
    x = d[:, None] * sla.lu_solve((lu, piv), d[:, None] * rhs)
    for _ in range(refine):
        x = x + d[:, None] * sla.lu_solve((lu, piv), d[:, None] * (rhs - m @ x))
    return x


#: Relative tolerance of the pivot rule of :func:`canonical_basis`: coordinates whose remaining
#: projection is within this fraction of the largest count as tied, and the first of them in the
#: model's order wins.  Far above rounding (a symmetric grasp's tied projections agree to ~1e-15,
#: a model perturbed by 1e-13 moves them by ~1e-12) and far below any printed digit.
PIVOT_RTOL = 1e-6


def canonical_pivots(v: np.ndarray, tie_rtol: float = PIVOT_RTOL) -> tuple[np.ndarray, np.ndarray]:
    """The pivots of :func:`canonical_basis` and the orthonormal ``Q`` (``r x r``, rows ``q_k``) with
    ``basis = v Q^T``.

    Greedy, one coordinate at a time: the remaining projection of axis ``i`` onto the subspace,
    after the directions already chosen, is ``rho_i = ||v_i - sum_l (v_i . q_l) q_l||`` (``v_i``
    the ``i``-th row of ``v``).  Among the free coordinates with ``rho_i >= (1 - tie_rtol) max rho``
    the **first** (lowest index) is the pivot ``k``, and ``q_k`` is its normalised residual (twice
    orthogonalised).  So a tie, exact or within the tolerance, is decided by the order of the
    coordinates, never by rounding.  The squared norms are downdated (``rho_i^2 -= (v_i . q_k)^2``):
    their absolute error is ``O(r eps)`` while the largest is at least ``(r - k) / n`` (the trace of
    the remaining projector), far inside the tolerance.  It picks the anchors of the bases of
    Bicchi eq. (2), (25) and (27).

    >>> piv, Q = canonical_pivots(np.array([[0.6, 0.0], [0.0, 1.0], [0.8, 0.0]]))
    >>> piv.tolist(), np.abs(Q).round(12).tolist()
    ([1, 2], [[0.0, 1.0], [1.0, 0.0]])
    """
    n, r = v.shape
    norms2 = np.einsum("ij,ij->i", v, v)
    Q = np.zeros((r, r))
    piv = np.zeros(r, dtype=int)
    free = np.ones(n, dtype=bool)
    keep = (1.0 - tie_rtol) ** 2
    for k in range(r):
        cand = np.where(free, norms2, -1.0)
        j = int(np.argmax(cand >= keep * cand.max()))  # the first of the tied
        q = v[j].copy()
        for _ in range(2):  # classical Gram-Schmidt, twice, against the chosen directions
            q -= Q[:k].T @ (Q[:k] @ q)
        q /= np.sqrt(q @ q)
        Q[k], piv[k], free[j] = q, j, False
        norms2 -= np.square(v @ q)
    return piv, Q


def first_minimum(values: np.ndarray, atol: float) -> int:
    """Index of the first entry of ``values`` within ``atol`` of their minimum: the tie rule wherever the
    least of several computed costs is chosen (the order of the entries decides a tie, never rounding).
    E.g. which candidate place a label takes, or which face a click on an edge touches (no equation).

    >>> first_minimum(np.array([2.0, 1.0 + 1e-15, 1.0, 3.0]), 1e-9), first_minimum(np.array([2.0, 1.1, 1.0]), 1e-9)
    (1, 2)
    """
    values = np.asarray(values, dtype=float)
    return int(np.argmax(values <= values.min() + atol))


def canonical_basis(v: np.ndarray, tie_rtol: float = PIVOT_RTOL) -> CanonicalBasis:
    """Canonical orthonormal basis of ``range(v)`` for ``v`` with orthonormal columns.

    One after another, the coordinate axes whose remaining projections onto the
    subspace are largest are picked as pivots ``k_1, k_2, ...``
    (:func:`canonical_pivots`); the basis is the Gram-Schmidt orthonormalisation
    of those projections ``W = Pi [e_k1, e_k2, ...]`` with ``Pi = v v^T``, so each
    vector's pivot entry is positive.  Projections within ``tie_rtol`` (relative)
    of the largest are tied, and the first coordinate in the model's order wins:
    the result depends only on the subspace and the order of the coordinates,
    for exact and near ties alike, never on rounding (the LAPACK build, the BLAS
    kernel or its thread count).  The form in which the engine reports the bases
    of Bicchi eq. (2), (25), (27).

    >>> cb = canonical_basis(np.array([[0.0], [-1.0]]))
    >>> cb.basis.tolist(), cb.pivots.tolist()
    ([[0.0], [1.0]], [1])
    >>> cb = canonical_basis(np.array([[1.0], [0.0], [-1.0]]) / np.sqrt(2))  # a tie: the first wins
    >>> cb.pivots.tolist(), bool(cb.basis[0, 0] > 0)
    ([0], True)
    """
    n, r = v.shape
    if r == 0:
        return CanonicalBasis(np.zeros((n, 0)), np.zeros(0, dtype=int))
    piv, Q = canonical_pivots(v, tie_rtol)
    return CanonicalBasis(v @ Q.T, piv)


def pinv(m: np.ndarray, scale: float, rtol: float = DEFAULT_RTOL) -> np.ndarray:
    """Moore-Penrose pseudo-inverse ``m^+ = V_r S_r^-1 U_r^T`` truncated at ``rtol * scale``
    (the least-norm motion map ``[J, -G^T]^+`` of Bicchi eq. 26).

    >>> pinv(np.diag([2.0, 0.0]), 2.0).tolist()
    [[0.5, 0.0], [0.0, 0.0]]
    """
    rows, cols = m.shape
    if rows == 0 or cols == 0:
        return np.zeros((cols, rows))
    u, s, vt = np.linalg.svd(m, full_matrices=False)
    keep = s > rtol * scale
    return (vt[keep].T / s[keep]) @ u[:, keep].T


def principal_angles(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Principal angles (radians, ascending) between ``range(a)`` and ``range(b)``:
    ``cos theta_k = sigma_k(Q_a^T Q_b)``; all zero when two bases of Bicchi eq. (25) or (27) span the same space.

    >>> [round(float(x), 6) for x in principal_angles(np.array([[1.0], [0.0]]), np.array([[1.0], [1.0]]))]
    [0.785398]
    """
    if a.shape[1] == 0 or b.shape[1] == 0:
        return np.zeros(0)
    return np.sort(sla.subspace_angles(a, b))


def numerical_rank(m: np.ndarray, scale: float, rtol: float = DEFAULT_RTOL) -> int:
    """Number of singular values of ``m`` above ``rtol * scale`` (``scale``: the norm of what produced ``m``):
    ``rank G = d`` is the condition of Lemma 1 (Prattichizzo & Bicchi 1996).

    >>> numerical_rank(np.diag([1.0, 1e-12]), 1.0)
    1
    """
    if m.size == 0 or scale == 0.0:
        return 0
    return int(np.count_nonzero(np.linalg.svd(m, compute_uv=False) > rtol * scale))


def same_span(a: np.ndarray, b: np.ndarray, atol: float = 1e-6) -> bool:
    """True when ``a`` and ``b`` span the same subspace (all principal angles below ``atol``).

    Ranks are decided against each basis's own norm (the bases are the inputs, not products).  How the
    tests compare the bases of Bicchi eq. (25) and (27) found by different methods.

    >>> same_span(np.array([[1.0], [1.0]]), np.array([[-2.0], [-2.0]]))
    True
    """
    ra = numerical_rank(a, matrix_norm(a))
    rb = numerical_rank(b, matrix_norm(b))
    if ra != rb:
        return False
    if ra == 0:
        return True
    return bool(np.max(principal_angles(a, b)) < atol)
