"""Geometry for the scene: the object's mesh, friction cones, forward kinematics, picking.

numpy and trimesh only.  ``shape_mesh`` turns a model's ``object.shape`` into a
trimesh; ``forward_kinematics`` moves every link by a joint displacement along
the joint tree (revolute: a rotation about the axis through the origin,
prismatic: a translation along the axis); ``pick_surface`` intersects a click
ray with the object and returns the point and the *inward* face normal.
"""

from __future__ import annotations

import functools
import re
from pathlib import Path
from typing import Optional

import numpy as np
import trimesh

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


def wxyz(R: np.ndarray) -> tuple[float, float, float, float]:
    """Quaternion (w, x, y, z) of a rotation matrix."""
    q = trimesh.transformations.quaternion_from_matrix(np.block([[R, np.zeros((3, 1))], [np.zeros((1, 3)), 1]]))
    return tuple(float(v) for v in q)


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
    k = int(np.argmin(np.where(hit, dist, np.inf)))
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
