"""Contact models (Bicchi 1993, §2): which force and torque components a contact transmits.

This module is the one home of the contact-model rules, used by the system
(:mod:`.system`: the rows of H in G and J, eq. 4-9), the batched path
(:mod:`.batch`), the optimiser (:mod:`.optimize`: friction cones) and the
explorer (reading a contact's wrench out of ``t``):

==============  =====================  =====================
model           forces (rows of H)     torques
==============  =====================  =====================
frictionless    the normal ``n``       none
hard_finger     x, y, z                none
soft_finger     x, y, z                about ``n`` (torsion)
complete        x, y, z                x, y, z
==============  =====================  =====================

The entries of ``t`` come in the paper's order, the forces of every contact
first, then the torques; each has a *layout label*: ``fn``/``mn`` (along the
normal) or ``fx``…``mz`` (along a base axis).  :func:`component_labels` makes
them, :func:`component_direction` reads one back.

>>> component_labels(["hard_finger", "soft_finger"])
['fx', 'fy', 'fz', 'fx', 'fy', 'fz', 'mn']
"""

from __future__ import annotations

from typing import Literal, NamedTuple, Sequence, get_args

import numpy as np

ContactModelName = Literal["frictionless", "hard_finger", "soft_finger", "complete"]
#: The contact models, in the order of :data:`ContactModelName`.
CONTACT_MODELS: tuple[str, ...] = get_args(ContactModelName)

FORCE_LABELS = {1: ["fn"], 3: ["fx", "fy", "fz"]}
TORQUE_LABELS = {0: [], 1: ["mn"], 3: ["mx", "my", "mz"]}

#: The components a planar model keeps of the 3-D layout, and the object rows (fx, fy, mz) of G.
PLANAR_COMPONENTS = ("fx", "fy", "fn", "mz")
PLANAR_ROWS = [0, 1, 5]

_AXES = {"x": 0, "y": 1, "z": 2}


class ContactDirections(NamedTuple):
    """The unit directions of the force and torque components a contact transmits (rows of ``H``)."""

    forces: np.ndarray  # (..., k_f, 3)
    torques: np.ndarray  # (..., k_m, 3)


class Component(NamedTuple):
    """What one entry of ``t`` is: a ``"force"`` or a ``"torque"`` along the unit ``direction``."""

    kind: str
    direction: np.ndarray


class Wrench(NamedTuple):
    """The force and torque (base-frame 3-vectors) one contact transmits."""

    force: np.ndarray
    torque: np.ndarray


def transmits_torsion(model: str) -> bool:
    """Whether the contact transmits a torque about its normal (soft finger, complete): a torque row
    in its block of ``H`` (Bicchi eq. 9), which then needs a torsional compliance and may have a
    torsional friction coefficient.

    >>> [transmits_torsion(m) for m in CONTACT_MODELS]
    [False, False, True, True]
    """
    return model in ("soft_finger", "complete")


def has_friction(model: str) -> bool:
    """Whether the contact transmits tangential forces (every model but frictionless): its force rows
    in ``H`` (Bicchi eq. 9) are the three base axes, not the normal alone, and it has a friction cone.

    >>> [has_friction(m) for m in CONTACT_MODELS]
    [False, True, True, True]
    """
    return model != "frictionless"


def fits_plane(model: str) -> bool:
    """Whether a planar model may use the contact model: not a soft finger, whose torsion (about an
    in-plane normal) is out of the plane (the planar rows of Bicchi eq. 4, 9 are fx, fy and mz).

    >>> [fits_plane(m) for m in CONTACT_MODELS]
    [True, True, False, True]
    """
    return model != "soft_finger"


def contact_directions(model: str, normal: np.ndarray) -> ContactDirections:
    """The force and torque directions a contact transmits (the rows of its block of ``H``, Bicchi eq. 9).

    ``normal`` is a unit 3-vector or a stack ``(B, 3)``; the result is a pair of
    arrays ``(..., k_f, 3)`` and ``(..., k_m, 3)``.

    >>> f, m = contact_directions("soft_finger", np.array([0.0, 0.0, 1.0]))
    >>> f.shape, m.tolist()
    ((3, 3), [[0.0, 0.0, 1.0]])
    """
    normal = np.asarray(normal, dtype=float)
    lead = normal.shape[:-1]
    eye = np.broadcast_to(np.eye(3), (*lead, 3, 3))
    forces = normal[..., None, :] if model == "frictionless" else eye
    if model == "soft_finger":
        torques = normal[..., None, :]
    elif model == "complete":
        torques = eye
    else:
        torques = np.zeros((*lead, 0, 3))
    return ContactDirections(forces, torques)


def component_labels(models: Sequence[str]) -> list[str]:
    """The layout label of every entry of ``t``, in the paper's order (forces of all contacts, then torques:
    ``t = H t~``, Bicchi eq. 9).

    >>> component_labels(["frictionless", "complete"])
    ['fn', 'fx', 'fy', 'fz', 'mx', 'my', 'mz']
    """
    z = np.array([0.0, 0.0, 1.0])  # the labels do not depend on the normal
    out: list[str] = []
    for kind in ("force", "torque"):
        for m in models:
            fdirs, tdirs = contact_directions(m, z)
            out += FORCE_LABELS[len(fdirs)] if kind == "force" else TORQUE_LABELS[len(tdirs)]
    return out


def contact_layout(names: Sequence[str], models: Sequence[str]) -> list[dict[str, str]]:
    """The layout of ``t`` (Bicchi eq. 9): per entry its contact, component label and kind (``force``/``torque``).

    >>> contact_layout(["c1"], ["soft_finger"])[-1]
    {'contact': 'c1', 'component': 'mn', 'kind': 'torque'}
    """
    z = np.array([0.0, 0.0, 1.0])
    out: list[dict[str, str]] = []
    for kind in ("force", "torque"):
        for name, m in zip(names, models):
            fdirs, tdirs = contact_directions(m, z)
            labels = FORCE_LABELS[len(fdirs)] if kind == "force" else TORQUE_LABELS[len(tdirs)]
            out += [{"contact": name, "component": label, "kind": kind} for label in labels]
    return out


def planar_keep(models: Sequence[str]) -> list[int]:
    """Entries of the 3-D ``t`` that a planar model keeps (in-plane forces, torques about z; with the
    object rows :data:`PLANAR_ROWS` of ``G``, Bicchi eq. 4).

    >>> planar_keep(["hard_finger", "complete"])
    [0, 1, 3, 4, 8]
    """
    return [i for i, c in enumerate(component_labels(models)) if c in PLANAR_COMPONENTS]


def component_direction(label: str, normal: np.ndarray) -> Component:
    """What one entry of ``t`` is, from its layout label: ``("force" | "torque", unit direction)``,
    the entry's row of ``H`` (Bicchi eq. 9).

    >>> c = component_direction("mn", np.array([0.0, 1.0, 0.0]))
    >>> c.kind, c.direction.tolist()
    ('torque', [0.0, 1.0, 0.0])
    >>> component_direction("fx", np.array([0.0, 1.0, 0.0])).direction.tolist()
    [1.0, 0.0, 0.0]
    """
    kind = "force" if label[0] == "f" else "torque"
    if label[1:] == "n":
        return Component(kind, np.asarray(normal, dtype=float))
    d = np.zeros(3)
    d[_AXES[label[1]]] = 1.0
    return Component(kind, d)


def normal_component(label: str, normal: np.ndarray) -> float:
    """``n . d``: the part along the contact normal ``n`` of a unit entry of ``t`` with layout label
    ``label`` (direction ``d``, Bicchi eq. 9): 1 for ``fn``/``mn``, ``n_x`` for ``fx``/``mx`` …
    (the normal force, or the torsion, of that entry).

    >>> normal_component("mn", np.array([0.0, 0.6, 0.8])), normal_component("my", np.array([0.0, 0.6, 0.8]))
    (1.0, 0.6)
    """
    if label[1:] == "n":
        return 1.0
    return float(normal[_AXES[label[1]]])


def contact_wrench(layout: Sequence[dict], t: np.ndarray, contact: str, normal: np.ndarray) -> Wrench:
    """Force and torque (base-frame 3-vectors) that contact ``contact`` transmits, read from ``t``
    through the layout (``t~ = H^T t`` for that contact, Bicchi eq. 9).

    >>> lay = contact_layout(["c"], ["soft_finger"])
    >>> f, m = contact_wrench(lay, np.array([1.0, 2.0, 3.0, 0.5]), "c", np.array([0.0, 0.0, 1.0]))
    >>> f.tolist(), m.tolist()
    ([1.0, 2.0, 3.0], [0.0, 0.0, 0.5])
    """
    f, m = np.zeros(3), np.zeros(3)
    for value, entry in zip(t, layout):
        if entry["contact"] != contact:
            continue
        kind, d = component_direction(entry["component"], normal)
        if kind == "force":
            f += value * d
        else:
            m += value * d
    return Wrench(f, m)


#: Relative tolerance of "inside a friction cone": a contact force within ``CONE_RTOL`` times the
#: forces' scale of its cone (or of pushing) counts as inside.  One rule for the contact table,
#: the cones' colours and the optimiser's feasibility (:func:`cone_tolerance`); it is the accuracy
#: of the conic solver (about 1e-9 relative), with room to spare, not the rank tolerance, so that a
#: feasible optimum lying on a cone's surface (a margin of -2e-15) is inside everywhere.
CONE_RTOL = 1e-6
#: Relative tolerance below which a number is rounding noise and shown as 0 (the rank tolerance
#: of :mod:`.linalg`).
ZERO_RTOL = 1e-9


def force_scale(t: np.ndarray) -> float:
    """The scale of a force vector ``t``: its largest entry's magnitude (0 for no force);
    no equation (the scale of the tolerances of Bicchi §6's friction constraints).

    >>> force_scale(np.array([0.5, -2.0])), force_scale(np.zeros(0))
    (2.0, 0.0)
    """
    return float(np.abs(np.asarray(t, float)).max(initial=0.0))


def cone_tolerance(scale: float) -> float:
    """How far (in force units) a force of scale ``scale`` may be outside its cone and still count
    as inside: ``CONE_RTOL * scale`` (the friction constraints of Bicchi §6).

    >>> cone_tolerance(2.0)
    2e-06
    """
    return CONE_RTOL * max(float(scale), 1e-300)


def cone_violation(fn: float, ft: float, mn: float, mu, mu_t) -> float:
    """How far a contact force is outside its cone, in force units (<= 0: inside): the largest of
    ``-f_n`` (it must push), ``|f_t| - mu f_n`` (friction; with a coefficient) and ``|m_n| - mu_t f_n``
    (torsion; with a torsional coefficient): the constraints of Bicchi §6.

    >>> cone_violation(1.0, 0.5, 0.0, 0.5, None), cone_violation(1.0, 0.6, 0.0, 0.5, None)
    (0.0, 0.09999999999999998)
    """
    v = -fn
    if mu is not None:
        v = max(v, ft - mu * fn)
    if mu_t is not None:
        v = max(v, abs(mn) - mu_t * fn)
    return float(v)


def inside_cone(fn: float, ft: float, mn: float, mu, mu_t, scale: float) -> bool:
    """Whether the force is inside its cone (Bicchi §6) up to :func:`cone_tolerance` of ``scale``.

    >>> inside_cone(1.0, 0.5 + 1e-15, 0.0, 0.5, None, 1.0), inside_cone(1.0, 0.51, 0.0, 0.5, None, 1.0)
    (True, False)
    """
    return cone_violation(fn, ft, mn, mu, mu_t) <= cone_tolerance(scale)


def zero_small(value: float, scale: float, rtol: float = ZERO_RTOL) -> float:
    """``value``, or 0.0 when it is below ``rtol * scale`` (rounding noise, not a number to print); no equation.

    >>> zero_small(-1.97e-16, 1.0), zero_small(0.25, 1.0)
    (0.0, 0.25)
    """
    value = float(value)
    return 0.0 if abs(value) <= rtol * max(float(scale), 0.0) else value
