"""A robot model's visual meshes: each URDF link's ``<visual>`` elements (mesh files read with trimesh,
boxes, spheres and cylinders) in the URDF's colours, hung under the frame of the link's *body* (the
expanded model's link, :attr:`~grasp_explorer.engine.robot.PosedRobot.body`) so that every pose of the
mechanism (the Animate tab's swing, the Dynamics tab's motions and transients, a follower's replay)
moves them with it; and the same meshes, translucent, for the set-point ghost.

The scene graph (display units; every body frame is the identity at rest):

* ``/world/links/<body>/robot/<link>``: a frame per URDF link with visuals on a moving body, at the
  link's rest pose; its visuals are ``…/<link>/visual<i>`` (vertices in the link's frame, so that a
  configuration edit moves the frame and sends no vertices again);
* ``/world/robot/<link>``: the same for a link of a fixed body (a palm, a torso);
* ``/world/ghost/<body>/robot/<link>/visual<i>``: the set-point ghost's.

A mesh file is read once (cached by its path and ``<mesh scale>``); URDF metres become the model's
length unit by :attr:`~grasp_explorer.engine.robot.PosedRobot.scale`, then display units by ``k``.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Optional

import numpy as np
import trimesh

from ..geometry import cached_mesh, quaternions, shaded
from .nodes import NodeSet, digest, set_pose
from .style import COLORS, SceneStyle

LOG = logging.getLogger("grasp_explorer.explorer")

#: A visual without a URDF colour.
DEFAULT_RGB = (175, 178, 185)
#: Below this alpha a visual is drawn translucent.
OPAQUE_ALPHA = 0.99


@dataclass(frozen=True)
class DrawnVisual:
    """One visual as drawn: its URDF ``link`` and index ``n`` among the link's visuals, its vertices in
    the link's frame (model units) and faces, its colour and opacity, the corners ``lo``, ``hi`` of its
    box in the link's frame and a ``token`` (a fingerprint of all that)."""

    link: str
    n: int
    vertices: np.ndarray
    faces: np.ndarray
    color: tuple[int, int, int]
    opacity: Optional[float]
    lo: np.ndarray
    hi: np.ndarray
    token: bytes


#: The visuals of recent robots (a tree is parsed once and cached: the same object for every edit).
_PREPARED: dict[tuple[int, float], tuple[Any, list[DrawnVisual]]] = {}


def prepared_visuals(tree: Any, to_model: float, lookup: Optional[Callable[[str], Any]] = None) -> list[DrawnVisual]:
    """Every drawable visual of ``tree`` in its link's frame, in model units (``to_model`` per metre),
    made once per tree and scale (a configuration edit reuses them).  ``lookup`` gives an uploaded robot's
    meshes by their URDF file name (its visuals have no file: the upload is held in memory)."""
    key = (id(tree), float(to_model), id(lookup) if lookup is not None else 0)
    hit = _PREPARED.get(key)
    if hit is not None and hit[0] is tree:
        return hit[1]
    out: list[DrawnVisual] = []
    count: dict[str, int] = {}
    for v in tree.visuals:
        mesh = visual_mesh(v) if lookup is None or v.kind != "mesh" or v.path is not None else uploaded_mesh(v, lookup)
        if mesh is None:
            continue
        T = np.asarray(v.T_origin, float)
        verts = to_model * (np.asarray(mesh.vertices, float) @ T[:3, :3].T + T[:3, 3])
        faces = np.asarray(mesh.faces, np.uint32)
        n = count[v.link] = count.get(v.link, -1) + 1
        color, opacity = visual_color(v.rgba)
        out.append(DrawnVisual(v.link, n, verts, faces, color, opacity, verts.min(0), verts.max(0),
                               digest((verts, faces, color, opacity))))
    if len(_PREPARED) >= 8:
        _PREPARED.clear()
    _PREPARED[key] = (tree, out)  # the tree is kept with its visuals, so that its id stays its own
    return out


def _read_mesh(path: Path, scale: tuple[float, float, float]) -> trimesh.Trimesh:
    mesh = trimesh.load(str(path), force="mesh")
    if not isinstance(mesh, trimesh.Trimesh) or not len(mesh.faces):
        raise ValueError(f"{path.name}: no triangles")
    mesh = trimesh.Trimesh(np.asarray(mesh.vertices, float) * np.asarray(scale, float), np.asarray(mesh.faces),
                           process=False)
    return shaded(mesh)


def uploaded_mesh(visual: Any, lookup: Callable[[str], Any]) -> Optional[trimesh.Trimesh]:
    """An uploaded robot's mesh of ``visual`` (``lookup`` by its URDF file name), ``<mesh scale>`` applied and
    split at sharp edges; None when the upload does not hold it."""
    raw = lookup(visual.filename)
    if raw is None or not len(getattr(raw, "faces", ())):
        return None
    return cached_mesh(("urdf-upload", id(raw), tuple(visual.scale)),
                       lambda: shaded(trimesh.Trimesh(np.asarray(raw.vertices, float) * np.asarray(visual.scale, float),
                                                      np.asarray(raw.faces), process=False)))


def visual_mesh(visual: Any) -> Optional[trimesh.Trimesh]:
    """A URDF visual's triangles in its own frame (metres, ``<mesh scale>`` applied; split at sharp edges
    so that flat faces shade flat); None for a mesh that is not there or cannot be read."""
    kind, size = visual.kind, visual.size
    if kind == "mesh":
        if visual.path is None:
            return None
        path = Path(visual.path)
        try:
            stamp = path.stat().st_mtime_ns
            return cached_mesh(("urdf-mesh", str(path), stamp, tuple(visual.scale)),
                               lambda: _read_mesh(path, tuple(visual.scale)))
        except (OSError, ValueError, ImportError) as exc:  # a broken file: the link keeps its sticks
            LOG.warning("robot mesh %s not drawn: %s", visual.filename, exc)
            return None
    if kind == "box":
        return cached_mesh(("urdf-box", size), lambda: trimesh.creation.box(extents=size))
    if kind == "sphere":
        return cached_mesh(("urdf-sphere", size), lambda: trimesh.creation.icosphere(subdivisions=2, radius=size[0]))
    if kind == "cylinder":
        return cached_mesh(("urdf-cylinder", size),
                           lambda: shaded(trimesh.creation.cylinder(radius=size[0], height=size[1], sections=24)))
    return None


def visual_color(rgba: Optional[tuple]) -> tuple[tuple[int, int, int], Optional[float]]:
    """A URDF colour (RGBA in 0..1, or None) as the scene's RGB and opacity (None: opaque)."""
    if rgba is None:
        return DEFAULT_RGB, None
    rgb = tuple(int(round(255 * float(c))) for c in rgba[:3])
    alpha = float(rgba[3]) if len(rgba) > 3 else 1.0
    return rgb, (max(alpha, 0.15) if alpha < OPAQUE_ALPHA else None)  # type: ignore[return-value]


class RobotMeshes:
    """The visual meshes of the robot of the model drawn (nothing for a model without one)."""

    def __init__(self, nodes: NodeSet, style: SceneStyle) -> None:
        self.nodes, self.style = nodes, style
        self.posed: Optional[Any] = None
        self.visuals: list[DrawnVisual] = []
        #: Each URDF link's frame node name, and once drawn its handle, by link.
        self.link_nodes: dict[str, str] = {}
        self.frames: dict[str, Any] = {}
        #: The bodies that have meshes (their sticks are not drawn).
        self.bodies: set[str] = set()
        self._framed: list[int] = []
        self._display: dict[tuple[bytes, float], np.ndarray] = {}  # vertices in display units, by (token, k)
        #: Called with (URDF link, pointer event) when a link's mesh is clicked (the Build tab's
        #: contact on a link); None: the meshes take no clicks.
        self.on_click: Optional[Callable[[str, Any], None]] = None

    def measure(self, posed: Optional[Any], moving: set[str], contact_links: set[str],
                lookup: Optional[Callable[[str], Any]] = None) -> None:
        """The robot of this drawing (``posed``, a PosedRobot, or None): which visuals are drawn, and
        which of them the camera frames (those of a moving body or of a link that holds a contact);
        ``lookup``: an uploaded robot's meshes by file name (:func:`prepared_visuals`)."""
        self.posed, self.visuals, self.bodies, self._framed, self.link_nodes = posed, [], set(), [], {}
        if posed is None:
            return
        self.visuals = prepared_visuals(posed.tree, float(posed.scale), lookup)
        for i, v in enumerate(self.visuals):
            body = self.body_of(v.link)
            self.bodies.add(body)
            if v.link not in self.link_nodes:
                self.link_nodes[v.link] = (f"/world/links/{body}/robot/{v.link}" if body in moving
                                           else f"/world/robot/{v.link}")
            if body in moving or v.link in contact_links:
                self._framed.append(i)

    def body_of(self, link: str) -> str:
        """The body (the expanded model's link) a URDF link belongs to."""
        return self.posed.body.get(link, link)

    def node(self, v: DrawnVisual) -> str:
        """The mesh node of a visual: a child of its link's frame."""
        return f"{self.link_nodes[v.link]}/visual{v.n}"

    def points(self, k: float = 1.0) -> np.ndarray:
        """The world corners of the framed visuals' boxes at rest (times ``k``): what the camera keeps in view."""
        if self.posed is None or not self._framed:
            return np.zeros((0, 3))
        bits = np.array([[b >> a & 1 for a in range(3)] for b in range(8)], bool)
        out = []
        for i in self._framed:
            v = self.visuals[i]
            corners = np.where(bits, v.hi, v.lo)
            T = self.posed.poses[v.link]
            out.append(corners @ T[:3, :3].T + T[:3, 3])
        return k * np.vstack(out)

    def _vertices(self, v: DrawnVisual, k: float) -> np.ndarray:
        key = (v.token, float(k))
        verts = self._display.get(key)
        if verts is None:
            if len(self._display) > 4 * max(len(self.visuals), 16):
                self._display.clear()
            verts = self._display[key] = (k * v.vertices).astype(np.float32)
        return verts

    def draw(self, k: float) -> None:
        """Every visual, under its link's frame posed where the configuration puts the link."""
        self.frames = {}
        if self.posed is None:
            return
        links = list(self.link_nodes)
        if links:
            T = np.array([self.posed.poses[link] for link in links])
            wxyz = quaternions(T[:, :3, :3]).tolist()
            for link, p, q in zip(links, (k * T[:, :3, 3]).tolist(), wxyz):
                h = self.frames[link] = self.nodes.add("frame", self.link_nodes[link], show_axes=False)
                set_pose(h, p, q)
        for v in self.visuals:
            name = self.node(v)
            h = self.nodes.add_keyed("mesh_simple", name, (v.token, float(k)), self._vertices(v, k), v.faces,
                                     color=v.color, opacity=v.opacity)
            if self.on_click is not None and name in self.nodes.fresh:  # a kept node keeps its callback
                h.on_click(lambda event, link=v.link: self.on_click(link, event))

    def draw_ghost(self, body: str, frame: str, k: float) -> bool:
        """The visuals of ``body`` under the ghost's frame ``frame``, translucent; False if it has none."""
        if self.posed is None or body not in self.bodies:
            return False
        for v in self.visuals:
            if self.body_of(v.link) != body:
                continue
            T = self.posed.poses[v.link]
            verts = k * (v.vertices @ T[:3, :3].T + T[:3, 3])
            self.nodes.add("mesh_simple", f"{frame}/robot/{v.link}/visual{v.n}", verts.astype(np.float32), v.faces,
                           color=COLORS["ghost"], opacity=self.style.ghost_opacity)
        return True
