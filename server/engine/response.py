"""What a joint command does: eq. (22), (23), (26) of Bicchi 1993.

* :func:`command` goes from a chosen active internal force ``E y`` to the
  joint set-point change ``Δq`` that realises it and the object displacement
  ``Δu`` that accompanies it (eq. 25-26), and gives the total contact force
  ``t = -G_K^R w + E y + P z`` (eq. 31).
* :func:`respond` is the forward map: the contact-force change and object
  displacement caused by a set-point change ``Δq`` (eq. 22-23).

Every ``(Δq, Δu)`` with ``K (J Δq - G^T Δu) = E y`` realises ``E y``; when the
mechanism has rigid-body or redundant motions (``Γ = ker [J, -G^T] != 0``)
there are many, differing by elements of ``Γ``.  Eq. (26),
``(Δq, Δu) = (B_2, B_3) (A B_1)^+ E y``, picks with an orthonormal ``B`` the
one of least ``|Δq|^2 + |Δu|^2`` (in the model's units), i.e. the one
orthogonal to ``Γ``; :func:`command` computes exactly that, as
``(Δq, Δu) = [J, -G^T]^+ K^-1 E y``.  Where ``Γ = 0`` the answer is unique.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Optional, Sequence

import numpy as np

from .decomposition import Decomposition, LayoutEntry, decompose
from .documents import Vector, optional, to_document
from .errors import ModelError
from .paper_basis import _vector, engine_coordinates, paper_basis_usable, to_paper
from .system import System


@dataclass
class PaperCoordinates:
    """The command's coordinates in the model's paper basis (``paper_basis``): ``E y = E_paper y`` (Bicchi eq. 31)."""

    y: Vector
    #: In the printed P (null when the model prints none, or it does not span P).
    z: Optional[Vector] = None


@dataclass
class Response:
    """Contact forces, joint and object displacements for one command."""

    t: Vector
    dq: Vector
    du: Vector
    tau: Vector
    dq_actual: Optional[Vector]
    dt: Vector
    y: Vector
    z: Vector
    wrench: Vector
    layout: list[LayoutEntry]
    warnings: list[str] = field(default_factory=list)
    active_force_residual: Optional[Vector] = optional(
        description="With 'active_force': its part outside R(E), which no joint command produces.")
    in_paper_basis: Optional[PaperCoordinates] = optional(
        description="y (and z) in the model's paper_basis, when its printed E spans E.")

    def to_dict(self) -> dict[str, Any]:
        """``t`` (eq. 31), ``dq`` (eq. 26), ``du``, ``tau = J^T t``,
        ``dq_actual = Δq - C_q J^T E y``, ``dt`` (internal forces ``E y + P z``),
        the ``y``, ``z``, ``wrench`` used, ``active_force_residual`` when set
        (:func:`project_active_force`) and ``in_paper_basis`` when the model has a usable paper basis."""
        return to_document(self)


def _response(system: System, dec: Decomposition, dq, du, active, dt, y, z, w) -> Response:
    """Assemble a :class:`Response`: ``t = -G_K^R w + Δt``, ``τ = J^T t`` and the servo deflection.

    ``active`` is the internal-force change the joints cause (``E y``); the
    servos yield ``C_q J^T E y`` under it, so the joints turn ``Δq - C_q J^T E y``.
    """
    t = -dec.GKR @ w + dt
    warnings = []
    if system.Cq is None:
        warnings.append("dq_actual needs C_q, which this model (given by K) does not provide")
        dq_actual = None
    else:
        dq_actual = dq - system.Cq @ (system.J.T @ active)
    in_paper = None
    if paper_basis_usable(dec, "E"):
        in_paper = PaperCoordinates(y=to_paper(dec, "E", y),
                                    z=to_paper(dec, "P", z) if paper_basis_usable(dec, "P") else None)
    return Response(
        t=t, dq=dq, du=du, tau=dec.J.T @ t, dq_actual=dq_actual, dt=dt, y=y, z=z,
        wrench=np.array(w, dtype=float), layout=system.layout, warnings=warnings, in_paper_basis=in_paper,
    )


def command(
    system: System,
    decomposition: Decomposition,
    y: Sequence[float],
    z: Optional[Sequence[float]] = None,
    wrench: Optional[Sequence[float]] = None,
    basis: str = "engine",
) -> Response:
    """Realise the active internal force ``E y`` (with preload ``P z`` and load ``w``): the joint
    command ``Δq`` and object motion ``Δu`` of Bicchi eq. (26), and ``t = -G_K^R w + E y + P z`` (eq. 31).

    ``y`` has ``e`` entries (coordinates in ``decomposition.E``), ``z`` has ``p``
    (default 0), ``wrench`` has ``d`` (default: the model's load).  With ``basis="paper"``, ``y`` and
    ``z`` are coordinates in the model's printed ``E`` and ``P`` (its ``paper_basis``, as the CLI's and
    the REST API's ``basis``); a model without a usable printed basis gets a :class:`ModelError`
    naming ``basis``.  The response's ``y``/``z`` are always in the engine's bases (and
    ``in_paper_basis`` in the printed ones).

    §7.1's command, ``y = 0.01`` in the paper's basis ``(0 2 0 | 0 -1 0 | 0 -1 0 | 0 0 0)``
    (``E`` here has unit columns)::

        >>> from grasp_explorer import load_model, decompose
        >>> s = load_model("models/bicchi_7_1_simple_gripper.json")
        >>> r = command(s, decompose(s), [0.01 * 6 ** 0.5])
        >>> round(float(r.dq[0]), 4), [round(float(x), 2) for x in r.t[[1, 4, 7]]]
        (-0.02, [0.02, -0.51, -0.51])

    §7.2's command as printed, ``y = (-0.3, 0)`` in the paper's basis::

        >>> s = load_model("bicchi_7_2_two_joint_hand")
        >>> r = command(s, decompose(s), [-0.3, 0.0], basis="paper")
        >>> [round(float(v), 6) + 0.0 for v in r.in_paper_basis.y]
        [-0.3, 0.0]
    """
    dec = decomposition
    if basis not in ("engine", "paper"):
        raise ModelError.single(("basis",), f"basis must be 'engine' or 'paper', not {basis!r}")
    if basis == "paper":
        y, z = engine_coordinates(dec, "paper", y, z)
    e, p = dec.E.shape[1], dec.P.shape[1]
    yv = _vector(y, e, "y")
    zv = np.zeros(p) if z is None else _vector(z, p, "z")
    w = system.wrench if wrench is None else _vector(wrench, dec.G.shape[0], "wrench")
    active = dec.E @ yv
    target = system.compliance @ active  # K^-1 E y: the contact-spring deformation to impose
    motion = dec.motion_map @ target
    q = dec.J.shape[1]
    return _response(system, dec, motion[:q], motion[q:], active, active + dec.P @ zv, yv, zv, w)


def respond(system: System, dq: Sequence[float], *, wrench: Optional[Sequence[float]] = None,
            decomposition: Optional[Decomposition] = None) -> Response:
    """Forward map: the effect of a joint set-point change ``Δq`` (eq. 22-23).

    ``Δu = (G K G^T)^-1 G K J Δq = (G_K^R)^T J Δq`` and
    ``Δt = (I - G_K^R G) K J Δq``; ``t = -G_K^R w + Δt`` and ``y = E^T Δt``
    (the coordinates of ``Δt``, an active internal force, in ``E``).
    Pass ``decomposition`` (from :func:`decompose`) to avoid recomputing it.

    >>> from grasp_explorer import load_model
    >>> r = respond(load_model("models/bicchi_7_1_simple_gripper.json"), [-0.02])
    >>> [round(float(x), 4) for x in r.dt[[1, 4, 7]]], round(float(r.du[1]), 4)
    ([0.02, -0.01, -0.01], 0.0005)
    """
    dec = decomposition if decomposition is not None else decompose(system)
    dqv = _vector(dq, dec.J.shape[1], "dq")
    w = system.wrench if wrench is None else _vector(wrench, dec.G.shape[0], "wrench")
    jdq = dec.J @ dqv
    kjdq = dec.K @ jdq
    dt = kjdq - dec.GKR @ (dec.G @ kjdq)
    return _response(system, dec, dqv, dec.GKR.T @ jdq, dt, dt, dec.E.T @ dt, np.zeros(dec.P.shape[1]), w)


@dataclass(frozen=True)
class ActiveForceProjection:
    """An internal-force vector ``f`` split as ``f = E y + r``: ``y`` its coordinates in
    R(E) (the active internal forces, eq. 25) and ``residual`` the part no joint command
    can produce."""

    y: np.ndarray
    residual: np.ndarray
    #: A warning when the residual is not negligible against ``|f|`` (relative 1e-9), else None.
    warning: Optional[str]


def project_active_force(decomposition: Decomposition, force: Sequence[float],
                         rtol: float = 1e-9) -> ActiveForceProjection:
    """The orthogonal projection of a contact-force vector onto R(E) (eq. 25).

    ``E`` is orthonormal, so ``y = Eᵀ f`` and ``residual = f - E y``; pass ``y`` to
    :func:`command` to realise the active part.

    Example::

        >>> from grasp_explorer import load_model, decompose, project_active_force
        >>> dec = decompose(load_model("models/bicchi_7_1_simple_gripper.json"))
        >>> pr = project_active_force(dec, dec.E[:, 0] * 2.0)
        >>> [round(float(v), 12) for v in pr.y], pr.warning is None
        ([2.0], True)
    """
    E = decomposition.E
    f = _vector(force, E.shape[0], "active_force")
    y = E.T @ f
    residual = f - E @ y
    norm, total = float(np.linalg.norm(residual)), float(np.linalg.norm(f))
    warning = None
    if norm > rtol * max(total, 1e-300):
        warning = (f"projected: active_force has a part of norm {norm:.3g} (of {total:.3g}) outside R(E), "
                   "which no joint command can produce; it is reported as active_force_residual")
    return ActiveForceProjection(y=y, residual=residual, warning=warning)
