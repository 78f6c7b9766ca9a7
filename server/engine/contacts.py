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

from typing import Literal, Sequence, get_args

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


def transmits_torsion(model: str) -> bool:
    """Whether the contact transmits a torque about its normal (soft finger, complete)."""
    return model in ("soft_finger", "complete")


def has_friction(model: str) -> bool:
    """Whether the contact transmits tangential forces (every model but frictionless)."""
    return model != "frictionless"


def contact_directions(model: str, normal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The force and torque directions a contact transmits (the rows of its block of ``H``, eq. 9).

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
    return forces, torques


def component_labels(models: Sequence[str]) -> list[str]:
    """The layout label of every entry of ``t``, in the paper's order (forces of all contacts, then torques)."""
    z = np.array([0.0, 0.0, 1.0])  # the labels do not depend on the normal
    out: list[str] = []
    for kind in ("force", "torque"):
        for m in models:
            fdirs, tdirs = contact_directions(m, z)
            out += FORCE_LABELS[len(fdirs)] if kind == "force" else TORQUE_LABELS[len(tdirs)]
    return out


def contact_layout(names: Sequence[str], models: Sequence[str]) -> list[dict[str, str]]:
    """The layout of ``t``: per entry its contact, component label and kind (``force``/``torque``)."""
    z = np.array([0.0, 0.0, 1.0])
    out: list[dict[str, str]] = []
    for kind in ("force", "torque"):
        for name, m in zip(names, models):
            fdirs, tdirs = contact_directions(m, z)
            labels = FORCE_LABELS[len(fdirs)] if kind == "force" else TORQUE_LABELS[len(tdirs)]
            out += [{"contact": name, "component": label, "kind": kind} for label in labels]
    return out


def planar_keep(models: Sequence[str]) -> list[int]:
    """Entries of the 3-D ``t`` that a planar model keeps (in-plane forces, torques about z)."""
    return [i for i, c in enumerate(component_labels(models)) if c in PLANAR_COMPONENTS]


def component_direction(label: str, normal: np.ndarray) -> tuple[str, np.ndarray]:
    """What one entry of ``t`` is, from its layout label: ``("force" | "torque", unit direction)``.

    >>> component_direction("mn", np.array([0.0, 1.0, 0.0]))
    ('torque', array([0., 1., 0.]))
    >>> component_direction("fx", np.array([0.0, 1.0, 0.0]))
    ('force', array([1., 0., 0.]))
    """
    kind = "force" if label[0] == "f" else "torque"
    if label[1:] == "n":
        return kind, np.asarray(normal, dtype=float)
    d = np.zeros(3)
    d[_AXES[label[1]]] = 1.0
    return kind, d


def contact_wrench(layout: Sequence[dict], t: np.ndarray, contact: str,
                   normal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Force and torque (base-frame 3-vectors) that contact ``contact`` transmits, read from ``t``
    through the layout.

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
    return f, m
