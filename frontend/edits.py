"""The edits of a model document (the JSON model format as a plain dict) and what the *Build* tab needs
besides them: blank models, the draft of a model that has no contacts yet, where new joints and fingers
go, and names (of an edited model, of its file).

Every edit is a function *document in, document out*: it never mutates its input, and it raises
:class:`EditRefused` (the panel's message) for an edit it cannot make, :class:`NoSuchItem` (a KeyError)
for a contact, joint or link that is not there.  Whether the new document is a valid model is the
engine's business (:class:`~grasp_explorer.frontend.session.Session` decomposes it, keeps it or keeps
the last valid one, and holds the undo history).

Pure Python (numpy and the engine), no viser, so each rule can be tested on its own
(tests/test_edits.py, tests/test_session_build.py).

A **draft** is a model the explorer shows but cannot decompose yet: it has an object, perhaps links and
joints, but no contact (G would have rank 0, and the engine refuses a model without contacts).  Its
:class:`DraftSystem` carries what the scene draws (the object, the joints, the fixed links) and the
line that says what is missing; it has no forces at all, so nothing of another model's forces can be
shown with it.
"""

from __future__ import annotations

import copy
import re
from dataclasses import dataclass, field
from typing import Any, Optional, Sequence

import numpy as np

from grasp_explorer.engine.contacts import CONTACT_MODELS
from grasp_explorer.engine.linalg import first_minimum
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
#: Compliance given to contacts added in the explorer (the paper's §7 values).
DEFAULT_COMPLIANCE = {"force": 0.05, "torque": 0.01}
DEFAULT_FRICTION = 0.5
#: The fields of a contact or joint that are 3-vectors.
VECTOR_FIELDS = {"contacts": ("position", "normal"), "joints": ("origin", "axis")}
#: The kinds of item a model lists by name.
KINDS = ("contacts", "joints", "links")


class EditRefused(ValueError):
    """An edit that cannot be made, with the line the panel shows (the model is not changed)."""


class NoSuchItem(KeyError):
    """No contact, joint or link of that name in the model."""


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


# ------------------------------------------------------------------------------------------- reading
def link_names(model: dict) -> list[str]:
    """Every link of ``model``: ground, the listed (fixed) links, then each joint's child, once each."""
    names = ["ground"] + [link["name"] for link in model.get("links", [])]
    names += [j["child"] for j in model.get("joints", [])]
    return list(dict.fromkeys(names))


def contact_names(model: dict) -> list[str]:
    return [c["name"] for c in model.get("contacts", [])]


def joint_names(model: dict) -> list[str]:
    return [j["name"] for j in model.get("joints", [])]


def item(model: dict, kind: str, name: Optional[str]) -> Optional[dict]:
    """The contact, joint or link (``kind`` "contacts", "joints" or "links") named ``name``, or None."""
    return next((c for c in model.get(kind, []) if c["name"] == name), None)


def index_of(model: dict, kind: str, name: str) -> int:
    """Where the item ``name`` of ``kind`` is listed; :class:`NoSuchItem` when it is not."""
    for i, entry in enumerate(model.get(kind, [])):
        if entry["name"] == name:
            return i
    raise NoSuchItem(f"no {kind[:-1]} named {name!r}")


def free_name(prefix: str, taken: Sequence[str]) -> str:
    """The first of ``<prefix>1``, ``<prefix>2``, … not in ``taken``."""
    used = set(taken)
    return next(f"{prefix}{k}" for k in range(1, 100_000) if f"{prefix}{k}" not in used)


def base_link(fixed_links: Sequence[str]) -> str:
    """The link new fingers are mounted on: the first listed fixed link (a new model's palm), else ground."""
    return next((n for n in fixed_links if n != "ground"), "ground")


def link_points(model: dict, link: str) -> np.ndarray:
    """The points of ``link`` (model units): its joint's origin, its contacts, its child joints' origins."""
    pts = [j.get("origin", [0, 0, 0]) for j in model.get("joints", []) if j["child"] == link]
    pts += [c["position"] for c in model.get("contacts", []) if c["link"] == link]
    pts += [j.get("origin", [0, 0, 0]) for j in model.get("joints", []) if j["parent"] == link]
    return np.asarray(pts, float).reshape(-1, 3)


def nearest_link(model: dict, point, base: str) -> str:
    """The moving link with a joint nearest ``point`` (where a contact added there goes), else ``base``."""
    best, dist = None, np.inf
    for j in model.get("joints", []):
        d = float(np.linalg.norm(np.subtract(j.get("origin", [0, 0, 0]), point)))
        # A joint's own origin belongs to its child link, and so does every child joint it carries.
        if d < dist:
            best, dist = j["child"], d
    return best or base


def chained_joint_origin(model: dict, parent: str, segment: float, away_from) -> list[float]:
    """Where a new joint on ``parent`` goes: at the parent link's end (its point farthest from its own
    joint; for a fixed link, its farthest point from ``away_from``), moved ``segment`` away from
    ``away_from`` (the object's centre) while it would stack on an existing joint."""
    pts = link_points(model, parent)
    taken = [j.get("origin", [0, 0, 0]) for j in model.get("joints", [])]
    own = [j.get("origin", [0, 0, 0]) for j in model.get("joints", []) if j["child"] == parent]
    ref = np.asarray(own[0], float) if own else np.asarray(away_from, float)
    if len(pts):
        far = np.linalg.norm(pts - ref, axis=1)
        end = pts[first_minimum(-far, 1e-9 * float(far.max()))]  # the first of equally far points
    else:  # a link with nothing on it yet: beside the object
        end = np.asarray(away_from, float) + np.array([0.0, -2.0 * segment, 0.0])
    direction = end - np.asarray(away_from, float)
    if np.linalg.norm(direction) < 1e-12 * max(segment, 1e-300):
        direction = np.array([0.0, -1.0, 0.0])
    if model.get("planar"):
        direction[2] = 0.0
    return free_origin(end, taken, segment, direction)


# ------------------------------------------------------------------------------------------ contacts
def in_plane(position, normal=None):
    """``position`` with z = 0 and ``normal`` projected on the x-y plane (None if it has no in-plane part)."""
    p = np.array(position, dtype=float)
    p[2] = 0.0
    if normal is None:
        return p, None
    n = np.array(normal, dtype=float)
    n[2] = 0.0
    size = float(np.linalg.norm(n))
    if size <= 1e-6 * max(float(np.linalg.norm(normal)), 1e-300):
        return p, None
    return p, n / size


def contact_placement(position, normal, contact_model: str, planar: bool):
    """``(position, normal)`` of a new contact of ``contact_model`` (a planar model's: in z = 0 with an
    in-plane normal); :class:`EditRefused` when the contact model is unknown or the normal has no in-plane part."""
    if contact_model not in CONTACT_MODELS:
        raise EditRefused(f"unknown contact model {contact_model!r}")
    if planar:  # a planar contact lies in z = 0 with an in-plane normal
        position, normal = in_plane(position, normal)
        if normal is None:
            raise EditRefused("a planar model's contacts need an in-plane normal: touch the object's rim, "
                              "not its top or bottom face")
    return position, normal


def contact_entry(name: str, link: str, position, normal, contact_model: str = "hard_finger",
                  friction: float = DEFAULT_FRICTION, torsional_friction: Optional[float] = None,
                  compliance: Optional[dict] = None) -> dict:
    """A contact as the model file lists it (its compliance: :data:`DEFAULT_COMPLIANCE` unless given)."""
    entry = {"name": name, "link": link, "position": [float(x) for x in position],
             "normal": [float(x) for x in normal], "model": contact_model,
             "compliance": dict(compliance or DEFAULT_COMPLIANCE), "friction": float(friction)}
    if torsional_friction is not None:
        entry["torsional_friction"] = float(torsional_friction)
    return entry


def new_contact_options(model: dict, defaults: dict) -> dict:
    """What a contact added on ``model`` carries (``defaults``: the Build tab's *New contacts* model,
    friction, torsional friction and compliance).  A robot model's new contact is like its other contacts:
    the friction, torsional friction and compliance of its last contact where it has them (what the
    contact model ``defaults["model"]`` uses); any other model's takes ``defaults``."""
    contacts = model.get("contacts") or []
    if not model.get("robot") or not contacts:
        return dict(defaults)
    last = contacts[-1]
    out = copy.deepcopy(defaults)
    if out.get("friction") and last.get("friction"):  # a model with friction, after one with friction
        out["friction"] = float(last["friction"])
    if "torsional_friction" in out and last.get("torsional_friction") is not None:
        out["torsional_friction"] = float(last["torsional_friction"])
    compliance = last.get("compliance") or {}
    for key in out.get("compliance", {}):
        if compliance.get(key):
            out["compliance"][key] = float(compliance[key])
    return out


def add_contact(model: dict, position, normal, link: str, contact_model: str = "hard_finger",
                name: Optional[str] = None, friction: float = DEFAULT_FRICTION,
                torsional_friction: Optional[float] = None, compliance: Optional[dict] = None) -> dict:
    """``model`` with a contact at ``position`` (inward ``normal``) on ``link`` (named ``c<k>`` unless given)."""
    position, normal = contact_placement(position, normal, contact_model, bool(model.get("planar")))
    out = copy.deepcopy(model)
    out.setdefault("contacts", []).append(contact_entry(name or free_name("c", contact_names(model)), link,
                                                        position, normal, contact_model, friction,
                                                        torsional_friction, compliance))
    return out


def update_item(model: dict, kind: str, name: str, /, **fields: Any) -> dict:
    """``model`` with fields of the contact or joint (``kind`` "contacts" or "joints") ``name`` changed; its
    vectors (a contact's position and normal, a joint's origin and axis) become lists of floats."""
    i = index_of(model, kind, name)
    out = copy.deepcopy(model)
    for k, v in fields.items():
        out[kind][i][k] = [float(x) for x in v] if k in VECTOR_FIELDS[kind] else v
    return out


def delete_item(model: dict, kind: str, name: str) -> dict:
    """``model`` without the contact, joint or link ``name`` (nothing else changes: see :func:`delete_joint`)."""
    i = index_of(model, kind, name)
    out = copy.deepcopy(model)
    out[kind].pop(i)
    return out


# -------------------------------------------------------------------------------- joints and links
def joint_entry(name: str, parent: str, child: str, origin, axis, type_: str = "revolute",
                stiffness: float = 100.0) -> dict:
    """A joint as the model file lists it."""
    return {"name": name, "type": type_, "axis": [float(x) for x in axis], "origin": [float(x) for x in origin],
            "parent": parent, "child": child, "stiffness": float(stiffness)}


def add_joint(model: dict, parent: str, child: str, origin, axis, type_: str = "revolute",
              stiffness: float = 100.0, name: Optional[str] = None) -> dict:
    """``model`` with a joint from ``parent`` to ``child`` (named ``j<k>`` unless given)."""
    out = copy.deepcopy(model)
    out.setdefault("joints", []).append(joint_entry(name or free_name("j", joint_names(model)), parent, child,
                                                    origin, axis, type_, stiffness))
    return out


def add_chained_joint(model: dict, parent: str, origin, axis, type_: str = "revolute", stiffness: float = 100.0,
                      name: Optional[str] = None, child: Optional[str] = None) -> dict:
    """``model`` with a joint from the existing link ``parent`` to a new link (``child``, default ``link<k>``)."""
    links = link_names(model)
    if parent not in links:
        raise EditRefused(f"Joint parent: no link named {parent!r}")
    if type_ not in ("revolute", "prismatic"):
        raise EditRefused(f"Joint type: revolute or prismatic, not {type_!r}")
    return add_joint(model, parent, child or free_name("link", links), origin, axis, type_, stiffness, name)


def delete_joint(model: dict, name: str) -> dict:
    """``model`` without joint ``name``, its child link merged into its parent link (contacts and joints move up)."""
    i = index_of(model, "joints", name)
    out = copy.deepcopy(model)
    joint = out["joints"].pop(i)
    for c in out.get("contacts", []):
        if c["link"] == joint["child"]:
            c["link"] = joint["parent"]
    for j in out["joints"]:
        if j["parent"] == joint["child"]:
            j["parent"] = joint["parent"]
    return out


def add_link(model: dict, name: str) -> dict:
    """``model`` with a fixed link ``name``."""
    out = copy.deepcopy(model)
    out.setdefault("links", []).append({"name": name, "fixed": True})
    return out


def rename_link(model: dict, old: str, new: str) -> dict:
    """``model`` with link ``old`` called ``new`` everywhere (the joint whose child it is, its contacts, the
    joints it carries, ``links``); ``model`` itself when the name does not change."""
    new = (new or "").strip()
    if not new:
        raise EditRefused("Joint child: a link needs a name")
    if new == old:
        return model
    if new in link_names(model):
        raise EditRefused(f"Joint child: a link named {new!r} exists already")
    out = copy.deepcopy(model)
    for j in out.get("joints", []):
        for key in ("parent", "child"):
            if j[key] == old:
                j[key] = new
    for c in out.get("contacts", []):
        if c["link"] == old:
            c["link"] = new
    for link in out.get("links", []):
        if link["name"] == old:
            link["name"] = new
    return out


def add_finger(model: dict, point, normal, joints: int, segment: float, base: str,
               contact: Optional[dict] = None, stiffness: float = 100.0) -> dict:
    """``model`` with a contact at ``point`` (inward ``normal``) on the tip of a new finger of ``joints``
    revolute joints mounted on ``base``, placed by :func:`finger_joints` (``segment`` apart, outside the
    object).  ``contact``: the new contact's model, friction, torsional_friction, compliance."""
    joints = int(joints)
    if not 1 <= joints <= 6:
        raise EditRefused("Joints per finger: 1 to 6")
    if not (np.isfinite(segment) and segment > 0):
        raise EditRefused("finger segment: a positive length")
    opts = dict(contact or {})
    cmodel = opts.get("model", "hard_finger")
    point, normal = contact_placement(point, normal, cmodel, bool(model.get("planar")))
    links = set(link_names(model))
    k = next(k for k in range(1, 100_000) if f"f{k}_1" not in links)
    origins, axis = finger_joints(point, normal, joints, segment, bool(model.get("planar")))
    out = copy.deepcopy(model)
    if base != "ground" and base not in [link["name"] for link in out.get("links", [])]:
        out.setdefault("links", []).append({"name": base, "fixed": True})
    taken, parent = joint_names(model), base
    for i, o in enumerate(origins):
        taken.append(free_name("j", taken))
        child = f"f{k}_{i + 1}"
        out.setdefault("joints", []).append(joint_entry(taken[-1], parent, child, o, axis, "revolute", stiffness))
        parent = child
    out.setdefault("contacts", []).append(contact_entry(
        free_name("c", contact_names(model)), parent, point, normal, cmodel, opts.get("friction", DEFAULT_FRICTION),
        opts.get("torsional_friction"), opts.get("compliance")))
    return out


def mark_edited(model: dict, loaded_as: str) -> dict:
    """``model`` once edited: a preset or an uploaded model (``loaded_as`` not "new") is "<name> (edited)" and
    its lesson says so (:func:`edited_name`, :func:`edited_lesson`); otherwise ``model`` itself."""
    if loaded_as == "new" or str(model.get("name", "")).endswith(EDITED):
        return model
    name = model.get("name") or "untitled"
    out = copy.deepcopy(model)
    out["name"] = edited_name(name)
    out["lesson"] = edited_lesson(name, model.get("lesson"))
    return out


def repose_robot(model: dict, values: dict[str, float]) -> dict:
    """A robot model with its URDF joints ``values`` (joint name -> angle in rad, or metres for a
    prismatic joint) merged into ``robot.configuration``, each contact carried with its link (the
    engine's :func:`~grasp_explorer.engine.robot.repose`) and the object left where it is; the rest of
    the document as it was.  EditRefused for a model without a robot, a value that is not a finite
    number, an unknown or fixed joint (the engine's message)."""
    from grasp_explorer.engine import Model, ModelError
    from grasp_explorer.engine.errors import error_text
    from grasp_explorer.engine.robot import repose

    if not isinstance(model.get("robot"), dict):
        raise EditRefused("this model has no robot section (no URDF joints to pose)")
    clean: dict[str, float] = {}
    for name, v in values.items():
        v = float(v)
        if not np.isfinite(v):
            raise EditRefused(f"joint '{name}': the value must be a finite number, not {v}")
        clean[str(name)] = v
    try:
        moved = repose(Model.model_validate(model), clean)
    except (ModelError, ValueError) as exc:
        raise EditRefused(error_text(exc) if isinstance(exc, ModelError) else str(exc)) from None
    out = copy.deepcopy(model)
    out["robot"]["configuration"] = {**out["robot"].get("configuration", {}), **clean}
    for c, m in zip(out.get("contacts") or [], moved.contacts or []):
        c["position"], c["normal"] = [float(x) for x in m.position], [float(x) for x in m.normal]
    return out
