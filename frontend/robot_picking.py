"""Where a click on a robot model puts a contact (the Build tab, README "Build a grasp"): pure geometry.

A robot model's links are its URDF's (:func:`grasp_explorer.engine.robot.pose_robot`: each link's world
pose in model units, its visuals in the link frame in metres).  Here

* :func:`link_meshes` — each link's visual geometry (mesh files read with trimesh once, cached by path;
  boxes, spheres and cylinders built) in the link's frame, in model units;
* :func:`link_distances` and :func:`nearest_link` — which link's posed geometry is nearest a point (a
  click on the object: the contact goes on that link), ties within :data:`TIE` of the robot's size
  going to the link first in the URDF's order of links;
* :func:`pick_link` — where a ray (a click on a link's mesh) first meets that link's posed geometry;
* :func:`nearest_object_point` — the object's surface point nearest a point and the inward normal there
  (a click on a link: the contact goes on the object where it is nearest the click).

numpy and trimesh only, no viser: each rule is tested on its own (tests/test_robot_picking.py).
"""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import numpy as np
import trimesh

from grasp_explorer.engine.linalg import first_minimum
from grasp_explorer.engine.model import Model
from grasp_explorer.engine.robot import PosedRobot, pose_robot
from grasp_explorer.engine.urdf import UrdfVisual

from .geometry import pick_surface

#: Two links are equally near a point when their distances differ by less than this fraction of the
#: robot's size (the diagonal of its posed geometry's bounds): the link first in the URDF's order wins.
TIE = 1e-6
#: Two faces of the object are equally near a point when their distances differ by less than this
#: fraction of the object's size: the first face (the mesh's order) gives the point, all of them the normal.
FACE_TIE = 1e-9

_FILES: dict[str, Optional[trimesh.Trimesh]] = {}
_VISUALS: dict[tuple, Optional[trimesh.Trimesh]] = {}
_LINKS: dict[tuple, dict[str, trimesh.Trimesh]] = {}


def load_mesh(path: Path) -> Optional[trimesh.Trimesh]:
    """The mesh file at ``path`` (URDF units: metres), read with trimesh once; None if it cannot be read."""
    key = str(path)
    if key not in _FILES:
        try:
            mesh = trimesh.load(key, force="mesh")
            ok = isinstance(mesh, trimesh.Trimesh) and len(mesh.faces) > 0
        except Exception:  # noqa: BLE001 - an unreadable mesh is left out of the picking, never a crash
            ok = False
        if len(_FILES) > 256:
            _FILES.clear()
        _FILES[key] = mesh if ok else None
    return _FILES[key]


def _visual_key(visual: UrdfVisual, scale: float) -> tuple:
    return (visual.kind, str(visual.path), visual.size, visual.scale, np.asarray(visual.T_origin, float).tobytes(),
            float(scale))


def visual_mesh(visual: UrdfVisual, scale: float) -> Optional[trimesh.Trimesh]:
    """A link's ``<visual>`` in the link's frame, in model units (``scale``: model units per metre), or
    None (a mesh that cannot be read, a primitive of no size)."""
    key = _visual_key(visual, scale)
    if key in _VISUALS:
        return _VISUALS[key]
    mesh: Optional[trimesh.Trimesh] = None
    size = tuple(float(x) for x in visual.size)
    if visual.kind == "mesh" and visual.path is not None:
        raw = load_mesh(visual.path)
        if raw is not None:
            mesh = raw.copy().apply_transform(np.diag([*(float(x) for x in visual.scale), 1.0]))
    elif visual.kind == "box" and len(size) == 3 and min(size) > 0:
        mesh = trimesh.creation.box(extents=size)
    elif visual.kind == "sphere" and size and size[0] > 0:
        mesh = trimesh.creation.icosphere(subdivisions=2, radius=size[0])
    elif visual.kind == "cylinder" and len(size) == 2 and min(size) > 0:
        mesh = trimesh.creation.cylinder(radius=size[0], height=size[1], sections=32)
    if mesh is not None:
        mesh.apply_transform(visual.T_origin)
        mesh.apply_scale(float(scale))
    if len(_VISUALS) > 1024:
        _VISUALS.clear()
    _VISUALS[key] = mesh
    return mesh


def link_meshes(posed: PosedRobot) -> dict[str, trimesh.Trimesh]:
    """Each link with visual geometry: its visuals as one mesh in the link's frame, in model units (links
    in the URDF's order; a link without a visual, or whose meshes cannot be read, is left out).  Cached
    by the visuals and the scale (the meshes are shared: copy one before changing it)."""
    key = tuple(_visual_key(v, posed.scale) + (v.link,) for v in posed.tree.visuals)
    if key in _LINKS:
        return _LINKS[key]
    parts: dict[str, list[trimesh.Trimesh]] = {}
    for v in posed.tree.visuals:
        mesh = visual_mesh(v, posed.scale)
        if mesh is not None:
            parts.setdefault(v.link, []).append(mesh)
    out = {link: (parts[link][0] if len(parts[link]) == 1 else trimesh.util.concatenate(parts[link]))
           for link in posed.tree.links if link in parts}
    if len(_LINKS) > 16:
        _LINKS.clear()
    _LINKS[key] = out
    return out


def posed_link_meshes(posed: PosedRobot) -> dict[str, trimesh.Trimesh]:
    """Each link's geometry (:func:`link_meshes`) posed in the world (model units): new meshes."""
    return {link: mesh.copy().apply_transform(posed.poses[link]) for link, mesh in link_meshes(posed).items()}


def _to_link(posed: PosedRobot, link: str, point: np.ndarray) -> np.ndarray:
    T = posed.poses[link]
    return T[:3, :3].T @ (np.asarray(point, float) - T[:3, 3])


def robot_size(posed: PosedRobot) -> float:
    """The diagonal of the bounds of the robot's posed geometry (of its link origins if it has none)."""
    corners = [posed.poses[link][:3, 3] for link in posed.tree.links]
    for link, mesh in link_meshes(posed).items():
        T = posed.poses[link]
        box = trimesh.bounds.corners(mesh.bounds)
        corners += list(box @ T[:3, :3].T + T[:3, 3])
    pts = np.asarray(corners, float)
    return float(np.linalg.norm(np.ptp(pts, axis=0))) or 1.0


def _mesh_distance(mesh: trimesh.Trimesh, point: np.ndarray) -> float:
    """The distance from ``point`` to ``mesh``'s surface (every face's nearest point)."""
    closest = trimesh.triangles.closest_point(mesh.triangles, np.broadcast_to(point, (len(mesh.faces), 3)))
    return float(np.linalg.norm(closest - point, axis=1).min())


def _box_distance(bounds: np.ndarray, point: np.ndarray) -> float:
    """The distance from ``point`` to the box ``bounds`` (0 inside): no point of what it bounds is nearer."""
    return float(np.linalg.norm(np.maximum(np.maximum(bounds[0] - point, point - bounds[1]), 0.0)))


def link_distances(posed: PosedRobot, point, below: float = np.inf) -> dict[str, float]:
    """The distance from ``point`` (world, model units) to each link's posed geometry, links in the URDF's
    order (when no link has geometry: to each link's frame origin).  A link whose bounding box is farther
    than ``below`` is given that box's distance instead (it is farther than ``below`` anyway)."""
    p = np.asarray(point, float)
    meshes = link_meshes(posed)
    if not meshes:
        return {link: float(np.linalg.norm(p - posed.poses[link][:3, 3])) for link in posed.tree.links}
    out = {}
    for link, mesh in meshes.items():
        local = _to_link(posed, link, p)
        box = _box_distance(mesh.bounds, local)
        out[link] = box if box > below else _mesh_distance(mesh, local)
    return out


def nearest_link(posed: PosedRobot, point) -> str:
    """The URDF link whose posed geometry is nearest ``point`` (world, model units): of the links within
    ``TIE × robot size`` of the least distance, the first in the URDF's order of links.  (Links are
    measured nearest bounding box first; one whose box is farther than the best distance so far plus
    the tolerance cannot win or tie, and is not measured.)"""
    p = np.asarray(point, float)
    if p.shape != (3,) or not np.all(np.isfinite(p)):
        raise ValueError("a point is three finite numbers")
    tol = TIE * robot_size(posed)
    meshes = link_meshes(posed)
    if not meshes:
        distances = link_distances(posed, p)
    else:
        local = {link: _to_link(posed, link, p) for link in meshes}
        boxes = {link: _box_distance(mesh.bounds, local[link]) for link, mesh in meshes.items()}
        distances, best = {}, np.inf
        for link in sorted(meshes, key=lambda n: boxes[n]):  # a stable sort: URDF order among equal boxes
            if boxes[link] > best + tol:
                break
            distances[link] = _mesh_distance(meshes[link], local[link])
            best = min(best, distances[link])
        distances = {link: distances[link] for link in meshes if link in distances}  # the URDF's order again
    names = list(distances)
    return names[first_minimum(np.array([distances[n] for n in names]), tol)]


def pick_link(posed: PosedRobot, link: str, origin, direction) -> Optional[np.ndarray]:
    """Where the ray from ``origin`` along ``direction`` (world, model units) first meets ``link``'s posed
    geometry, or None (no hit, no geometry)."""
    mesh = link_meshes(posed).get(link)
    if mesh is None:
        return None
    R = posed.poses[link][:3, :3]
    hit = pick_surface(mesh, _to_link(posed, link, origin), R.T @ np.asarray(direction, float))
    if hit is None:
        return None
    return R @ hit[0] + posed.poses[link][:3, 3]


def link_ray_point(posed: PosedRobot, link: str, origin, direction) -> np.ndarray:
    """Where a click's ray (world, model units) touches ``link``: its first hit on the link's posed geometry
    (:func:`pick_link`), else (the link drawn elsewhere, e.g. moved by an animation; no geometry) the
    ray's point nearest the centre of the link's posed geometry (its frame origin without geometry)."""
    hit = pick_link(posed, link, origin, direction)
    if hit is not None:
        return hit
    T = posed.poses[link]
    mesh = link_meshes(posed).get(link)
    centre = T[:3, :3] @ mesh.bounds.mean(axis=0) + T[:3, 3] if mesh is not None else T[:3, 3]
    o, d = np.asarray(origin, float), np.asarray(direction, float)
    d = d / np.linalg.norm(d)
    return o + max(float((centre - o) @ d), 0.0) * d


def nearest_object_point(mesh: trimesh.Trimesh, point) -> tuple[np.ndarray, np.ndarray]:
    """The point of ``mesh`` (the object, :func:`~grasp_explorer.frontend.geometry.shape_mesh`) nearest
    ``point``, and the unit inward normal there (into the object, as a contact's normal points).

    Every face's nearest point is computed (``trimesh.triangles.closest_point``, what
    ``trimesh.proximity.closest_point`` does for its candidate faces); of the faces within
    ``FACE_TIE × size`` of the least distance, the first (the mesh's order) gives the point, and the
    normal is the mean of the distinct inward normals of those that share it (an edge, a vertex: between
    its faces, however they are cut into triangles), so no rounding decides either."""
    p = np.asarray(point, float)
    if p.shape != (3,) or not np.all(np.isfinite(p)):
        raise ValueError("a point is three finite numbers")
    closest = trimesh.triangles.closest_point(mesh.triangles, np.broadcast_to(p, (len(mesh.faces), 3)))
    distance = np.linalg.norm(closest - p, axis=1)
    tol = FACE_TIE * max(float(mesh.scale), float(distance.min()), 1e-300)
    k = first_minimum(distance, tol)
    same = (distance <= distance.min() + tol) & (np.linalg.norm(closest - closest[k], axis=1) <= tol)
    distinct: list[np.ndarray] = []
    for n in -np.asarray(mesh.face_normals, float)[same]:
        if all(n @ m < 1.0 - 1e-9 for m in distinct):  # a face's plane counted once (two triangles of a box face)
            distinct.append(n)
    inward = np.sum(distinct, axis=0)
    size = float(np.linalg.norm(inward))
    normal = inward / size if size > 1e-6 else -np.asarray(mesh.face_normals[k], float)
    return closest[k].copy(), normal


def pose_document(model: dict) -> PosedRobot:
    """A robot model document's posed robot (:func:`~grasp_explorer.engine.robot.pose_robot`): ModelError
    or a pydantic ValidationError for a document that is not a valid robot model."""
    return pose_robot(Model.model_validate(model))
