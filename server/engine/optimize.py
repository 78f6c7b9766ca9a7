"""Optimal active internal forces under friction constraints (Bicchi 1993, §6), and grasp quality.

The joints can only change the active internal force ``E y`` (eq. 31): with the
load ``w`` and the preload ``P z`` fixed, ``t(y) = -G_K^R w + P z + E y``.
:func:`optimize` chooses ``y`` so that every contact is compressive and inside
its friction cone, at least cost:

* constraints per contact (normal ``n``, tangents ``u, v``, force ``f``, ``f_n = n.f``):
  ``f_min <= f_n <= f_max``; hard and soft fingers and complete constraints with a
  friction coefficient ``mu``: the cone ``|f_t| <= mu f_n``, either exactly (a
  second-order cone, solved by clarabel) or linearised as the *inscribed* pyramid
  of ``facets`` faces, ``d_k . f <= mu cos(pi/facets) f_n`` (conservative, as in
  Cheng & Orin); soft fingers (and complete constraints) with a
  ``torsional_friction`` ``mu_t``: ``|m_n| <= mu_t f_n``; a contact without a
  friction coefficient is only unilateral (reported in the warnings);
* objectives: ``"torque"``, the paper's ``V = tau^T W tau`` with ``tau = J^T t``
  (``W`` positive definite, identity by default); ``"min_squeeze"``, the least sum
  of squared normal forces that stays feasible; ``"max_margin"``, the largest
  common margin ``s`` (in force units) by which every constraint holds
  (``mu f_n - d_k.f >= s``, ``f_n - f_min >= s``, ``f_n - |m_n|/mu_t >= s``),
  with the normal forces bounded by ``f_max`` so that it is finite.

``space="A"`` optimises over all internal forces ``ker G`` instead (what
Kerr & Roth did): the optimum may need preload the joints cannot produce; the
result says so (its part outside ``R(E)`` for the given ``z``).

An infeasible grasp is a result: the least-violating ``y`` (the smallest common
violation ``s >= 0`` of all constraints; among those, the one of least cost) and the
contacts that cannot be satisfied.

**Equal optima** (the tie rule).  Where the optimum is not unique (``max_margin`` and
the least violation are linear programs, and a quadratic cost may be flat along some
``y``), the reported ``y`` is the one of least norm ``|y|`` among the choices within
``TIE_RTOL`` (relative) of the optimal cost, margin or violation: a second QP with the
objective held in that band and cost ``|y|^2``, strictly convex, so its answer depends on
the problem and not on the vertex an active-set solver happened to meet first (an
interior-point solve where the active-set one stalls in the thin band).  A cost whose
Hessian is positive definite has one optimum and needs no second solve.  daqp's primal
tolerance is set relative to the constraints' right-hand sides (``DAQP_PRIMAL_RTOL``).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any, Mapping, NamedTuple, NotRequired, Optional, Sequence, TypedDict

import numpy as np
import scipy.sparse as sp

from .contacts import (ZERO_RTOL, component_direction, cone_tolerance, force_scale, has_friction, inside_cone,
                       normal_component, transmits_torsion, zero_small)
from .decomposition import Decomposition
from .documents import Vector, optional, to_document
from .errors import ModelError
from .response import _vector, command
from .system import System

OBJECTIVES = ("torque", "min_squeeze", "max_margin")
CONES = ("pyramid", "exact")
SPACES = ("E", "A")
#: Measured with bench/bench_optimize.py on the presets and random 3-30 contact systems: daqp and
#: quadprog tie on the whole call (quadprog's solver time is ~1.3x lower, clarabel's ~9x higher), but
#: quadprog declared a feasible problem with an empty interior infeasible where daqp and clarabel agreed.
DEFAULT_SOLVER = "daqp"
QP_SOLVERS = ("daqp", "quadprog", "clarabel")


@dataclass
class ContactOperators:
    """Linear maps from ``t`` to each contact's force and torque (base frame)."""

    names: list[str]
    models: list[str]
    normals: np.ndarray  # (n, 3)
    tangents: np.ndarray  # (n, 2, 3)
    force: np.ndarray  # (n, 3, t): f_i = force[i] @ t
    torque_n: np.ndarray  # (n, t): m_n,i = torque_n[i] @ t (zero rows where there is none)
    mu: list[Optional[float]]
    mu_t: list[Optional[float]]
    #: A planar model (d = 3): forces in the x-y plane, tangents[i, 0] the in-plane tangent, the
    #: friction cone the exact 2-D wedge |f . u| <= mu f_n (whatever cone and facets are asked for).
    planar: bool = False


def contact_operators(system: System) -> ContactOperators:
    """The per-contact selectors of ``t`` (from the layout and the contact normals, the rows of ``H`` of
    Bicchi eq. 9), with the tangent frames and friction coefficients of §6; cached on the system.

    >>> from grasp_explorer import load_model
    >>> ops = contact_operators(load_model("models/bicchi_7_1_simple_gripper.json"))
    >>> ops.names, ops.force.shape, ops.mu
    (['c1', 'c2', 'c3'], (3, 3, 12), [0.8, 0.8, 0.8])
    """
    cached = system.cache.get("contact_operators")
    if cached is None:
        cached = system.cache["contact_operators"] = _contact_operators(system)
    return cached


def _contact_operators(system: System) -> ContactOperators:
    geo = system.geometry
    if geo is None or system.model is None:
        raise ModelError.single(("matrices",), "friction constraints need contacts with normals "
                                               "(a model with geometry, not raw matrices)")
    contacts = system.model.contacts or []
    index = {c.name: i for i, c in enumerate(contacts)}
    n, t = len(contacts), len(system.layout)
    force = np.zeros((n, 3, t))
    torque_n = np.zeros((n, t))
    for j, entry in enumerate(system.layout):
        i = index[entry["contact"]]
        comp, normal = entry["component"], geo.contact_normals[i]
        kind, direction = component_direction(comp, normal)
        if kind == "force":
            force[i, :, j] = direction
        else:  # a torque: its component about the normal (mn, or mx, my, mz of a complete constraint)
            torque_n[i, j] = normal_component(comp, normal)
    # Tangent frames tied to the grasp, not to the base axes (so the pyramid turns with the system):
    # u along the contact's offset from the object centre, projected on the tangent plane.
    obj = system.model.object
    centre = np.asarray(obj.center, float) if obj is not None else geo.contact_positions.mean(0)
    tangents = np.zeros((n, 2, 3))
    planar = bool(system.model.planar)
    for i, normal in enumerate(geo.contact_normals):
        if planar:  # u = z x n in the plane, v = z (carries no force)
            tangents[i] = [np.cross([0.0, 0.0, 1.0], normal), [0.0, 0.0, 1.0]]
            continue
        a = None
        for cand in [geo.contact_positions[i] - centre, *(geo.contact_positions - centre)]:
            proj = cand - (cand @ normal) * normal
            if np.linalg.norm(proj) > TANGENT_RTOL * max(np.linalg.norm(cand), 1e-300):
                a = proj / np.linalg.norm(proj)
                a -= (a @ normal) * normal  # once more: perpendicular to rounding whatever |proj| was
                a /= np.linalg.norm(a)
                break
        if a is None:  # every offset along this normal: any perpendicular will do
            a = np.cross(normal, [1.0, 0.0, 0.0] if abs(normal[0]) < 0.9 else [0.0, 1.0, 0.0])
            a /= np.linalg.norm(a)
        tangents[i] = [a, np.cross(normal, a)]
    return ContactOperators(
        names=[c.name for c in contacts], models=[c.model for c in contacts], normals=geo.contact_normals,
        tangents=tangents, force=force, torque_n=torque_n,
        mu=[c.friction if has_friction(c.model) else None for c in contacts],
        mu_t=[c.torsional_friction if transmits_torsion(c.model) else None for c in contacts],
        planar=planar)


#: An offset counts as giving a contact's tangent direction when its part in the tangent plane is more than
#: this fraction of it (0.06°): a contact on a sphere, whose offset lies along its normal to the digits the
#: file gives, falls back to the next contact's offset instead of a direction made of rounding errors.
TANGENT_RTOL = 1e-3


def friction_margins(ops: ContactOperators, t: np.ndarray) -> list[dict[str, Any]]:
    """Per contact: normal force, tangential force, torsion, and the friction margin.

    The margin is the angle (rad) from the force to the cone surface,
    ``atan(mu) - atan2(|f_t|, f_n)``: positive inside; for a frictionless contact,
    or one without a coefficient, the normal force itself (the constraints of Bicchi §6).

    >>> from grasp_explorer import load_model, decompose
    >>> s = load_model("models/bicchi_7_1_simple_gripper.json")
    >>> margins = friction_margins(contact_operators(s), decompose(s).t_p)
    >>> [m["inside"] for m in margins], round(margins[1]["normal_force"], 4)
    ([False, True, True], 0.4329)
    """
    out = []
    scale = force_scale(t)
    tiny = ZERO_RTOL * max(scale, 1e-300)
    for i, name in enumerate(ops.names):
        f = ops.force[i] @ t
        fn = zero_small(ops.normals[i] @ f, scale)
        ft = zero_small(np.linalg.norm(f - fn * ops.normals[i]), scale)
        mn = zero_small(ops.torque_n[i] @ t, scale)
        mu, mu_t = ops.mu[i], ops.mu_t[i]
        # One rule for inside (the table, the cones' colours, the optimiser's feasibility).
        inside = inside_cone(fn, ft, mn, mu, mu_t, scale)
        if mu is None:
            margin = fn
        elif abs(fn) <= tiny and ft <= tiny:  # no force at all: on the apex of the cone
            margin = 0.0
        else:
            margin = math.atan(mu) - math.atan2(ft, fn)
        if inside and margin < 0:  # on the surface up to rounding: the margin is 0, not -2e-15
            margin = 0.0
        out.append({"contact": name, "model": ops.models[i], "normal_force": fn, "tangential_force": ft,
                    "torsion": mn, "margin": margin, "inside": bool(inside)})
    return out


def contacts_on_the_edge(margins: Sequence[Mapping[str, Any]]) -> tuple[list[str], list[str]]:
    """Of the contacts of :func:`friction_margins`, those that carry no normal force and those on
    their cone's surface (friction margin 0 up to the cone tolerance, Bicchi §6): a feasible optimum
    with either is feasible only on the edge (the slightest disturbance slips or lifts them).

    The normal force counts as none below :func:`~.contacts.cone_tolerance` of the largest contact
    force; the margin (an angle) as 0 below that tolerance over the contact's own force.

    >>> contacts_on_the_edge([{"contact": "c1", "normal_force": 0.0, "tangential_force": 0.0, "margin": 0.0},
    ...                       {"contact": "c2", "normal_force": 2.0, "tangential_force": 1.0, "margin": 0.0},
    ...                       {"contact": "c3", "normal_force": 2.0, "tangential_force": 0.0, "margin": 0.3}])
    (['c1'], ['c2'])
    """
    scale = max((max(abs(m["normal_force"]), abs(m["tangential_force"])) for m in margins), default=0.0)
    tol = cone_tolerance(scale)
    unloaded, on_surface = [], []
    for m in margins:
        fn, ft = float(m["normal_force"]), float(m["tangential_force"])
        if fn <= tol:
            unloaded.append(m["contact"])
        elif float(m["margin"]) <= tol / max(math.hypot(fn, ft), tol):
            on_surface.append(m["contact"])
    return unloaded, on_surface


@dataclass
class _Constraints:
    """``C t <= b`` (linear rows) and the second-order cones ``|U_i t| <= mu_i n_i.F_i t``."""

    C: np.ndarray
    b: np.ndarray
    labels: list[tuple[str, str]]  # (contact, constraint)
    margin_weight: np.ndarray  # coefficient of the margin s in each row (max_margin)
    cones: list[tuple[int, np.ndarray, np.ndarray, float]]  # (contact index, n.F, U (2 x t), mu)


def _constraints(ops: ContactOperators, cone: str, facets: int, f_min: float,
                 f_max: Optional[float], length: float = 1.0) -> _Constraints:
    """The constraint rows; ``length`` is the grasp's size (torsional friction far below it counts as 0)."""
    rows, rhs, labels, weight, cones = [], [], [], [], []
    inscribed = math.cos(math.pi / facets)
    for i, name in enumerate(ops.names):
        nF = ops.normals[i] @ ops.force[i]  # (t,): f_n
        rows.append(-nF)
        rhs.append(-f_min)
        labels.append((name, "normal force >= f_min"))
        weight.append(1.0)
        if f_max is not None:
            rows.append(nF)
            rhs.append(f_max)
            labels.append((name, "normal force <= f_max"))
            weight.append(0.0)
        mu = ops.mu[i]
        if mu is not None:
            U = ops.tangents[i] @ ops.force[i]  # (2, t): tangential components
            if ops.planar:  # the planar cone is the wedge |f . u| <= mu f_n: two exact rows
                for sign, side in ((1.0, "+u"), (-1.0, "-u")):
                    rows.append(sign * U[0] - mu * nF)
                    rhs.append(0.0)
                    labels.append((name, f"friction edge {side}"))
                    weight.append(1.0)
            elif cone == "exact":
                cones.append((i, nF, U, mu))
            else:
                for k in range(facets):
                    ang = 2 * math.pi * (k + 0.5) / facets
                    d = math.cos(ang) * U[0] + math.sin(ang) * U[1]
                    rows.append(d - mu * inscribed * nF)
                    rhs.append(0.0)
                    labels.append((name, f"friction facet {k + 1}/{facets}"))
                    weight.append(1.0)
        mu_t = ops.mu_t[i]
        if mu_t is not None and np.any(ops.torque_n[i]):
            for sign in (1.0, -1.0):
                label = "torsion <= mu_t f_n" if sign > 0 else "-torsion <= mu_t f_n"
                if mu_t > 1e-6 * length:  # in force units: f_n -/+ m_n / mu_t >= 0
                    rows.append((sign * ops.torque_n[i] - mu_t * nF) / mu_t)
                    weight.append(1.0)
                else:  # (next to) no torsional friction: +-m_n <= mu_t f_n in torque units, no margin
                    rows.append(sign * ops.torque_n[i] - mu_t * nF)
                    weight.append(0.0)
                rhs.append(0.0)
                labels.append((name, label))
    return _Constraints(np.array(rows), np.array(rhs), labels, np.array(weight), cones)


class Constraint(TypedDict):
    """One constraint of a contact: active (with its slack) or violated (with its violation)."""

    contact: str
    constraint: str
    slack: NotRequired[float]
    violation: NotRequired[float]


class ContactMargin(TypedDict):
    """One contact's normal and tangential force, torsion and friction margin."""

    contact: str
    model: str
    normal_force: float
    tangential_force: float
    torsion: float
    margin: float
    inside: bool


class Quality(TypedDict):
    """Grasp quality indices: sigma_min(G), its isotropy, the Ferrari–Canny epsilon, the least friction margin."""

    sigma_min_G: float
    isotropy_G: float
    ferrari_canny_epsilon: float
    ferrari_canny_note: str
    friction_margin: NotRequired[Optional[float]]


def _over_A(result: "OptimizationResult") -> bool:
    return result.space == "A"


@dataclass
class OptimizationResult:
    """The optimal (or least-violating) active internal force and what it does.

    Its document (:meth:`to_dict`) has ``x``, ``realisable`` and ``outside_E`` only when
    ``space == "A"``, and ``over_A`` (the optimum over all of ker G, for comparison) when set.
    """

    y: Vector
    t: Vector
    tau: Vector
    dq: Vector
    du: Vector
    feasible: bool
    cost: float
    objective: str
    cone: str
    facets: int
    space: str
    solver: str
    solve_time: float
    active: list[Constraint]
    violated: list[Constraint]
    contacts: list[ContactMargin]
    quality: Quality
    warnings: list[str] = field(default_factory=list)
    x: Optional[Vector] = optional(when=_over_A)  # coordinates in A
    realisable: Optional[bool] = optional(when=_over_A)
    outside_E: Optional[Vector] = optional(when=_over_A)
    over_A: Optional[OptimizationResult] = optional()

    def to_dict(self) -> dict[str, Any]:
        """The optimisation's JSON document (see the class docstring)."""
        return to_document(self)


def _solve_qp(P, q, G, h, solver: str):
    import qpsolvers

    if solver == "daqp":
        # daqp's primal tolerance is absolute (1e-6 by default): on the scale of the right-hand sides
        # (forces), so that its optimum is accurate to DAQP_PRIMAL_RTOL of them, whatever their units.
        tol = DAQP_PRIMAL_RTOL * max(float(np.abs(h).max(initial=0.0)), 1e-6)
        x = qpsolvers.solve_qp(P, q, G, h, solver=solver, primal_tol=tol)
        if x is not None:
            return x
        # daqp gives up on some badly scaled feasible problems (the human_hug_box preset's 64-facet pyramid,
        # forces of 10 N against moments of 1e5 N mm): a failure is confirmed by a second active-set
        # solver (quadprog's Goldfarb-Idnani, dense), never taken for infeasibility on daqp's word alone.
        try:
            return qpsolvers.solve_qp(P + 1e-14 * np.abs(P).max(initial=0.0) * np.eye(len(P)), q, G, h, solver="quadprog")
        except ValueError:  # quadprog: "constraints are inconsistent, no solution"
            return None
    return qpsolvers.solve_qp(P, q, G, h, solver=solver)


def _solve_socp(P, q, G, h, cones, extra_rows, solver_time_limit: float = 10.0):
    """clarabel: min 1/2 x'Px + q'x  s.t.  G x <= h,  (a_i'x + b_i, B_i x + c_i) in SOC."""
    import clarabel

    A_blocks, b_blocks, cone_types = [], [], []
    if G.shape[0]:
        A_blocks.append(G)
        b_blocks.append(h)
        cone_types.append(clarabel.NonnegativeConeT(G.shape[0]))
    for a_row, a0, B, c0 in extra_rows:
        # s = b - A x with s = (a'x + a0, B x + c0) in SOC  =>  A = -[a'; B], b = [a0; c0]
        A_blocks.append(-np.vstack([a_row[None, :], B]))
        b_blocks.append(np.concatenate([[a0], c0]))
        cone_types.append(clarabel.SecondOrderConeT(1 + B.shape[0]))
    A = sp.csc_matrix(np.vstack(A_blocks)) if A_blocks else sp.csc_matrix((0, P.shape[0]))
    b = np.concatenate(b_blocks) if b_blocks else np.zeros(0)
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    settings.time_limit = solver_time_limit
    solver = clarabel.DefaultSolver(sp.csc_matrix(np.triu(P)), q, A, b, cone_types, settings)
    sol = solver.solve()
    if str(sol.status) not in ("Solved", "AlmostSolved"):
        return None
    return np.asarray(sol.x)


#: daqp's primal tolerance, relative to the constraints' right-hand sides (see _solve_qp).
DAQP_PRIMAL_RTOL = 1e-10
#: Equal optima: choices whose cost (or margin, or violation) is within this fraction of the optimum
#: tie, and the one of least norm ``|y|`` is reported (far above the solvers' accuracy, below CONE_RTOL).
TIE_RTOL = 1e-7


def _eig_split(P_obj: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Eigenvectors of the symmetric cost Hessian ``P_obj`` with eigenvalues above / at or below
    ``n eps_tie max |lambda|`` (``eps_tie = 1e-9``): the directions the cost rises along, and the flat ones."""
    n = P_obj.shape[0]
    if n == 0:
        return np.zeros((0, 0)), np.zeros((0, 0))
    lam, V = np.linalg.eigh(0.5 * (P_obj + P_obj.T))
    top = float(np.abs(lam).max(initial=0.0))
    steep = lam > 1e-9 * n * top if top > 0 else np.zeros(n, bool)
    return V[:, steep], V[:, ~steep]


def optimize(
    system: System,
    decomposition: Decomposition,
    objective: str = "torque",
    cone: str = "pyramid",
    facets: int = 8,
    f_min: float = 0.0,
    f_max: Optional[float] = None,
    z: Optional[Sequence[float]] = None,
    wrench: Optional[Sequence[float]] = None,
    W: Optional[np.ndarray] = None,
    solver: Optional[str] = None,
    space: str = "E",
) -> OptimizationResult:
    """The §6 optimisation (Bicchi 1993) of the active internal force: ``t(y) = -G_K^R w + P z + E y``
    (eq. 31) inside the friction cones, minimising ``V = tau^T W tau`` or another objective (see the
    module docstring).

    >>> from grasp_explorer import load_model, decompose
    >>> s = load_model("models/bicchi_7_1_simple_gripper.json")
    >>> res = optimize(s, decompose(s))
    >>> res.feasible, res.y.shape, all(c["inside"] for c in res.contacts)
    (True, (1,), True)
    """
    dec = decomposition
    if objective not in OBJECTIVES:
        raise ModelError.single(("objective",), f"must be one of {', '.join(OBJECTIVES)}")
    if cone not in CONES:
        raise ModelError.single(("cone",), f"must be one of {', '.join(CONES)}")
    if space not in SPACES:
        raise ModelError.single(("space",), "must be 'E' (active forces) or 'A' (all internal forces)")
    if not 3 <= int(facets) <= 64:
        raise ModelError.single(("facets",), "must be between 3 and 64")
    if not (math.isfinite(f_min) and f_min >= 0):
        raise ModelError.single(("f_min",), "must be a finite number >= 0")
    if f_max is not None and not (math.isfinite(f_max) and f_max > f_min):
        raise ModelError.single(("f_max",), "must be a finite number > f_min")
    solver = solver or (DEFAULT_SOLVER if cone == "pyramid" else "clarabel")
    if cone == "exact" and solver != "clarabel":
        raise ModelError.single(("solver",), "the exact cone needs the 'clarabel' solver")
    if solver not in QP_SOLVERS:
        raise ModelError.single(("solver",), f"must be one of {', '.join(QP_SOLVERS)}")
    facets = int(facets)
    ops = contact_operators(system)
    p = dec.P.shape[1]
    zv = np.zeros(p) if z is None else _vector(z, p, "z")
    w = system.wrench if wrench is None else _vector(wrench, dec.G.shape[0], "wrench")
    q_joints = dec.J.shape[1]
    try:
        Wm = np.eye(q_joints) if W is None else np.asarray(W, dtype=float)
    except (TypeError, ValueError):  # a ragged list of rows
        raise ModelError.single(("W",), f"must be a finite {q_joints}x{q_joints} matrix") from None
    if W is not None:
        if Wm.shape != (q_joints, q_joints) or not np.all(np.isfinite(Wm)):
            raise ModelError.single(("W",), f"must be a finite {q_joints}x{q_joints} matrix")
        if q_joints and np.linalg.eigvalsh(0.5 * (Wm + Wm.T))[0] <= 0:
            raise ModelError.single(("W",), "must be positive definite")
    warnings: list[str] = []
    if ops.planar:
        warnings.append("planar model: each friction cone is the exact wedge |f_t| <= mu f_n in the plane "
                        "(the cone and facets settings do not change it)")
    for i, name in enumerate(ops.names):
        if ops.mu[i] is None and has_friction(ops.models[i]):
            warnings.append(f"no friction coefficient: contact {name} is only constrained to push (f_n >= f_min)")

    if space == "E":
        basis, t0 = dec.E, -dec.GKR @ w + dec.P @ zv
    else:
        basis, t0 = dec.A, -dec.GKR @ w
    n_var = basis.shape[1]
    if objective == "max_margin" and f_max is None:
        f_max = 10.0 * max(float(np.abs(w[:3]).sum()), float(np.abs(t0).max(initial=0.0)), 1.0)
        warnings.append(f"max_margin: normal forces bounded by f_max = {f_max:.3g} (give f_max to choose)")
    key = ("constraints", cone, facets, f_min, f_max)
    cons = system.cache.get(key)
    if cons is None:  # depends on the system and these settings only
        P = system.geometry.contact_positions
        length = float(np.linalg.norm(P - P.mean(0), axis=1).max()) or 1.0
        cons = system.cache[key] = _constraints(ops, cone, facets, f_min, f_max, length)

    # Objective in the basis coordinates (t = t0 + basis @ x).
    if objective == "torque":
        JE, Jt0 = dec.J.T @ basis, dec.J.T @ t0
        P_obj, q_obj = 2 * JE.T @ Wm @ JE, 2 * JE.T @ Wm @ Jt0
    elif objective == "min_squeeze":
        N = np.array([ops.normals[i] @ ops.force[i] for i in range(len(ops.names))])
        NE = N @ basis
        P_obj, q_obj = 2 * NE.T @ NE, 2 * NE.T @ (N @ t0)
    else:
        P_obj, q_obj = np.zeros((n_var, n_var)), np.zeros(n_var)
    scale = max(float(np.abs(P_obj).max(initial=0.0)), 1.0)
    reg = 1e-9 * scale
    # Equal optima (a flat objective along some y: max_margin always, a quadratic cost whose Hessian is
    # singular to its tolerance, the least-violating choice) are decided by a rule, not by the solver's
    # path: among the choices within TIE_RTOL of the optimum, the one of least norm |y| (a second,
    # strictly convex QP). See "Equal optima" in the module docstring.
    steep, flat = _eig_split(P_obj) if objective != "max_margin" else (np.zeros((n_var, 0)), np.eye(n_var))

    violation = [0.0]  # how far the last optimum's linear rows were outside (the solver's own tolerance)

    def solve(with_margin: bool, phase_one: bool, relax: float = 0.0, least_norm: Optional[tuple] = None,
              interior: bool = False):
        """Solve in x (and s), every constraint loosened by ``relax``: returns (solution or None, seconds).

        ``least_norm``: instead, the least-norm x among the (near-)optima of that problem, given as
        ``("margin", s)``, the margin (or, in phase one, the violation) held at ``s``, or ``("hold", R, r)``,
        extra rows ``R x <= r`` that keep the objective at its optimum; ``interior``: by clarabel's
        interior-point method whatever the cone."""
        C = cons.C @ basis
        h = cons.b - cons.C @ t0 + relax
        nv = n_var + (1 if with_margin else 0)
        P = np.zeros((nv, nv))
        q = np.zeros(nv)
        if least_norm is not None:
            P[:n_var, :n_var] = np.eye(n_var)
        elif not phase_one:
            P[:n_var, :n_var] = P_obj
            q[:n_var] = q_obj
        P += reg * np.eye(nv)
        G, hh = C, h
        socs = []
        if with_margin:
            wcol = np.ones(len(h)) if phase_one else cons.margin_weight
            # max_margin: rows + s * w <= h; phase one: rows - s <= h with s >= 0 (minimise s).
            G = np.hstack([C, (-wcol if phase_one else wcol)[:, None]])
            q[-1] = 0.0 if least_norm is not None else 1.0 if phase_one else -1.0
            if phase_one:
                G = np.vstack([G, np.concatenate([np.zeros(n_var), [-1.0]])])
                hh = np.concatenate([h, [0.0]])
        if least_norm is not None and least_norm[0] == "margin":
            # s held: s <= held (phase one's violation) or s >= held (max_margin's margin).
            held = least_norm[1]
            G = np.vstack([G, np.concatenate([np.zeros(n_var), [1.0 if phase_one else -1.0]])])
            hh = np.concatenate([hh, [held if phase_one else -held]])
        elif least_norm is not None:
            _, R, r = least_norm
            G = np.vstack([G, np.hstack([R, np.zeros((len(R), nv - n_var))])])
            hh = np.concatenate([hh, r])
        for i, nF, U, mu in cons.cones:
            a = mu * (nF @ basis)
            a0 = mu * float(nF @ t0) + relax
            B, c0 = U @ basis, U @ t0
            if with_margin:
                a = np.concatenate([a, [1.0 if phase_one else -1.0]])  # (mu f_n -/+ s) >= |f_t|
                B = np.hstack([B, np.zeros((2, 1))])
            socs.append((a, a0, B, c0))
        start = time.perf_counter()
        if cone == "exact" or (least_norm is not None and interior):
            sol = _solve_socp(P, q, G, hh, cones=None, extra_rows=socs)
        else:
            sol = _solve_qp(P, q, G, hh, solver)
        elapsed = time.perf_counter() - start
        if sol is not None:
            sol = np.asarray(sol, dtype=float)
            violation[0] = float(max(0.0, (G @ sol - hh).max(initial=0.0)))
        return sol, elapsed

    def least_norm_optimum(x_opt: np.ndarray, with_margin: bool, phase_one: bool, relax: float = 0.0):
        """The tie rule: the least-norm x among the choices within TIE_RTOL of the optimum ``x_opt`` of
        ``solve(with_margin, phase_one, relax)``; ``x_opt`` itself when the optimum is unique (no flat
        direction) or the second problem fails (then the solver's choice stands)."""
        if with_margin:
            s_opt = float(x_opt[n_var])
            # The band: TIE_RTOL of the scale, and twice what the solver's optimum itself was outside by.
            band = TIE_RTOL * max(abs(s_opt), force_scale(t0 + basis @ x_opt[:n_var]), 1e-300) + 2 * violation[0]
            spec = ("margin", s_opt + band if phase_one else s_opt - band)
        else:
            if flat.shape[1] == 0:
                return x_opt, 0.0
            # A convex quadratic's optima share their components along the directions the cost rises
            # (it is strictly convex there) and q.x (it is linear along the flat ones): both are held.
            band = TIE_RTOL * max(float(np.abs(x_opt).max(initial=0.0)), 1e-300) + 2 * violation[0]
            lin = q_obj @ x_opt
            R = np.vstack([steep.T, -steep.T, q_obj[None, :]])
            r = np.concatenate([steep.T @ x_opt + band, -(steep.T @ x_opt) + band,
                                [lin + max(TIE_RTOL * abs(lin), float(np.abs(q_obj).sum()) * band, 1e-300)]])
            spec = ("hold", R, r)
        first = violation[0]
        sol, more = solve(with_margin, phase_one, relax, least_norm=spec)
        # An active-set solver can stall in the thin band of near-optima (degenerate vertices): then the
        # interior-point method, which does not; then the first optimum stands.
        allowed = 2 * first + TIE_RTOL * max(force_scale(cons.b - cons.C @ t0), 1e-300)
        if cone != "exact" and (sol is None or violation[0] > allowed):
            sol, again = solve(with_margin, phase_one, relax, least_norm=spec, interior=True)
            more += again
        if sol is None or violation[0] > allowed:
            return x_opt, more
        return sol, more

    if n_var == 0:
        x, elapsed = np.zeros(0), 0.0
    else:
        x, elapsed = solve(objective == "max_margin", phase_one=False)
        if x is not None:
            x, more = least_norm_optimum(x, objective == "max_margin", phase_one=False)
            elapsed += more
        if x is not None and objective == "max_margin":
            x = x[:n_var]
    t = t0 + basis @ x if x is not None else None
    slack = None if t is None else cons.b - cons.C @ t
    # The shared tolerance of "inside a cone" (contacts.cone_tolerance), on the scale of the forces.
    tol = cone_tolerance(max(force_scale(t0), force_scale(t) if t is not None else 0.0))

    def max_violation(tt: np.ndarray) -> float:
        v = float(max(0.0, -(cons.b - cons.C @ tt).min(initial=0.0)))
        for _, nF, U, mu in cons.cones:
            v = max(v, float(np.linalg.norm(U @ tt) - mu * (nF @ tt)))
        return v

    def within(tt: np.ndarray) -> bool:
        """Feasible up to the shared cone tolerance of ``tt``'s own scale (as the contact table judges)."""
        return max_violation(tt) <= cone_tolerance(force_scale(tt))

    feasible = t is not None and within(t)
    if not feasible:
        # Least-violating choice: minimise the common violation s >= 0 of all constraints.
        if n_var:
            sol, more = solve(True, phase_one=True)
            elapsed += more
            if sol is not None:
                sol, more = least_norm_optimum(sol, True, phase_one=True)  # phase one's is not unique
                elapsed += more
            x = sol[:n_var] if sol is not None else np.zeros(n_var)
        else:
            x = np.zeros(0)
        t = t0 + basis @ x
        least = max_violation(t)
        feasible = within(t)  # the solver's first answer may only have missed by rounding
        if not feasible and objective != "max_margin":
            # Among the least-violating choices, the one of least cost.
            relax = least * (1 + 1e-6) + tol
            sol, more = solve(False, phase_one=False, relax=relax)
            elapsed += more
            if sol is not None:
                sol, more = least_norm_optimum(sol, False, phase_one=False, relax=relax)
                elapsed += more
            if sol is not None and max_violation(t0 + basis @ sol) <= least * (1 + 1e-5) + 2 * tol:
                x = sol
                t = t0 + basis @ x
        slack = cons.b - cons.C @ t
        if not feasible:
            warnings.append("infeasible: no active internal force satisfies every constraint; "
                            "this is the least-violating choice")
    margins = friction_margins(ops, t)
    if feasible:
        unloaded, on_surface = contacts_on_the_edge(margins)
        if unloaded or on_surface:
            parts = ([f"{', '.join(unloaded)} carr{'ies' if len(unloaded) == 1 else 'y'} no normal force "
                      "(touching without pressing)"] if unloaded else []) + \
                    ([f"{', '.join(on_surface)} on the surface of {'its' if len(on_surface) == 1 else 'their'} "
                      "friction cone (margin 0 rad)"] if on_surface else [])
            warnings.append("feasible only on the edge: " + "; ".join(parts) + "; the slightest disturbance "
                            "slips or lifts them. Ask for a squeeze: a minimum normal force f_min > 0, "
                            "the objective max_margin, or preload z")
    violated = [{"contact": c, "constraint": k, "violation": float(-s)}
                for (c, k), s in zip(cons.labels, slack) if s < -tol]
    if cons.cones:
        for i, nF, U, mu in cons.cones:
            excess = float(np.linalg.norm(U @ t) - mu * (nF @ t))
            if excess > tol:
                violated.append({"contact": ops.names[i], "constraint": "friction cone", "violation": excess})
    act_tol = 1e-6 * max(float(np.abs(t).max(initial=0.0)), 1.0)
    active = [{"contact": c, "constraint": k, "slack": float(s)}
              for (c, k), s in zip(cons.labels, slack) if abs(s) <= act_tol]
    if objective == "torque":
        tau = dec.J.T @ t
        cost = float(tau @ Wm @ tau)
    elif objective == "min_squeeze":
        cost = float(sum(m["normal_force"] ** 2 for m in margins))
    else:  # the common margin s achieved (larger is better)
        with_w = cons.margin_weight > 0
        cost = float(slack[with_w].min()) if with_w.any() else 0.0
        for i, nF, U, mu in cons.cones:
            cost = min(cost, float(mu * (nF @ t) - np.linalg.norm(U @ t)))
    result = OptimizationResult(
        y=np.zeros(dec.E.shape[1]), t=t, tau=dec.J.T @ t, dq=np.zeros(q_joints), du=np.zeros(dec.G.shape[0]),
        feasible=bool(feasible), cost=cost, objective=objective, cone=cone, facets=facets, space=space,
        solver=solver, solve_time=elapsed, active=active, violated=violated, contacts=margins,
        quality=grasp_quality(system, dec, ops, margins), warnings=warnings,
    )
    if space == "E":
        result.y = x
        resp = command(system, dec, x, zv, w)
        result.dq, result.du = resp.dq, resp.du
    else:
        result.x = x
        internal = basis @ x
        EP = np.hstack([dec.E, dec.P])
        coords = np.linalg.lstsq(EP, internal, rcond=None)[0] if EP.shape[1] else np.zeros(0)
        y_part, z_part = coords[: dec.E.shape[1]], coords[dec.E.shape[1]:]
        result.y = y_part
        result.outside_E = dec.P @ (z_part - zv)
        norm = float(np.linalg.norm(result.outside_E))
        scale_t = max(float(np.abs(t).max(initial=0.0)), 1.0)
        result.realisable = norm <= 1e-6 * scale_t
        if not result.realisable and feasible:
            # The optimum over ker G need not be unique: realisable when E reaches the same cost.
            over_e = optimize(system, dec, objective=objective, cone=cone, facets=facets, f_min=f_min,
                              f_max=f_max, z=zv, wrench=w, W=W, solver=solver, space="E")
            same = over_e.feasible and (
                over_e.cost <= cost + 1e-6 * max(abs(cost), 1.0) if objective != "max_margin"
                else over_e.cost >= cost - 1e-6 * max(abs(cost), 1.0))
            if same:
                result.realisable = True
                result.warnings.append("the optimum over ker G is not unique: an equally good one lies in R(E) "
                                       "(the optimum over E)")
        if not result.realisable:
            result.warnings.append(
                f"not realisable: the optimum over ker G needs a preload change P dz of norm {norm:.3g}, "
                "which no joint command produces (optimise over E instead)")
        resp = command(system, dec, y_part, zv, w)
        result.dq, result.du = resp.dq, resp.du
    return result


class FerrariCanny(NamedTuple):
    """The Ferrari–Canny epsilon of a grasp and a note on how it was computed (or why it is 0)."""

    epsilon: float
    note: str


def ferrari_canny(system: System, ops: ContactOperators, facets: int = 8) -> FerrariCanny:
    """The Ferrari–Canny epsilon (the radius of the largest wrench ball inside the grasp wrench space of
    unit normal forces; a quality index beside Bicchi §6).  See :func:`_ferrari_canny`; it depends on the
    geometry and friction only, so it is cached on the system.

    >>> from grasp_explorer import load_model
    >>> s = load_model("models/bicchi_7_1_simple_gripper.json")
    >>> fc = ferrari_canny(s, contact_operators(s))
    >>> round(fc.epsilon, 6), fc.note
    (0.270686, 'moments scaled by L = 75.86 mm')
    """
    key = ("ferrari_canny", facets)
    if key not in system.cache:
        system.cache[key] = _ferrari_canny(system, ops, facets)
    return system.cache[key]


def _ferrari_canny(system: System, ops: ContactOperators, facets: int = 8) -> FerrariCanny:
    """Ferrari–Canny epsilon for point contacts with friction (unit normal forces, L1 hull).

    Every contact with a friction coefficient is taken as a point contact with
    friction (torsion ignored); its cone is the ``facets``-edge pyramid. The
    wrenches ``(f, (c - o) x f / L)`` use the object centre ``o`` and the largest
    contact distance ``L`` (so moments are in force units); epsilon is the radius
    of the largest origin-centred ball inside their convex hull (scipy's qhull),
    0 when the origin is not inside (no force closure).  A planar model's cones are
    the two edges ``n ± mu u`` of each wedge and its wrenches ``(f_x, f_y, m_z / L)``
    (force closure in the plane, a 3-D hull).
    """
    from scipy.spatial import ConvexHull, QhullError

    geo = system.geometry
    obj = system.model.object if system.model is not None else None
    centre = np.asarray(obj.center, float) if obj is not None else geo.contact_positions.mean(0)
    rel = geo.contact_positions - centre
    L = float(np.linalg.norm(rel, axis=1).max()) or 1.0
    points = []
    dim = 3 if ops.planar else 6
    for i, mu in enumerate(ops.mu):
        if mu is None:
            continue
        n, (u, v) = ops.normals[i], ops.tangents[i]
        if ops.planar:  # the two edges of the wedge; wrenches (fx, fy, mz / L)
            for f in (n + mu * u, n - mu * u):
                points.append(np.array([f[0], f[1], np.cross(rel[i], f)[2] / L]))
            continue
        for k in range(facets):
            ang = 2 * math.pi * k / facets
            f = n + mu * (math.cos(ang) * u + math.sin(ang) * v)
            points.append(np.concatenate([f, np.cross(rel[i], f) / L]))
    if len(points) < dim + 1:
        return FerrariCanny(0.0, f"fewer than {dim + 1} cone edges: no force closure possible")
    pts = np.array(points)
    sv = np.linalg.svd(pts, compute_uv=False)
    if sv.size < dim or sv[dim - 1] <= 1e-9 * sv[0]:
        return FerrariCanny(0.0, f"the contact wrenches span less than {dim} dimensions: no force closure")
    try:
        hull = ConvexHull(pts)
    except QhullError:  # a precision problem (the points are full-dimensional): joggle them
        hull = ConvexHull(pts, qhull_options="QJ")
    offsets = -hull.equations[:, -1]  # n.x <= offset inside, |n| = 1
    eps = float(offsets.min())
    if eps <= 0:
        return FerrariCanny(0.0, "the origin is not inside the grasp wrench space: no force closure")
    plane = "planar wrenches (fx, fy, mz / L), " if ops.planar else ""
    return FerrariCanny(eps, f"{plane}moments scaled by L = {L:.4g} {system.units['length']}")


def grasp_quality(system: System, dec: Decomposition, ops: ContactOperators,
                  margins: Optional[list[dict[str, Any]]] = None) -> dict[str, Any]:
    """Quality indices: sigma_min(G) and the isotropy sigma_min/sigma_max of the grasp matrix (Bicchi
    eq. 4), the optimum's least friction margin (§6), and the Ferrari–Canny epsilon.

    >>> from grasp_explorer import load_model, decompose
    >>> s = load_model("models/bicchi_7_1_simple_gripper.json")
    >>> q = grasp_quality(s, decompose(s), contact_operators(s))
    >>> round(q["sigma_min_G"], 6), round(q["ferrari_canny_epsilon"], 6)
    (0.577435, 0.270686)
    """
    s = np.linalg.svd(dec.G, compute_uv=False)
    eps, note = ferrari_canny(system, ops)
    out = {
        "sigma_min_G": float(s[-1]) if s.size else 0.0,
        "isotropy_G": float(s[-1] / s[0]) if s.size and s[0] > 0 else 0.0,
        "ferrari_canny_epsilon": eps,
        "ferrari_canny_note": note,
    }
    if margins is not None:
        friction = [m["margin"] for m in margins if ops.mu[ops.names.index(m["contact"])] is not None]
        out["friction_margin"] = float(min(friction)) if friction else None
    return out
