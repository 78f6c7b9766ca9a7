"""Geometry for the scene: the object's mesh, friction cones, forward kinematics, picking.

numpy and trimesh only.  ``shape_mesh`` turns a model's ``object.shape`` into a
trimesh; ``forward_kinematics`` moves every link by a joint displacement along
the joint tree (revolute: a rotation about the axis through the origin,
prismatic: a translation along the axis); ``pick_surface`` intersects a click
ray with the object and returns the point and the *inward* face normal; ``quat`` and
``quaternions`` turn rotation matrices into the (w, x, y, z) quaternions a pose is sent as;
``capsules``, ``cylinder``, ``shaded`` and ``feature_edges`` are the mechanism's and the object's
meshes as the scene (:mod:`grasp_explorer.frontend.scene`) draws them.
"""

from __future__ import annotations

import functools
import hashlib
import math
import re
from pathlib import Path
from typing import Callable, Optional

import numpy as np
import trimesh

from grasp_explorer.engine.linalg import first_minimum
from grasp_explorer.presets import models_dir

MESH_NAME = re.compile(r"^[A-Za-z0-9_][A-Za-z0-9_.-]{0,63}\.(stl|obj|ply|glb)$")


def rotation(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rotation matrix about unit ``axis`` by ``angle`` (Rodrigues)."""
    x, y, z = axis
    k = np.array([[0, -z, y], [z, 0, -x], [-y, x, 0]])
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * (k @ k)


def rotation_vector(phi: np.ndarray) -> np.ndarray:
    """Rotation matrix of the rotation vector ``phi`` (a small object rotation Δφ)."""
    angle = float(np.linalg.norm(phi))
    return np.eye(3) if angle < 1e-15 else rotation(phi / angle, angle)


def quaternion_matrix(q) -> np.ndarray:
    """Rotation matrix of the unit quaternion ``q = (w, x, y, z)``."""
    return trimesh.transformations.quaternion_matrix(np.asarray(q, dtype=float))[:3, :3]


@functools.lru_cache(maxsize=8)
def mesh_files(folder: Path) -> dict[str, Path]:
    """The mesh files (.stl .obj .ply .glb) directly in ``folder``, by name, listed once.

    A model names its mesh; the name is looked up here, so no name a client sends
    is ever turned into a path.
    """
    if not folder.is_dir():
        return {}
    return {p.name: p for p in sorted(folder.iterdir()) if p.is_file() and MESH_NAME.match(p.name)}


def shape_mesh(obj: Optional[dict], fallback_points: np.ndarray, root: Optional[Path] = None) -> trimesh.Trimesh:
    """The object's mesh in the base frame (a convex hull of the contacts when no shape is given)."""
    shape = (obj or {}).get("shape")
    center = np.asarray((obj or {}).get("center", [0, 0, 0]), dtype=float)
    if shape is None:
        pts = np.asarray(fallback_points, dtype=float)
        if len(pts) < 4 or np.linalg.matrix_rank(pts - pts.mean(0)) < 3:
            # Too few or coplanar contacts for a hull: the sphere through the farthest one.
            center = pts.mean(0) if len(pts) else np.zeros(3)
            radius = float(np.linalg.norm(pts - center, axis=1).max()) if len(pts) else 1.0
            return trimesh.creation.icosphere(subdivisions=2, radius=radius or 1.0).apply_translation(center)
        return trimesh.convex.convex_hull(pts)
    kind = shape["type"]
    if kind == "box":
        mesh = trimesh.creation.box(extents=shape["size"])
    elif kind == "sphere":
        mesh = trimesh.creation.icosphere(subdivisions=3, radius=shape["radius"])
    elif kind == "cylinder":
        mesh = trimesh.creation.cylinder(radius=shape["radius"], height=shape["height"], sections=48)
        axis = np.asarray(shape.get("axis", [0, 0, 1]), dtype=float)
        axis /= np.linalg.norm(axis)
        T = trimesh.geometry.align_vectors([0, 0, 1], axis)
        mesh.apply_transform(T)
    elif kind == "convex_hull":
        return trimesh.convex.convex_hull(np.asarray(shape["points"], dtype=float))
    elif kind == "mesh":
        name = shape["file"]
        if not MESH_NAME.match(name):
            raise ValueError(f"object.shape.file: not a mesh file name: {name!r}")
        path = mesh_files(root or models_dir()).get(name)
        if path is None:  # only files listed from the folder are ever opened
            raise ValueError(f"object.shape.file: no mesh {name!r} in models/")
        mesh = trimesh.load(path, force="mesh")
        mesh.apply_scale(float(shape.get("scale", 1.0)))
    else:  # pragma: no cover - the schema allows no other type
        raise ValueError(f"unknown shape {kind!r}")
    return mesh.apply_translation(center)


def friction_cone(apex: np.ndarray, normal: np.ndarray, mu: float, height: float, sections: int = 24):
    """A cone with its apex at the contact, opening *out of* the object along ``-normal``.

    The contact force on the object must lie in the cone around ``+normal``;
    drawn outside the object (the side the finger pushes from), the cone shows
    the directions the finger's force may come from.  Returns ``(vertices, faces)``.
    """
    n = -np.asarray(normal, dtype=float)
    n = n / np.linalg.norm(n)
    radius = mu * height
    a = np.cross(n, [1.0, 0, 0] if abs(n[0]) < 0.9 else [0, 1.0, 0])
    a /= np.linalg.norm(a)
    b = np.cross(n, a)
    ang = np.linspace(0, 2 * np.pi, sections, endpoint=False)
    rim = apex + height * n + radius * (np.outer(np.cos(ang), a) + np.outer(np.sin(ang), b))
    vertices = np.vstack([apex, rim])
    faces = np.array([[0, 1 + k, 1 + (k + 1) % sections] for k in range(sections)])
    faces = np.vstack([faces, faces[:, ::-1]])  # both sides visible
    return vertices.astype(np.float32), faces.astype(np.uint32)


def pick_surface(mesh: trimesh.Trimesh, origin, direction):
    """First intersection of a ray with ``mesh``: ``(point, inward_normal)`` or ``None``.

    Möller–Trumbore over all faces at once (numpy; meshes here have at most a
    few thousand faces).
    """
    o = np.asarray(origin, dtype=float)
    d = np.asarray(direction, dtype=float)
    d = d / np.linalg.norm(d)
    tri = mesh.triangles
    v0, e1, e2 = tri[:, 0], tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
    p = np.cross(d, e2)
    det = np.einsum("ij,ij->i", e1, p)
    ok = np.abs(det) > 1e-12 * (np.linalg.norm(e1, axis=1) * np.linalg.norm(e2, axis=1) + 1e-300)
    inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
    s = o - v0
    u = np.einsum("ij,ij->i", s, p) * inv
    q = np.cross(s, e1)
    v = (q @ d) * inv
    dist = np.einsum("ij,ij->i", e2, q) * inv
    hit = ok & (u >= -1e-9) & (v >= -1e-9) & (u + v <= 1 + 1e-9) & (dist > 0)
    if not hit.any():
        return None
    # A ray through an edge or a vertex hits several faces at one distance: the first face (in the mesh's
    # order) among those within a rounding tolerance of the nearest decides the normal, not the rounding.
    near = np.where(hit, dist, np.inf)
    k = first_minimum(near, 1e-9 * max(float(near[hit].min()), float(np.abs(o).max(initial=0.0)), 1e-300))
    return o + dist[k] * d, -mesh.face_normals[k]


def link_frames(model: dict, dq: np.ndarray) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Forward kinematics: each link's displacement ``(R, p)`` (x -> R x + p) after joint motion ``dq``.

    Fixed links do not move; a joint's displacement composes with its parent link's.
    """
    joints = model.get("joints", [])
    moving = {j["child"] for j in joints}
    frames: dict[str, tuple[np.ndarray, np.ndarray]] = {"ground": (np.eye(3), np.zeros(3))}
    for link in model.get("links", []):
        if link["name"] not in moving:  # a fixed link (a listed link moved by a joint is not)
            frames.setdefault(link["name"], (np.eye(3), np.zeros(3)))
    pending = list(range(len(joints)))
    while pending:
        progressed = False
        for j in list(pending):
            joint = joints[j]
            if joint["parent"] not in frames:
                continue
            Rp, pp = frames[joint["parent"]]
            axis = np.asarray(joint["axis"], dtype=float)
            axis = axis / np.linalg.norm(axis)
            origin = Rp @ np.asarray(joint.get("origin", [0, 0, 0]), dtype=float) + pp
            axis_w = Rp @ axis
            if joint.get("type", "revolute") == "revolute":
                Rj = rotation(axis_w, float(dq[j]))
                frames[joint["child"]] = (Rj @ Rp, Rj @ (pp - origin) + origin)
            else:
                frames[joint["child"]] = (Rp, pp + float(dq[j]) * axis_w)
            pending.remove(j)
            progressed = True
        if not progressed:  # pragma: no cover - a validated model is a forest
            break
    return frames


class LinkKinematics:
    """:func:`link_frames` for one model, prepared once and batched over the joints (an animation's
    frames call it thirty times a second).

    A joint's child link is displaced by its parent's displacement composed with the joint's own
    motion about (or along) its axis at rest: ``D_child = D_parent ∘ L_j(Δq_j)``, which equals
    link_frames' rotation about the parent-displaced axis.  :meth:`frames` returns every row's
    ``(R, p)`` stacked; :attr:`row` gives each link's row (row 0, the identity, for the fixed links,
    the ground and any link no joint reaches)."""

    def __init__(self, model: dict) -> None:
        joints = model.get("joints", [])
        moving = {j["child"] for j in joints}
        row = {"ground": 0}
        for link in model.get("links", []):
            if link["name"] not in moving:
                row.setdefault(link["name"], 0)
        # The same sweep as link_frames (a link set twice keeps its last joint's entry): entries
        # (joint, parent entry, depth), entry 0 the identity.
        entries: list[tuple[int, int, int]] = [(-1, 0, 0)]
        pending = list(range(len(joints)))
        while pending:
            progressed = False
            for j in list(pending):
                parent = joints[j]["parent"]
                if parent not in row:
                    continue
                entries.append((j, row[parent], entries[row[parent]][2] + 1))
                row[joints[j]["child"]] = len(entries) - 1
                pending.remove(j)
                progressed = True
            if not progressed:
                break
        # Rows sorted by depth: each level is a slice and needs only rows of lower levels.
        by_depth = sorted(range(len(entries)), key=lambda e: entries[e][2])
        renumber = {e: r for r, e in enumerate(by_depth)}
        self.row = {link: renumber[e] for link, e in row.items()}
        self.size = len(entries)
        order = [entries[e][0] for e in by_depth[1:]]
        self._order = np.array(order, dtype=int)
        axes = np.array([joints[j]["axis"] for j in order], float).reshape(-1, 3)
        if len(axes):
            axes /= np.linalg.norm(axes, axis=1, keepdims=True)
        self._origin = np.array([joints[j].get("origin", [0, 0, 0]) for j in order], float).reshape(-1, 3)
        revolute = np.array([joints[j].get("type", "revolute") == "revolute" for j in order], bool)
        x, y, z = axes.T if len(axes) else (np.zeros(0),) * 3
        K = np.zeros((len(order), 3, 3))
        K[:, 0, 1], K[:, 0, 2], K[:, 1, 0], K[:, 1, 2], K[:, 2, 0], K[:, 2, 1] = -z, y, z, -x, -y, x
        self._K = K * revolute[:, None, None]
        self._K2 = self._K @ self._K
        self._slide = axes * (~revolute)[:, None]  # prismatic joints: displacement per unit Δq
        self._levels: list[tuple[slice, Optional[np.ndarray]]] = []  # (rows, their parents' rows or None: row 0)
        depth = [entries[e][2] for e in by_depth]
        for d in range(1, max(depth) + 1):
            rows = [r for r in range(self.size) if depth[r] == d]
            parents = [renumber[entries[by_depth[r]][1]] for r in rows]
            self._levels.append((slice(rows[0], rows[-1] + 1), np.array(parents) if any(parents) else None))

    def frames(self, dq: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(R, p)`` of every row after the joint motion ``dq``: shapes ``(size, 3, 3)`` and ``(size, 3)``."""
        R = np.empty((self.size, 3, 3))
        p = np.empty((self.size, 3))
        R[0], p[0] = _EYE3, 0.0
        if self.size == 1:
            return R, p
        th = np.asarray(dq, float)[self._order]
        Rl = _EYE3 + np.sin(th)[:, None, None] * self._K + (1.0 - np.cos(th))[:, None, None] * self._K2
        o = self._origin
        pl = o - (Rl @ o[:, :, None])[:, :, 0] + th[:, None] * self._slide  # about the axis through o
        for rows, par in self._levels:
            local = slice(rows.start - 1, rows.stop - 1)
            if par is None:  # children of the fixed links
                R[rows], p[rows] = Rl[local], pl[local]
            else:
                Rp = R[par]
                R[rows] = Rp @ Rl[local]
                p[rows] = (Rp @ pl[local][:, :, None])[:, :, 0] + p[par]
        return R, p

    def frames_many(self, dq: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`frames` of every row of ``dq`` (motions, q) at once: ``(motions, size, 3, 3)`` and
        ``(motions, size, 3)``."""
        dq = np.asarray(dq, float).reshape(len(dq), -1)
        n = len(dq)
        R = np.empty((n, self.size, 3, 3))
        p = np.empty((n, self.size, 3))
        R[:, 0], p[:, 0] = _EYE3, 0.0
        if self.size == 1:
            return R, p
        th = dq[:, self._order][:, :, None, None]
        Rl = _EYE3 + np.sin(th) * self._K + (1.0 - np.cos(th)) * self._K2
        o = self._origin
        pl = o - (Rl @ o[:, :, None])[..., 0] + th[..., 0] * self._slide
        for rows, par in self._levels:
            local = slice(rows.start - 1, rows.stop - 1)
            if par is None:
                R[:, rows], p[:, rows] = Rl[:, local], pl[:, local]
            else:
                Rp = R[:, par]
                R[:, rows] = Rp @ Rl[:, local]
                p[:, rows] = (Rp @ pl[:, local][..., None])[..., 0] + p[:, par]
        return R, p


_EYE3 = np.eye(3)


def quaternions(R: np.ndarray) -> np.ndarray:
    """Unit quaternions (w, x, y, z) of a stack of rotation matrices ``(n, 3, 3)``, as ``(n, 4)`` (the same
    branches, and so the same signs, as :func:`quat`)."""
    R = np.asarray(R, float)
    q = np.empty((len(R), 4))
    tr = R[:, 0, 0] + R[:, 1, 1] + R[:, 2, 2]
    if tr.min(initial=1.0) > 0:  # the usual case (rotations below 120°): one branch for all
        s = 2.0 * np.sqrt(tr + 1.0)
        q[:, 0] = 0.25 * s
        q[:, 1] = (R[:, 2, 1] - R[:, 1, 2]) / s
        q[:, 2] = (R[:, 0, 2] - R[:, 2, 0]) / s
        q[:, 3] = (R[:, 1, 0] - R[:, 0, 1]) / s
        return q
    for n, m in enumerate(R):
        q[n] = quat(m)
    return q


def quat(R: np.ndarray) -> tuple[float, float, float, float]:
    """Quaternion (w, x, y, z) of a rotation matrix (fast, for per-frame poses; :func:`quaternions`'
    branches, one matrix at a time)."""
    tr = R[0, 0] + R[1, 1] + R[2, 2]
    if tr > 0:
        s = 2.0 * np.sqrt(tr + 1.0)
        q = (0.25 * s, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s)
    elif R[0, 0] > R[1, 1] and R[0, 0] > R[2, 2]:
        s = 2.0 * np.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2])
        q = ((R[2, 1] - R[1, 2]) / s, 0.25 * s, (R[0, 1] + R[1, 0]) / s, (R[0, 2] + R[2, 0]) / s)
    elif R[1, 1] > R[2, 2]:
        s = 2.0 * np.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2])
        q = ((R[0, 2] - R[2, 0]) / s, (R[0, 1] + R[1, 0]) / s, 0.25 * s, (R[1, 2] + R[2, 1]) / s)
    else:
        s = 2.0 * np.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1])
        q = ((R[1, 0] - R[0, 1]) / s, (R[0, 2] + R[2, 0]) / s, (R[1, 2] + R[2, 1]) / s, 0.25 * s)
    return tuple(float(v) for v in q)


def rotation_quat(x: float, y: float, z: float) -> tuple[float, float, float, float]:
    """``quat(rotation_vector((x, y, z)))`` in plain floats: (cos θ/2, sin θ/2 · axis) for a rotation by θ
    below a right angle (an object's small motion), the matrix's quaternion beyond."""
    angle = math.sqrt(x * x + y * y + z * z)
    if angle < 1e-15:
        return 1.0, 0.0, 0.0, 0.0
    if angle > 0.5 * math.pi:
        return quat(rotation_vector(np.array([x, y, z])))
    s = math.sin(0.5 * angle) / angle
    return math.cos(0.5 * angle), s * x, s * y, s * z


def unit(v: np.ndarray) -> np.ndarray:
    """``v`` scaled to length 1 (a zero vector stays as it is)."""
    n = float(np.linalg.norm(v))
    return v / n if n > 1e-15 else v


def perpendicular(v: np.ndarray) -> np.ndarray:
    """A unit vector perpendicular to ``v``."""
    return unit(np.cross(v, [1.0, 0, 0] if abs(v[0]) < 0.9 else [0, 1.0, 0]))


# --- meshes of the mechanism (cached: an edit redraws the same links and joints) ---------------------

_MESHES: dict[tuple, trimesh.Trimesh] = {}


def cached_mesh(key: tuple, build: Callable[[], trimesh.Trimesh]) -> trimesh.Trimesh:
    """``build()``, remembered under ``key``."""
    mesh = _MESHES.get(key)
    if mesh is None:
        if len(_MESHES) > 512:
            _MESHES.clear()
        mesh = _MESHES[key] = build()
    return mesh


def capsules(segments: list[tuple[np.ndarray, np.ndarray]], radius: float) -> trimesh.Trimesh:
    """Solid capsules (a cylinder and two balls) along ``segments`` (cached)."""
    key = ("capsules", round(radius, 12), tuple(tuple(np.round(np.concatenate([a, b]), 12)) for a, b in segments))
    return cached_mesh(key, lambda: _build_capsules(segments, radius))


def cylinder(radius: float, a: np.ndarray, b: np.ndarray) -> trimesh.Trimesh:
    """A joint's cylinder from ``a`` to ``b`` (cached)."""
    key = ("cylinder", round(radius, 12), tuple(np.round(np.concatenate([a, b]), 12)))
    return cached_mesh(key, lambda: trimesh.creation.cylinder(radius=radius, segment=np.array([a, b]), sections=24))


def _build_capsules(segments: list[tuple[np.ndarray, np.ndarray]], radius: float) -> trimesh.Trimesh:
    parts = []
    for a, b in segments:
        if np.linalg.norm(b - a) > 1e-9:
            parts.append(trimesh.creation.cylinder(radius=radius, segment=np.array([a, b]), sections=20))
        for p in (a, b):
            parts.append(trimesh.creation.icosphere(subdivisions=1, radius=radius * 1.05).apply_translation(p))
    return trimesh.util.concatenate(parts)


#: Faces meeting at more than this are drawn apart (shading) and outlined (edges).
SHARP_ANGLE = np.radians(25)


def shaded(mesh: trimesh.Trimesh) -> trimesh.Trimesh:
    """``mesh`` with its vertices split where faces meet at more than 25°, so that each flat face is
    shaded as one and a curved surface stays smooth (cached)."""
    key = ("shaded", len(mesh.vertices), hashlib.blake2b(np.ascontiguousarray(mesh.vertices).tobytes()
                                                          + np.ascontiguousarray(mesh.faces).tobytes()).digest())
    try:
        return cached_mesh(key, lambda: trimesh.graph.smooth_shade(mesh, angle=SHARP_ANGLE, facet_minarea=None))
    except Exception:  # noqa: BLE001 - an odd mesh: drawn as it is
        return mesh


def feature_edges(mesh: trimesh.Trimesh) -> np.ndarray:
    """The mesh's sharp edges (adjacent faces at more than 25°), as segments (the mesh's units)."""
    try:
        sharp = mesh.face_adjacency_angles > SHARP_ANGLE
        return mesh.vertices[mesh.face_adjacency_edges[sharp]]
    except Exception:  # noqa: BLE001 - an odd mesh: no outline
        return np.zeros((0, 2, 3))
