"""What an animation of a small motion shows, computed once per animation (numpy only, no viser).

A motion is a joint displacement Δq and an object displacement Δu (model units, radians).
:func:`displacements` gives, to first order, how far every point of the mechanism (the joints
and the contacts on their links) and of the object moves, and how far each contact's point on
its link moves *relative to* the object's point under it: the contact spring's deformation
(``J Δq_actual − Gᵀ Δu = C_s Δt``, Bicchi eq. 26 — zero only for rigid contacts).
:func:`auto_gain` picks the magnification that shows the largest displacement as a fixed
fraction of the scene, keeping the contacts' deformation small, so the fingers press on the
object instead of passing through it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional, Sequence

import numpy as np

from .geometry import link_frames

#: The largest displacement of an automatically magnified motion, as a fraction of the scene's diagonal.
AUTO_FRACTION = 0.10
#: The largest deformation of a contact (its link's point against the object's), as a fraction of the scene.
DEFORMATION_FRACTION = 0.03


@dataclass(frozen=True)
class Displacements:
    """First-order displacements (model length units) of a motion (Δq, Δu)."""

    links: np.ndarray  # (points,): the joints' origins and the contacts, on their links
    object: np.ndarray  # (vertices,): the object's mesh
    deformation: np.ndarray  # (contacts,): a contact's point on its link against the object's point

    @property
    def largest(self) -> float:
        return float(max(self.links.max(initial=0.0), self.object.max(initial=0.0)))


def _object_motion(du6: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """First-order displacement of points ``pts`` (n, 3) of the object moved by ``du6`` (about the origin,
    as the scene draws it)."""
    return du6[:3] + np.cross(du6[3:6], pts)


def displacements(model: dict, geometry, du6: np.ndarray, dq: np.ndarray,
                  object_points: Optional[np.ndarray] = None) -> Displacements:
    """The first-order displacements of the motion (``dq``, the object's 6-vector ``du6``).

    The links' are a finite difference of :func:`~grasp_explorer.frontend.geometry.link_frames`
    (a displacement this small is linear to rounding).
    """
    dq = np.asarray(dq, float)
    joints = model.get("joints", [])
    peak = float(np.abs(dq).max(initial=0.0))
    n_c = len(geometry.contact_links)
    contact_d = np.zeros((n_c, 3))
    joint_d = np.zeros((len(joints), 3))
    if peak > 0:
        eps = 1e-7 / peak
        frames = link_frames(model, eps * dq)
        ident = (np.eye(3), np.zeros(3))

        def moved(link: str, x: np.ndarray) -> np.ndarray:
            R, p = frames.get(link, ident)
            return (R @ x + p - x) / eps
        contact_d = np.array([moved(l, geometry.contact_positions[i]) for i, l in enumerate(geometry.contact_links)]
                             ).reshape(n_c, 3)
        joint_d = np.array([moved(j["parent"], geometry.joint_origins[k]) for k, j in enumerate(joints)]
                           ).reshape(len(joints), 3)
    du6 = np.asarray(du6, float)
    obj_pts = geometry.contact_positions if object_points is None else np.asarray(object_points, float)
    under = _object_motion(du6, geometry.contact_positions)
    return Displacements(
        links=np.linalg.norm(np.vstack([contact_d, joint_d]), axis=1),
        object=np.linalg.norm(_object_motion(du6, obj_pts), axis=1),
        deformation=np.linalg.norm(contact_d - under, axis=1))


def auto_gain(extent: float, motions: Sequence[Displacements], fraction: float = AUTO_FRACTION,
              deformation: float = DEFORMATION_FRACTION) -> float:
    """The magnification that shows the largest displacement of ``motions`` as ``fraction`` of the
    scene's diagonal ``extent`` (model units) and no contact deformation above ``deformation`` of it;
    1 for no motion at all.

    >>> d = Displacements(np.array([0.01]), np.array([0.002]), np.array([0.0]))
    >>> round(auto_gain(2.0, [d]), 6)
    20.0
    """
    largest = max((m.largest for m in motions), default=0.0)
    worst = max((float(m.deformation.max(initial=0.0)) for m in motions), default=0.0)
    gains = []
    if largest > 0:
        gains.append(fraction * extent / largest)
    if worst > 0:
        gains.append(deformation * extent / worst)
    return min(gains) if gains else 1.0


def swing_gain(model: dict, geometry, du6: np.ndarray, dq: np.ndarray, ghost: Optional[np.ndarray],
               object_points: Optional[np.ndarray], extent: float) -> float:
    """The Animate tab's automatic magnification of the Δq/Δu swing (:func:`auto_gain` of the motion
    (``dq``, ``du6``) and, when drawn, of the set-point ``ghost``'s, with the object's points)."""
    motions = [displacements(model, geometry, du6, dq, object_points)]
    if ghost is not None:
        motions.append(displacements(model, geometry, du6, ghost, object_points))
    return auto_gain(extent, motions)


def sample_magnification(model: dict, du6: np.ndarray, dq: np.ndarray, extent: float) -> float:
    """The magnification of the Dynamics tab's animations (a transient, a rigid-body motion): the
    largest displacement among the samples shown as about a tenth of the scene's ``extent`` (model
    units) for a translation, or 0.35 rad for a rotation.  ``du6``: object motions as 6 numbers each
    (samples, 6); ``dq``: joint displacements (samples, q).  1 when nothing moves."""
    joints = model.get("joints", [])
    du6 = np.asarray(du6, float).reshape(-1, 6)
    dq = np.asarray(dq, float).reshape(-1, len(joints)) if joints else np.zeros((0, 0))
    lin = [np.abs(du6[:, :3]).max(initial=0.0)] if du6.size else []
    ang = [np.abs(du6[:, 3:]).max(initial=0.0)] if du6.size else []
    for j, jt in enumerate(joints):
        (ang if jt["type"] == "revolute" else lin).append(np.abs(dq[:, j]).max(initial=0.0))
    gains = [0.1 * extent / v for v in lin if v > 0] + [0.35 / v for v in ang if v > 0]
    return min(gains) if gains else 1.0


def session_sample_magnification(session, dq: np.ndarray, du: np.ndarray, extent: float) -> float:
    """:func:`sample_magnification` of the samples ``dq`` (samples, q) and ``du`` (samples, the
    session's object coordinates: 3 for a planar model, else 6), converted by ``session.spatial``."""
    du = np.asarray(du, float)
    du6 = np.array([session.spatial(row) for row in du]) if du.size else np.zeros((0, 6))
    return sample_magnification(session.model, du6, dq, extent)
