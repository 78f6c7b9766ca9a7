"""Linearised dynamics of a manipulation system (Prattichizzo & Bicchi 1996).

State ``x = (Δq, Δu, q̇, u̇)`` (``n = q + d`` coordinates and their rates), with
``S = [J, -G^T]`` mapping joint and object displacements to contact-spring
deformations (§2):

    M ẍ_pos + P_b ẋ_pos + P_k x_pos = [τ; w],   M = diag(M_h, M_o),
    P_k = S^T K S,   P_b = S^T B S,

so ``A = [[0, I], [-M^-1 P_k, -M^-1 P_b]]``, ``B_τ = [0; M^-1 [I; 0]]``,
``B_w = [0; M^-1 [0; I]]``; contact forces ``t = K S x_pos + B S ẋ_pos``.
With the joint servo ``τ = R_q (q_ref - q) - R_q̇ q̇`` the closed loop is
``A - B_τ R`` with ``R = [R_q, 0, R_q̇, 0]`` and the set-point input
``B_τ R_q``.  Lemma 1: if G has full row rank and R_q, R_q̇ are positive
definite, the closed loop is asymptotically stable.

Steady state (§4): with ``K̄^-1 = K^-1 + J R_q^-1 J^T`` the reproducible
internal forces are ``F_hr = R((I - G_K̄^+ G) K̄ J)`` and object motions
``U_r = R((G K̄ G^T)^-1 G K̄ J)``; with the defaults (K = C_s^-1, R_q =
diag(k_p)) ``K̄`` is the quasi-static K and F_hr is the quasi-static E.
Rigid-body motions ``Γ = ker [J, -G^T] = [[Γ_r, Γ_qc], [0, Γ_uc]]`` (eq. 4),
and the output matrix C of Theorem 1 stacks ``Γ_uc^+ C_u``, ``E^+ C_t`` and
``Γ_r^+ C_q``; its steady-state gain ``Z_C(0)`` is square (q x q) and of full rank.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple, Optional, Sequence, TypedDict

import numpy as np
import scipy.linalg as sla

from .decomposition import (active_internal_forces, active_internal_forces_direct, decompose,
                            grasp_matrix_right_inverse, internal_forces)
from .documents import Matrix, Vector, flattened, internal, to_document
from .errors import ModelError, PhysicsError
from .linalg import (DEFAULT_RTOL, canonical_basis, equilibrated_cholesky, matrix_norm, null_space, numerical_rank,
                     range_space)
from .response import _vector
from .contacts import PLANAR_ROWS
from .system import System, _joint_factor, skew, structural_stiffness

#: Limits on what a transient may ask for.
MAX_SAMPLES = 20_000


def _spd(m: np.ndarray, field: str) -> np.ndarray:
    m = 0.5 * (m + m.T)
    if m.size and np.linalg.eigvalsh(m)[0] <= 0:
        raise ModelError.single(("dynamics", field), "must be positive definite")
    return m


def _diag_or_matrix(value, n: int, field: str) -> np.ndarray:
    a = np.asarray(value, dtype=float)
    if a.ndim == 1:
        if a.size != n:
            raise ModelError.single(("dynamics", field), f"must have {n} entries, got {a.size}")
        return np.diag(a)
    if a.shape != (n, n):
        raise ModelError.single(("dynamics", field), f"must be {n}x{n}, got {a.shape[0]}x{a.shape[1]}")
    return a


def object_mass_matrix(mass: float, inertia: np.ndarray, center: np.ndarray) -> np.ndarray:
    """``M_o`` in the coordinates ``(Δr at the base origin, Δφ)`` of Δu (the object block of
    ``M = diag(M_h, M_o)``, Prattichizzo & Bicchi eq. 1).

    Kinetic energy ``m |v_o + ω x c|^2 / 2 + ω^T I_c ω / 2`` gives
    ``M_o = [[m I, -m S(c)], [m S(c), I_c - m S(c)^2]]``.

    >>> object_mass_matrix(2.0, np.eye(3), np.zeros(3)).diagonal().tolist()
    [2.0, 2.0, 2.0, 1.0, 1.0, 1.0]
    """
    Sc = skew(center)
    return np.block([[mass * np.eye(3), -mass * Sc], [mass * Sc, inertia - mass * Sc @ Sc]])


class StateSpace(NamedTuple):
    """``ẋ = A x + B_in u + B_w w`` (Prattichizzo & Bicchi eq. 1): ``u`` is the set-point ``q_ref``
    (closed loop) or the joint torque ``τ`` (open loop)."""

    A: np.ndarray
    B_in: np.ndarray
    B_w: np.ndarray


@dataclass
class DynamicModel:
    """The linearised model of one system (see the module docstring)."""

    system: System
    M: np.ndarray  # (n, n)
    K: np.ndarray  # contact stiffness (t, t)
    B: np.ndarray  # contact damping (t, t)
    S: np.ndarray  # [J, -G^T] (t, n)
    Rq: np.ndarray  # (q, q)
    Rqd: np.ndarray  # (q, q)

    @property
    def q(self) -> int:
        return self.system.J.shape[1]

    @property
    def n(self) -> int:
        return self.S.shape[1]

    def matrices(self, closed_loop: bool = True) -> StateSpace:
        """``(A, B_in, B_w)`` of eq. (1): closed loop (servo on, input the set-point q_ref) or open loop
        (input τ)."""
        n, q = self.n, self.q
        Minv = np.linalg.inv(self.M)
        Pk = self.S.T @ self.K @ self.S
        Pb = self.S.T @ self.B @ self.S
        if closed_loop:
            Pk = Pk.copy()
            Pb = Pb.copy()
            Pk[:q, :q] += self.Rq
            Pb[:q, :q] += self.Rqd
        A = np.block([[np.zeros((n, n)), np.eye(n)], [-Minv @ Pk, -Minv @ Pb]])
        inj = np.zeros((n, q))
        inj[:q] = self.Rq if closed_loop else np.eye(q)
        B_in = np.vstack([np.zeros((n, q)), Minv @ inj])
        inj_w = np.zeros((n, n - q))
        inj_w[q:] = np.eye(n - q)
        B_w = np.vstack([np.zeros((n, n - q)), Minv @ inj_w])
        return StateSpace(A, B_in, B_w)

    def output_forces(self) -> np.ndarray:
        """``C_t``: contact-force change from the state, ``t = K S x_pos + B S ẋ_pos``."""
        return np.hstack([self.K @ self.S, self.B @ self.S])


def dynamic_model(system: System, **overrides) -> DynamicModel:
    """Build the linearised model (Prattichizzo & Bicchi eq. 1: ``M``, ``P_k = S^T K S``,
    ``P_b = S^T B S``, ``S = [J, -G^T]``) from the model file's ``dynamics`` (and ``object``) fields.

    ``overrides`` (keyword arguments named like the fields of
    :class:`~grasp_explorer.engine.model.DynamicsSpec`) take precedence; see its docstring for defaults.

    >>> from grasp_explorer import load_model
    >>> dm = dynamic_model(load_model("models/bicchi_7_1_simple_gripper.json"))
    >>> dm.M.shape, dm.S.shape, dm.matrices().A.shape
    ((7, 7), (12, 7), (14, 14))
    """
    model = system.model
    spec = model.dynamics if model is not None else None

    def get(key: str):
        if overrides.get(key) is not None:
            return overrides[key]
        return getattr(spec, key) if spec is not None else None
    d, t = system.G.shape
    q = system.J.shape[1]
    if d not in (3, 6):
        raise ModelError.single(("matrices", "G"), "the dynamics need 6 object freedoms (3-D) or 3 (planar)")
    Mh = np.eye(q) if get("joint_inertia") is None else _diag_or_matrix(get("joint_inertia"), q, "joint_inertia")
    obj = model.object if model is not None else None
    mass = get("object_mass") or (obj.mass if obj is not None and obj.mass else 1.0)
    inertia = get("object_inertia") or (obj.inertia if obj is not None and obj.inertia else np.eye(3).tolist())
    center = np.asarray(obj.center, float) if obj is not None else np.zeros(3)
    Mo = object_mass_matrix(float(mass), np.asarray(inertia, float), center)
    if d == 3:  # planar: (x, y, rotation about z)
        Mo = Mo[np.ix_(PLANAR_ROWS, PLANAR_ROWS)]
    M = sla.block_diag(_spd(Mh, "joint_inertia"), _spd(Mo, "object_inertia"))
    if system.Cs is not None:
        # the structural (contact) part of the quasi-static stiffness
        if system.Cs_factor is None and equilibrated_cholesky(system.Cs) is None:
            field = "structural_compliance" if model is not None and model.matrices is None else "matrices.Cs"
            raise PhysicsError(field, "the dynamics need a positive definite C_s (the contact stiffness is "
                                      "C_s^-1), and this one is singular")
        K = structural_stiffness(system.Cs, np.zeros((t, 0)), np.zeros((0, 0)), "matrices.Cs").K
    else:
        K = system.K
    K = 0.5 * (K + K.T)
    if get("contact_damping") is not None:
        B = _diag_or_matrix(get("contact_damping"), t, "contact_damping")
    else:
        ratio = get("damping_ratio")
        B = (0.1 if ratio is None else float(ratio)) * K
    if get("servo_stiffness") is not None:
        Rq = _diag_or_matrix(get("servo_stiffness"), q, "servo_stiffness")
    elif system.Cq is not None and q:
        if equilibrated_cholesky(system.Cq) is None:
            raise ModelError.single(("dynamics", "servo_stiffness"), "required: C_q is singular, so the servo "
                                    "gains R_q = C_q^-1 do not exist")
        Rq = np.linalg.inv(system.Cq)  # = diag(joint stiffness) for a model with joints
    else:
        Rq = np.eye(q)
    Rq = _spd(Rq, "servo_stiffness")
    if get("servo_damping") is not None:
        Rqd = _diag_or_matrix(get("servo_damping"), q, "servo_damping")
    else:
        Rqd = 2.0 * np.sqrt(np.diag(np.diag(Rq) * np.diag(Mh))) if q else np.zeros((0, 0))
    S = np.hstack([system.J, -system.G.T])
    return DynamicModel(system=system, M=M, K=K, B=0.5 * (B + B.T), S=S, Rq=Rq, Rqd=_spd(Rqd, "servo_damping"))


def settling_horizon(eigenvalues: np.ndarray, decays: float = 8.0) -> float:
    """A horizon over which the slowest mode of a stable closed loop decays by ``e^-decays``.

    ``decays / min |Re λ|``, clipped to [1e-3, 1e4] (the API's limit); 1e4 when a mode does not decay.
    A horizon for the step response of the closed loop of Lemma 1 (Prattichizzo & Bicchi 1996, §3).

    >>> settling_horizon(np.array([-2.0, -4.0 + 1.0j]))
    4.0
    """
    re = -np.asarray(eigenvalues).real
    slowest = float(re.min()) if re.size else 0.0
    if not slowest > 0:
        return 1e4
    return float(np.clip(decays / slowest, 1e-3, 1e4))


@dataclass(frozen=True)
class Lemma1:
    """The conditions of Lemma 1 (1996): G of full row rank and the servo gains positive definite
    imply an asymptotically stable closed loop."""

    G_full_row_rank: bool
    Rq_positive_definite: bool
    Rqd_positive_definite: bool

    @property
    def predicts_asymptotic_stability(self) -> bool:
        return self.G_full_row_rank and self.Rq_positive_definite and self.Rqd_positive_definite


@dataclass(frozen=True)
class Stability:
    """Eigenvalues of the open and closed loops, their verdicts and Lemma 1's conditions."""

    eigenvalues_open: np.ndarray
    eigenvalues_closed: np.ndarray
    #: No open-loop eigenvalue in the right half plane (within the eigenvalue error).
    open_loop_marginal: bool
    #: Every closed-loop eigenvalue strictly in the left half plane.
    closed_loop_asymptotically_stable: bool
    lemma_1: Lemma1


def stability(dm: DynamicModel) -> Stability:
    """Eigenvalues of the open and closed loops of eq. (1), and Lemma 1's condition (Prattichizzo &
    Bicchi 1996, §3).

    Example::

        >>> from grasp_explorer import load_model, dynamic_model, stability
        >>> st = stability(dynamic_model(load_model("models/bicchi_7_1_simple_gripper.json")))
        >>> st.closed_loop_asymptotically_stable, st.lemma_1.predicts_asymptotic_stability
        (True, True)
    """
    A_open = dm.matrices(closed_loop=False).A
    A_closed = dm.matrices(closed_loop=True).A
    eo, ec = np.linalg.eigvals(A_open), np.linalg.eigvals(A_closed)
    # Eigenvalue errors: about eps ||A|| for simple eigenvalues, sqrt(eps ||A||) for the zero
    # eigenvalues of the open loop's Jordan blocks (rigid-body motions: ẍ = 0).
    eps = np.finfo(float).eps
    scale = max(float(np.linalg.norm(A_closed, 1)), float(np.linalg.norm(A_open, 1)), 1e-300)
    g_rank = numerical_rank(dm.system.G, matrix_norm(dm.system.G))
    lemma = Lemma1(
        G_full_row_rank=bool(g_rank == dm.system.G.shape[0]),
        Rq_positive_definite=bool(dm.q == 0 or np.linalg.eigvalsh(dm.Rq)[0] > 0),
        Rqd_positive_definite=bool(dm.q == 0 or np.linalg.eigvalsh(dm.Rqd)[0] > 0),
    )
    return Stability(
        eigenvalues_open=eo, eigenvalues_closed=ec,
        open_loop_marginal=bool(np.all(eo.real <= 10 * np.sqrt(eps * scale))),
        closed_loop_asymptotically_stable=bool(np.all(ec.real < -100 * eps * scale)),
        lemma_1=lemma,
    )


@dataclass
class RigidBodyMotions:
    """``Γ = ker [J, -G^T]`` split as in eq. (4)."""

    Gamma: np.ndarray  # (q + d, g)
    Gamma_r: np.ndarray  # (q, r): redundant motions, ker J
    Gamma_qc: np.ndarray  # (q, c)
    Gamma_uc: np.ndarray  # (d, c)


def rigid_body_motions(system: System, rtol: float = DEFAULT_RTOL) -> RigidBodyMotions:
    """Prattichizzo & Bicchi eq. (4): ``Γ = ker [J, -G^T]``; ``Γ_r`` a basis of ker J; ``[Γ_qc; Γ_uc]`` a
    basis of the complement in Γ.

    >>> from grasp_explorer import load_model
    >>> rb = rigid_body_motions(load_model("models/prattichizzo_1996_case_2.json"))
    >>> rb.Gamma.shape[1], rb.Gamma_r.shape[1] + rb.Gamma_uc.shape[1]
    (1, 1)
    """
    J, G = system.J, system.G
    q = J.shape[1]
    S = np.hstack([J, -G.T])
    N = null_space(S, matrix_norm(S), rtol).basis
    Gr = null_space(J, matrix_norm(J), rtol).basis if q else np.zeros((0, 0))
    Gr = canonical_basis(Gr)[0] if Gr.shape[1] else np.zeros((q, 0))
    # The complement of (ker J x {0}) within Γ, orthogonal to it.
    embed = np.vstack([Gr, np.zeros((G.shape[0], Gr.shape[1]))])
    rest = N - embed @ (embed.T @ N)
    comp = range_space(rest, 1.0, rtol).basis
    comp = canonical_basis(comp)[0] if comp.shape[1] else comp
    N = canonical_basis(N)[0] if N.shape[1] else N  # as reported: anchored, not as the SVD left it
    return RigidBodyMotions(Gamma=N, Gamma_r=Gr, Gamma_qc=comp[:q], Gamma_uc=comp[q:])


@dataclass
class Reproducible:
    """Asymptotically reproducible forces and object motions (§4.1–4.2) and Theorem 1's output."""

    K_bar: np.ndarray
    F_hr: np.ndarray  # basis of range Z_t,τ(0), eq. (2)
    U_r: np.ndarray  # basis of range Z_u,τ(0), eq. (3)
    C: np.ndarray  # output matrix of Theorem 1, (q, 2n) when square
    checks: dict


def reproducible(dm: DynamicModel, rtol: float = DEFAULT_RTOL) -> Reproducible:
    """Prattichizzo & Bicchi eq. (2) ``F_hr = R((I - G_K̄^+ G) K̄ J)``, eq. (3)
    ``U_r = R((G K̄ G^T)^-1 G K̄ J)`` and Theorem 1's output matrix ``C`` (eq. 6, with its two checks)
    for the closed loop.

    >>> from grasp_explorer import load_model
    >>> rp = reproducible(dynamic_model(load_model("models/bicchi_7_1_simple_gripper.json")))
    >>> rp.F_hr.shape, rp.U_r.shape, rp.checks["Z_C0_full_row_rank"]
    ((12, 1), (6, 1), True)
    """
    system = dm.system
    J, G = system.J, system.G
    q, d = J.shape[1], G.shape[0]
    Kinv = system.Cs if system.Cs is not None else np.linalg.inv(dm.K)  # dm.K = C_s^-1 when there is C_s
    Kinv = 0.5 * (Kinv + Kinv.T)
    # K̄ = (K^-1 + J R_q^-1 J^T)^-1 without inverting the sum (exact when the servos are far softer
    # than the contacts), and F_hr by the blockwise method of eq. (25) (see decomposition).
    bar = structural_stiffness(Kinv, J, np.linalg.inv(dm.Rq) if q else np.zeros((0, 0)), "dynamics")
    Kbar = bar.K
    parts = (Kinv, J @ _joint_factor(np.linalg.inv(dm.Rq)) if q else np.zeros((J.shape[0], 0)))
    GKR = grasp_matrix_right_inverse(G, Kbar, rtol, parts).GKR
    if bar.Cs_factor is not None:
        A = internal_forces(G, rtol).basis
        F_hr = active_internal_forces(A, bar.C, J, rtol, Cs_factor=bar.Cs_factor).basis
    else:
        F_hr = active_internal_forces_direct(GKR, G, Kbar, J, rtol).basis
    Zu0 = GKR.T @ J  # (G K̄ G^T)^-1 G K̄ J
    U_r = range_space(Zu0, matrix_norm(GKR) * matrix_norm(J), rtol).basis if q else np.zeros((d, 0))
    U_r = canonical_basis(U_r)[0] if U_r.shape[1] else U_r
    rb = rigid_body_motions(system, rtol)
    n = q + d
    Cu = np.hstack([np.zeros((d, q)), np.eye(d), np.zeros((d, n))])
    Cq = np.hstack([np.eye(q), np.zeros((q, d)), np.zeros((q, n))])
    Ct = dm.output_forces()
    blocks = []
    if rb.Gamma_uc.shape[1]:
        blocks.append(np.linalg.pinv(rb.Gamma_uc) @ Cu)
    if F_hr.shape[1]:
        blocks.append(F_hr.T @ Ct)  # F_hr orthonormal: its pseudo-inverse is its transpose
    if rb.Gamma_r.shape[1]:
        blocks.append(rb.Gamma_r.T @ Cq)
    C = np.vstack(blocks) if blocks else np.zeros((0, 2 * n))
    A, B_in, _ = dm.matrices(closed_loop=True)
    try:
        gain = np.linalg.solve(A, B_in) if C.shape[0] and q else np.zeros((A.shape[0], q))
    except np.linalg.LinAlgError:
        # A singular to rounding (a motion neither the contacts nor the servos resist: G not of full row
        # rank, or servo gains far below the contact stiffness): no static gain Z_C(0), so Theorem 1's
        # rank condition does not hold.
        gain = None
    count = rb.Gamma_uc.shape[1] + F_hr.shape[1] + rb.Gamma_r.shape[1]
    if gain is None:
        rank = -1
    else:
        rank = numerical_rank(-C @ gain, matrix_norm(C) * matrix_norm(gain), rtol)  # scale: the factors of Z_C(0)
    checks = {
        "count": {"Gamma_uc": rb.Gamma_uc.shape[1], "E": F_hr.shape[1], "Gamma_r": rb.Gamma_r.shape[1],
                  "q": q, "holds": count == q},
        "Z_C0_full_row_rank": bool(rank == C.shape[0] and count == q),
        "ker_GT_zero": bool(numerical_rank(G, matrix_norm(G), rtol) == d),
    }
    return Reproducible(K_bar=Kbar, F_hr=F_hr, U_r=U_r, C=C, checks=checks)


class SteadyState(TypedDict):
    """The final (steady) values of a step response."""

    dq: Vector
    du: Vector
    t: Vector


@dataclass
class Transient:
    """Sampled step response: time, state, contact forces (t_o + Δt) and object displacement.

    Its document (:meth:`to_dict`) is that of ``POST /api/simulate``.
    """

    time: Vector
    dq: Matrix  # (k, q) actual joint displacement
    du: Matrix  # (k, d)
    t: Matrix  # (k, t) total contact forces (the quasi-static load share plus the change)
    final: SteadyState
    dq_ref: Vector  # (q,) the set-point step (zeros without one)

    def to_dict(self) -> dict:
        return to_document(self)


#: The closed loop's ``A`` is singular to rounding (no steady state) when its smallest singular value is
#: at most this times its largest: a thousand roundings.  Far from both sides of the decision on the
#: presets with the documented least stiffness (1e-12): the three-joint limb held by its joints alone
#: has 2e-19, every other preset, soft or mixed, at least 1.6e-9.
STEADY_STATE_RTOL = 1e3 * float(np.finfo(float).eps)


def step_response(dm: DynamicModel, dq_ref: Optional[Sequence[float]] = None,
                  wrench_step: Optional[Sequence[float]] = None, horizon: float = 5.0,
                  samples: int = 500, initial_forces: Optional[Sequence[float]] = None) -> Transient:
    """Response of the closed loop of eq. (1) (Prattichizzo & Bicchi 1996), from rest, to a step of the
    joint set-points and/or of the wrench.

    Exact discretisation: ``x_{k+1} = Φ x_k + Γ u`` with ``Φ = e^{A h}`` and
    ``Γ = ∫_0^h e^{A s} ds B`` from one matrix exponential of an augmented
    matrix.  The returned contact forces are those of the reference equilibrium
    (``initial_forces``; default the model load's share ``-G_K^R w``) plus the
    change ``K S x_pos + B S ẋ_pos``.

    >>> from grasp_explorer import load_model
    >>> dm = dynamic_model(load_model("models/bicchi_7_1_simple_gripper.json"))
    >>> tr = step_response(dm, dq_ref=[0.01], horizon=1.0, samples=11)
    >>> tr.time.shape, tr.t.shape
    ((11,), (11, 12))
    """
    q, n = dm.q, dm.n
    d = n - q
    if not (np.isfinite(horizon) and horizon > 0):
        raise ModelError.single(("horizon",), "must be a positive number")
    if not 2 <= int(samples) <= MAX_SAMPLES:
        raise ModelError.single(("samples",), f"must be between 2 and {MAX_SAMPLES}")
    r = np.zeros(q) if dq_ref is None else _vector(dq_ref, q, "dq")
    w = np.zeros(d) if wrench_step is None else _vector(wrench_step, d, "wrench")
    A, B_in, B_w = dm.matrices(closed_loop=True)
    B = np.hstack([B_in, B_w])
    u = np.concatenate([r, w])
    h = horizon / (samples - 1)
    m = A.shape[0]
    aug = np.zeros((m + B.shape[1], m + B.shape[1]))
    aug[:m, :m] = A * h
    aug[:m, m:] = B * h
    E = sla.expm(aug)
    Phi, Gam = E[:m, :m], E[:m, m:]
    x = np.zeros(m)
    xs = np.empty((samples, m))
    drive = Gam @ u
    for k in range(samples):
        xs[k] = x
        x = Phi @ x + drive
    if not np.all(np.isfinite(xs)):
        raise PhysicsError("dynamics", "the transient is not finite (an unstable closed loop)")
    if initial_forces is None:
        t0 = -decompose(dm.system).GKR @ dm.system.wrench
    else:
        t0 = _vector(initial_forces, dm.S.shape[0], "initial_forces")
    forces = t0 + xs @ dm.output_forces().T
    # Final (steady) values: A x = -B u, when A is not singular to rounding (decided on its singular
    # values, not on whether LU happens to meet an exact zero pivot, which depends on the last bit).
    sv = np.linalg.svd(A, compute_uv=False) if A.size else np.zeros(0)
    singular = bool(sv.size) and not sv[-1] > STEADY_STATE_RTOL * sv[0]
    try:
        if singular:
            raise np.linalg.LinAlgError("singular to rounding")
        x_inf = -np.linalg.solve(A, B @ u)
    except np.linalg.LinAlgError:
        raise PhysicsError("dynamics", "the closed loop has no steady state: its matrix A is singular to rounding "
                                       "(an object or joint motion that neither the contacts nor the servos resist)"
                           ) from None
    final = {"dq": x_inf[:q], "du": x_inf[q:n], "t": t0 + dm.output_forces() @ x_inf}
    return Transient(time=np.linspace(0.0, horizon, samples), dq=xs[:, :q], du=xs[:, q:n], t=forces,
                     final=final, dq_ref=r)


class Transfer(NamedTuple):
    """The closed loop's transfer matrices from the set-points at one frequency ``s``."""

    Z_u: np.ndarray  # (d, q): object motion
    Z_t: np.ndarray  # (t, q): contact forces


def transfer(dm: DynamicModel, s: complex) -> Transfer:
    """``Z_u,τ(s) = C_u (sI - Â)^-1 B_τ`` and ``Z_t,τ(s) = C_t (sI - Â)^-1 B_τ`` of the closed loop
    (set-point input), at one complex frequency (Prattichizzo & Bicchi §4; at ``s = 0``, eq. 2-3).

    >>> from grasp_explorer import load_model
    >>> tf = transfer(dynamic_model(load_model("models/bicchi_7_1_simple_gripper.json")), 0.0)
    >>> tf.Z_u.shape, tf.Z_t.shape
    ((6, 1), (12, 1))
    """
    A, B_in, _ = dm.matrices(closed_loop=True)
    n, q = dm.n, dm.q
    X = np.linalg.solve(s * np.eye(A.shape[0]) - A, B_in)
    Cu = np.hstack([np.zeros((n - q, q)), np.eye(n - q), np.zeros((n - q, n))])
    return Transfer(Cu @ X, dm.output_forces() @ X)


@dataclass(frozen=True)
class DynamicsAnalysis:
    """The whole 1996 analysis of a system: its dynamic model, stability (Lemma 1), rigid-body
    motions (eq. 4) and reproducible forces and motions with Theorem 1's output matrix.

    Its document (:meth:`to_dict`) is the members of the three analyses in order (but ``K_bar``).
    """

    model: DynamicModel = internal()
    stability: Stability = flattened()
    rigid_body_motions: RigidBodyMotions = flattened()
    reproducible: Reproducible = flattened(exclude=("K_bar",))

    def to_dict(self) -> dict:
        """The document of ``POST /api/dynamics`` (eigenvalues as ``[re, im]`` pairs)."""
        return to_document(self)


def dynamics_analysis(system: System, rtol: float = DEFAULT_RTOL, **overrides) -> DynamicsAnalysis:
    """:func:`dynamic_model` (eq. 1), :func:`stability` (Lemma 1), :func:`rigid_body_motions` (eq. 4) and
    :func:`reproducible` (eq. 2-3, Theorem 1) of ``system`` in one call (Prattichizzo & Bicchi 1996).

    Example::

        >>> from grasp_explorer import load_model, dynamics_analysis
        >>> a = dynamics_analysis(load_model("models/prattichizzo_1996_case_2.json"))
        >>> a.rigid_body_motions.Gamma.shape[1], a.reproducible.checks["count"]["holds"]
        (1, True)
    """
    dm = dynamic_model(system, **overrides)
    return DynamicsAnalysis(model=dm, stability=stability(dm), rigid_body_motions=rigid_body_motions(system, rtol),
                            reproducible=reproducible(dm, rtol))
