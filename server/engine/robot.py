"""A model's ``robot`` section turned into the model's links and joints (README "Robots").

The URDF (:mod:`.urdf`) is posed at ``robot.configuration`` with its root at ``robot.base``; then

* every link welded to another by a fixed joint or a held joint (``robot.fixed``, or a moving joint not
  actuated) is merged into it: a *body*, named after its link nearest the root;
* each actuated revolute/continuous/prismatic joint becomes a model joint between two bodies, with its
  **world axis and a point on it at this configuration** (Bicchi 1993 eq. 6's ``z_j``, ``o_j``) and the
  stiffness ``robot.stiffness`` gives it (``C_q = diag(1/k)``);
* a URDF ``<mimic>`` joint becomes a model joint with ``mimic`` (no servo): the Jacobian's column of its
  source is the sum of both columns, the second times the multiplier (``J = J_all A``, ``A`` the
  actuation matrix: :func:`~grasp_explorer.engine.system.actuation_matrix`);
* a floating base adds six joints ``base_x, base_y, base_z`` (prismatic) and ``base_rx, base_ry,
  base_rz`` (revolute about the base position) between ``ground`` and the root body.

Contacts name URDF links and are stored in the world at the configuration, so the expanded model is an
ordinary version-1 model (:func:`expand_robot`), and every function of the engine works on it.  URDF
lengths are metres, scaled to ``units.length`` (m, cm or mm).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, Optional

import numpy as np
from pydantic import ValidationError

from .errors import ModelError
from .model import Model
from .presets import models_dir
from .urdf import RobotTree, bodies, joint_values, link_transforms, parse_cached, posed_tree, read_urdf

#: URDF metres in the model's length units.
LENGTH_SCALE = {"m": 1.0, "cm": 100.0, "mm": 1000.0}

FLOATING_JOINTS = ("base_x", "base_y", "base_z", "base_rx", "base_ry", "base_rz")


@dataclass(frozen=True)
class PosedRobot:
    """A robot section resolved: its URDF ``tree``, each URDF link's world pose ``poses`` (4x4, model
    units), each link's ``body``, the ``actuated`` URDF joints (J's columns, in order), the ``held``
    ones, the ``scale`` from metres to the model's length unit, the ``expanded`` model and warnings."""

    tree: RobotTree
    poses: dict[str, np.ndarray]
    body: dict[str, str]
    actuated: list[str]
    held: list[str]
    scale: float
    expanded: Model
    warnings: list[str]


def quaternion_matrix(wxyz) -> np.ndarray:
    """Rotation matrix of the quaternion ``(w, x, y, z)`` (normalised first)."""
    w, x, y, z = np.asarray(wxyz, float) / np.linalg.norm(np.asarray(wxyz, float))
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def robots_folder() -> Path:
    """Where shipped robots' files live: ``models/robots`` (``robot.urdf`` paths are relative to ``models/``)."""
    return models_dir() / "robots"


def urdf_file(relative: str) -> tuple[Path, Path]:
    """The URDF file ``robot.urdf`` names (relative to ``models/``) and the robot's folder (its first
    folder under ``models/robots``, which its meshes must lie in).  ModelError if it is not a file there.
    A path found is remembered (resolving it costs more than posing a hand); one that has gone since
    fails at :func:`~.urdf.read_urdf`'s ``stat``."""
    base = models_dir()
    key = (str(base), relative)
    hit = _URDF_FILES.get(key)
    if hit is not None:
        return hit
    found = _find_urdf_file(base, relative)
    if len(_URDF_FILES) < 256:
        _URDF_FILES[key] = found
    return found


_URDF_FILES: dict[tuple[str, str], tuple[Path, Path]] = {}


def _find_urdf_file(base: Path, relative: str) -> tuple[Path, Path]:
    path = (base / relative)
    parts = Path(relative).parts
    if len(parts) < 3 or parts[0] != "robots":
        raise ModelError.single(("robot", "urdf"), f"{relative!r}: a shipped robot's URDF is "
                                                  "'robots/<folder>/.../<name>.urdf' (see GET /api/robots)")
    folder = base / parts[0] / parts[1]
    real = path.resolve()
    if folder.resolve() not in real.parents or not real.is_file():
        raise ModelError.single(("robot", "urdf"), f"no URDF {relative!r} in models/ (see GET /api/robots)")
    return real, folder.resolve()


def robot_tree(model: Model) -> RobotTree:
    """The parsed URDF of ``model.robot`` (a shipped file, or the inline ``urdf_xml``), cached."""
    robot = model.robot
    if robot.urdf is not None:
        path, folder = urdf_file(robot.urdf)
        return read_urdf(path, folder)
    try:
        return parse_cached(robot.urdf_xml)
    except ModelError as exc:  # the problem is in the text given, robot.urdf_xml (robot.urdf is absent)
        raise ModelError({**e, "loc": ("robot", "urdf_xml", *e["loc"][2:])} if tuple(e["loc"][:2]) == ("robot", "urdf")
                         else e for e in exc.errors) from None


def base_transform(model: Model) -> np.ndarray:
    """The root link's pose in the model's frame (4x4, model length units)."""
    T = np.eye(4)
    T[:3, :3] = quaternion_matrix(model.robot.base.wxyz)
    T[:3, 3] = model.robot.base.position
    return T


def _check_names(model: Model, tree: RobotTree) -> list[dict]:
    robot = model.robot
    errors = []
    moving = {j.name for j in tree.moving_joints}
    known = ", ".join(sorted(moving)) or "none"
    for name in robot.configuration:
        if name not in tree.joint_index:
            errors.append({"loc": ("robot", "configuration", name), "msg": f"unknown joint '{name}' (moving joints: {known})"})
        elif name not in moving:
            errors.append({"loc": ("robot", "configuration", name), "msg": f"joint '{name}' is fixed in the URDF"})
        elif tree.joint(name).mimic is not None:
            errors.append({"loc": ("robot", "configuration", name),
                           "msg": f"joint '{name}' mimics '{tree.joint(name).mimic[0]}': set that one"})
    for key, names in (("actuated", robot.actuated or []), ("fixed", robot.fixed),
                       ("stiffness.joints", list(robot.stiffness.joints))):
        for name in names:
            if name not in moving:
                what = "fixed in the URDF" if name in tree.joint_index else "unknown"
                errors.append({"loc": ("robot", *key.split("."), name), "msg": f"joint '{name}' is {what} (moving joints: {known})"})
    return errors


def _actuated(model: Model, tree: RobotTree) -> tuple[list[str], list[str], dict[str, str]]:
    """(actuated, held, mimic followers -> the actuated joint they follow, or '' if held)."""
    robot = model.robot
    chosen = set(robot.actuated) if robot.actuated is not None else None
    fixed = set(robot.fixed)
    actuated, held = [], []
    for j in tree.moving_joints:
        if j.mimic is not None:
            continue
        if j.name in fixed or (chosen is not None and j.name not in chosen):
            held.append(j.name)
        else:
            actuated.append(j.name)
    follow: dict[str, str] = {}
    for j in tree.moving_joints:
        if j.mimic is None:
            continue
        src = j.mimic[0]
        while tree.joint(src).mimic is not None:
            src = tree.joint(src).mimic[0]
        if j.name in fixed:
            raise ModelError.single(("robot", "fixed"), f"joint '{j.name}' mimics '{src}': fix '{src}' instead")
        if chosen is not None and j.name in chosen:
            raise ModelError.single(("robot", "actuated"), f"joint '{j.name}' mimics '{src}': it has no servo of its own")
        if src in held:
            held.append(j.name)
        else:
            follow[j.name] = src
    return actuated, held, follow


def _multiplier(tree: RobotTree, name: str, scale: float) -> float:
    """How far the mimic joint ``name`` moves per unit of the servoed joint it follows, in the model's
    units: the URDF's multipliers' product, a prismatic joint's metres counted as ``scale`` model lengths
    (a revolute joint following a prismatic one turns ``m / scale`` rad per model length)."""
    m, follower = 1.0, tree.joint(name)
    while tree.joint(name).mimic is not None:
        src, mult, _ = tree.joint(name).mimic
        m *= mult
        name = src
    unit = {True: 1.0, False: scale}  # by ``revolute``: rad, or model lengths per metre
    return m * unit[follower.revolute] / unit[tree.joint(name).revolute]


def _floating_joints(model: Model, root_body: str, origin: np.ndarray) -> list[dict]:
    k = model.robot.base.stiffness
    out, parent = [], "ground"
    axes = np.eye(3)
    for i, name in enumerate(FLOATING_JOINTS):
        child = root_body if i == 5 else f"{name}::frame"
        out.append({"name": name, "type": "prismatic" if i < 3 else "revolute", "axis": axes[i % 3].tolist(),
                    "origin": origin.tolist(), "parent": parent, "child": child,
                    "stiffness": k.translation if i < 3 else k.rotation})
        parent = child
    return out


def _limit_warnings(tree: RobotTree, configuration: Mapping[str, float]) -> list[str]:
    out = []
    for j in tree.moving_joints:
        if j.mimic is not None or (j.lower is None and j.upper is None):
            continue
        v = float(configuration.get(j.name, 0.0))
        span = max(abs(j.upper or 0.0), abs(j.lower or 0.0), 1.0)
        if (j.lower is not None and v < j.lower - 1e-9 * span) or (j.upper is not None and v > j.upper + 1e-9 * span):
            out.append(f"robot: joint '{j.name}' at {v:g} is outside its limits [{j.lower:g}, {j.upper:g}] "
                       "(reported, not enforced)")
    return out


def _expansion_error(model: Model, data: Mapping[str, Any], exc: ValidationError) -> ModelError:
    """What the posed URDF gave that no model may contain (a name over 64 characters, a coordinate over
    the format's bound), at the robot's source field, naming the URDF joint or the contact."""
    source = ("robot", "urdf" if model.robot.urdf is not None else "urdf_xml")
    problems = []
    for e in exc.errors():
        loc = tuple(e["loc"])
        where = ""
        if loc[:1] in (("joints",), ("links",)) and len(loc) > 1 and isinstance(loc[1], int):
            name = str(data[loc[0]][loc[1]].get("name", ""))
            what = "joint" if loc[0] == "joints" else "link"
            where = f"{what} '{name[:64]}{'…' if len(name) > 64 else ''}', {'.'.join(map(str, loc[2:]))}: "
        elif loc[:1] == ("contacts",) and len(loc) > 1:
            where = f"contacts[{loc[1]}].{'.'.join(map(str, loc[2:]))} (the link's body): "
        problems.append({"loc": source, "msg": f"the posed robot is no valid model: {where}{e['msg']}"})
    return ModelError(problems)


def pose_robot(model: Model) -> PosedRobot:
    """Resolve ``model.robot``: parse (cached) and pose its URDF, merge welded links into bodies, and
    build the expanded version-1 model (joints with their world axes and origins at the configuration,
    Bicchi eq. 6; contacts' links replaced by their bodies).  ModelError naming the field for an
    unknown joint or link, a unit the URDF cannot be scaled to, a contact on a link of no body."""
    if model.robot is None:
        raise ModelError.single(("robot",), "the model has no robot section")
    length = model.units.length
    if length not in LENGTH_SCALE:
        raise ModelError.single(("units", "length"), f"a model with a robot measures lengths in "
                                                     f"{', '.join(LENGTH_SCALE)} (URDF metres are scaled), not {length!r}")
    scale = LENGTH_SCALE[length]
    tree = robot_tree(model)
    errors = _check_names(model, tree)
    for i, c in enumerate(model.contacts or []):
        if c.link not in tree.links:
            errors.append({"loc": ("contacts", i, "link"),
                           "msg": f"unknown link '{c.link}' of robot '{tree.name}' (links: {', '.join(tree.links[:40])}"
                                  + (", …" if len(tree.links) > 40 else "") + ")"})
    if errors:
        raise ModelError(errors)
    actuated, held, follow = _actuated(model, tree)
    body = bodies(tree, held)
    configuration = dict(model.robot.configuration)
    poses, frames = posed_tree(tree, configuration, base_transform(model), scale)
    root_body = body[tree.root]
    joints: list[dict] = []
    if model.robot.base.floating:
        joints += _floating_joints(model, root_body, poses[tree.root][:3, 3])
    stiff = model.robot.stiffness
    for j in tree.moving_joints:
        if j.name in held:
            continue
        axis, origin = frames[j.name]
        entry = {"name": j.name, "type": "revolute" if j.revolute else "prismatic", "axis": axis.tolist(),
                 "origin": origin.tolist(), "parent": body[j.parent], "child": body[j.child]}
        if j.name in follow:
            entry["mimic"] = {"joint": follow[j.name], "multiplier": _multiplier(tree, j.name, scale)}
        else:
            entry["stiffness"] = stiff.joints.get(j.name, stiff.default)
        joints.append(entry)
    links = [{"name": root_body, "fixed": not model.robot.base.floating}] if root_body != "ground" else []
    data = model.model_dump(exclude_none=True)
    data.pop("robot")
    data["links"], data["joints"] = links, joints
    for c in data.get("contacts", []):
        c["link"] = body[c["link"]]
    try:
        expanded = Model.model_validate(data)
    except ValidationError as exc:  # a URDF name or length the model format cannot hold
        raise _expansion_error(model, data, exc) from None
    warnings = _limit_warnings(tree, configuration)
    return PosedRobot(tree, poses, body, actuated, held, scale, expanded, warnings)


def expand_robot(model: Model) -> Model:
    """The version-1 model a robot model stands for (:func:`pose_robot`'s ``expanded``)."""
    return pose_robot(model).expanded


def repose(model: Model, configuration: Mapping[str, float]) -> Model:
    """The model at another configuration: the robot's joints set to ``configuration`` (a partial
    mapping, merged into the present one) and every contact carried with its link (its position and
    normal moved by the link's change of pose), the object left where it is."""
    before = pose_robot(model)
    data = model.model_dump(exclude_none=True)
    data["robot"]["configuration"] = {**data["robot"].get("configuration", {}), **{k: float(v) for k, v in configuration.items()}}
    try:
        moved = Model.model_validate(data)
    except ValidationError as exc:  # a configuration value that is NaN, infinite or too large
        raise ModelError.from_pydantic(exc) from None
    tree = before.tree
    errors = _check_names(moved, tree)
    if errors:
        raise ModelError(errors)
    after = link_transforms(tree, moved.robot.configuration, base_transform(moved), before.scale)
    old_q, new_q = joint_values(tree, model.robot.configuration), joint_values(tree, moved.robot.configuration)
    changed = {name for name in new_q if new_q[name] != old_q[name]}
    for c in data.get("contacts", []):
        if not any(j.name in changed for j in tree.chain(c["link"])):
            continue  # its link did not move: the stored numbers stay exactly as they are
        D = after[c["link"]] @ np.linalg.inv(before.poses[c["link"]])
        c["position"] = (D[:3, :3] @ np.asarray(c["position"], float) + D[:3, 3]).tolist()
        c["normal"] = (D[:3, :3] @ np.asarray(c["normal"], float)).tolist()
    return Model.model_validate(data)


def robot_pose_report(model: Model) -> dict[str, Any]:
    """What ``POST /api/robots/pose`` answers: each URDF link's world frame (``position``, ``wxyz``), each
    contact's ``name``, ``link``, world ``position`` and unit ``normal``, ``joints`` (the actuated URDF
    joints in the order of J's columns), the held joints and each link's body."""
    from .urdf import rotation_wxyz

    posed = pose_robot(model)
    links = {name: {"position": T[:3, 3].tolist(), "wxyz": rotation_wxyz(T[:3, :3]), "body": posed.body[name]}
             for name, T in posed.poses.items()}
    contacts = []
    for c in model.contacts or []:
        n = np.asarray(c.normal, float)
        contacts.append({"name": c.name, "link": c.link, "body": posed.body[c.link], "position": list(c.position),
                         "normal": (n / np.linalg.norm(n)).tolist()})
    columns = (list(FLOATING_JOINTS) if model.robot.base.floating else []) + posed.actuated
    return {"robot": posed.tree.name, "units": {"length": model.units.length}, "links": links, "contacts": contacts,
            "joints": columns, "held": posed.held, "warnings": posed.warnings}


def robot_summary(tree: RobotTree) -> dict[str, Any]:
    """A URDF tree for ``GET /api/robots`` and ``grasp-explorer robot``: its root, links (with their
    parent joint and whether they have a visual), joints (type, parent, child, axis, limits, mimic)."""
    visual_links = {v.link for v in tree.visuals}
    joints = []
    for j in tree.joints:
        entry = {"name": j.name, "type": j.type, "parent": j.parent, "child": j.child, "axis": j.axis.tolist()}
        if j.moving:
            entry["limits"] = [j.lower, j.upper] if (j.lower is not None or j.upper is not None) else None
        if j.mimic is not None:
            entry["mimic"] = {"joint": j.mimic[0], "multiplier": j.mimic[1], "offset": j.mimic[2]}
        joints.append(entry)
    parent = {j.child: j.name for j in tree.joints}
    return {"name": tree.name, "root": tree.root,
            "links": [{"name": l, "parent_joint": parent.get(l), "visual": l in visual_links} for l in tree.links],
            "joints": joints,
            "actuated": [j.name for j in tree.moving_joints if j.mimic is None]}


def shipped_robots() -> list[dict[str, Any]]:
    """The robots in ``models/robots``: for each URDF, its ``urdf`` path (relative to ``models/``), the
    licence file of its folder and :func:`robot_summary`."""
    base = models_dir()
    out = []
    root = robots_folder()
    if not root.is_dir():
        return out
    for path in sorted(root.glob("*/**/*.urdf")):
        rel = path.relative_to(base).as_posix()
        folder = root / path.relative_to(root).parts[0]
        tree = read_urdf(path, folder)
        licence = next((p.relative_to(base).as_posix() for p in (folder / "LICENSE", root / "LICENSE") if p.is_file()), None)
        out.append({"urdf": rel, "license": licence, **robot_summary(tree)})
    return out
