"""URDF robots: the kinematic tree read from a URDF file (with ``yourdfpy``) and posed in numpy.

A URDF is parsed once (strict XML, no DTD or entities, no network), checked as a tree (every joint's
parent and child links exist, each link has at most one parent joint, one root, no cycle, mimic joints
name existing joints) and kept as a :class:`RobotTree`: per joint its type, parent and child link, its
fixed transform ``T_origin`` (parent link frame to joint frame), its unit axis in the joint frame,
its limits and its ``<mimic>``; per link its visuals (mesh files resolved inside the robot's folder).
:func:`link_transforms` is the forward kinematics used everywhere else (the pose of every link in the
world for a configuration): ``T_child = T_parent · T_origin · M(q)`` with ``M`` a rotation about the
axis (revolute, continuous) or a translation along it (prismatic), the URDF's own definition.

Mesh paths (``package://pkg/a/b.stl``, relative or ``file://`` names) are resolved against the robot's
folder only (:func:`resolve_mesh`): never outside it, never over the network.  Lengths are metres, as
in every URDF; :mod:`.robot` scales them to the model's length unit.
"""

from __future__ import annotations

import io
import os
import threading
from collections import OrderedDict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping, Optional, Sequence

import numpy as np

from .errors import ModelError

#: The URDF joint types that move (continuous counts as revolute) and those held rigid.
MOVING_TYPES = ("revolute", "continuous", "prismatic")
#: Bounds on a URDF: its text, its links and joints, and the meshes it may name.
MAX_URDF_BYTES = 2_000_000
MAX_URDF_LINKS = 400
MAX_URDF_JOINTS = 400
#: Mesh files a URDF may reference (trimesh reads them; DAE needs pycollada, shipped with yourdfpy).
MESH_SUFFIXES = (".stl", ".obj", ".ply", ".glb", ".gltf", ".dae", ".off")


@dataclass(frozen=True)
class UrdfJoint:
    """One ``<joint>``: ``T_origin`` (4x4, parent link frame to joint frame), unit ``axis`` in the joint
    frame, limits (None where the URDF gives none) and its mimic ``(joint, multiplier, offset)``."""

    name: str
    type: str
    parent: str
    child: str
    T_origin: np.ndarray
    axis: np.ndarray
    lower: Optional[float] = None
    upper: Optional[float] = None
    mimic: Optional[tuple[str, float, float]] = None

    @property
    def moving(self) -> bool:
        """Revolute, continuous or prismatic (a joint with a degree of freedom along its axis)."""
        return self.type in MOVING_TYPES

    @property
    def revolute(self) -> bool:
        return self.type in ("revolute", "continuous")


@dataclass(frozen=True)
class UrdfVisual:
    """A ``<visual>`` of a link: a mesh file (resolved path, or None when the robot has no folder) or a
    primitive (``box`` sizes, ``sphere``/``cylinder`` radius and length), its pose in the link frame,
    its scale and its colour (RGBA in 0..1, None if the URDF gives none)."""

    link: str
    kind: str  # "mesh", "box", "sphere", "cylinder"
    T_origin: np.ndarray
    filename: Optional[str] = None
    path: Optional[Path] = None
    scale: tuple[float, float, float] = (1.0, 1.0, 1.0)
    size: tuple[float, ...] = ()
    rgba: Optional[tuple[float, float, float, float]] = None


@dataclass(frozen=True)
class RobotTree:
    """A URDF's kinematic tree, checked; ``joints`` in topological order (parents first)."""

    name: str
    root: str
    links: tuple[str, ...]
    joints: tuple[UrdfJoint, ...]
    visuals: tuple[UrdfVisual, ...] = ()
    folder: Optional[Path] = None
    joint_index: dict = field(default_factory=dict, repr=False, compare=False)
    parent_joint: dict = field(default_factory=dict, repr=False, compare=False)
    #: Per length scale, what posing needs that does not depend on the configuration (:func:`_plan`);
    #: under "moving", the moving joints.
    plans: dict = field(default_factory=dict, repr=False, compare=False)

    def joint(self, name: str) -> UrdfJoint:
        return self.joints[self.joint_index[name]]

    @property
    def moving_joints(self) -> list[UrdfJoint]:
        """The joints with a degree of freedom (revolute, continuous, prismatic), in tree order."""
        found = self.plans.get("moving")
        if found is None:
            found = self.plans["moving"] = tuple(j for j in self.joints if j.moving)
        return list(found)

    def chain(self, link: str) -> list[UrdfJoint]:
        """The joints from the root to ``link`` (root first)."""
        out = []
        while link in self.parent_joint:
            j = self.joints[self.parent_joint[link]]
            out.append(j)
            link = j.parent
        return out[::-1]


def _problem(element: str, msg: str) -> ModelError:
    return ModelError.single(("robot", "urdf"), f"{element}: {msg}" if element else msg)


def _strict_xml(data: bytes):
    """Parse ``data`` as XML strictly: refused when malformed, when it has a DTD (entities could expand
    or reach files) and when it is too large."""
    from lxml import etree

    if len(data) > MAX_URDF_BYTES:
        raise _problem("", f"the URDF is {len(data):,} bytes (at most {MAX_URDF_BYTES:,})")
    head = data[:4096].lower()
    if b"<!doctype" in head or b"<!entity" in data.lower():
        raise _problem("", "a URDF with a DTD or entities (<!DOCTYPE, <!ENTITY) is not accepted")
    parser = etree.XMLParser(resolve_entities=False, no_network=True, load_dtd=False, huge_tree=False,
                             remove_blank_text=True)
    try:
        root = etree.fromstring(data, parser=parser)
    except etree.XMLSyntaxError as exc:
        text = str(getattr(exc, "msg", None) or exc)
        line = getattr(exc, "lineno", None)
        text = str(exc.msg if hasattr(exc, "msg") else exc)
        raise _problem("", f"malformed XML: {text}"
                           + (f" (line {line})" if line and f"line {line}" not in text else "")) from None
    if not isinstance(root.tag, str) or root.tag != "robot":
        raise _problem("", f"the root element is <{root.tag}>, not <robot>")
    return root


def _names(root, tag: str) -> list[str]:
    """The ``name`` of every ``<tag>`` child of the root: each present and given once."""
    seen: list[str] = []
    for el in root.findall(tag):
        name = el.get("name")
        if not name:
            raise _problem(f"<{tag}>", f"a {tag} without a name")
        if name in seen:
            raise _problem(f"{tag} '{name}'", "defined twice")
        seen.append(name)
    return seen


def _check_elements(root) -> None:
    """What yourdfpy would accept silently: joints without a parent/child/type, names missing or repeated."""
    seen_links = set(_names(root, "link"))
    seen_joints = _names(root, "joint")
    for el in root.findall("joint"):
        name = el.get("name")
        kind = el.get("type")
        if kind not in MOVING_TYPES + ("fixed", "floating", "planar"):
            raise _problem(f"joint '{name}'", f"unknown type {kind!r} (revolute, continuous, prismatic or fixed)")
        if kind in ("floating", "planar"):
            raise _problem(f"joint '{name}'", f"a {kind} joint is not supported (model a floating base with "
                                              "robot.base.floating)")
        for tag in ("parent", "child"):
            sub = el.find(tag)
            if sub is None or not sub.get("link"):
                raise _problem(f"joint '{name}'", f"no <{tag} link=...>")
            if sub.get("link") not in seen_links:  # every link is in it: the links were read first
                raise _problem(f"joint '{name}'", f"unknown {tag} link '{sub.get('link')}'")
    if len(seen_links) > MAX_URDF_LINKS:
        raise _problem("", f"{len(seen_links)} links (at most {MAX_URDF_LINKS})")
    if len(seen_joints) > MAX_URDF_JOINTS:
        raise _problem("", f"{len(seen_joints)} joints (at most {MAX_URDF_JOINTS})")


def resolve_mesh(filename: str, folder: Optional[Path], urdf_dir: Optional[Path] = None, *,
                 real_folder: Optional[Path] = None) -> Optional[Path]:
    """The file a URDF mesh name means, inside ``folder`` only (None when it is not there).

    ``package://pkg/a/b.stl`` and ``file://...`` lose their scheme (and the package name); the rest is
    tried relative to the URDF's own folder and then, dropping leading components one at a time
    (``robots/x/meshes/b.stl``, ``x/meshes/b.stl``, ``meshes/b.stl``), relative to ``folder``.  A
    candidate counts only if its real path (symbolic links followed) lies inside ``folder``
    (``real_folder``: that real path of ``folder`` when the caller has it already)."""
    if folder is None:
        return None
    name = filename.strip()
    for scheme in ("package://", "file://"):
        if name.startswith(scheme):
            name = name[len(scheme):]
            if scheme == "package://":
                name = name.split("/", 1)[1] if "/" in name else ""
            break
    if "://" in name or not name:
        return None
    parts = [p for p in name.replace("\\", "/").split("/") if p not in ("", ".")]
    if any(p == ".." for p in parts) and urdf_dir is None:
        return None
    base = real_folder if real_folder is not None else Path(os.path.realpath(folder))
    candidates = []
    if urdf_dir is not None and not name.startswith("/"):
        candidates.append(Path(urdf_dir) / "/".join(parts))
    candidates += [base / "/".join(parts[k:]) for k in range(len(parts))]
    for c in candidates:
        if not c.is_file():  # one stat; the realpath (a syscall per component) only for a file that is there
            continue
        real = Path(os.path.realpath(c))
        if (real == base or base in real.parents) and real.is_file():
            return real
    return None


def _rgba(visual, materials: Mapping[str, object]) -> Optional[tuple[float, float, float, float]]:
    mat = visual.material
    color = None
    if mat is not None:
        color = mat.color if mat.color is not None else None
        if color is None and mat.name in materials:
            color = materials[mat.name].color
    if color is None or color.rgba is None:
        return None
    return tuple(float(x) for x in np.clip(np.asarray(color.rgba, float).ravel()[:4], 0.0, 1.0))


def _visuals(urdf, folder: Optional[Path], urdf_dir: Optional[Path], check_meshes: bool) -> list[UrdfVisual]:
    materials = {m.name: m for m in urdf.robot.materials if m.name}
    real_folder = Path(os.path.realpath(folder)) if folder is not None else None
    out = []
    for link in urdf.robot.links:
        for v in link.visuals:
            g = v.geometry
            T = np.asarray(v.origin, float) if v.origin is not None else np.eye(4)
            rgba = _rgba(v, materials)
            if g is None:
                continue
            if g.mesh is not None:
                fname = g.mesh.filename or ""
                scale = g.mesh.scale
                s = (1.0, 1.0, 1.0) if scale is None else tuple(float(x) for x in np.broadcast_to(np.asarray(scale, float).ravel(), (3,)))
                if not np.all(np.isfinite(s)) or min(abs(x) for x in s) == 0:
                    raise _problem(f"link '{link.name}'", f"mesh {fname!r} has scale {s}")
                path = resolve_mesh(fname, folder, urdf_dir, real_folder=real_folder)
                if Path(fname).suffix.lower() not in MESH_SUFFIXES:
                    raise _problem(f"link '{link.name}'", f"mesh {fname!r}: not a mesh file ({', '.join(MESH_SUFFIXES)})")
                if check_meshes and folder is not None and path is None:
                    raise _problem(f"link '{link.name}'", f"mesh {fname!r} is not in the robot's folder")
                out.append(UrdfVisual(link.name, "mesh", T, fname, path, s, (), rgba))
            elif g.box is not None:
                out.append(UrdfVisual(link.name, "box", T, size=tuple(float(x) for x in g.box.size), rgba=rgba))
            elif g.sphere is not None:
                out.append(UrdfVisual(link.name, "sphere", T, size=(float(g.sphere.radius),), rgba=rgba))
            elif g.cylinder is not None:
                out.append(UrdfVisual(link.name, "cylinder", T, size=(float(g.cylinder.radius), float(g.cylinder.length)),
                                      rgba=rgba))
    return out


def _finite(element: str, what: str, value) -> np.ndarray:
    a = np.asarray(value, dtype=float)
    if not np.all(np.isfinite(a)):
        raise _problem(element, f"{what} is not finite")
    return a


def _tree(urdf, visuals: list[UrdfVisual], folder: Optional[Path]) -> RobotTree:
    robot = urdf.robot
    links = [l.name for l in robot.links]
    parent_joint: dict[str, int] = {}
    raw = []
    for j in robot.joints:
        el = f"joint '{j.name}'"
        if j.child in parent_joint:
            raise _problem(el, f"link '{j.child}' already has parent joint '{robot.joints[parent_joint[j.child]].name}'")
        if j.child == j.parent:
            raise _problem(el, f"link '{j.child}' is its own parent")
        parent_joint[j.child] = len(raw)
        T = _finite(el, "its origin", j.origin if j.origin is not None else np.eye(4))
        axis = _finite(el, "its axis", j.axis if j.axis is not None else [1.0, 0.0, 0.0]).ravel()
        norm = float(np.linalg.norm(axis))
        if j.type in MOVING_TYPES and norm < 1e-9:
            raise _problem(el, "its axis is zero")
        axis = axis / norm if norm > 0 else np.array([1.0, 0.0, 0.0])
        lo = hi = None
        if j.limit is not None and j.type in ("revolute", "prismatic"):
            lo = None if j.limit.lower is None else float(j.limit.lower)
            hi = None if j.limit.upper is None else float(j.limit.upper)
            for v in (lo, hi):
                if v is not None and not np.isfinite(v):
                    raise _problem(el, "its limits are not finite")
            if lo is not None and hi is not None and lo > hi:
                raise _problem(el, f"its lower limit {lo} is above its upper limit {hi}")
        mimic = None
        if j.mimic is not None:
            mult = float(j.mimic.multiplier if j.mimic.multiplier is not None else 1.0)
            off = float(j.mimic.offset if j.mimic.offset is not None else 0.0)
            if not (np.isfinite(mult) and np.isfinite(off)):
                raise _problem(el, "its mimic multiplier or offset is not finite")
            mimic = (str(j.mimic.joint), mult, off)
        raw.append(UrdfJoint(j.name, j.type, j.parent, j.child, T, axis, lo, hi, mimic))
    roots = [l for l in links if l not in parent_joint]
    if not roots:
        raise _problem("", "the joints form a cycle: every link has a parent joint")
    if len(roots) > 1:
        raise _problem("", f"{len(roots)} root links ({', '.join(roots[:5])}): a URDF is one tree, "
                           "joined to the rest by joints")
    # Topological order from the root, as close to the document's as it can be (a URDF listing each
    # chain parents first keeps its order, so J's columns follow the file); a joint never reached is
    # on a cycle.
    children: dict[str, list[int]] = {}
    for i, j in enumerate(raw):
        children.setdefault(j.parent, []).append(i)
    order: list[int] = []
    stack = list(reversed(children.get(roots[0], [])))
    while stack:  # depth first, siblings in document order: a chain stays together
        i = stack.pop()
        order.append(i)
        stack.extend(reversed(children.get(raw[i].child, [])))
    if len(order) != len(raw):
        lost = sorted({raw[i].name for i in range(len(raw))} - {raw[i].name for i in order})
        raise _problem(f"joint '{lost[0]}'", "is on a cycle of joints (its links never reach the root)")
    joints = tuple(raw[i] for i in order)
    index = {j.name: k for k, j in enumerate(joints)}
    for j in joints:
        if j.mimic is not None:
            if j.mimic[0] not in index:
                raise _problem(f"joint '{j.name}'", f"mimics unknown joint '{j.mimic[0]}'")
            if not j.moving or not joints[index[j.mimic[0]]].moving:
                raise _problem(f"joint '{j.name}'", "a mimic joint and the joint it mimics must both move")
            seen, k = {j.name}, j.mimic[0]
            while joints[index[k]].mimic is not None:
                if k in seen:
                    raise _problem(f"joint '{j.name}'", "its mimic joints form a cycle")
                seen.add(k)
                k = joints[index[k]].mimic[0]
    return RobotTree(robot.name or "robot", roots[0], tuple(links), joints, tuple(visuals), folder, index,
                     {j.child: k for k, j in enumerate(joints)})


def parse_urdf(xml: "str | bytes", folder: Optional[Path] = None, urdf_dir: Optional[Path] = None,
               check_meshes: bool = True) -> RobotTree:
    """Parse and check a URDF document; ``folder`` is the robot's folder (its mesh files must lie in it),
    ``urdf_dir`` the URDF file's own folder inside it.  :class:`ModelError` at ``robot.urdf`` naming the
    element for malformed XML, a DTD, an unknown link, a cycle, a missing mesh, a non-finite number."""
    import yourdfpy

    data = xml.encode("utf-8") if isinstance(xml, str) else bytes(xml)
    root = _strict_xml(data)
    _check_elements(root)
    try:
        urdf = yourdfpy.URDF.load(io.BytesIO(data), build_scene_graph=False, load_meshes=False,
                                  filename_handler=lambda name: name)
    except ModelError:
        raise
    except Exception as exc:  # yourdfpy raises ValueError/TypeError/IndexError on malformed attributes
        raise _problem("", f"not a URDF yourdfpy can read: {type(exc).__name__}: {exc}") from None
    return _tree(urdf, _visuals(urdf, folder, urdf_dir, check_meshes), folder)


_CACHE: "OrderedDict[tuple, RobotTree]" = OrderedDict()
_CACHE_LOCK = threading.Lock()
_CACHE_SIZE = 16


def read_urdf(path: Path, folder: Optional[Path] = None) -> RobotTree:
    """:func:`parse_urdf` of the file ``path`` (its meshes inside ``folder``, default the file's folder),
    cached by path, size and modification time (a URDF is parsed once per process)."""
    path = Path(path)
    try:
        st = path.stat()
    except OSError as exc:
        raise _problem("", f"cannot read {path.name!r}: {exc.strerror}") from None
    key = (os.path.abspath(path), st.st_size, st.st_mtime_ns, str(folder))  # abspath: no syscalls
    with _CACHE_LOCK:
        hit = _CACHE.get(key)
        if hit is not None:
            _CACHE.move_to_end(key)
            return hit
    if st.st_size > MAX_URDF_BYTES:
        raise _problem("", f"the URDF is {st.st_size:,} bytes (at most {MAX_URDF_BYTES:,})")
    tree = parse_urdf(path.read_bytes(), folder if folder is not None else path.parent, path.parent)
    with _CACHE_LOCK:
        _CACHE[key] = tree
        while len(_CACHE) > _CACHE_SIZE:
            _CACHE.popitem(last=False)
    return tree


def parse_cached(xml: str) -> RobotTree:
    """:func:`parse_urdf` of an inline document (no folder, so no meshes), cached by its text."""
    key = ("xml", hash(xml), len(xml))
    with _CACHE_LOCK:
        hit = _CACHE.get(key)
        if hit is not None:
            _CACHE.move_to_end(key)
            return hit
    tree = parse_urdf(xml, None, None, check_meshes=False)
    with _CACHE_LOCK:
        _CACHE[key] = tree
        while len(_CACHE) > _CACHE_SIZE:
            _CACHE.popitem(last=False)
    return tree


def _axis_angle(axis: np.ndarray, angle: float) -> np.ndarray:
    x, y, z = axis
    K = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    return np.eye(3) + np.sin(angle) * K + (1.0 - np.cos(angle)) * (K @ K)


def joint_values(tree: RobotTree, configuration: Mapping[str, float]) -> dict[str, float]:
    """Every moving joint's value: given ones, mimic joints from their source (``q = m q_s + offset``,
    URDF), 0 for the others."""
    values: dict[str, float] = {}

    def value(name: str) -> float:
        if name in values:
            return values[name]
        j = tree.joint(name)
        if j.mimic is not None:
            v = j.mimic[1] * value(j.mimic[0]) + j.mimic[2]
        else:
            v = float(configuration.get(name, 0.0))
        values[name] = v
        return v

    for j in tree.moving_joints:
        value(j.name)
    return values


def _plan(tree: RobotTree, scale: float) -> list[tuple]:
    """Per joint (tree order) what posing it needs apart from its value: the scaled origin and, for a
    revolute joint, ``K`` (its axis' cross-product matrix) and ``K K`` (:func:`_axis_angle`'s), cached
    on the tree per scale (the same numbers :func:`_axis_angle` and :func:`_scaled` compute)."""
    plan = tree.plans.get(scale)
    if plan is None:
        plan = []
        for j in tree.joints:
            K = KK = None
            if j.moving and j.revolute:
                x, y, z = j.axis
                K = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
                KK = K @ K
            plan.append((j, _scaled(j.T_origin, scale), K, KK))
        tree.plans[scale] = plan
    return plan


def posed_tree(tree: RobotTree, configuration: Mapping[str, float], base: Optional[np.ndarray] = None,
               scale: float = 1.0) -> tuple[dict[str, np.ndarray], dict[str, tuple[np.ndarray, np.ndarray]]]:
    """:func:`link_transforms` and :func:`joint_frames` in one pass (the joint frame ``T_parent T_origin``
    is the product both need): ``(poses, frames)``, the same numbers to the last bit."""
    values = joint_values(tree, configuration)
    T_base = np.eye(4) if base is None else np.asarray(base, float)
    poses = {tree.root: T_base}
    frames = {}
    eye3, eye4 = np.eye(3), np.eye(4)
    for j, origin, K, KK in _plan(tree, scale):
        T = poses[j.parent] @ origin
        if j.moving:
            frames[j.name] = (T[:3, :3] @ j.axis, T[:3, 3].copy())
            M = eye4.copy()
            v = values[j.name]
            if j.revolute:
                M[:3, :3] = eye3 + np.sin(v) * K + (1.0 - np.cos(v)) * KK
            else:
                M[:3, 3] = j.axis * v * scale
            T = T @ M
        poses[j.child] = T
    for link in tree.links:
        poses.setdefault(link, T_base)
    return poses, frames


def link_transforms(tree: RobotTree, configuration: Mapping[str, float],
                    base: Optional[np.ndarray] = None, scale: float = 1.0) -> dict[str, np.ndarray]:
    """World pose (4x4) of every link at ``configuration`` (joint values by name; mimic joints follow
    their source), the root at ``base`` (4x4, default identity); translations times ``scale``."""
    return posed_tree(tree, configuration, base, scale)[0]


def _scaled(T: np.ndarray, scale: float) -> np.ndarray:
    if scale == 1.0:
        return T
    S = T.copy()
    S[:3, 3] *= scale
    return S


def joint_frames(tree: RobotTree, poses: Mapping[str, np.ndarray], scale: float = 1.0) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Each moving joint's world axis (unit) and a point on it (its frame's origin), from the links'
    poses: the joint frame is ``T_parent · T_origin``, the axis is fixed in it."""
    out = {}
    for j in tree.joints:
        if not j.moving:
            continue
        T = poses[j.parent] @ _scaled(j.T_origin, scale)
        out[j.name] = (T[:3, :3] @ j.axis, T[:3, 3].copy())
    return out


def bodies(tree: RobotTree, rigid: Sequence[str]) -> dict[str, str]:
    """Each link's body: the link nearest the root it is welded to by fixed joints and by the joints
    named in ``rigid`` (held joints).  Bodies are named after that link."""
    held = set(rigid)
    body = {tree.root: tree.root}
    for j in tree.joints:  # topological order: the parent's body is known
        body[j.child] = body[j.parent] if (not j.moving or j.name in held) else j.child
    for link in tree.links:
        body.setdefault(link, link)
    return body


def rotation_wxyz(R: np.ndarray) -> list[float]:
    """The unit quaternion ``(w, x, y, z)`` of a rotation matrix, with ``w >= 0`` (Shepperd's branches)."""
    R = np.asarray(R, float)
    tr = R[0, 0] + R[1, 1] + R[2, 2]
    if tr > 0:
        s = 2.0 * np.sqrt(tr + 1.0)
        q = [0.25 * s, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s]
    else:
        i = int(np.argmax([R[0, 0], R[1, 1], R[2, 2]]))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * np.sqrt(max(1.0 + R[i, i] - R[j, j] - R[k, k], 0.0))
        q = [0.0, 0.0, 0.0, 0.0]
        q[0] = (R[k, j] - R[j, k]) / s
        q[1 + i] = 0.25 * s
        q[1 + j] = (R[j, i] + R[i, j]) / s
        q[1 + k] = (R[k, i] + R[i, k]) / s
    q = np.asarray(q)
    q = q / np.linalg.norm(q)
    return (q if q[0] >= 0 else -q).tolist()
