"""The mechanism as drawn: the object, the moving links (solid bodies from their joints to their contacts
and child joints), the joints, the fixed links' blocks, the contacts with their friction cones, posing
them after a joint motion Δq and an object motion Δu, and the translucent set-point ghost.

Display units are :attr:`Mechanism.k` per model length unit, so that the model's bounding box is 2
across.  Each moving link is one frame (``/world/links/<link>``) with its body, joints and contacts as
children, so that a pose is one transform per link (forward kinematics, :class:`LinkKinematics`).
The contact-force operators :attr:`Mechanism.F` and :attr:`Mechanism.M` map t to each contact's force
and moment (the columns of the contact wrench, Bicchi 1993 eq. 1's H t̃ read per contact).
"""

from __future__ import annotations

from typing import Any, Callable, Optional

import numpy as np
import trimesh

from grasp_explorer.engine.contacts import component_direction, has_friction

from ..geometry import (LinkKinematics, capsules, cylinder, feature_edges, friction_cone, perpendicular, quaternions,
                        rotation_quat, shaded, shape_mesh, unit)
from .nodes import NodeSet, alive, hide, set_pose
from .robot import RobotMeshes
from .source import SceneSource
from .style import CHAIN_COLORS, COLORS, SceneStyle


#: An edit keeps the display scale while the model's size stays within this factor of the drawing's.
KEEP_SCALE = 2.0


class ContactView:
    """A contact as drawn: ``position`` is where it is now (display units); ``node`` its scene node
    (a child of its link's frame, so it moves with the link)."""

    def __init__(self, mechanism: "Mechanism", index: int, node: Any) -> None:
        self._mechanism, self._index, self.node = mechanism, index, node

    @property
    def position(self) -> np.ndarray:
        return np.array(self._mechanism.where[self._index])


class _PosePlan:
    """Per drawing, what a pose needs: the model's batched kinematics, each moving link's handle and
    row, and each contact's row, position and normal at rest (model units)."""

    def __init__(self, model: dict, system: Any, handles: "dict[str, Any]") -> None:
        self.model, self.system, self.handles = model, system, handles
        self.kinematics = LinkKinematics(model)
        row = self.kinematics.row
        self.links = [(h, row.get(link, 0)) for link, h in handles.items()]
        self.link_rows = np.array([r for _, r in self.links], dtype=int)
        geo = system.geometry
        self.contact_rows = np.array([row.get(link, 0) for link in geo.contact_links], dtype=int)
        self.contact_positions = np.asarray(geo.contact_positions, float).reshape(-1, 3)
        self.contact_normals = np.asarray(geo.contact_normals, float).reshape(-1, 3)


def drawn_model(source: SceneSource) -> dict:
    """The model the scene draws: the source's ``drawn_model`` (a robot model expanded into links and
    joints), else its document."""
    return getattr(source, "drawn_model", None) or source.model


def chain_colors(joints: list[dict]) -> dict[str, tuple[int, int, int]]:
    """Each moving link's colour: one per kinematic chain from a fixed link."""
    parent_joint = {j["child"]: i for i, j in enumerate(joints)}
    chain_of: dict[str, int] = {}
    roots: list[int] = []
    for i, j in enumerate(joints):
        link, root = j["child"], i
        seen = 0
        while joints[root]["parent"] in parent_joint and seen < len(joints):
            root = parent_joint[joints[root]["parent"]]
            seen += 1
        if root not in roots:
            roots.append(root)
        chain_of[link] = roots.index(root)
    return {link: CHAIN_COLORS[c % len(CHAIN_COLORS)] for link, c in chain_of.items()}


def force_operators(source: SceneSource, contacts: list[dict]) -> tuple[np.ndarray, np.ndarray]:
    """``(F, M)``, each (contacts, 3, t): column j of a contact's operator is the contact wrench of the unit
    vector e_j, the direction of component j if it is that contact's, else zero (one pass over the
    layout: O(t), not O(n t²)).  A draft (no decomposition) has no t: empty operators."""
    geo = source.system.geometry
    n = len(contacts)
    T = int(np.asarray(source.decomposition.E).shape[0]) if source.decomposition is not None else 0
    F, M = np.zeros((n, 3, T)), np.zeros((n, 3, T))
    index = {c["name"]: i for i, c in enumerate(contacts)}
    for j, entry in enumerate(source.system.layout[:T]):
        i = index.get(entry["contact"])
        if i is None:
            continue
        kind, d = component_direction(entry["component"], geo.contact_normals[i])
        (F if kind == "force" else M)[i, :, j] = d
    return F, M


class Mechanism:
    """The object, links, joints, fixed blocks and contacts of one model, drawn into ``nodes``."""

    def __init__(self, nodes: NodeSet, style: SceneStyle, guarded: Callable, on_object_click: Callable) -> None:
        self.nodes, self.style = nodes, style
        self.guarded, self.on_object_click = guarded, on_object_click
        self.mesh: Optional[trimesh.Trimesh] = None  # the object's trimesh (model units)
        self.k = 1.0
        self.obj_handle: Any = None
        #: The contacts' frames (their ``position`` is where the contact is drawn, display units).
        self.contact_handles: dict[str, ContactView] = {}
        self.link_handles: dict[str, Any] = {}
        self.ghost_handles: dict[str, Any] = {}
        self.cone_handles: dict[str, Any] = {}
        self.fixed_boxes: list[tuple[str, np.ndarray]] = []  # (fixed link, box centre in display units)
        self._plan: Optional[_PosePlan] = None
        self._measured = False  # a drawing has set the display scale
        #: A robot model's visual meshes (:mod:`.robot`).
        self.robot = RobotMeshes(nodes, style)

    # ---------------------------------------------------------------- static
    def measure(self, source: SceneSource, keep: bool = False) -> None:
        """The model's mesh, display scale, centre and thin direction, and which link each contact and
        joint belongs to, the chains' colours and the force operators.  With ``keep`` (an edit: the
        camera stays where the user put it), the display scale stays the previous drawing's while the
        model's size stays within :data:`KEEP_SCALE` of it, so that what was in view stays the same size."""
        self.source = source
        geo = source.system.geometry
        model = drawn_model(source)
        self.mesh = shape_mesh(model.get("object"), geo.contact_positions)
        self.joints = model.get("joints", [])
        self.contacts = model.get("contacts") or []
        self.moving = [j["child"] for j in self.joints]
        self.robot.measure(getattr(source, "robot", None), set(self.moving),
                           {c.get("link") for c in source.model.get("contacts") or []},
                           getattr(source, "robot_meshes", None))
        # (A robot's meshes are framed by the camera, fit_points, but do not set the display scale: the
        # scene's diagonal, which the animations' magnifications are measured against, is the mechanism's.)
        pts = np.vstack([self.mesh.vertices, geo.contact_positions, geo.joint_origins.reshape(-1, 3)])
        diag = float(np.linalg.norm(pts.max(0) - pts.min(0))) or 1.0
        fitted = 2.0 / diag
        kept = keep and self._measured and 1.0 / KEEP_SCALE <= self.k / fitted <= KEEP_SCALE
        self.k = k = self.k if kept else fitted
        self._measured = True
        self.center = 0.5 * (pts.min(0) + pts.max(0)) * k
        self.low = pts.min(0) * k
        spread = pts - pts.mean(0)
        self.thin = np.linalg.svd(spread, full_matrices=False)[2][-1]  # normal of the plane the system spans most
        self.chain_color = chain_colors(self.joints)
        self.F, self.M = force_operators(source, self.contacts)
        self.friction = [float(c["friction"]) if has_friction(c["model"]) and c.get("friction") is not None else None
                         for c in self.contacts]

    def draw(self) -> None:
        """The object (its sharp edges as a child), the links, the fixed blocks and the contacts at rest."""
        k, st = self.k, self.style
        # Drawn with its vertices split along the sharp edges, so that each flat face is shaded as one
        # (a curved surface stays smooth); self.mesh stays the model's mesh (picking, fitting).
        shown = shaded(self.mesh)
        obj = self.nodes.add("mesh_simple", "/world/object", (k * shown.vertices).astype(np.float32),
                             shown.faces.astype(np.uint32), color=COLORS["object"], opacity=st.object_opacity,
                             side="double", position=(0.0, 0.0, 0.0), wxyz=(1.0, 0.0, 0.0, 0.0))
        if "/world/object" in self.nodes.fresh:  # a kept node keeps its callback
            obj.on_click(self.guarded(self.on_object_click))
        self.obj_handle = obj
        edges = feature_edges(self.mesh)
        if len(edges):
            self.nodes.add("line_segments", "/world/object/edges", (k * edges).astype(np.float32), COLORS["edge"],
                           thickness=st.edge_thickness, thickness_units="screen")
        self._draw_links()
        self.robot.draw(k)
        self._draw_joints()
        self._draw_fixed()
        self._draw_contacts()
        self.normals = np.asarray(self.source.system.geometry.contact_normals, float).copy()  # at rest

    def _draw_links(self) -> None:
        """A frame per moving link with its solid body: capsules from its joint to its contacts and child joints."""
        k, geo = self.k, self.source.system.geometry
        self.link_handles = {}
        self.link_bodies: dict[str, trimesh.Trimesh] = {}
        #: Per contact: the unit directions (rest, display units) from it along the link bodies that end there.
        self.link_dirs: list[np.ndarray] = [np.zeros((0, 3)) for _ in self.contacts]
        self.link_segments: list[tuple[np.ndarray, np.ndarray]] = []  # every capsule's axis (rest, display units)
        radius = self.style.link_radius
        for j, joint in enumerate(self.joints):
            link = joint["child"]
            o = k * geo.joint_origins[j]
            segs = [(o, k * geo.contact_positions[i]) for i, ln in enumerate(geo.contact_links) if ln == link]
            for i, ln in enumerate(geo.contact_links):
                d = o - k * geo.contact_positions[i]
                if ln == link and np.linalg.norm(d) > 1e-9:
                    self.link_dirs[i] = np.vstack([self.link_dirs[i], unit(d)[None]])
            segs += [(o, k * geo.joint_origins[jj]) for jj, other in enumerate(self.joints) if other["parent"] == link]
            if not segs:
                segs = [(o, o)]
            self.link_segments += segs
            if link not in self.link_handles:
                self.link_handles[link] = self.nodes.add("frame", f"/world/links/{link}", show_axes=False,
                                                         position=(0.0, 0.0, 0.0), wxyz=(1.0, 0.0, 0.0, 0.0))
                self.link_bodies[link] = capsules(segs, radius)
            else:
                self.link_bodies[link] = trimesh.util.concatenate([self.link_bodies[link], capsules(segs, radius)])
        for link, body in self.link_bodies.items():
            if link in self.robot.bodies:  # drawn by its meshes
                continue
            self.nodes.add("mesh_simple", f"/world/links/{link}/body", body.vertices.astype(np.float32),
                           body.faces.astype(np.uint32), color=self.chain_color.get(link, COLORS["link"]))

    def joint_base(self, joint: dict) -> str:
        """Where a joint's nodes hang: under its parent link's frame (a fixed parent: the world's joints)."""
        parent = joint["parent"]
        return f"/world/links/{parent}/joints" if parent in self.link_handles else "/world/joints"

    def _draw_joints(self) -> None:
        """Each joint: an axis cylinder (revolute) or a long thin bar (prismatic), a child of the parent link."""
        k, geo, st = self.k, self.source.system.geometry, self.style
        for j, joint in enumerate(self.joints):
            o, ax = k * geo.joint_origins[j], geo.joint_axes[j]
            revolute = joint.get("type", "revolute") == "revolute"
            half = st.revolute_half if revolute else st.prismatic_half
            r = st.revolute_radius if revolute else st.prismatic_radius
            cyl = cylinder(r, o - half * ax, o + half * ax)
            self.nodes.add("mesh_simple", f"{self.joint_base(joint)}/{joint['name']}", cyl.vertices.astype(np.float32),
                           cyl.faces.astype(np.uint32), color=COLORS["joint"])

    def _fixed_places(self) -> list[tuple[str, np.ndarray, Optional[int]]]:
        """(link, box centre, the contact it holds): where each fixed link holds its contacts (behind
        them) and its joints (a mount)."""
        k, geo, size = self.k, self.source.system.geometry, self.style.fixed_box
        boxes: list[tuple[str, np.ndarray, Optional[int]]] = []
        for i, link in enumerate(geo.contact_links):
            if link in geo.fixed_links:
                boxes.append((link, k * geo.contact_positions[i]
                              - (0.5 * size + self.style.fixed_gap) * geo.contact_normals[i], i))
        for j, joint in enumerate(self.joints):
            if joint["parent"] in geo.fixed_links:
                boxes.append((joint["parent"], k * geo.joint_origins[j], None))
        return boxes

    def _draw_fixed(self) -> None:
        """Each fixed link as boxes where it holds its contacts and joints; no two boxes in one place."""
        k, geo, st = self.k, self.source.system.geometry, self.style
        size = st.fixed_box
        placed: list[tuple[str, np.ndarray]] = []
        #: Per contact: where its block's centre is from it (display units), or None (a moving link's contact).
        self.contact_box: list[Optional[np.ndarray]] = [None] * len(self.contacts)
        for link, c, owner in self._fixed_places():
            if any(lk == link and np.linalg.norm(c - p) < 1e-9 for lk, p in placed):
                continue  # two joints of one link at one place: one mount
            for _ in range(6):  # another link's box here: step away from the scene centre
                clash = [p for lk, p in placed if np.linalg.norm(c - p) < st.fixed_clash * size]
                if not clash:
                    break
                away = unit(c - self.center)
                if np.linalg.norm(away) < 1e-9:
                    away = perpendicular(self.thin)
                c = c + st.fixed_step * size * away
            placed.append((link, c))
            if owner is not None:
                self.contact_box[owner] = c - k * geo.contact_positions[owner]
        self.fixed_boxes = placed
        count: dict[str, int] = {}
        for link, c in placed:
            if link in self.robot.bodies:  # drawn by its meshes (the block still steers the arrows)
                continue
            n = count.get(link, 0)
            count[link] = n + 1
            self.nodes.add("box", f"/world/fixed/{link}/box{n}", color=COLORS["fixed"], dimensions=(size,) * 3,
                           position=tuple(c), wxyz=(1.0, 0.0, 0.0, 0.0))

    def contact_node(self, i: int) -> str:
        """The node of contact ``i``: a child of its link's frame (a fixed link's at the world)."""
        link, name = self.source.system.geometry.contact_links[i], self.contacts[i]["name"]
        return f"/world/links/{link}/contacts/{name}" if link in self.link_handles else f"/world/contacts/{name}"

    def _draw_contacts(self) -> None:
        """A frame per contact with its sphere and (with friction) its cone."""
        k, geo, st = self.k, self.source.system.geometry, self.style
        self.contact_handles, self.cone_handles = {}, {}
        for i, c in enumerate(self.contacts):
            name, link = c["name"], geo.contact_links[i]
            node = self.contact_node(i)
            h = self.nodes.add("frame", node, show_axes=False, position=tuple(k * geo.contact_positions[i]),
                               wxyz=(1.0, 0.0, 0.0, 0.0))
            self.contact_handles[name] = ContactView(self, i, h)
            color = COLORS["fixed"] if link in geo.fixed_links else self.chain_color.get(link, COLORS["link"])
            self.nodes.add("icosphere", f"{node}/sphere", radius=st.sphere_radius, color=color, position=(0.0, 0.0, 0.0))
            mu = self.friction[i]
            if mu is not None:
                verts, faces = friction_cone(np.zeros(3), geo.contact_normals[i], mu, st.cone_height)
                self.cone_handles[name] = self.nodes.add("mesh_simple", f"{node}/cone", verts, faces,
                                                         color=COLORS["inside"], opacity=st.cone_opacity,
                                                         position=(0.0, 0.0, 0.0))

    def fit_points(self) -> np.ndarray:
        """The points the camera keeps in view (display units): the object, contacts, joints and blocks."""
        geo = self.source.system.geometry
        pts = self.k * np.vstack([self.mesh.vertices, geo.contact_positions, geo.joint_origins.reshape(-1, 3),
                                  self.robot.points()])
        return np.vstack([pts] + [c[None] for _, c in self.fixed_boxes])

    def prune_ghosts(self) -> None:
        """Forget the ghost's links that the drawing removed."""
        self.ghost_handles = {n: h for n, h in self.ghost_handles.items() if alive(h)}

    # ------------------------------------------------------------------ pose
    def pose(self, dq: np.ndarray, du: np.ndarray) -> None:
        """Pose the links (with their contacts, cones and labels) after the joint motion ``dq`` and the
        object after ``du``; :attr:`where` and :attr:`normals` are the contacts' now."""
        k = self.k
        plan = self._pose_plan()
        R, p = plan.kinematics.frames(dq)
        self._move_links(plan.links, R, p, plan.link_rows)
        rows = plan.contact_rows
        Rc = R[rows]
        self.where = k * ((Rc @ plan.contact_positions[:, :, None])[:, :, 0] + p[rows])
        self.normals = (Rc @ plan.contact_normals[:, :, None])[:, :, 0]
        du = self.source.spatial(du).tolist()
        set_pose(self.obj_handle, (k * du[0], k * du[1], k * du[2]), rotation_quat(du[3], du[4], du[5]))

    def _move_links(self, links: "list[tuple[Any, int]]", R: np.ndarray, p: np.ndarray,
                    rows: Optional[np.ndarray] = None) -> None:
        """Pose each ``(handle, row)`` of ``links`` at row ``row`` of the kinematics' ``(R, p)`` (``rows``:
        those rows, as an array)."""
        if not links:
            return
        rows = np.array([r for _, r in links], dtype=int) if rows is None else rows
        positions = (self.k * p[rows]).tolist()
        wxyzs = quaternions(R[rows]).tolist()
        for (h, _), x, w in zip(links, positions, wxyzs):
            set_pose(h, x, w)

    def _pose_plan(self) -> _PosePlan:
        """What posing the current drawing needs, prepared once per drawing (per model and set of nodes)."""
        s, plan = self.source, self._plan
        if (plan is None or plan.model is not drawn_model(s) or plan.system is not s.system
                or plan.handles is not self.link_handles):
            plan = self._plan = _PosePlan(drawn_model(s), s.system, self.link_handles)
        return plan

    def show_ghost(self, dq: np.ndarray) -> None:
        """The set-point links posed after ``dq``, translucent."""
        plan = self._pose_plan()
        ghosts = []
        for link, (_, row) in zip(self.link_handles, plan.links):
            h = self.ghost_handles.get(link)
            if not alive(h):
                h = self.nodes.add("frame", f"/world/ghost/{link}", show_axes=False)
                if not self.robot.draw_ghost(link, f"/world/ghost/{link}", self.k):
                    body = self.link_bodies[link]
                    self.nodes.add("mesh_simple", f"/world/ghost/{link}/body", body.vertices.astype(np.float32),
                                   body.faces.astype(np.uint32), color=COLORS["ghost"], opacity=self.style.ghost_opacity)
                self.ghost_handles[link] = h
            ghosts.append((h, row))
        R, p = plan.kinematics.frames(dq)
        self._move_links(ghosts, R, p)
        for h, _ in ghosts:
            h.visible = True

    def clear_ghost(self) -> None:
        """Hide the set-point ghost."""
        for h in self.ghost_handles.values():
            hide(h)
