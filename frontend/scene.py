"""The 3-D scene of one tab: the object, contacts, mechanism, force arrows, friction cones, gizmo, camera.

The scene is drawn in display units, :attr:`Scene.k` per model length unit, so that it is
about 2 units across whatever the model's length unit; glyphs scale with :attr:`Scene.scale`.
Arrows end at the contact they act on (forces on the object).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Optional

import numpy as np
import viser

from grasp_explorer.engine.contacts import contact_wrench, has_friction

from .geometry import friction_cone, link_frames, quaternion_matrix, rotation_vector, shape_mesh, wxyz
from .session import ContactRow, Session

COLORS = {
    "t": (220, 40, 40), "t_p": (40, 90, 220), "E": (20, 160, 60), "P": (200, 120, 0),
    "torque": (150, 40, 190), "link": (70, 110, 200), "fixed": (120, 120, 120), "joint": (240, 140, 20),
    "object": (180, 200, 220), "A": (0, 190, 210), "inside": (40, 190, 70), "outside": (225, 50, 50), "normal": (90, 90, 90),
}
#: The arrow families, in drawing order, with their panel names.
FAMILIES = (("t_p", "load share t_p"), ("t", "total force t"), ("E", "active basis E"), ("P", "preload basis P"))

Guard = Callable[[Callable[..., None]], Callable[..., None]]


@dataclass(frozen=True)
class Arrows:
    """Which arrows to draw (the Explore tab's choices)."""

    shown: frozenset[str]  # keys of FAMILIES
    basis: str  # "all", or one basis vector: "E1", "P2", ...
    gain: float


class Scene:
    """``client.scene`` drawn for ``session``; clicks on the object go to ``on_object_click``.

    ``guarded`` wraps the scene's callbacks (see :meth:`grasp_explorer.frontend.tab.Tab.guarded`).
    """

    def __init__(self, client: viser.ClientHandle, session: Session, guarded: Guard,
                 on_object_click: Callable[[viser.SceneNodePointerEvent], None]) -> None:
        self.client = client
        self.session = session
        self.guarded = guarded
        self.on_object_click = on_object_click
        self.mesh = None  # the object's trimesh (model units)
        self.k = 1.0
        self.scale = 1.0
        self.gizmo: Optional[viser.TransformControlsHandle] = None
        self.obj_handle: Optional[viser.MeshHandle] = None
        self.contact_handles: dict[str, viser.IcosphereHandle] = {}

    # ---------------------------------------------------------------- static
    def draw_static(self, camera: bool) -> None:
        """Reset the scene and draw the object, contacts, normals and the mechanism at rest."""
        s, scene = self.session, self.client.scene
        geo = s.system.geometry
        scene.reset()
        self.gizmo = None
        self.mesh = shape_mesh(s.model.get("object"), geo.contact_positions)
        pts = np.vstack([self.mesh.vertices, geo.contact_positions, geo.joint_origins.reshape(-1, 3)])
        extent = float(np.linalg.norm(pts.max(0) - pts.min(0))) or 1.0
        self.k = 2.0 / extent
        self.scale = 0.2
        k = self.k
        obj = scene.add_mesh_simple("/world/object", (k * self.mesh.vertices).astype(np.float32),
                                    self.mesh.faces.astype(np.uint32), color=COLORS["object"], opacity=0.55)
        obj.on_click(self.guarded(self.on_object_click))
        self.obj_handle = obj
        r = 0.12 * self.scale
        self.contact_handles = {}
        for i, c in enumerate(s.model["contacts"]):
            fixed = not geo.contact_joints[i]
            h = scene.add_icosphere(f"/world/contacts/{c['name']}", radius=r, color=COLORS["fixed" if fixed else "link"],
                                    position=tuple(k * geo.contact_positions[i]))
            self.contact_handles[c["name"]] = h
            scene.add_label(f"/world/contacts/{c['name']}/label", c["name"], position=(0.0, 0.0, 1.6 * r))
        normals = np.stack([k * geo.contact_positions, k * geo.contact_positions + 0.6 * self.scale * geo.contact_normals], 1)
        scene.add_arrows("/world/normals", normals.astype(np.float32), COLORS["normal"], shaft_radius=0.012 * self.scale,
                         head_radius=0.03 * self.scale, head_length=0.08 * self.scale)
        self.draw_rest()
        if camera:
            self._aim_camera(pts)

    def _aim_camera(self, pts: np.ndarray) -> None:
        """Look along the direction in which the system is thinnest (face-on for the planar §7
        systems), tilted a little so depth still shows."""
        center = 0.5 * (pts.min(0) + pts.max(0)) * self.k
        spread = pts - pts.mean(0)
        thin = np.linalg.svd(spread, full_matrices=False)[2][-1]
        if thin @ np.array([1.0, -0.7, 0.5]) < 0:
            thin = -thin
        up = np.array([0.0, 0.0, 1.0])
        view = thin + 0.35 * np.cross(up, thin) + 0.3 * up
        if self.session.planar:  # from above the x-y plane, y up on the screen, tilted a little
            up, view = np.array([0.0, 1.0, 0.0]), np.array([0.0, -0.3, 1.0])
        view /= np.linalg.norm(view)
        # Position first: viser keeps the view direction when the position changes.
        self.client.camera.position = tuple(center + 2.4 * view)
        self.client.camera.look_at = tuple(center)
        self.client.camera.up_direction = tuple(up)

    # ------------------------------------------------------------- mechanism
    def draw_rest(self) -> None:
        """The mechanism and the object where the model puts them."""
        self.draw_mechanism(np.zeros(len(self.session.model.get("joints", []))), np.zeros(6))

    def draw_mechanism(self, dq: np.ndarray, du: np.ndarray) -> dict[str, np.ndarray]:
        """Links, joints and fixed links after the joint motion ``dq`` (and the object after ``du``).

        Returns where each contact (on its link) is drawn, in display units.
        """
        s, scene = self.session, self.client.scene
        du = s.spatial(du)
        geo = s.system.geometry
        frames = link_frames(s.model, dq)
        joints = s.model.get("joints", [])
        k = self.k

        def moved(link: str, x: np.ndarray) -> np.ndarray:
            """Where point ``x`` of ``link`` is after the motion, in display units."""
            R, p = frames.get(link, (np.eye(3), np.zeros(3)))
            return k * (R @ x + p)

        segs, colors, fixed_pts = [], [], {}
        for j, joint in enumerate(joints):
            o = moved(joint["parent"], geo.joint_origins[j])
            for i, link in enumerate(geo.contact_links):
                if link == joint["child"]:
                    segs.append([o, moved(link, geo.contact_positions[i])])
                    colors.append(COLORS["link"])
            for jj, other in enumerate(joints):
                if other["parent"] == joint["child"]:
                    segs.append([o, moved(joint["child"], geo.joint_origins[jj])])
                    colors.append(COLORS["link"])
        for i, link in enumerate(geo.contact_links):
            if link in geo.fixed_links:
                fixed_pts.setdefault(link, []).append(k * geo.contact_positions[i])
        for j, joint in enumerate(joints):
            if joint["parent"] in geo.fixed_links:
                fixed_pts.setdefault(joint["parent"], []).append(k * geo.joint_origins[j])
        if segs:
            scene.add_line_segments("/world/links", np.array(segs, dtype=np.float32),
                                    np.repeat(np.array(colors, dtype=np.uint8)[:, None, :], 2, axis=1),
                                    thickness=0.06 * self.scale)
        for link, pts in fixed_pts.items():
            pts = np.array(pts)
            centroid = pts.mean(0)
            scene.add_box(f"/world/fixed/{link}", color=COLORS["fixed"], dimensions=(0.5 * self.scale,) * 3,
                          position=tuple(centroid))
            scene.add_label(f"/world/fixed/{link}/label", f"{link} (fixed)", position=(0.0, 0.0, 0.5 * self.scale))
            scene.add_line_segments(f"/world/fixed_arms/{link}", np.array([[centroid, p] for p in pts], dtype=np.float32),
                                    COLORS["fixed"], thickness=0.1 * self.scale)
        if joints:
            starts = np.array([moved(jt["parent"], geo.joint_origins[j]) for j, jt in enumerate(joints)])
            axes = np.array([frames.get(jt["parent"], (np.eye(3), None))[0] @ geo.joint_axes[j]
                             for j, jt in enumerate(joints)])
            pts = np.stack([starts - 0.5 * self.scale * axes, starts + 0.5 * self.scale * axes], 1)
            scene.add_arrows("/world/joints", pts.astype(np.float32), COLORS["joint"], shaft_radius=0.03 * self.scale,
                             head_radius=0.07 * self.scale, head_length=0.12 * self.scale)
            for j, jt in enumerate(joints):
                scene.add_label(f"/world/joint_labels/{jt['name']}", jt["name"], position=tuple(starts[j]))
        where = {}
        for i, c in enumerate(s.model["contacts"]):
            where[c["name"]] = moved(geo.contact_links[i], geo.contact_positions[i])
            h = self.contact_handles.get(c["name"])
            if h is not None:
                h.position = tuple(where[c["name"]])
        self.obj_handle.wxyz = wxyz(rotation_vector(du[3:6]))
        self.obj_handle.position = tuple(k * du[:3])
        return where

    # ---------------------------------------------------------------- forces
    def draw_forces(self, t: np.ndarray, arrows: Arrows, where: Optional[dict[str, np.ndarray]] = None,
                    peak: Optional[float] = None, compare_t: Optional[np.ndarray] = None) -> list[ContactRow]:
        """Arrows and cones of the contact forces ``t``, the contacts drawn at ``where`` (default: at
        rest) and the arrows scaled to ``peak`` (default: the largest of t and t_p); ``compare_t``
        (the optimum over ker G) in thinner cyan arrows.  Returns the contact rows of ``t``."""
        s, scene = self.session, self.client.scene
        dec = s.decomposition
        geo = s.system.geometry
        families = {"t": [t], "t_p": [-dec.GKR @ (s.system.wrench if s.wrench is None else s.wrench)]}
        families["E"] = [dec.E[:, k] for k in range(dec.E.shape[1]) if arrows.basis in ("all", f"E{k + 1}")]
        families["P"] = [dec.P[:, k] for k in range(dec.P.shape[1]) if arrows.basis in ("all", f"P{k + 1}")]
        if peak is None:
            peak = max(float(np.abs(t).max(initial=0.0)), float(np.abs(families["t_p"][0]).max(initial=0.0)), 1e-12)

        def at(i: int, name: str) -> np.ndarray:
            return where[name] if where is not None and name in where else self.k * geo.contact_positions[i]

        def wrench(vec: np.ndarray, i: int, name: str) -> tuple[np.ndarray, np.ndarray]:
            return contact_wrench(s.system.layout, vec, name, geo.contact_normals[i])

        unit = 2.0 * self.scale / peak * arrows.gain
        for key, _label in FAMILIES:
            force_pts, torque_pts = [], []
            if key in arrows.shown:
                for vec in families[key]:
                    gain = unit if key in ("t", "t_p") else 2.0 * self.scale * arrows.gain
                    for i, c in enumerate(s.model["contacts"]):
                        f, m = wrench(vec, i, c["name"])
                        p = at(i, c["name"])
                        if np.linalg.norm(f) > 1e-12 * peak:
                            force_pts.append([p - gain * f, p])
                        if np.linalg.norm(m) > 1e-12 * peak:
                            torque_pts.append([p, p + gain * m * self.k])
            self._arrows(f"/forces/{key}", force_pts, COLORS[key], 0.035)
            self._arrows(f"/torques/{key}", torque_pts, COLORS["torque"], 0.015)
        compare_pts = []
        if compare_t is not None and compare_t.shape == t.shape:
            for i, c in enumerate(s.model["contacts"]):
                f, _m = wrench(compare_t, i, c["name"])
                p = self.k * geo.contact_positions[i]
                if np.linalg.norm(f) > 1e-12 * peak:
                    compare_pts.append([p - unit * f, p])
        self._arrows("/world/forces/A_optimum", compare_pts, COLORS["A"], 0.025)
        rows = s.contact_rows(t)
        for i, c in enumerate(s.model["contacts"]):
            mu = c.get("friction")
            if not has_friction(c["model"]) or mu is None:
                continue
            verts, faces = friction_cone(at(i, c["name"]), geo.contact_normals[i], float(mu), 0.9 * self.scale)
            scene.add_mesh_simple(f"/world/cones/{c['name']}", verts, faces,
                                  color=COLORS["inside" if rows[i].inside else "outside"], opacity=0.35)
        return rows

    def _arrows(self, name: str, pts: list, color: tuple[int, int, int], shaft: float) -> None:
        scene = self.client.scene
        if not pts:
            scene.add_arrows(name, np.zeros((0, 2, 3), np.float32), color, visible=False)
            return
        scene.add_arrows(name, np.array(pts, dtype=np.float32), color, shaft_radius=shaft * self.scale,
                         head_radius=2.5 * shaft * self.scale, head_length=5 * shaft * self.scale)

    # ----------------------------------------------------------------- gizmo
    def show_gizmo(self, name: str, position: np.ndarray, rotations: bool,
                   on_release: Callable[[list[float], np.ndarray], None]) -> None:
        """Replace the gizmo by one at ``position`` (model units): drag to move, and with ``rotations``
        rotate; when the user lets go, ``on_release(position, R)`` (model units, the rotation made)."""
        self.remove_gizmo()
        gizmo = self.gizmo = self.client.scene.add_transform_controls(
            f"/world/gizmo/{name}", scale=2 * self.scale, position=tuple(self.k * position),
            disable_rotations=not rotations, depth_test=False)

        @gizmo.on_update
        @self.guarded
        def _(event: Any) -> None:
            if event.phase != "end":  # re-decompose when the user lets go, not on every pose
                return
            on_release([float(v) / self.k for v in gizmo.position], quaternion_matrix(gizmo.wxyz))

    def remove_gizmo(self) -> None:
        if self.gizmo is not None:
            self.gizmo.remove()
            self.gizmo = None
