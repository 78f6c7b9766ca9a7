"""What the *Build* tab needs besides the session's edits: blank models, the draft of a model that has no
contacts yet, where new joints and fingers go, and names (of an edited model, of its file).

Pure Python (numpy and the engine), no viser, so each rule can be tested on its own
(tests/test_session_build.py).

A **draft** is a model the explorer shows but cannot decompose yet: it has an object, perhaps links and
joints, but no contact (G would have rank 0, and the engine refuses a model without contacts).  Its
:class:`DraftSystem` carries what the scene draws (the object, the joints, the fixed links) and the
line that says what is missing; it has no forces at all, so nothing of another model's forces can be
shown with it.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from typing import Optional

import numpy as np

from grasp_explorer.engine.system import Geometry, model_geometry

#: Standard gravity (m/s²), for the weight of the object's mass.
GRAVITY = 9.81
#: Length units a new model can use, and metres per unit (the weight's moment needs no conversion:
#: a new model's object is centred at the origin, so its weight has no moment about it).
LENGTH_UNITS = {"mm": 1e-3, "cm": 1e-2, "m": 1.0}
#: The object shapes a new model can have (the model schema's box, sphere and cylinder).
SHAPES = ("box", "sphere", "cylinder")
#: How the load of a new model is set.
LOADS = ("gravity on the mass (−z)", "no load")
#: The fixed link a new model starts with (fingers are mounted on it).
PALM = "palm"


@dataclass
class DraftSystem:
    """What the explorer draws of a model without contacts (a draft): its geometry and units, no forces."""

    name: str
    geometry: Geometry
    units: dict[str, str]
    wrench: np.ndarray
    #: What the user must add before the model decomposes (the panel's line).
    missing: str
    warnings: list[str] = field(default_factory=list)
    layout: list = field(default_factory=list)


def is_draft(model: dict) -> bool:
    """A geometric model with no contact yet (nothing to decompose, but something to draw)."""
    return not model.get("contacts") and model.get("matrices") is None


def draft_system(model: dict) -> DraftSystem:
    """Check a draft (everything the engine checks of a model but its contacts and stiffness,
    :func:`grasp_explorer.engine.system.model_geometry`) and build what the scene draws.  Raises the
    engine's :class:`ModelError` naming the field, as ``load_model`` would."""
    m, geometry, warnings = model_geometry(model, require_contacts=False)
    q = len(m.joints)
    d = 3 if m.planar else 6
    wrench = np.asarray(m.load.wrench, float) if m.load else np.zeros(d)
    if q:
        missing = ("add contacts: tick *Add contact on click* (or *Add finger on click*) on the Build tab and click "
                   "the object; the model decomposes as soon as it has one")
    else:
        missing = ("add contacts: tick *Add finger on click* on the Build tab and click the object (each click: a "
                   "contact and its finger's joints)")
    return DraftSystem(name=m.name, geometry=geometry, units={"length": m.units.length, "force": m.units.force},
                       wrench=wrench, missing=missing, warnings=warnings)


def blank_model(name: str, shape: str, size, mass: Optional[float], load: str = LOADS[0], length: str = "mm",
                force: str = "N") -> dict:
    """A new model: an object of ``shape`` (``size``: a box's edge lengths; a sphere's diameter is
    ``size[0]``; a cylinder's diameter ``size[0]`` and height ``size[2]``, axis z) centred at the origin, of
    ``mass`` (kg), a fixed palm, no joints and no contacts, and its load: the weight ``mass × g`` along −z
    (in newtons, the force unit must then be N) or none.  Raises ValueError naming the field."""
    if shape not in SHAPES:
        raise ValueError(f"Shape: one of {', '.join(SHAPES)}, not {shape!r}")
    size = [float(v) for v in size]
    if len(size) != 3 or not all(np.isfinite(size)) or min(size) <= 0:
        raise ValueError("Size: three positive numbers (a box's edges; sphere: x is the diameter; "
                         "cylinder: x the diameter, z the height)")
    if length not in LENGTH_UNITS:
        raise ValueError(f"Length unit: one of {', '.join(LENGTH_UNITS)}")
    if load not in LOADS:
        raise ValueError(f"Load: one of {', '.join(LOADS)}")
    if mass is not None and not (np.isfinite(mass) and mass > 0):
        raise ValueError("Mass: a positive number of kg")
    if load == LOADS[0] and (mass is None or force != "N"):
        raise ValueError("Load: gravity needs a mass (kg) and forces in N")
    name = (name or "").strip() or "new model"
    if shape == "box":
        spec = {"type": "box", "size": size}
    elif shape == "sphere":
        spec = {"type": "sphere", "radius": 0.5 * size[0]}
    else:
        spec = {"type": "cylinder", "radius": 0.5 * size[0], "height": size[2], "axis": [0.0, 0.0, 1.0]}
    obj: dict = {"shape": spec, "center": [0.0, 0.0, 0.0]}
    if mass is not None:
        obj["mass"] = float(mass)
    weight = GRAVITY * float(mass) if load == LOADS[0] else 0.0
    reach = 3.0 * max(size)
    return {
        "version": 1, "name": name[:64],
        "lesson": (f"A model built on the Build tab: a {shape} of {mass:g} kg" if mass is not None else
                   f"A model built on the Build tab: a {shape}")
                  + (f", its weight {weight:.3g} N along −z through its centre." if weight else ", no load."),
        "units": {"length": length, "force": force},
        "links": [{"name": PALM, "fixed": True}], "joints": [], "contacts": [],
        "object": obj,
        "load": {"wrench": [0.0, 0.0, -weight, 0.0, 0.0, 0.0]},
        # Seen from −x, −y and above: the faces −x, −y and +z face the camera (the *Side* view shows +x).
        "view": {"position": [-reach, -1.2 * reach, 0.8 * reach], "target": [0.0, 0.0, 0.0], "up": [0.0, 0.0, 1.0]},
    }


# ------------------------------------------------------------------------------------------ placing
def _tangent(n: np.ndarray, planar: bool) -> np.ndarray:
    """A unit direction perpendicular to ``n`` (in the x-y plane for a planar model), preferring up (+z)."""
    for c in ((0.0, 0.0, 1.0), (0.0, 1.0, 0.0), (1.0, 0.0, 0.0)):
        c = np.asarray(c)
        if planar and c[2]:
            continue
        u = c - (c @ n) * n
        if planar:
            u[2] = 0.0
        if np.linalg.norm(u) > 0.3:
            return u / np.linalg.norm(u)
    raise ValueError("no tangent direction")  # pragma: no cover - one of the three always works


def finger_joints(point, normal, joints: int, segment: float, planar: bool = False):
    """Origins (base first) and the common axis of a finger of ``joints`` revolute joints that reaches the
    contact at ``point`` (inward ``normal``) from outside the object: the last joint is ``segment`` out
    along the outward normal, the others step alternately up the face and outward, like a bent finger, so
    the finger moves its contact both along the normal and along the face.  The axis is perpendicular to
    the normal and to that face direction (z for a planar model)."""
    n = np.asarray(normal, float)
    n = n / np.linalg.norm(n)
    out = -n
    u = _tangent(n, planar)
    axis = np.cross(out, u)
    axis = axis / np.linalg.norm(axis)
    origins = [np.asarray(point, float) + segment * out]
    for k in range(1, int(joints)):
        origins.append(origins[-1] + segment * (u if k % 2 else out))
    origins = origins[::-1]
    if planar:
        for o in origins:
            o[2] = 0.0
        axis = np.array([0.0, 0.0, 1.0 if axis[2] >= 0 else -1.0])
    return [o.tolist() for o in origins], axis.tolist()


def free_origin(origin, taken, step, direction) -> list[float]:
    """``origin``, moved by ``step`` along ``direction`` until it is at least ``0.2 step`` from every point of
    ``taken`` (new joints are never stacked)."""
    o = np.asarray(origin, float)
    d = np.asarray(direction, float)
    d = d / (np.linalg.norm(d) or 1.0)
    taken = np.asarray(taken, float).reshape(-1, 3)
    for _ in range(100):
        if not len(taken) or np.min(np.linalg.norm(taken - o, axis=1)) >= 0.2 * step:
            break
        o = o + step * d
    return o.tolist()


# -------------------------------------------------------------------------------------------- names
EDITED = " (edited)"


def edited_name(name: str) -> str:
    """The name of a model after an edit: ``<name> (edited)`` (once)."""
    name = name or "untitled"
    return name if name.endswith(EDITED) else (name[:64 - len(EDITED)] + EDITED)


def edited_lesson(name: str, lesson: Optional[str]) -> str:
    """The lesson of a model edited from ``name``: it says so, and quotes the original lesson as no longer
    necessarily true."""
    head = f"*Edited from **{name}**.* The numbers above are this edited model's."
    if not lesson:
        return head
    return (head + f" {name}'s lesson, which may no longer hold:\n\n"
            + "\n".join("> " + line for line in lesson.splitlines()))


def file_stem(name: str) -> str:
    """A file name (no extension) for a model named ``name``: letters, digits, ``_`` ``-`` ``.``."""
    stem = re.sub(r"[^A-Za-z0-9_.-]+", "_", name.replace(EDITED, "_edited")).strip("_.")
    return (stem or "model")[:80]
