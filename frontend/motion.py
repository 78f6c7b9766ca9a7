"""What an animation of a small motion shows, computed once per animation (numpy only, no viser).

A motion is a joint displacement Δq and an object displacement Δu (model units, radians).
:func:`displacements` gives, to first order, how far every point of the mechanism (the joints
and the contacts on their links) and of the object moves, and how far each contact's point on
its link moves *relative to* the object's point under it: the contact spring's deformation
(``J Δq_actual − Gᵀ Δu = C_s Δt``, Bicchi eq. 26 — zero only for rigid contacts).
:func:`auto_gain` picks the magnification that shows the largest displacement as a fixed
fraction of the scene, keeping the contacts' deformation small, so the fingers press on the
object instead of passing through it.

That bound is first order; the scene draws finite motions (the links by the forward kinematics of
gain·Δq, the object rotated by the rotation vector gain·Δφ), whose mismatch grows with the square of
the gain.  :class:`DrawnContacts` computes each contact exactly as the scene draws it — its point on
its link and the object's point under it — and :func:`keep_contact` lowers a magnification until, in
every frame an animation can draw, no contact's two points are more than :data:`DEFORMATION_FRACTION`
of the scene apart and no distance between two contacts changes by more than that either.  Every
animation's automatic magnification goes through it: the Animate tab's swing (:func:`swing_gain`), the
Dynamics tab's rigid-body motions and transients (:func:`session_sample_magnification`), their
followers and the HTML export.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional, Sequence

import numpy as np

from .geometry import LinkKinematics, link_frames, rotation_vector

#: The largest displacement of an automatically magnified motion, as a fraction of the scene's diagonal.
AUTO_FRACTION = 0.10
#: The largest deformation of a contact (its link's point against the object's), as a fraction of the scene.
DEFORMATION_FRACTION = 0.03
#: :func:`keep_contact` aims this far below its bound: a swing is checked at :data:`SWING_CHECKS`
#: amplitudes, and the frames drawn between them may come a little closer to it.
KEEP_MARGIN = 0.95
#: Amplitudes (evenly spaced from 0 to 1) at which a swing's drawn mismatch is checked.
SWING_CHECKS = 41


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
    gain = auto_gain(extent, motions)
    return keep_contact(DrawnContacts(model, geometry), *_swing_frames(dq, du6), gain, extent)


def _swing_frames(dq: np.ndarray, du6: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The swing's frames before magnification: a·(Δq, Δu) for :data:`SWING_CHECKS` amplitudes a from 0 to 1."""
    a = np.linspace(0.0, 1.0, SWING_CHECKS)[:, None]
    return a * np.asarray(dq, float).ravel()[None], a * np.asarray(du6, float).ravel()[None]


def swing_error(model: dict, geometry, du6: np.ndarray, dq: np.ndarray, gain: float) -> float:
    """The largest drawn mismatch (:meth:`DrawnContacts.error`, model units) of the Animate tab's swing
    of (``dq``, ``du6``) at magnification ``gain`` (a typed one, which :func:`keep_contact` does not lower)."""
    dqs, du6s = _swing_frames(dq, du6)
    return DrawnContacts(model, geometry).error(gain * dqs, gain * du6s)


class DrawnContacts:
    """Each contact as the scene draws it after a motion (Δq, Δu): its point on its link, moved by the
    link's pose (:class:`~grasp_explorer.frontend.geometry.LinkKinematics`, as
    :meth:`~grasp_explorer.frontend.scene.mechanism.Mechanism.pose`), and the object's point under it,
    moved by the finite rigid motion the object is drawn with (the rotation vector Δφ about the origin,
    then the translation).  Model units."""

    def __init__(self, model: dict, geometry) -> None:
        self.kinematics = LinkKinematics(model)
        row = self.kinematics.row
        self.rows = np.array([row.get(link, 0) for link in geometry.contact_links], dtype=int)
        self.rest = np.asarray(geometry.contact_positions, float).reshape(-1, 3)

    def points(self, dq: np.ndarray, du6: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(on_links, on_object)``, each (contacts, 3): where the contacts are drawn on their links and
        where the object's points under them are drawn, after ``dq`` and the object's 6-vector ``du6``."""
        R, p = self.kinematics.frames(np.asarray(dq, float))
        Rc = R[self.rows]
        on_links = (Rc @ self.rest[:, :, None])[:, :, 0] + p[self.rows]
        du6 = np.asarray(du6, float)
        on_object = self.rest @ rotation_vector(du6[3:6]).T + du6[:3]
        return on_links, on_object

    def error(self, dq: np.ndarray, du6: np.ndarray) -> float:
        """The worst, over the frames (rows of ``dq`` and ``du6``), of each contact's two points' distance
        and of the change of the distance between two contacts (model units)."""
        du6 = np.asarray(du6, float).reshape(-1, 6)
        dq = np.asarray(dq, float).reshape(len(du6), -1)
        iu = np.triu_indices(len(self.rest), 1)
        rest = np.linalg.norm(self.rest[:, None] - self.rest[None], axis=2)[iu]
        worst = 0.0
        for start in range(0, len(du6), 256):  # in blocks: bounded memory for long transients
            q, u = dq[start:start + 256], du6[start:start + 256]
            R, p = self.kinematics.frames_many(q)
            on_links = (R[:, self.rows] @ self.rest[None, :, :, None])[..., 0] + p[:, self.rows]
            rot = _rotations(u[:, 3:6])
            on_object = np.einsum("nij,cj->nci", rot, self.rest) + u[:, None, :3]
            gap = np.linalg.norm(on_links - on_object, axis=2).max(initial=0.0)
            apart = np.linalg.norm(on_links[:, :, None] - on_links[:, None], axis=3)[:, iu[0], iu[1]]
            worst = max(worst, float(gap), float(np.abs(apart - rest).max(initial=0.0)))
        return worst


def _rotations(phi: np.ndarray) -> np.ndarray:
    """The rotation matrices (n, 3, 3) of the rotation vectors ``phi`` (n, 3) (Rodrigues' formula, as
    :func:`~grasp_explorer.frontend.geometry.rotation_vector`, for many at once)."""
    angle = np.linalg.norm(phi, axis=1)
    safe = np.where(angle > 1e-15, angle, 1.0)
    x, y, z = (phi / safe[:, None]).T
    K = np.zeros((len(phi), 3, 3))
    K[:, 0, 1], K[:, 0, 2], K[:, 1, 0], K[:, 1, 2], K[:, 2, 0], K[:, 2, 1] = -z, y, z, -x, -y, x
    return np.eye(3) + np.sin(angle)[:, None, None] * K + (1.0 - np.cos(angle))[:, None, None] * (K @ K)


def keep_contact(drawn: DrawnContacts, dq: np.ndarray, du6: np.ndarray, gain: float, extent: float,
                 fraction: float = DEFORMATION_FRACTION, tries: int = 40) -> float:
    """The largest magnification up to ``gain`` found (by shrinking it) at which the frames
    ``gain·(dq, du6)`` (rows: the frames an animation can draw) keep every contact's point on its link
    within ``fraction`` of the scene's diagonal ``extent`` of the object's point under it, and every
    distance between two contacts within that of its rest length (:meth:`DrawnContacts.error`, exact:
    the second-order mismatch of finite rotations included).  ``gain`` itself when it already does.

    The error of a magnification g is about a·g + b·g² (a: the contacts' first-order deformation, b:
    the finite rotations'), so g·(bound / error) nearly meets the bound; it is repeated until it does.
    """
    limit = fraction * extent
    target = KEEP_MARGIN * limit
    g = float(gain)
    for _ in range(tries):
        err = drawn.error(g * np.asarray(dq, float), g * np.asarray(du6, float))
        if err <= limit:
            return g
        g *= min(0.9, target / err)
    return 0.0  # pragma: no cover - the error vanishes with the gain: forty shrinks reach it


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


def session_sample_magnification(session, dq: np.ndarray, du: np.ndarray, extent: float,
                                  swing: bool = False) -> float:
    """:func:`sample_magnification` of the samples ``dq`` (samples, q) and ``du`` (samples, the
    session's object coordinates: 3 for a planar model, else 6), converted by ``session.spatial``,
    lowered by :func:`keep_contact` so that every sample drawn keeps its contacts.  With ``swing``,
    the one sample is drawn at every amplitude from −1 to 1 (a rigid-body motion swung back and forth)."""
    du = np.asarray(du, float)
    du6 = np.array([session.spatial(row) for row in du]) if du.size else np.zeros((0, 6))
    dq = np.asarray(dq, float).reshape(len(du6), -1)
    gain = sample_magnification(session.drawn_model, du6, dq, extent)
    if not len(du6):
        return gain
    if swing:
        a = np.linspace(-1.0, 1.0, 2 * SWING_CHECKS - 1)[:, None]
        dq, du6 = a * dq[:1], a * du6[:1]
    return keep_contact(DrawnContacts(session.drawn_model, session.system.geometry), dq, du6, gain, extent)
