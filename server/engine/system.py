"""From a model file to the matrices of the quasi-static model (Bicchi 1993, §3).

``load_model`` validates a model (pydantic for its shape, this module for its
meaning) and returns a :class:`System`: the grasp matrix ``G`` (eq. 4 and
``G = G~ H^T``), the Jacobian ``J`` (eq. 6 and ``J = H J~``), the structural
and joint compliances and the stiffness ``K = (C_s + J C_q J^T)^-1`` (eq. 11).

The contact-force vector ``t`` follows the paper's ordering: the force
components of every contact in contact order, then the torque components of
every contact in contact order.  Force components are base-frame ``fx fy fz``
(hard finger, soft finger, complete constraint) or the scalar ``fn`` along the
normal (frictionless); torque components are the scalar ``mn`` about the
normal (soft finger) or base-frame ``mx my mz`` (complete constraint).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, NamedTuple, Optional, Union

import numpy as np
import scipy.linalg as sla
from pydantic import ValidationError

from .contacts import (PLANAR_ROWS, contact_directions, contact_layout, fits_plane, has_friction, planar_keep,
                       transmits_torsion)
from .errors import ModelError, PhysicsError, format_loc
from .linalg import EPS, Definiteness, definiteness, equilibrated_cholesky
from .model import Model
from .presets import preset_ids, preset_path

#: A direction whose norm differs from 1 by more than this is reported when normalised.
UNIT_TOLERANCE = 1e-6
#: Why a grasp matrix of rank 0 is refused (:class:`PhysicsError`).
ZERO_GRASP = ("G has rank 0 (every entry is zero): no contact force acts on the object, so none can balance "
              "any wrench and there is no grasp to decompose; a contact needs a non-zero column of G")
#: A direction shorter than this is rejected as zero.
ZERO_DIRECTION = 1e-9
#: A compliance or stiffness whose eigenvalues span more than the inverse of this ratio gets an
#: "ill-conditioned" warning (it is refused only when singular or indefinite to rounding:
#: :func:`~grasp_explorer.engine.linalg.definiteness`).
ILL_CONDITIONED = 1e-13


@dataclass(frozen=True)
class Limits:
    """Size limits on what a model may contain (oversized models are refused)."""

    max_contacts: int = 200
    max_joints: int = 200
    max_links: int = 400
    max_components: int = 1200


@dataclass
class Geometry:
    """The resolved geometry of a model built from contacts and joints."""

    contact_positions: np.ndarray  # (n, 3)
    contact_normals: np.ndarray  # (n, 3), unit
    contact_models: list[str]
    contact_links: list[str]
    joint_axes: np.ndarray  # (q, 3), unit
    joint_origins: np.ndarray  # (q, 3)
    joint_types: list[str]
    joint_parents: list[str]
    joint_children: list[str]
    fixed_links: list[str]
    #: For each contact, the indices of the joints that move it (root first).
    contact_joints: list[list[int]]
    #: The actuation matrix A (all joints x the joints with a servo) when some joint is a ``mimic``
    #: joint: the joints' motion is ``A Δq`` and ``J = J_all A`` (:func:`actuation_matrix`); else None.
    actuation: Optional[np.ndarray] = None


class SystemDims(NamedTuple):
    """The sizes of a system: ``d`` object freedoms, ``t`` contact-force components, ``q`` joints."""

    d: int
    t: int
    q: int


@dataclass
class System:
    """A manipulation system in the form the decomposition works on.

    ``G`` is ``d x t``, ``J`` is ``t x q``, ``K`` and its inverse ``compliance``
    are ``t x t``, ``wrench`` is the model's load (``d``).
    """

    name: str
    G: np.ndarray
    J: np.ndarray
    K: np.ndarray
    compliance: np.ndarray
    wrench: np.ndarray
    layout: list[dict[str, str]]
    joint_names: list[str]
    contact_names: list[str]
    Cs: Optional[np.ndarray] = None
    Cq: Optional[np.ndarray] = None
    #: ``R`` (upper triangular) with ``C_s = R^T R`` when ``C_s`` is positive definite (see
    #: :func:`structural_stiffness`): the decomposition's ``E`` is computed from it.
    Cs_factor: Optional[np.ndarray] = field(default=None, repr=False)
    warnings: list[str] = field(default_factory=list)
    model: Optional[Model] = None
    geometry: Optional[Geometry] = None
    units: dict[str, str] = field(default_factory=lambda: {"length": "mm", "force": "N"})
    #: A robot model's posed URDF (:class:`~grasp_explorer.engine.robot.PosedRobot`; None otherwise).
    robot: Optional[Any] = field(default=None, repr=False, compare=False)
    #: Results that depend only on the system (contact operators, Ferrari–Canny epsilon), computed once.
    cache: dict = field(default_factory=dict, repr=False, compare=False)

    @property
    def compliance_parts(self) -> Optional[tuple[np.ndarray, np.ndarray]]:
        """``(C_s, J L)`` with ``K^-1 = C_s + J L (J L)^T`` (``C_q = L L^T``), when the system has ``C_s``
        and ``C_q`` (else None, a system given by ``K``): the compliance without forming it."""
        if self.Cs is None or self.Cq is None or self.Cq.shape[0] != self.J.shape[1]:
            return None
        jl = self.cache.get("J L")
        if jl is None:
            jl = self.cache["J L"] = self.J @ _joint_factor(self.Cq) if self.Cq.size else np.zeros((self.J.shape[0], 0))
        return self.Cs, jl

    @property
    def dims(self) -> SystemDims:
        """``(d, t, q)``: object freedoms, contact-force components, joints."""
        return SystemDims(self.G.shape[0], self.G.shape[1], self.J.shape[1])


def skew(c: np.ndarray) -> np.ndarray:
    """Cross-product matrix ``S(c)`` with ``S(c) p = c x p``."""
    x, y, z = c
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def grasp_matrix(positions: np.ndarray, normals: np.ndarray, models: list[str]) -> np.ndarray:
    """Grasp matrix ``G = G~ H^T`` (Bicchi eq. 4, 9): ``w = -G t``, moments about the base origin.

    A force component along unit direction ``d`` applied at ``c`` contributes the
    column ``(d, c x d)``; a torque component along ``d`` the column ``(0, d)``.

    >>> grasp_matrix(np.array([[1.0, 0.0, 0.0]]), np.array([[0.0, 0.0, 1.0]]), ["frictionless"]).ravel().tolist()
    [0.0, 0.0, 1.0, 0.0, -1.0, 0.0]
    """
    force_blocks, torque_blocks = [], []
    for c, n, m in zip(positions, normals, models):
        fdirs, tdirs = contact_directions(m, n)
        force_blocks.append(np.vstack([fdirs.T, skew(c) @ fdirs.T]))
        if len(tdirs):
            torque_blocks.append(np.vstack([np.zeros((3, len(tdirs))), tdirs.T]))
    blocks = force_blocks + torque_blocks
    return np.hstack(blocks) if blocks else np.zeros((6, 0))


def jacobian(
    positions: np.ndarray,
    normals: np.ndarray,
    models: list[str],
    axes: np.ndarray,
    origins: np.ndarray,
    types: list[str],
    contact_joints: list[list[int]],
) -> np.ndarray:
    """Jacobian ``J = H J~`` (eq. 6, 9): contact-frame displacements from joint displacements.

    For a joint ``j`` on the path to contact ``i`` (``D_ij``, ``L_ij`` of eq. 6):
    revolute, a force row along ``d`` gets ``d . (z_j x (c_i - o_j))`` and a
    torque row ``d . z_j``; prismatic, a force row gets ``d . z_j`` and a torque
    row 0.  Joints not on the path contribute 0.

    >>> jacobian(np.array([[0.0, 1.0, 0.0]]), np.array([[0.0, 0.0, 1.0]]), ["frictionless"],
    ...          np.array([[1.0, 0.0, 0.0]]), np.zeros((1, 3)), ["revolute"], [[0]]).tolist()
    [[1.0]]
    """
    q = len(types)
    force_rows, torque_rows = [], []
    for i, (c, n, m) in enumerate(zip(positions, normals, models)):
        fdirs, tdirs = contact_directions(m, n)
        lin = np.zeros((3, q))  # displacement of the contact point on the link
        ang = np.zeros((3, q))  # rotation of the link at the contact
        for j in contact_joints[i]:
            z = axes[j]
            if types[j] == "revolute":
                lin[:, j] = skew(z) @ (c - origins[j])
                ang[:, j] = z
            else:
                lin[:, j] = z
        force_rows.extend(fdirs @ lin)
        torque_rows.extend(tdirs @ ang)
    rows = force_rows + torque_rows
    return np.array(rows).reshape(len(rows), q)


def actuation_matrix(joints: list) -> Optional[np.ndarray]:
    """The actuation matrix ``A`` (every joint x the joints with a servo) of joints some of which mimic
    another (URDF ``<mimic>``): a servoed joint's row is its unit vector, a mimic joint's row the
    multiplier times its source's row; None when no joint is a mimic joint (``A = I``).

    The Jacobian of the servoed joints is ``J = J_all A`` and their compliance ``C_q = diag(1/k)``: a
    mimic joint's transmission is rigid, it adds no compliance of its own (README "Robots").

    >>> from grasp_explorer.engine.model import Joint
    >>> A = actuation_matrix([Joint(name="a", axis=[0, 0, 1], child="l1", stiffness=1),
    ...     Joint(name="b", axis=[0, 0, 1], parent="l1", child="l2", mimic={"joint": "a", "multiplier": 0.5})])
    >>> A.tolist()
    [[1.0], [0.5]]
    """
    if not any(getattr(j, "mimic", None) is not None for j in joints):
        return None
    servo = [i for i, j in enumerate(joints) if j.mimic is None]
    column = {joints[i].name: c for c, i in enumerate(servo)}
    A = np.zeros((len(joints), len(servo)))
    for i, j in enumerate(joints):
        if j.mimic is None:
            A[i, column[j.name]] = 1.0
        else:
            A[i, column[j.mimic.joint]] = j.mimic.multiplier
    return A


def compliance_matrix(Cs: np.ndarray, J: np.ndarray, Cq: np.ndarray) -> np.ndarray:
    """The compliance of the contacts seen from the object, ``C = C_s + J C_q Jᵀ`` (Bicchi eq. 11),
    symmetrised; ``J`` and ``Cq`` may be stacks (``(B, t, q)``, ``(B, q, q)``) for a batch.

    Example::

        >>> import numpy as np
        >>> compliance_matrix(np.eye(2), np.array([[1.0], [0.0]]), np.array([[0.5]])).tolist()
        [[1.5, 0.0], [0.0, 1.0]]
    """
    C = Cs + J @ Cq @ np.swapaxes(J, -1, -2)
    return 0.5 * (C + np.swapaxes(C, -1, -2))


def _refuse_compliance(field_name: str, check: Definiteness) -> PhysicsError:
    what = ("singular (its smallest eigenvalue is zero to rounding)" if check.verdict == "singular"
            else "not positive definite")
    return PhysicsError(
        field_name,
        f"the compliance C_s + J C_q J^T is {what} ({check.describe()}), so the stiffness K does not exist; "
        "every contact-force component needs a positive compliance",
    )


def _spread(condition: float) -> tuple[str, str]:
    """How far a positive definite matrix's eigenvalues spread, and the relative accuracy of its inverse."""
    if not np.isfinite(condition):  # the smallest eigenvalue is below the eigenvalues' rounding
        return f"more than {1 / EPS:.0g}", "no better than its own size"
    return f"{condition:.2g}", f"about {condition * EPS:.1g} of its norm"


def _ill_conditioned(condition: float) -> str:
    spread, accuracy = _spread(condition)
    return (f"ill-conditioned: the compliance C_s + J C_q J^T (rows scaled to a unit diagonal) spans {spread} (more than "
            f"{1 / ILL_CONDITIONED:.0g}); the stiffness K is accurate to {accuracy}")


def _equilibrated_condition(m: np.ndarray) -> float:
    """The condition number of the positive definite ``m`` with unit diagonal (``D^-1 m D^-1``): what
    bounds the accuracy of its inverse (a diagonal ``m`` inverts exactly, however badly scaled)."""
    d = np.sqrt(np.diag(m))
    lam = np.linalg.eigvalsh(m / d[:, None] / d[None, :])
    return float(lam[-1] / lam[0]) if lam[0] > 0 else float("inf")


def _inverse_stiffness(compliance: np.ndarray, field_name: str) -> tuple[np.ndarray, list[str]]:
    """``K = C^-1`` after :func:`~grasp_explorer.engine.linalg.definiteness`, and a warning if ill-conditioned."""
    check = definiteness(compliance)
    if check.verdict != "positive definite":
        raise _refuse_compliance(field_name, check)
    k = np.linalg.inv(compliance)
    condition = _equilibrated_condition(compliance)
    warnings = [_ill_conditioned(condition)] if condition * ILL_CONDITIONED > 1 else []
    return 0.5 * (k + k.T), warnings


def stiffness_matrix(compliance: np.ndarray, field_name: str) -> np.ndarray:
    """``K = C^-1`` for a symmetric positive-definite compliance ``C`` (Bicchi eq. 11).

    Raises :class:`PhysicsError` naming ``field_name`` when ``C`` is singular or not positive
    definite (then no stiffness exists and no decomposition either), judged against rounding
    (:func:`~grasp_explorer.engine.linalg.definiteness`: eigenvalues within ``t eps ||C||`` of 0 are
    zero).  :func:`structural_stiffness` computes ``K`` from ``C_s`` and ``C_q`` without inverting
    ``C``, which keeps the accuracy when the joints are far more compliant than the contacts.

    >>> stiffness_matrix(np.diag([0.5, 0.25]), "compliance").tolist()
    [[2.0, 0.0], [0.0, 4.0]]
    """
    if compliance.shape[0] == 0:
        return np.zeros((0, 0))
    return _inverse_stiffness(compliance, field_name)[0]


class Stiffness(NamedTuple):
    """The compliance ``C = C_s + J C_q J^T`` and the stiffness ``K = C^-1`` (Bicchi eq. 11)."""

    C: np.ndarray
    K: np.ndarray
    #: ``R`` with ``C_s = R^T R`` (None when ``C_s`` is not positive definite).
    Cs_factor: Optional[np.ndarray]
    warnings: list[str]


def _joint_factor(Cq: np.ndarray) -> np.ndarray:
    """``L`` with ``C_q = L L^T`` for a positive semi-definite ``C_q`` (its square root when diagonal)."""
    if Cq.size == 0:
        return np.zeros((0, 0))
    if np.count_nonzero(Cq - np.diag(np.diag(Cq))) == 0:
        return np.diag(np.sqrt(np.maximum(np.diag(Cq), 0.0)))
    lam, vec = np.linalg.eigh(0.5 * (Cq + Cq.T))
    return vec * np.sqrt(np.maximum(lam, 0.0))


def factored_stiffness(R: np.ndarray, W: np.ndarray) -> np.ndarray:
    """``K = R^-1 (I + W W^T)^-1 R^-T``: the stiffness of ``C = R^T (I + W W^T) R`` (Bicchi eq. 11)
    without forming ``C`` (see :func:`structural_stiffness`).

    ``(I + W W^T)^-1 = I - X^T X`` with ``X = M^-T W^T``, ``M^T M = I + W^T W`` (an equilibrated
    Cholesky factorisation: ``I + W^T W >= I`` whatever the scale of ``W``); when ``W``'s columns are
    dependent to rounding (redundant soft joints) that factorisation is refused and the SVD
    ``W = U diag(s) V^T`` gives ``(I + W W^T)^-1 = U diag(1 / (1 + s_i^2)) U^T`` instead.

    >>> factored_stiffness(np.eye(2), np.array([[1.0], [0.0]])).round(12).tolist()
    [[0.5, 0.0], [0.0, 1.0]]
    """
    t, q = W.shape
    r_inv = sla.solve_triangular(R, np.eye(t))
    M = equilibrated_cholesky(np.eye(q) + W.T @ W) if q else None
    if M is not None:
        X = sla.solve_triangular(M, W.T, trans="T")
        B = r_inv - (r_inv @ X.T) @ X  # R^-1 (I - X^T X)
        K = B @ r_inv.T
    else:
        if q:
            U, s, _ = np.linalg.svd(W, full_matrices=True)
        else:
            U, s = np.eye(t), np.zeros(0)
        scale = np.ones(t)
        scale[: s.size] = 1.0 / np.sqrt(1.0 + s * s)
        F = scale[:, None] * (U.T @ r_inv.T)
        K = F.T @ F
    return 0.5 * (K + K.T)


def structural_stiffness(Cs: np.ndarray, J: np.ndarray, Cq: np.ndarray, field_name: str) -> Stiffness:
    """``C = C_s + J C_q J^T`` and ``K = C^-1`` (Bicchi eq. 11), ``K`` computed without inverting ``C``.

    With ``C_s = R^T R`` (:func:`~grasp_explorer.engine.linalg.equilibrated_cholesky`),
    ``C_q = L L^T`` and ``W = R^-T J L``: ``C = R^T (I + W W^T) R``, and
    :func:`factored_stiffness` inverts that.  ``C`` is positive definite whenever ``C_s`` is
    (``C_q`` is positive semi-definite), whatever the ratio of the two: a joint stiffness of 1e-12
    beside contact compliances of 0.01 makes ``C`` span 18 orders of magnitude, which no eigenvalue
    test of ``C`` resolves (nor ``inv(C)``), but ``K`` (nearly singular along the soft joints'
    directions) is accurate to rounding here, with an "ill-conditioned" warning.  When ``C_s`` is not
    positive definite ``C`` is checked and inverted (:func:`stiffness_matrix`).

    >>> st = structural_stiffness(np.eye(2), np.array([[1.0], [1.0]]), np.array([[1e14]]), "Cs")
    >>> np.round(st.K * 2, 9).tolist(), st.warnings[0][:16]
    ([[1.0, -1.0], [-1.0, 1.0]], 'ill-conditioned:')
    """
    C = compliance_matrix(Cs, J, Cq)
    t = C.shape[0]
    R = equilibrated_cholesky(Cs)
    if t == 0:
        return Stiffness(C, np.zeros((0, 0)), R, [])
    if R is None:
        K, warnings = _inverse_stiffness(C, field_name)
        return Stiffness(C, K, None, warnings)
    W = sla.solve_triangular(R, J @ _joint_factor(Cq), trans="T") if J.shape[1] else np.zeros((t, 0))
    K = factored_stiffness(R, W)
    warnings = []
    ratio = float((W * W).sum(axis=0).max()) if W.size else 0.0
    if ratio > 1.0 / ILL_CONDITIONED:
        warnings.append(
            f"ill-conditioned: the joints are up to {ratio:.2g} times more compliant than the contacts "
            f"(J C_q J^T against C_s), so the stiffness K is nearly singular along the softest joints' "
            "directions (K is computed from C_s and C_q without inverting C_s + J C_q J^T); where only those "
            f"joints hold the object, t_p is sensitive to rounding, at worst to about {ratio * EPS:.1g} of its size")
    return Stiffness(C, K, R, warnings)


def _unit(v, loc, what, errors, warnings):
    v = np.asarray(v, dtype=float)
    norm = float(np.linalg.norm(v))
    if norm < ZERO_DIRECTION:
        errors.append({"loc": loc, "msg": f"{what} must not be zero", "type": "value_error.zero_vector"})
        return None
    if abs(norm - 1.0) > UNIT_TOLERANCE:
        warnings.append(f"normalised: {format_loc(loc)} had norm {norm:.6g}; it was divided by it")
    return v / norm


def _check_unique(items, key, errors):
    seen: dict[str, int] = {}
    for i, it in enumerate(items):
        name = it.name
        if name in seen:
            errors.append({"loc": (key, i, "name"), "msg": f"duplicate name '{name}' (also {key}[{seen[name]}])",
                           "type": "value_error.duplicate"})
        else:
            seen[name] = i


def _parse(source: Union[str, Path, Mapping[str, Any], Model]) -> Model:
    if isinstance(source, Model):
        return source
    if isinstance(source, (str, Path)):
        path = _preset_or_path(source)
        try:
            text = path.read_text(encoding="utf-8")
        except (OSError, ValueError) as exc:  # ValueError: a NUL byte in the path, or not UTF-8
            raise ModelError.single((), f"cannot read model file {str(path)!r}: "
                                        f"{getattr(exc, 'strerror', None) or exc}") from None
        try:
            source = json.loads(text)
        except json.JSONDecodeError as exc:
            raise ModelError.single((), f"not valid JSON: {exc.msg} at line {exc.lineno} column {exc.colno}") from None
    if not isinstance(source, Mapping):
        raise ModelError.single((), "a model must be a JSON object")
    try:
        return Model.model_validate(dict(source))
    except ValidationError as exc:
        raise ModelError.from_pydantic(exc) from None


def _preset_or_path(source: Union[str, Path]) -> Path:
    """The file ``source`` names: a path, or the id of a shipped preset (:func:`~.presets.preset_ids`,
    e.g. ``"bicchi_7_2_two_joint_hand"``) when no file of that name exists.  A bare name that is
    neither gets a :class:`ModelError` listing the presets."""
    path = Path(source)
    if path.exists() or isinstance(source, Path) or path.suffix or len(path.parts) != 1:
        return path
    ids = preset_ids()
    if str(source) in ids:
        return preset_path(str(source))
    raise ModelError.single((), f"no model file {str(source)!r} and no preset of that id "
                                f"(presets: {', '.join(ids) or 'none installed'})")


def load_model(
    source: Union[str, Path, Mapping[str, Any], Model], limits: Limits = Limits()
) -> System:
    """Validate a model (a path to a JSON file, a preset's id, a dict, or a :class:`Model`) and build
    its :class:`System`.  A string that names no file but is the id of a shipped preset
    (``grasp_explorer.presets.preset_ids()``) loads that preset: ``load_model("bicchi_7_2_two_joint_hand")``.

    Raises :class:`ModelError` listing every problem found (each with its field
    path) or :class:`PhysicsError` for a well-formed but impossible system.  The
    system has the matrices of Bicchi §3: ``G`` (eq. 4, 9), ``J`` (eq. 6, 9) and
    ``K = (C_s + J C_q J^T)^-1`` (eq. 11).

    >>> s = load_model("models/bicchi_7_1_simple_gripper.json")
    >>> s.dims, s.J.T.tolist()[0][:3]
    (SystemDims(d=6, t=12, q=1), [0.0, -100.0, 0.0])
    >>> load_model("bicchi_7_1_simple_gripper").dims == s.dims
    True
    """
    model = _parse(source)
    if model.matrices is not None:
        return _from_matrices(model, limits)
    if model.robot is not None:
        return _from_robot(model, limits)
    return _from_geometry(model, limits)


def _from_robot(model: Model, limits: Limits) -> System:
    """A robot model (README "Robots"): its URDF posed and expanded into links and joints
    (:func:`~grasp_explorer.engine.robot.pose_robot`), then built like any other model; the system's
    ``model`` is the expanded one, ``robot`` the posed robot."""
    from .robot import pose_robot

    posed = pose_robot(model)
    system = _from_geometry(posed.expanded, limits)
    system.warnings[:0] = posed.warnings
    system.robot = posed
    return system


def _resolve_links(model: Model, errors: list) -> tuple[dict[str, Optional[int]], list[str]]:
    """Map every link name to the index of its parent joint (``None`` for fixed links)."""
    parent_joint: dict[str, Optional[int]] = {"ground": None}
    listed: dict[str, Any] = {}
    for i, link in enumerate(model.links):
        if link.name == "ground":
            if link.fixed is False:
                errors.append({"loc": ("links", i, "fixed"), "msg": "the link 'ground' is always fixed"})
            continue
        listed[link.name] = (i, link)
        parent_joint[link.name] = None
    for j, joint in enumerate(model.joints):
        child = joint.child
        if child == "ground":
            errors.append({"loc": ("joints", j, "child"), "msg": "'ground' cannot be the child of a joint"})
            continue
        if child in listed and listed[child][1].fixed is True:
            errors.append({"loc": ("joints", j, "child"),
                           "msg": f"link '{child}' is declared fixed (links[{listed[child][0]}]) but is the child of this joint"})
            continue
        if parent_joint.get(child) is not None:
            errors.append({"loc": ("joints", j, "child"),
                           "msg": f"link '{child}' already has parent joint '{model.joints[parent_joint[child]].name}'; "
                                  "each link has at most one parent joint"})
            continue
        parent_joint[child] = j
    for name, (i, link) in listed.items():
        if link.fixed is False and parent_joint.get(name) is None:
            errors.append({"loc": ("links", i, "fixed"),
                           "msg": f"link '{name}' is not fixed but no joint has it as its child"})
    for j, joint in enumerate(model.joints):
        if joint.parent not in parent_joint:
            errors.append({"loc": ("joints", j, "parent"),
                           "msg": f"unknown link '{joint.parent}' (known: {', '.join(sorted(parent_joint))})"})
    # Cycles: following parent joints from any link must reach a fixed link.
    for j, joint in enumerate(model.joints):
        seen = {j}
        link = joint.parent
        while link in parent_joint and parent_joint[link] is not None:
            k = parent_joint[link]
            if k in seen:
                errors.append({"loc": ("joints", j, "parent"),
                               "msg": f"the joints form a cycle through link '{link}'; joints must form a tree rooted at fixed links"})
                break
            seen.add(k)
            link = model.joints[k].parent
    fixed = [name for name, pj in parent_joint.items() if pj is None]
    return parent_joint, fixed


def _planar_problems(model: Model, normals, axes) -> list[dict]:
    """A planar model lives in z = 0: positions, normals and origins in the plane, revolute axes along z."""
    out = []
    scale = max([1.0] + [abs(x) for c in model.contacts or [] for x in c.position])
    for i, c in enumerate(model.contacts or []):
        if abs(c.position[2]) > 1e-9 * scale:
            out.append({"loc": ("contacts", i, "position", 2), "msg": "must be 0 in a planar model"})
        if normals[i] is not None and abs(normals[i][2]) > 1e-9:
            out.append({"loc": ("contacts", i, "normal", 2), "msg": "must be 0 in a planar model"})
        if not fits_plane(c.model):
            out.append({"loc": ("contacts", i, "model"),
                        "msg": "a soft finger's torsion is out of the plane: use hard_finger or complete"})
    for j, jt in enumerate(model.joints):
        z = axes[j]
        if z is None:
            continue
        if jt.type == "revolute" and abs(abs(z[2]) - 1.0) > 1e-9:
            out.append({"loc": ("joints", j, "axis"), "msg": "a revolute joint of a planar model turns about z"})
        if jt.type == "prismatic" and abs(z[2]) > 1e-9:
            out.append({"loc": ("joints", j, "axis"), "msg": "a prismatic joint of a planar model slides in the plane"})
        if abs(jt.origin[2]) > 1e-9 * scale:
            out.append({"loc": ("joints", j, "origin", 2), "msg": "must be 0 in a planar model"})
    return out


def _checked_geometry(model: Model, limits: Limits, require_contacts: bool = True) -> tuple[Geometry, list[str]]:
    """Every check of a model given by contacts and joints but the stiffness (names, links, cycles, unit
    axes and normals, compliances given, the load's size, the planar rules, the size limits) and its
    resolved :class:`Geometry`; ``require_contacts=False`` allows none (a model being built).  Raises
    :class:`ModelError` listing every problem found."""
    errors: list[dict] = []
    warnings: list[str] = []
    contacts = model.contacts or []
    if not contacts and require_contacts:
        raise ModelError.single(("contacts",), "a model needs at least one contact (or 'matrices')")
    if len(contacts) > limits.max_contacts:
        raise ModelError.single(("contacts",), f"too many contacts: {len(contacts)} > {limits.max_contacts}")
    if len(model.joints) > limits.max_joints:
        raise ModelError.single(("joints",), f"too many joints: {len(model.joints)} > {limits.max_joints}")
    if len(model.links) > limits.max_links:
        raise ModelError.single(("links",), f"too many links: {len(model.links)} > {limits.max_links}")
    _check_unique(contacts, "contacts", errors)
    _check_unique(model.joints, "joints", errors)
    _check_unique(model.links, "links", errors)
    parent_joint, fixed = _resolve_links(model, errors)

    servoed = {jt.name for jt in model.joints if jt.mimic is None}
    for j, joint in enumerate(model.joints):
        if joint.mimic is not None and joint.mimic.joint not in servoed:
            known = ", ".join(sorted(servoed)) or "none"
            errors.append({"loc": ("joints", j, "mimic", "joint"),
                           "msg": f"'{joint.mimic.joint}' is no joint with a servo (joints with a servo: {known})"})
    axes, origins = [], []
    for j, joint in enumerate(model.joints):
        axes.append(_unit(joint.axis, ("joints", j, "axis"), "a joint axis", errors, warnings))
        origins.append(np.asarray(joint.origin, dtype=float))

    positions, normals, models, contact_joints = [], [], [], []
    for i, c in enumerate(contacts):
        n = _unit(c.normal, ("contacts", i, "normal"), "a contact normal", errors, warnings)
        positions.append(np.asarray(c.position, dtype=float))
        normals.append(n)
        models.append(c.model)
        path: list[int] = []
        if c.link not in parent_joint:
            errors.append({"loc": ("contacts", i, "link"),
                           "msg": f"unknown link '{c.link}' (known: {', '.join(sorted(parent_joint))})"})
        else:
            link, guard = c.link, 0
            while parent_joint.get(link) is not None and guard <= len(model.joints):
                j = parent_joint[link]
                path.append(j)
                link = model.joints[j].parent
                guard += 1
            path.reverse()
        contact_joints.append(path)
        needs_torque = transmits_torsion(c.model)
        if model.structural_compliance is None:
            if c.compliance is None:
                errors.append({"loc": ("contacts", i, "compliance"),
                               "msg": "required (or give structural_compliance for the whole model)"})
            elif needs_torque and c.compliance.torque is None:
                errors.append({"loc": ("contacts", i, "compliance", "torque"),
                               "msg": f"required for a {c.model} contact (or give structural_compliance)"})
        if not has_friction(c.model) and c.friction:
            warnings.append(f"ignored: contacts[{i}].friction on a frictionless contact")
    d = 3 if model.planar else 6
    if model.load is not None and len(model.load.wrench) != d:
        what = "fx, fy, mz of a planar model" if model.planar else "force, moment"
        errors.append({"loc": ("load", "wrench"), "msg": f"must have {d} entries ({what}), got {len(model.load.wrench)}"})
    if model.planar:
        errors.extend(_planar_problems(model, normals, axes))
    if errors:
        raise ModelError(errors)

    q = len(model.joints)
    geometry = Geometry(
        contact_positions=np.array(positions, dtype=float).reshape(-1, 3),
        contact_normals=np.array(normals, dtype=float).reshape(-1, 3), contact_models=models,
        contact_links=[c.link for c in contacts], joint_axes=np.array(axes, dtype=float).reshape(q, 3),
        joint_origins=np.array(origins, dtype=float).reshape(q, 3), joint_types=[jt.type for jt in model.joints],
        joint_parents=[jt.parent for jt in model.joints], joint_children=[jt.child for jt in model.joints],
        fixed_links=fixed, contact_joints=contact_joints, actuation=actuation_matrix(model.joints),
    )
    return geometry, warnings


def model_geometry(source: Union[str, Path, Mapping[str, Any], Model], limits: Limits = Limits(),
                   require_contacts: bool = True) -> tuple[Model, Geometry, list[str]]:
    """The validated model, its resolved geometry and the warnings, without building any matrix: what
    the explorer draws of a model that has no contacts yet (``require_contacts=False``; G would have
    no column).  The same checks as :func:`load_model` but the stiffness; ModelError naming the field.

    >>> m, geo, warnings = model_geometry({"version": 1, "joints": [{"name": "j1", "axis": [0, 0, 2],
    ...     "parent": "ground", "child": "f", "stiffness": 10}]}, require_contacts=False)
    >>> geo.joint_axes.tolist(), geo.fixed_links, len(geo.contact_models)
    ([[0.0, 0.0, 1.0]], ['ground'], 0)
    """
    model = _parse(source)
    if model.matrices is not None:
        raise ModelError.single(("matrices",), "a model given by matrices has no geometry")
    robot_warnings: list[str] = []
    if model.robot is not None:
        from .robot import pose_robot

        posed = pose_robot(model)
        model, robot_warnings = posed.expanded, posed.warnings
    geometry, warnings = _checked_geometry(model, limits, require_contacts)
    return model, geometry, robot_warnings + warnings


def _from_geometry(model: Model, limits: Limits) -> System:
    geometry, warnings = _checked_geometry(model, limits)
    contacts = model.contacts
    P, N, models = geometry.contact_positions, geometry.contact_normals, geometry.contact_models
    Z, O, types = geometry.joint_axes, geometry.joint_origins, geometry.joint_types
    contact_joints = geometry.contact_joints
    d = 3 if model.planar else 6
    errors: list[dict] = []
    G = grasp_matrix(P, N, models)
    J = jacobian(P, N, models, Z, O, types, contact_joints)
    servo = [jt for jt in model.joints if jt.mimic is None]
    if geometry.actuation is not None:
        J = J @ geometry.actuation  # mimic joints: J = J_all A
    q = len(servo)

    layout = contact_layout([c.name for c in contacts], models)
    by_name = {c.name: c for c in contacts}
    cs_diag = [0.0 if (comp := by_name[e["contact"]].compliance) is None
               else comp.force if e["kind"] == "force" else (comp.torque or 0.0) for e in layout]
    if model.planar:
        # The plane's part of the 3-D model: object rows (fx, fy, mz), in-plane force components,
        # torques about z.
        keep = planar_keep(models)
        G = G[PLANAR_ROWS][:, keep]
        J = J[keep]
        layout = [layout[i] for i in keep]
        cs_diag = [cs_diag[i] for i in keep]
    t = G.shape[1]
    if t > limits.max_components:
        raise ModelError.single(("contacts",), f"too many contact-force components: {t} > {limits.max_components}")
    if model.structural_compliance is not None:
        Cs = _matrix(model.structural_compliance, ("structural_compliance",), (t, t), errors)
        if errors:
            raise ModelError(errors)
        _check_symmetric(Cs, ("structural_compliance",))
        cs_field = "structural_compliance"
    else:
        Cs = np.diag(cs_diag)
        cs_field = "contacts[*].compliance"
    kp = np.array([jt.stiffness for jt in servo], dtype=float)
    Cq = np.diag(1.0 / kp) if q else np.zeros((0, 0))
    stiffness = structural_stiffness(Cs, J, Cq, cs_field)
    C, K = stiffness.C, stiffness.K
    warnings.extend(stiffness.warnings)

    if q == 0:
        warnings.append("no joints: every contact force is a preload (nothing can be commanded)")
    elif all(not path for path in contact_joints):
        warnings.append("all contacts are on fixed links: the joints cannot change any contact force")
    reach = [any(j in path for path in contact_joints) for j in range(len(model.joints))]
    if geometry.actuation is not None:
        reach = [bool(np.any(np.asarray(reach) & (geometry.actuation[:, c] != 0))) for c in range(q)]
    for j in range(q):
        if not reach[j]:
            warnings.append(f"joint '{servo[j].name}' moves no contact (its column of J is zero)")
    wrench = np.asarray(model.load.wrench, dtype=float) if model.load else np.zeros(d)
    return System(
        name=model.name, G=G, J=J, K=K, compliance=C, wrench=wrench, layout=layout,
        joint_names=[jt.name for jt in servo], contact_names=[c.name for c in contacts],
        Cs=Cs, Cq=Cq, Cs_factor=stiffness.Cs_factor, warnings=warnings, model=model, geometry=geometry,
        units={"length": model.units.length, "force": model.units.force},
    )


def _matrix(rows, loc, shape, errors) -> Optional[np.ndarray]:
    """A list of rows as an array of the expected ``shape`` (``None`` entries are free)."""
    if len(rows) and any(len(r) != len(rows[0]) for r in rows):
        errors.append({"loc": loc, "msg": "rows must all have the same length"})
        return None
    m = np.array(rows, dtype=float).reshape(len(rows), len(rows[0]) if rows else 0)
    want_r, want_c = shape
    if (want_r is not None and m.shape[0] != want_r) or (want_c is not None and m.shape[1] != want_c):
        exp = f"{'?' if want_r is None else want_r}x{'?' if want_c is None else want_c}"
        errors.append({"loc": loc, "msg": f"must be {exp}, got {m.shape[0]}x{m.shape[1]}"})
        return None
    return m


def _check_symmetric(m: np.ndarray, loc) -> None:
    scale = float(np.max(np.abs(m))) if m.size else 0.0
    if m.size and float(np.max(np.abs(m - m.T))) > 1e-9 * max(scale, np.finfo(float).tiny):
        raise ModelError.single(loc, "must be symmetric")


def _from_matrices(model: Model, limits: Limits) -> System:
    mats = model.matrices
    assert mats is not None
    errors: list[dict] = []
    if model.contacts or model.joints or model.links or model.structural_compliance is not None:
        raise ModelError.single(("matrices",), "give either 'matrices' or the geometry (links, joints, contacts), not both")
    G = _matrix(mats.G, ("matrices", "G"), (None, None), errors)
    if errors:
        raise ModelError(errors)
    d, t = G.shape
    if not 1 <= d <= 6:
        raise ModelError.single(("matrices", "G"), f"must have 1 to 6 rows (object freedoms), got {d}")
    if t == 0:
        raise ModelError.single(("matrices", "G"), "must have at least one column (contact-force component)")
    if t > limits.max_components:
        raise ModelError.single(("matrices", "G"), f"too many columns: {t} > {limits.max_components}")
    if not np.any(G):
        raise PhysicsError("matrices.G", ZERO_GRASP)
    if mats.J is None or all(len(r) == 0 for r in mats.J):
        if mats.J is not None and len(mats.J) not in (0, t):
            raise ModelError.single(("matrices", "J"), f"must have {t} rows (one per column of G), got {len(mats.J)}")
        J = np.zeros((t, 0))
    else:
        J = _matrix(mats.J, ("matrices", "J"), (t, None), errors)
        if errors:
            raise ModelError(errors)
    q = J.shape[1]
    if q > limits.max_joints:
        raise ModelError.single(("matrices", "J"), f"too many joints (columns): {q} > {limits.max_joints}")
    Cs = Cq = Cs_factor = None
    warnings: list[str] = []
    if mats.K is not None:
        if mats.Cs is not None or mats.Cq is not None:
            raise ModelError.single(("matrices", "K"), "give K, or Cs and Cq, not both")
        K = _matrix(mats.K, ("matrices", "K"), (t, t), errors)
        if errors:
            raise ModelError(errors)
        _check_symmetric(K, ("matrices", "K"))
        K = 0.5 * (K + K.T)
        check = definiteness(K)
        if check.verdict != "positive definite":
            what = "singular to rounding" if check.verdict == "singular" else "indefinite"
            raise PhysicsError("matrices.K", f"must be positive definite ({check.describe()}: {what})")
        condition = _equilibrated_condition(K)
        if condition * ILL_CONDITIONED > 1:
            spread, accuracy = _spread(condition)
            warnings.append(f"ill-conditioned: matrices.K (rows scaled to a unit diagonal) spans {spread} (more than "
                            f"{1 / ILL_CONDITIONED:.0g}); "
                            f"its inverse, the compliance, is accurate to {accuracy}")
        C = np.linalg.inv(K)
        C = 0.5 * (C + C.T)
    else:
        if mats.Cs is None:
            raise ModelError.single(("matrices",), "give K, or Cs (and Cq when J has columns)")
        Cs = _matrix(mats.Cs, ("matrices", "Cs"), (t, t), errors)
        if errors:
            raise ModelError(errors)
        _check_symmetric(Cs, ("matrices", "Cs"))
        if q and mats.Cq is None:
            raise ModelError.single(("matrices", "Cq"), "required when J has columns")
        if mats.Cq is None:
            Cq = np.zeros((0, 0))
        elif mats.Cq and not isinstance(mats.Cq[0], list):
            diag = np.asarray(mats.Cq, dtype=float)
            if diag.size != q:
                raise ModelError.single(("matrices", "Cq"), f"must have {q} entries, got {diag.size}")
            Cq = np.diag(diag)
        else:
            Cq = _matrix(mats.Cq, ("matrices", "Cq"), (q, q), errors)
            if errors:
                raise ModelError(errors)
            _check_symmetric(Cq, ("matrices", "Cq"))
        if q and definiteness(Cq).verdict == "indefinite":
            raise ModelError.single(("matrices", "Cq"), "must be positive semi-definite")
        stiffness = structural_stiffness(Cs, J, Cq, "matrices.Cs")
        C, K, Cs_factor = stiffness.C, stiffness.K, stiffness.Cs_factor
        warnings.extend(stiffness.warnings)
    if mats.layout is not None:
        if len(mats.layout) != t:
            raise ModelError.single(("matrices", "layout"), f"must have {t} entries, got {len(mats.layout)}")
        layout = [{"contact": e.contact, "component": e.component, "kind": "unknown"} for e in mats.layout]
    else:
        layout = [{"contact": f"t{i + 1}", "component": "t", "kind": "unknown"} for i in range(t)]
    if model.load is not None:
        if len(model.load.wrench) != d:
            raise ModelError.single(("load", "wrench"), f"must have {d} entries (rows of G), got {len(model.load.wrench)}")
        wrench = np.asarray(model.load.wrench, dtype=float)
    else:
        wrench = np.zeros(d)
    if q == 0:
        warnings.append("no joints: every contact force is a preload (nothing can be commanded)")
    for j in range(q):
        if not np.any(J[:, j]):
            warnings.append(f"joint {j + 1} moves no contact (its column of J is zero)")
    return System(
        name=model.name, G=G, J=J, K=K, compliance=C, wrench=wrench, layout=layout,
        joint_names=[f"q{j + 1}" for j in range(q)], contact_names=sorted({e["contact"] for e in layout}),
        Cs=Cs, Cq=Cq, Cs_factor=Cs_factor, warnings=warnings, model=model, geometry=None,
        units={"length": model.units.length, "force": model.units.force},
    )
