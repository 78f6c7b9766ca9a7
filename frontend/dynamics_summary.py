"""The closed loop of the current system for the *Dynamics* tab: its summary (Prattichizzo & Bicchi 1996:
the linearised model, its stability, the rigid-body motions Γ = ker[J, −G^T] and whether a command is
reproducible) and a step response with the quasi-static answer it settles on (Bicchi 1993 eq. 26, 31).

Functions of a decomposed system (:mod:`grasp_explorer.engine.dynamics`), no viser; the session caches
the summary until its system changes.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

from grasp_explorer.engine import Decomposition, command
from grasp_explorer.engine.dynamics import (DynamicModel, Reproducible, RigidBodyMotions, Stability, Transient,
                                            dynamic_model, reproducible, rigid_body_motions, settling_horizon, stability,
                                            step_response)
from grasp_explorer.engine.optimize import contact_operators


@dataclass
class Motion:
    """One basis vector of Γ = ker[J, -G^T] (eq. 4), to animate."""

    label: str
    kind: str  # "redundant" (a column of Γ_r) or "coordinated" (a column of [Γ_qc; Γ_uc])
    dq: np.ndarray
    du: np.ndarray


@dataclass
class DynamicsSummary:
    """The 1996 analysis of the current system (see :mod:`grasp_explorer.engine.dynamics`)."""

    model: DynamicModel
    stability: Stability
    motions: RigidBodyMotions
    reproducible: Reproducible
    horizon: float  # a horizon over which the slowest closed-loop mode settles

    def basis_motions(self) -> list[Motion]:
        rb, d = self.motions, self.motions.Gamma_uc.shape[0]
        out = [Motion(f"Γ_r{k + 1}", "redundant", rb.Gamma_r[:, k], np.zeros(d)) for k in range(rb.Gamma_r.shape[1])]
        out += [Motion(f"Γ_c{k + 1}", "coordinated", rb.Gamma_qc[:, k], rb.Gamma_uc[:, k])
                for k in range(rb.Gamma_uc.shape[1])]
        return out


@dataclass
class TransientRun:
    """A step response of the closed loop and the quasi-static answer it must settle on."""

    transient: Transient
    dq_ref: np.ndarray  # the set-point step (the Δq of eq. 26 for the current y)
    wrench_step: np.ndarray
    normal_forces: np.ndarray  # (samples, contacts)
    quasi_static_t: np.ndarray  # command(y, z, w + Δw).t


def dynamics_summary(system) -> DynamicsSummary:
    """The linearised dynamics of a decomposed ``system``: model, stability, rigid-body motions,
    reproducibility and a settling horizon.  Raises the engine's ModelError / PhysicsError (for instance
    a non-positive-definite inertia in the model's ``dynamics`` field)."""
    dm = dynamic_model(system)
    st = stability(dm)
    return DynamicsSummary(model=dm, stability=st, motions=rigid_body_motions(system), reproducible=reproducible(dm),
                           horizon=settling_horizon(st.eigenvalues_closed))


def transient_run(decomposition: Decomposition, summary: DynamicsSummary, y: np.ndarray, z: np.ndarray,
                  wrench: np.ndarray, horizon: Optional[float] = None, samples: int = 300, set_points: bool = True,
                  wrench_step=None) -> TransientRun:
    """The closed loop's response, from the equilibrium at (``y``, ``z``, ``wrench``), to a step of the joint
    set-points by the Δq that realises ``y`` (eq. 26; ``set_points``) and/or of the wrench by ``wrench_step``.

    The start is the picture at y = 0 (load share plus preload P z); the final values equal the
    quasi-static ``command(y, z, w + Δw)``.
    """
    system = decomposition.system
    e, q = decomposition.dims["e"], decomposition.dims["q"]
    dw = np.zeros(system.G.shape[0]) if wrench_step is None else np.asarray(wrench_step, float)
    dq_ref = command(system, decomposition, y, z, wrench).dq if set_points else np.zeros(q)
    start = command(system, decomposition, np.zeros(e), z, wrench).t
    tr = step_response(summary.model, dq_ref, dw, summary.horizon if horizon is None else float(horizon),
                       int(samples), initial_forces=start)
    ops = contact_operators(system)
    normals = np.stack([ops.normals[i] @ ops.force[i] for i in range(len(ops.names))])  # (contacts, t)
    final = command(system, decomposition, y if set_points else np.zeros(e), z, wrench + dw).t
    return TransientRun(transient=tr, dq_ref=dq_ref, wrench_step=dw, normal_forces=tr.t @ normals.T,
                        quasi_static_t=final)
