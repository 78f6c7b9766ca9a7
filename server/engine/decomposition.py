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
  ``F_hr = A H^-1 R(L)``.  With ``C_c = C_s + J C_q J^T``, ``H = H_s + L C_q L^T``
  (``H_s = A^T C_s A``) and ``H^-1 R(L) = H_s^-1 R(L)`` (if ``H y = L x`` then
  ``H_s y = L (x - C_q L^T y)``, and both sides have dimension ``rank L``): the joints'
  compliance drops out, so ``E`` is computed from ``C_s`` when it is positive definite,
  which keeps it exact when the joints are far softer than the contacts.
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
from typing import Any, ClassVar, NamedTuple, Optional, TypedDict

import numpy as np
import scipy.linalg as sla
from scipy.linalg import lapack

from .documents import Matrix, Vector, to_document
from .errors import PhysicsError
from .paper_basis import PaperBasis, paper_basis_of
from .linalg import (DEFAULT_RTOL, CanonicalBasis, Equilibrated, canonical_basis, definiteness, equilibrate_columns,
                     matrix_norm, pinv, solve_equilibrated, svd_rank, zero_columns)
from .system import ZERO_GRASP, System


class Dims(TypedDict):
    """The dimensions: t force components, q joints, h = dim ker G, e = dim E, p = dim P."""

    t: int
    q: int
    h: int
    e: int
    p: int


class Properties(TypedDict):
    """The properties of Definition 1 (Prattichizzo & Bicchi 1996)."""

    defective: bool
    indeterminate: bool
    redundant: bool
    graspable: bool
    hyperstatic: bool


class LayoutEntry(TypedDict):
    """What one component of t is: its contact, its component and its kind."""

    contact: str
    component: str
    kind: str


@dataclass
class Decomposition:
    """The three-term decomposition of the contact forces of one system (eq. 31)."""

    #: The Decomposition JSON (:meth:`to_dict`): these members in this order, each typed where it
    #: is defined; the ``extras`` section only with ``to_dict(extras=True)``.
    DOCUMENT: ClassVar[tuple] = (
        "dims", "layout", "G", "J", "K", "GKR", "A", "E", "P", "t_p", "properties", "warnings", "paper_basis?",
        ("extras", ("d", "rank_G", "rank_J", "rtol", "ker_GT", "ker_JT", "ker_J", "residual", "E_anchors",
                    "P_anchors")),
    )

    system: System
    G: Matrix
    J: Matrix
    K: Matrix
    GKR: Matrix
    E: Matrix
    P: Matrix
    t_p: Vector
    residual: Vector
    rank_G: int
    rank_J: int
    E_pivots: np.ndarray
    P_pivots: np.ndarray
    rtol: float
    warnings: list[str] = field(default_factory=list)
    #: The model's ``paper_basis`` checked against E and P (None when the model gives none).
    paper_basis: Optional[PaperBasis] = None
    # Factors kept for the bases derived on demand below.
    _ker_G: np.ndarray = field(default=None, repr=False)  # type: ignore[assignment]
    _u_G: np.ndarray = field(default=None, repr=False)  # type: ignore[assignment]

    @property
    def dims(self) -> Dims:
        """``t`` force components, ``q`` joints, ``h = dim ker G``, ``e = dim E``, ``p = dim P``."""
        return {"t": self.G.shape[1], "q": self.J.shape[1], "h": self._ker_G.shape[1],
                "e": self.E.shape[1], "p": self.P.shape[1]}

    @property
    def properties(self) -> Properties:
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
    def layout(self) -> list[LayoutEntry]:
        return self.system.layout

    @property
    def d(self) -> int:
        """Object freedoms: the rows of ``G``."""
        return int(self.G.shape[0])

    @cached_property
    def A(self) -> Matrix:
        """Canonical basis of the internal forces ``ker G`` (eq. 2), ``t x h`` (= :func:`internal_forces`)."""
        return canonical_basis(self._ker_G)[0]

    @cached_property
    def ker_GT(self) -> Matrix:
        """Canonical basis of ``ker G^T`` (object motions no contact resists), ``d x (d - rank G)``."""
        k = self._u_G[:, self.rank_G:]
        return canonical_basis(k)[0] if k.shape[1] else k.copy()

    @cached_property
    def _svd_J(self):
        """SVD of the column-equilibrated ``J`` (the factor of the rank decision on ``J``)."""
        js, _, col = equilibrate_columns(self.J, self.rtol)
        u, _, vt, info = svd_rank(js, matrix_norm(js), self.rtol)
        assert info.rank == self.rank_J
        return u, vt, col

    @cached_property
    def ker_JT(self) -> Matrix:
        """``C``: canonical basis of ``ker J^T`` (contact forces that load no joint), eq. (27)."""
        u, _, _ = self._svd_J
        return canonical_basis(u[:, self.rank_J:].copy())[0]

    @cached_property
    def ker_J(self) -> Matrix:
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

    @property
    def E_anchors(self) -> list[str]:
        """The ``"contact.component"`` each column of ``E`` is anchored to."""
        return self.basis_labels("E")

    @property
    def P_anchors(self) -> list[str]:
        """The ``"contact.component"`` each column of ``P`` is anchored to."""
        return self.basis_labels("P")

    def to_dict(self, extras: bool = False) -> dict[str, Any]:
        """The Decomposition JSON (basis vectors as columns, matrices as lists of rows; see ``DOCUMENT``).

        With ``extras=True`` an ``"extras"`` entry adds the rank decisions,
        ``ker G^T``, ``ker J^T``, ``ker J``, the residual and the anchors of the bases.
        """
        return to_document(self, ("extras",) if extras else ())


class RightInverse(NamedTuple):
    """The K-weighted right inverse ``G_K^R`` and the SVD ``G = U S V^T`` it was built from."""

    GKR: np.ndarray
    U: np.ndarray
    s: np.ndarray
    Vt: np.ndarray
    #: The numerical rank of ``G`` (``rank`` columns of ``V`` span ``range G^T``).
    rank: int


class CouplingSplit(NamedTuple):
    """The SVD basis ``U`` of ``L = A^T J``: ``U[:, :e]`` spans ``R(L)``, ``U[:, e:]`` spans ``ker L^T``."""

    U: np.ndarray
    e: int


_EMPTY_PIVOTS = np.zeros(0, dtype=int)


def _no_basis(t: int) -> CanonicalBasis:
    """The empty basis of a subspace of R^t."""
    return CanonicalBasis(np.zeros((t, 0)), _EMPTY_PIVOTS.copy())


def grasp_matrix_right_inverse(G: np.ndarray, K: np.ndarray, rtol: float = DEFAULT_RTOL,
                               compliance_parts: Optional[tuple[np.ndarray, np.ndarray]] = None) -> RightInverse:
    """``G_K^R = K G^T (G K G^T)^-1`` (Bicchi Proposition 1, eq. 15-18), on ``range G`` when ``G`` is
    rank deficient; the load share is ``t_p = -G_K^R w``.

    With the SVD ``G = U S V^T`` truncated to rank ``r`` (singular values above
    ``rtol ||G||``): ``G_K^R = K V_r (V_r^T K V_r)^-1 S_r^-1 U_r^T``, which
    equals the formula above for full-row-rank ``G`` and is
    ``K G^T (G K G^T)^+`` otherwise.  Raises :class:`PhysicsError` when ``G`` is zero (rank 0).

    With ``compliance_parts`` ``(C_s, J L)`` (``K^-1 = C_s + J L (J L)^T``, ``C_q = L L^T``; see
    :attr:`System.compliance_parts <grasp_explorer.engine.system.System.compliance_parts>`) ``K`` is
    not used: ``t_p`` minimises ``t^T K^-1 t`` over ``G t = -w`` (eq. 18), the equilibrium of the
    contact springs and the servos, ``[[C_s, J L, V_r], [(J L)^T, -I, 0], [V_r^T, 0, 0]]
    [t; ν; λ] = [0; 0; -S_r^-1 U_r^T w]`` (``ν = L^T J^T t``), solved by
    :func:`~grasp_explorer.engine.linalg.solve_equilibrated`: accurate where ``K`` is nearly
    singular (joints far softer than the contacts, where ``G K G^T`` cannot be formed in floating point).

    >>> from grasp_explorer import load_model
    >>> s = load_model("models/bicchi_7_1_simple_gripper.json")
    >>> ri = grasp_matrix_right_inverse(s.G, s.K)
    >>> ri.GKR.shape, ri.rank, round(float(abs(s.G @ ri.GKR - np.eye(6)).max()), 9)
    ((12, 6), 6, 0.0)
    """
    u, s, vt, info = svd_rank(G, matrix_norm(G), rtol)
    r = info.rank
    if r == 0:
        raise PhysicsError("G", ZERO_GRASP)
    vr = vt[:r].T
    if compliance_parts is not None:
        Cs, JL = compliance_parts
        t, k = JL.shape
        M = np.block([[Cs, JL, vr], [JL.T, -np.eye(k), np.zeros((k, r))], [vr.T, np.zeros((r, k + r))]])
        try:
            X = solve_equilibrated(M, np.vstack([np.zeros((t + k, r)), np.eye(r)]))
        except np.linalg.LinAlgError:
            raise PhysicsError("K", "the equilibrium of the contacts and joints is singular to rounding: "
                                    "the compliance is too ill-conditioned to share the load") from None
        return RightInverse(X[:t] @ (u[:, :r] / s[:r]).T, u, s, vt, r)
    kv = K @ vr
    x, info_p = lapack.dposv(vr.T @ kv, (u[:, :r] / s[:r]).T)[1:]
    if info_p != 0:
        check = definiteness(vr.T @ kv, matrix_norm(K))
        what = ("is not positive definite: K is not a stiffness matrix" if check.verdict == "indefinite" else
                "is singular to rounding: K is too ill-conditioned (nearly singular along the directions "
                "of range G^T) to share the load")
        raise PhysicsError("K", f"V_r^T K V_r {what} ({check.describe()})")
    return RightInverse(kv @ x, u, s, vt, r)


def internal_forces(G: np.ndarray, rtol: float = DEFAULT_RTOL) -> CanonicalBasis:
    """``A``: canonical basis of the internal forces ``ker G`` (Bicchi eq. 2): ``G A = 0``.

    >>> from grasp_explorer import load_model
    >>> A = internal_forces(load_model("models/bicchi_7_1_simple_gripper.json").G)
    >>> A.basis.shape, len(A.pivots)
    ((12, 6), 6)
    """
    _, _, vt, info = svd_rank(G, matrix_norm(G), rtol)
    return canonical_basis(vt[info.rank:].T)


def _rank(ms: np.ndarray, norm: float, rtol: float) -> int:
    """Numerical rank of ``ms`` (from :func:`~grasp_explorer.engine.linalg.equilibrate_columns`) against
    ``rtol * norm``."""
    if ms.size == 0 or norm == 0.0:
        return 0
    s, info = lapack.dgesdd(ms, compute_uv=0)[1::2]
    if info != 0:  # pragma: no cover
        s = np.linalg.svd(ms, compute_uv=False)
    return int(np.count_nonzero(s > rtol * norm))


def coupling_split(A: np.ndarray, J: np.ndarray, rtol: float = DEFAULT_RTOL,
                   equilibrated: Optional[Equilibrated] = None) -> CouplingSplit:
    """SVD of ``L = A^T J`` (internal forces x joints), the matrix both Bicchi eq. (25) and (27) reduce to.

    ``J`` is column-equilibrated first (columns below ``rtol ||J||`` are zero;
    ``equilibrated`` may pass :func:`~grasp_explorer.engine.linalg.equilibrate_columns` of ``J``),
    which changes neither ``R(L)`` nor ``ker L^T``; ``A`` is orthonormal, so the
    rank decision has the scale of the equilibrated ``J``.

    >>> from grasp_explorer import load_model
    >>> s = load_model("models/bicchi_7_1_simple_gripper.json")
    >>> split = coupling_split(internal_forces(s.G).basis, s.J)
    >>> split.U.shape, split.e
    ((6, 6), 1)
    """
    h = A.shape[1]
    if h == 0 or J.shape[1] == 0:
        return CouplingSplit(np.eye(h), 0)
    eq = equilibrated if equilibrated is not None else equilibrate_columns(J, rtol)
    u, _, _, info = svd_rank(A.T @ eq.scaled, eq.norm, rtol)
    return CouplingSplit(u, info.rank)


def active_internal_forces(A: np.ndarray, compliance: np.ndarray, J: np.ndarray,
                           rtol: float = DEFAULT_RTOL, split: Optional[CouplingSplit] = None,
                           Cs_factor: Optional[np.ndarray] = None) -> CanonicalBasis:
    """``E``: canonical basis of the active internal forces, Bicchi eq. (25) solved blockwise.

    ``F_hr = R(A B_1) = A H^-1 R(A^T J)`` with ``H = A^T K^-1 A`` (see the module
    docstring for the derivation).  ``compliance`` is ``K^-1 = C_s + J C_q J^T``;
    ``split`` may pass a precomputed :func:`coupling_split`.  With ``Cs_factor`` (``R`` with
    ``C_s = R^T R``, :attr:`System.Cs_factor <grasp_explorer.engine.system.System.Cs_factor>`)
    ``H = A^T C_s A`` is used instead, from the QR factorisation of ``R A``: the same space, since
    ``R(H^-1 L) = R(H_s^-1 L)`` for ``H = H_s + L C_q L^T`` (see the module docstring), without
    ``C_s``'s part being lost to rounding beside a much larger ``J C_q J^T`` (very soft joints).

    >>> from grasp_explorer import load_model
    >>> s = load_model("models/bicchi_7_1_simple_gripper.json")
    >>> E = active_internal_forces(internal_forces(s.G).basis, s.compliance, s.J)
    >>> E.basis.shape, [round(float(x / E.basis[1, 0]), 6) for x in E.basis[[1, 4, 7], 0]]
    ((12, 1), [1.0, -0.5, -0.5])
    """
    t, h = A.shape
    u, e = split if split is not None else coupling_split(A, J, rtol)
    if e == 0:
        return _no_basis(t)
    if Cs_factor is not None:
        r = np.linalg.qr(Cs_factor @ A, mode="r")  # H_s = A^T C_s A = r^T r
        x = sla.solve_triangular(r, sla.solve_triangular(r, u[:, :e], trans="T"))
        info = 0 if np.all(np.isfinite(x)) and np.all(np.diag(r)) else 1
    else:
        H = A.T @ compliance @ A
        _, x, info = lapack.dposv(H, u[:, :e])
    if info != 0:
        check = definiteness(A.T @ compliance @ A, matrix_norm(compliance))
        what = ("is not positive definite: K is not a stiffness matrix" if check.verdict == "indefinite" else
                "is singular to rounding: the compliance is too ill-conditioned on the internal forces")
        raise PhysicsError("K", f"A^T K^-1 A {what} ({check.describe()})")
    qr_, tau, _, _ = lapack.dgeqrf(x)
    q = lapack.dorgqr(qr_, tau)[0]
    return canonical_basis(A @ q)


def preload_forces(A: np.ndarray, J: np.ndarray, rtol: float = DEFAULT_RTOL,
                   split: Optional[CouplingSplit] = None) -> CanonicalBasis:
    """``P``: canonical basis of the preload internal forces ``R(A) ∩ ker J^T``, Bicchi eq. (27) solved
    blockwise.

    ``A z_1 = C z_2`` with ``R(C) = ker J^T`` means ``J^T A z_1 = 0``, so
    ``R(B_o1) = ker (A^T J)^T`` and ``F_ho = A ker (A^T J)^T``; ``split`` may pass
    a precomputed :func:`coupling_split`.

    >>> from grasp_explorer import load_model
    >>> s = load_model("models/bicchi_7_1_simple_gripper.json")
    >>> P = preload_forces(internal_forces(s.G).basis, s.J)
    >>> P.basis.shape, round(float(abs(s.J.T @ P.basis).max()), 9)
    ((12, 5), 0.0)
    """
    t, h = A.shape
    u, e = split if split is not None else coupling_split(A, J, rtol)
    if e == h:
        return _no_basis(t)
    return canonical_basis(A @ u[:, e:])


def active_internal_forces_nullspace(A: np.ndarray, K: np.ndarray, J: np.ndarray, G: np.ndarray,
                                     rtol: float = DEFAULT_RTOL) -> CanonicalBasis:
    """``E`` by the literal null-space method of Bicchi eq. (25) (a check of :func:`active_internal_forces`).

    ``Q = [A, -KJ, KG^T]``; ``B = ker Q = [B_1; B_2; B_3]``; ``F_hr = R(A B_1)``.
    The blocks ``KJ`` and ``KG^T`` are column-equilibrated first; a column
    counts as zero where the column of ``J`` (row of ``G``) is below
    ``rtol ||J||`` (``rtol ||G||``), since ``K`` is invertible.  ``B`` is
    orthonormal, so ``R(A B_1) = A R(B_1)`` and the rank decision on ``B_1``
    has scale ``||B|| = 1``.

    >>> from grasp_explorer import load_model
    >>> s = load_model("models/bicchi_7_1_simple_gripper.json")
    >>> active_internal_forces_nullspace(internal_forces(s.G).basis, s.K, s.J, s.G).basis.shape
    (12, 1)
    """
    t, h = A.shape
    if h == 0 or J.shape[1] == 0:
        return _no_basis(t)
    kj = equilibrate_columns(K @ J, zero=zero_columns(J, rtol)).scaled
    kg = equilibrate_columns(K @ G.T, zero=zero_columns(G.T, rtol)).scaled
    Q = np.hstack([A, -kj, kg])
    _, _, vt, info = svd_rank(Q, matrix_norm(Q), rtol)
    B1 = vt[info.rank:, :h].T
    u, _, _, info_b = svd_rank(B1, 1.0, rtol)
    return canonical_basis(A @ u[:, : info_b.rank])


def preload_forces_nullspace(A: np.ndarray, J: np.ndarray, rtol: float = DEFAULT_RTOL) -> CanonicalBasis:
    """``P`` by the literal Bicchi eq. (27) (a check of :func:`preload_forces`).

    ``C`` = orthonormal basis of ``ker J^T``; ``B_o = ker [A, -C]``;
    ``F_ho = R(A B_o1)``.  Both blocks are orthonormal: the rank decisions have scale 1.

    >>> from grasp_explorer import load_model
    >>> s = load_model("models/bicchi_7_1_simple_gripper.json")
    >>> preload_forces_nullspace(internal_forces(s.G).basis, s.J).basis.shape
    (12, 5)
    """
    t, h = A.shape
    if J.shape[1]:
        js = equilibrate_columns(J, rtol).scaled
        u, _, _, info = svd_rank(js, matrix_norm(js), rtol)
        C = u[:, info.rank:]
    else:
        C = np.eye(t)
    if h == 0 or C.shape[1] == 0:
        return _no_basis(t)
    Qo = np.hstack([A, -C])
    _, _, vt, info_o = svd_rank(Qo, matrix_norm(Qo), rtol)
    Bo1 = vt[info_o.rank:, :h].T
    u, _, _, info_b = svd_rank(Bo1, 1.0, rtol)
    return canonical_basis(A @ u[:, : info_b.rank])


def active_internal_forces_direct(GKR: np.ndarray, G: np.ndarray, K: np.ndarray, J: np.ndarray,
                                  rtol: float = DEFAULT_RTOL) -> CanonicalBasis:
    """``E`` by the direct formula of Bicchi eq. (23): ``R((I - G_K^R G) K J)`` (an independent check;
    with ``K̄`` for ``K``, the reproducible forces ``F_hr`` of Prattichizzo & Bicchi eq. 2).

    The columns of ``KJ`` are equilibrated first (this changes no range); the
    rank decision's scale is ``||I|| + ||G_K^R|| ||G||`` times the norm of the
    equilibrated ``KJ``, the norms of the factors that produce the product.

    >>> from grasp_explorer import load_model
    >>> s = load_model("models/bicchi_7_1_simple_gripper.json")
    >>> active_internal_forces_direct(grasp_matrix_right_inverse(s.G, s.K).GKR, s.G, s.K, s.J).basis.shape
    (12, 1)
    """
    t = G.shape[1]
    if J.shape[1] == 0:
        return _no_basis(t)
    kj = equilibrate_columns(K @ J, zero=zero_columns(J, rtol)).scaled
    m = kj - GKR @ (G @ kj)
    scale = (np.sqrt(t) + matrix_norm(GKR) * matrix_norm(G)) * matrix_norm(kj)
    u, _, _, info = svd_rank(m, scale, rtol)
    return canonical_basis(u[:, : info.rank])


def decompose(system: System, rtol: float = DEFAULT_RTOL) -> Decomposition:
    """Decompose the contact forces of ``system``: ``t = -G_K^R w + E y + P z`` (Bicchi eq. 31).

    ``rtol`` is the relative tolerance of every rank decision (each relative to
    the norms of the matrices involved; see :mod:`grasp_explorer.engine.linalg`).

    >>> from grasp_explorer import load_model
    >>> dec = decompose(load_model("models/bicchi_7_1_simple_gripper.json"))
    >>> dec.dims, [round(float(x), 4) for x in dec.t_p[[1, 4, 7]]]
    ({'t': 12, 'q': 1, 'h': 6, 'e': 1, 'p': 5}, [-0.0002, -0.4999, -0.4999])
    """
    G, J, K = system.G, system.J, system.K
    d, t = G.shape
    q = J.shape[1]
    warnings = list(system.warnings)

    GKR, u, s, vt, rG = grasp_matrix_right_inverse(G, K, rtol, system.compliance_parts)
    A = vt[rG:].T  # an orthonormal basis of ker G; its canonical form is Decomposition.A
    equilibrated = equilibrate_columns(J, rtol)
    rJ = _rank(equilibrated.scaled, equilibrated.norm, rtol)

    split = coupling_split(A, J, rtol, equilibrated)
    E, E_piv = active_internal_forces(A, system.compliance, J, rtol, split, system.Cs_factor)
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
    spec = getattr(system.model, "paper_basis", None)
    if spec is not None:
        paper_basis_of(dec, spec)
    return dec
