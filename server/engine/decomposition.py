"""Force decomposition in whole-limb manipulation (Bicchi 1993, §4-6).

``decompose`` computes, for a :class:`~grasp_explorer.engine.system.System`:

* ``A``: a basis of the internal forces ``ker G`` (eq. 2);
* ``G_K^R = K G^T (G K G^T)^-1``, the K-weighted right inverse (Proposition 1,
  eq. 15-18) and the load share ``t_p = -G_K^R w``;
* ``E``: a basis of the *active* internal forces by the null-space method of
  eq. (25), ``F_hr = R(A B_1)`` with ``B = ker [A, -KJ, KG^T]``;
* ``P``: a basis of the *preload* internal forces by eq. (27),
  ``F_ho = R(A B_o1)`` with ``B_o = ker [A, -C]``, ``C`` a basis of ``ker J^T``;
* the properties of Definition 1 of Prattichizzo & Bicchi 1996.

Then ``t = -G_K^R w + E y + P z`` (eq. 31) for any ``y`` and ``z``.

**How (25) and (27) are solved.**  Both null spaces are solved blockwise,
without forming ``Q`` or ``Q_o``.  Write ``A`` for an orthonormal basis of
``ker G`` (so ``R(G^T) = R(A)^⊥``) and ``C_c = K^-1`` for the compliance.

* (25): ``(x, Δq, Δu) ∈ ker Q`` means ``A x = K (J Δq - G^T Δu)``, i.e.
  ``C_c A x - J Δq ∈ R(G^T)``; projecting on ``R(A)``: ``A^T C_c A x ∈ R(A^T J)``.
  So ``R(B_1) = H^-1 R(L)`` with ``H = A^T C_c A`` and ``L = A^T J``, and
  ``F_hr = A H^-1 R(L)``.
* (27): ``A z_1 ∈ R(C) = R(J)^⊥`` means ``J^T A z_1 = 0``: ``R(B_o1) = ker L^T``
  and ``F_ho = A ker L^T`` (no ``K`` in it, as the paper remarks).

One SVD of the small ``h x q`` matrix ``L`` gives both, with one rank decision:
``e = rank L`` and ``p = h - rank L``, so ``e + p = h`` holds by construction
(the dimension count of Theorem 1 of the 1996 paper, ``e = rank J -
dim(R(J) ∩ R(G^T))``, is the same statement).  The literal null-space
computations are kept as :func:`active_internal_forces_nullspace` and
:func:`preload_forces_nullspace`, and the direct formula of eq. (23) as
:func:`active_internal_forces_direct`; the tests check all three agree.

Bases (``A``, ``E``, ``P``) have orthonormal columns in the Euclidean metric
of ``t`` and are canonical (see :func:`grasp_explorer.engine.linalg.canonical_basis`):
column ``k`` is anchored to the contact-force component ``pivots[k]`` and has a
positive entry there, and the same model always gives the same basis.

Indeterminate systems (``G`` not of full row rank) get the same treatment with
``(G K G^T)^-1`` replaced by the pseudo-inverse on ``range G``: ``t_p`` is then
the K-weighted least-squares solution, and the part of ``w`` along ``ker G^T``
that no contact force can balance is reported as the residual.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numpy as np

from scipy.linalg import lapack

from .errors import PhysicsError
from .linalg import DEFAULT_RTOL, canonical_basis, matrix_norm, pinv, svd_rank
from .system import System


@dataclass
class Decomposition:
    """The three-term decomposition of the contact forces of one system (eq. 31)."""

    system: System
    G: np.ndarray
    J: np.ndarray
    K: np.ndarray
    GKR: np.ndarray
    E: np.ndarray
    P: np.ndarray
    t_p: np.ndarray
    residual: np.ndarray
    rank_G: int
    rank_J: int
    E_pivots: np.ndarray
    P_pivots: np.ndarray
    rtol: float
    warnings: list[str] = field(default_factory=list)
    # Factors kept for the bases derived on demand below.
    _ker_G: np.ndarray = field(default=None, repr=False)  # type: ignore[assignment]
    _u_G: np.ndarray = field(default=None, repr=False)  # type: ignore[assignment]

    @property
    def dims(self) -> dict[str, int]:
        """``t`` force components, ``q`` joints, ``h = dim ker G``, ``e = dim E``, ``p = dim P``."""
        return {"t": self.G.shape[1], "q": self.J.shape[1], "h": self._ker_G.shape[1],
                "e": self.E.shape[1], "p": self.P.shape[1]}

    @property
    def properties(self) -> dict[str, bool]:
        """Definition 1 (Prattichizzo & Bicchi 1996)."""
        d, t = self.G.shape
        q = self.J.shape[1]
        return {
            "defective": self.rank_J < t,  # ker J^T != 0
            "indeterminate": self.rank_G < d,  # ker G^T != 0
            "redundant": self.rank_J < q,  # ker J != 0
            "graspable": self._ker_G.shape[1] > 0,  # ker G != 0
            "hyperstatic": self.P.shape[1] > 0,  # ker J^T ∩ ker G != 0
        }

    @property
    def layout(self) -> list[dict[str, str]]:
        return self.system.layout

    @cached_property
    def A(self) -> np.ndarray:
        """Canonical basis of the internal forces ``ker G`` (eq. 2), ``t x h`` (= :func:`internal_forces`)."""
        return canonical_basis(self._ker_G)[0]

    @cached_property
    def ker_GT(self) -> np.ndarray:
        """Orthonormal basis of ``ker G^T`` (object motions no contact resists), ``d x (d - rank G)``."""
        return self._u_G[:, self.rank_G:].copy()

    @cached_property
    def _svd_J(self):
        """SVD of the column-equilibrated ``J`` (the factor of the rank decision on ``J``)."""
        js, col = _scale_columns(self.J, _zero_columns(self.J, self.rtol))
        u, _, vt, info = svd_rank(js, matrix_norm(js), self.rtol)
        assert info.rank == self.rank_J
        return u, vt, col

    @cached_property
    def ker_JT(self) -> np.ndarray:
        """``C``: canonical basis of ``ker J^T`` (contact forces that load no joint), eq. (27)."""
        u, _, _ = self._svd_J
        return canonical_basis(u[:, self.rank_J:].copy())[0]

    @cached_property
    def ker_J(self) -> np.ndarray:
        """``Γ_r``: canonical basis of ``ker J`` (redundant joint motions)."""
        _, vt, col = self._svd_J
        k = vt[self.rank_J:].T / col[:, None]
        if k.shape[1] == 0:
            return np.zeros((self.J.shape[1], 0))
        return canonical_basis(np.linalg.qr(k)[0])[0]

    @cached_property
    def motion_map(self) -> np.ndarray:
        """``[J, -G^T]^+``: from a contact-spring deformation to the least-norm ``(Δq, Δu)``.

        Applied to ``K^-1 E y`` it gives eq. (26) with an orthonormal ``B``
        (see :func:`grasp_explorer.engine.response.command`).
        """
        S = np.hstack([self.J, -self.G.T])
        return pinv(S, matrix_norm(S), self.rtol)

    def basis_labels(self, which: str) -> list[str]:
        """``"contact.component"`` each column of ``E`` or ``P`` is anchored to."""
        piv = self.E_pivots if which == "E" else self.P_pivots
        return [f"{self.layout[i]['contact']}.{self.layout[i]['component']}" for i in piv]

    def to_dict(self, extras: bool = False) -> dict[str, Any]:
        """The Decomposition JSON (basis vectors as columns, matrices as lists of rows).

        With ``extras=True`` an ``"extras"`` entry adds the rank decisions,
        ``ker G^T``, ``ker J^T``, ``ker J``, the residual and the anchors of the bases.
        """
        out: dict[str, Any] = {
            "dims": self.dims,
            "layout": [dict(e) for e in self.layout],
            "G": self.G.tolist(),
            "J": self.J.tolist(),
            "K": self.K.tolist(),
            "GKR": self.GKR.tolist(),
            "A": self.A.tolist(),
            "E": self.E.tolist(),
            "P": self.P.tolist(),
            "t_p": self.t_p.tolist(),
            "properties": self.properties,
            "warnings": list(self.warnings),
        }
        if extras:
            out["extras"] = {
                "d": int(self.G.shape[0]),
                "rank_G": self.rank_G,
                "rank_J": self.rank_J,
                "rtol": self.rtol,
                "ker_GT": self.ker_GT.tolist(),
                "ker_JT": self.ker_JT.tolist(),
                "ker_J": self.ker_J.tolist(),
                "residual": self.residual.tolist(),
                "E_anchors": self.basis_labels("E"),
                "P_anchors": self.basis_labels("P"),
            }
        return out


def _scale_columns(m: np.ndarray, zero: np.ndarray):
    """Columns of ``m`` scaled to unit norm, except those flagged ``zero``, which become 0.

    Column scaling changes neither a null space (``ker(M D) = D^-1 ker M``) nor
    a range, but makes rank decisions independent of the units of each column.
    Returns ``(scaled, norms)`` with ``norms`` 1 for the zeroed columns.
    """
    norms = np.sqrt((m * m).sum(axis=0))
    if zero.any():
        norms[zero] = 1.0
        scaled = m / norms
        scaled[:, zero] = 0.0
        return scaled, norms
    return m / norms, norms


def _zero_columns(m: np.ndarray, rtol: float) -> np.ndarray:
    """Columns of an input matrix at or below ``rtol ||m||`` (they are zero up to rounding)."""
    return np.sqrt((m * m).sum(axis=0)) <= rtol * matrix_norm(m)


def _equilibrate(m: np.ndarray, rtol: float):
    """``m`` with unit columns, its columns at or below ``rtol ||m||_F`` set to 0.

    Returns ``(scaled, norm)``; ``norm = sqrt(#non-zero columns)`` is the
    Frobenius norm of ``scaled``, the scale of rank decisions on it.
    """
    col2 = (m * m).sum(axis=0)
    threshold = (rtol * rtol) * col2.sum()
    if col2.min() > threshold:  # the usual case: no zero column
        return m / np.sqrt(col2), float(np.sqrt(m.shape[1]))
    zero = col2 <= threshold
    n_zero = int(np.count_nonzero(zero))
    norms = np.sqrt(np.where(zero, 1.0, col2))
    scaled = m / norms
    scaled[:, zero] = 0.0
    return scaled, float(np.sqrt(m.shape[1] - n_zero))


def grasp_matrix_right_inverse(G: np.ndarray, K: np.ndarray, rtol: float = DEFAULT_RTOL):
    """``G_K^R = K G^T (G K G^T)^-1`` (Proposition 1), on ``range G`` when ``G`` is rank deficient.

    With the SVD ``G = U S V^T`` truncated to rank ``r`` (singular values above
    ``rtol ||G||``): ``G_K^R = K V_r (V_r^T K V_r)^-1 S_r^-1 U_r^T``, which
    equals the formula above for full-row-rank ``G`` and is
    ``K G^T (G K G^T)^+`` otherwise.  Returns ``(GKR, U, s, Vt, r)``.
    """
    u, s, vt, info = svd_rank(G, matrix_norm(G), rtol)
    r = info.rank
    vr = vt[:r].T
    kv = K @ vr
    x, info_p = lapack.dposv(vr.T @ kv, (u[:, :r] / s[:r]).T)[1:]
    if info_p != 0:
        raise PhysicsError("K", "V_r^T K V_r is not positive definite: K is not a stiffness matrix")
    return kv @ x, u, s, vt, r


def internal_forces(G: np.ndarray, rtol: float = DEFAULT_RTOL):
    """``A``: canonical basis of the internal forces ``ker G`` (eq. 2). Returns ``(A, pivots)``."""
    _, _, vt, info = svd_rank(G, matrix_norm(G), rtol)
    return canonical_basis(vt[info.rank:].T)


def _rank(ms: np.ndarray, norm: float, rtol: float) -> int:
    """Numerical rank of ``ms`` (from :func:`_equilibrate`) against ``rtol * norm``."""
    if ms.size == 0 or norm == 0.0:
        return 0
    s, info = lapack.dgesdd(ms, compute_uv=0)[1::2]
    if info != 0:  # pragma: no cover
        s = np.linalg.svd(ms, compute_uv=False)
    return int(np.count_nonzero(s > rtol * norm))


def coupling_split(A: np.ndarray, J: np.ndarray, rtol: float = DEFAULT_RTOL, _equilibrated=None):
    """SVD of ``L = A^T J`` (internal forces x joints), the matrix both (25) and (27) reduce to.

    ``J`` is column-equilibrated first (columns below ``rtol ||J||`` are zero),
    which changes neither ``R(L)`` nor ``ker L^T``; ``A`` is orthonormal, so the
    rank decision has the scale of the equilibrated ``J``.  Returns ``(U, e)``:
    ``U[:, :e]`` spans ``R(L)`` and ``U[:, e:]`` spans ``ker L^T``.
    """
    h = A.shape[1]
    if h == 0 or J.shape[1] == 0:
        return np.eye(h), 0
    js, norm = _equilibrated if _equilibrated is not None else _equilibrate(J, rtol)
    u, _, _, info = svd_rank(A.T @ js, norm, rtol)
    return u, info.rank


def active_internal_forces(A: np.ndarray, compliance: np.ndarray, J: np.ndarray,
                           rtol: float = DEFAULT_RTOL, split=None):
    """``E``: basis of the active internal forces, eq. (25) solved blockwise.

    ``F_hr = R(A B_1) = A H^-1 R(A^T J)`` with ``H = A^T K^-1 A`` (see the module
    docstring for the derivation).  ``compliance`` is ``K^-1 = C_s + J C_q J^T``;
    ``split`` may pass a precomputed :func:`coupling_split`.  Returns ``(E, pivots)``.
    """
    t, h = A.shape
    u, e = split if split is not None else coupling_split(A, J, rtol)
    if e == 0:
        return np.zeros((t, 0)), np.zeros(0, dtype=int)
    H = A.T @ compliance @ A
    _, x, info = lapack.dposv(H, u[:, :e])
    if info != 0:
        raise PhysicsError("K", "A^T K^-1 A is not positive definite: K is not a stiffness matrix")
    qr_, tau, _, _ = lapack.dgeqrf(x)
    q = lapack.dorgqr(qr_, tau)[0]
    return canonical_basis(A @ q)


def preload_forces(A: np.ndarray, J: np.ndarray, rtol: float = DEFAULT_RTOL, split=None):
    """``P``: basis of the preload internal forces ``R(A) ∩ ker J^T``, eq. (27) solved blockwise.

    ``A z_1 = C z_2`` with ``R(C) = ker J^T`` means ``J^T A z_1 = 0``, so
    ``R(B_o1) = ker (A^T J)^T`` and ``F_ho = A ker (A^T J)^T``; ``split`` may pass
    a precomputed :func:`coupling_split`.  Returns ``(P, pivots)``.
    """
    t, h = A.shape
    u, e = split if split is not None else coupling_split(A, J, rtol)
    if e == h:
        return np.zeros((t, 0)), np.zeros(0, dtype=int)
    return canonical_basis(A @ u[:, e:])


def active_internal_forces_nullspace(A: np.ndarray, K: np.ndarray, J: np.ndarray, G: np.ndarray,
                                     rtol: float = DEFAULT_RTOL):
    """``E`` by the literal null-space method of eq. (25) (a check of :func:`active_internal_forces`).

    ``Q = [A, -KJ, KG^T]``; ``B = ker Q = [B_1; B_2; B_3]``; ``F_hr = R(A B_1)``.
    The blocks ``KJ`` and ``KG^T`` are column-equilibrated first; a column
    counts as zero where the column of ``J`` (row of ``G``) is below
    ``rtol ||J||`` (``rtol ||G||``), since ``K`` is invertible.  ``B`` is
    orthonormal, so ``R(A B_1) = A R(B_1)`` and the rank decision on ``B_1``
    has scale ``||B|| = 1``.  Returns ``(E, pivots)``.
    """
    t, h = A.shape
    if h == 0 or J.shape[1] == 0:
        return np.zeros((t, 0)), np.zeros(0, dtype=int)
    kj, _ = _scale_columns(K @ J, _zero_columns(J, rtol))
    kg, _ = _scale_columns(K @ G.T, _zero_columns(G.T, rtol))
    Q = np.hstack([A, -kj, kg])
    _, _, vt, info = svd_rank(Q, matrix_norm(Q), rtol)
    B1 = vt[info.rank:, :h].T
    u, _, _, info_b = svd_rank(B1, 1.0, rtol)
    return canonical_basis(A @ u[:, : info_b.rank])


def preload_forces_nullspace(A: np.ndarray, J: np.ndarray, rtol: float = DEFAULT_RTOL):
    """``P`` by the literal eq. (27) (a check of :func:`preload_forces`).

    ``C`` = orthonormal basis of ``ker J^T``; ``B_o = ker [A, -C]``;
    ``F_ho = R(A B_o1)``.  Both blocks are orthonormal: the rank decisions have scale 1.
    """
    t, h = A.shape
    if J.shape[1]:
        js, _ = _scale_columns(J, _zero_columns(J, rtol))
        u, _, _, info = svd_rank(js, matrix_norm(js), rtol)
        C = u[:, info.rank:]
    else:
        C = np.eye(t)
    if h == 0 or C.shape[1] == 0:
        return np.zeros((t, 0)), np.zeros(0, dtype=int)
    Qo = np.hstack([A, -C])
    _, _, vt, info_o = svd_rank(Qo, matrix_norm(Qo), rtol)
    Bo1 = vt[info_o.rank:, :h].T
    u, _, _, info_b = svd_rank(Bo1, 1.0, rtol)
    return canonical_basis(A @ u[:, : info_b.rank])


def active_internal_forces_direct(GKR: np.ndarray, G: np.ndarray, K: np.ndarray, J: np.ndarray,
                                  rtol: float = DEFAULT_RTOL):
    """``E`` by the direct formula of eq. (23): ``R((I - G_K^R G) K J)`` (an independent check).

    The columns of ``KJ`` are equilibrated first (this changes no range); the
    rank decision's scale is ``||I|| + ||G_K^R|| ||G||`` times the norm of the
    equilibrated ``KJ``, the norms of the factors that produce the product.
    """
    t = G.shape[1]
    if J.shape[1] == 0:
        return np.zeros((t, 0)), np.zeros(0, dtype=int)
    kj, _ = _scale_columns(K @ J, _zero_columns(J, rtol))
    m = kj - GKR @ (G @ kj)
    scale = (np.sqrt(t) + matrix_norm(GKR) * matrix_norm(G)) * matrix_norm(kj)
    u, _, _, info = svd_rank(m, scale, rtol)
    return canonical_basis(u[:, : info.rank])


def decompose(system: System, rtol: float = DEFAULT_RTOL) -> Decomposition:
    """Decompose the contact forces of ``system``: ``t = -G_K^R w + E y + P z`` (eq. 31).

    ``rtol`` is the relative tolerance of every rank decision (each relative to
    the norms of the matrices involved; see :mod:`grasp_explorer.engine.linalg`).
    """
    G, J, K = system.G, system.J, system.K
    d, t = G.shape
    q = J.shape[1]
    warnings = list(system.warnings)

    GKR, u, s, vt, rG = grasp_matrix_right_inverse(G, K, rtol)
    A = vt[rG:].T  # an orthonormal basis of ker G; its canonical form is Decomposition.A
    equilibrated = _equilibrate(J, rtol) if q else (J, 0.0)
    rJ = _rank(*equilibrated, rtol)

    split = coupling_split(A, J, rtol, equilibrated)
    E, E_piv = active_internal_forces(A, system.compliance, J, rtol, split)
    P, P_piv = preload_forces(A, J, rtol, split)

    w = system.wrench
    t_p = -GKR @ w
    residual = w + G @ t_p
    dec = Decomposition(
        system=system, G=G, J=J, K=K, GKR=GKR, E=E, P=P, t_p=t_p, residual=residual,
        rank_G=rG, rank_J=rJ, E_pivots=E_piv, P_pivots=P_piv, rtol=rtol, warnings=warnings,
        _ker_G=A, _u_G=u,
    )
    # Validated inputs are finite and bounded and every solve checks its pivots, so this
    # only guards against a LAPACK breakdown; NaN and inf propagate into the sums.
    if not np.isfinite(GKR.sum() + E.sum()):
        raise PhysicsError("model", "numerical breakdown: the decomposition is not finite (the system is too ill-conditioned)")

    if rG < d:
        kg = "; ".join("(" + ", ".join(f"{x:.3g}" for x in col) + ")" for col in dec.ker_GT.T)
        warnings.append(
            f"indeterminate: G has rank {rG} < {d}, so no contact force resists object motions along "
            f"ker G^T = span{{{kg}}}; t_p is the K-weighted least-squares solution and leaves the residual "
            f"w + G t_p = ({', '.join(f'{x:.3g}' for x in residual)})"
        )
    elif s.size and s[rG - 1] < 1e-8 * s[0]:
        warnings.append(f"ill-conditioned: G is close to rank deficient (sigma_min/sigma_max = {s[rG - 1] / s[0]:.2e})")
    h, e, p = A.shape[1], E.shape[1], P.shape[1]
    if e + p != h:
        warnings.append(
            f"numerical: dim E + dim P = {e} + {p} differs from dim ker G = {h}; "
            "the system is close to a rank boundary (try another rtol)"
        )
    if h == 0:
        warnings.append("not graspable: ker G = 0, there are no internal forces")
    elif e == 0 and q > 0:
        warnings.append("no active internal forces: the joints cannot change any internal force (E is empty)")
    if rJ < q:
        warnings.append(f"redundant: ker J has dimension {q - rJ} (joint motions that move no contact)")
    return dec
