"""The :class:`Scene` of one tab, composing the rooms of this package: the node set
(:mod:`.nodes`), the mechanism (:mod:`.mechanism`), the arrows (:mod:`.forces`, :mod:`.arrows`), the
labels (:mod:`.labels`) and the camera (:mod:`.camera`), with the stage's own lights, grid and gizmo.

The scene draws what a :class:`~.source.SceneSource` (the tab's session) holds, shows the label groups of
the tab's :class:`~grasp_explorer.frontend.view_state.ViewState`, and draws the forces of the
:class:`~grasp_explorer.frontend.view_state.ForceFrame` it is given (it computes no t_p and no rows).
"""

from __future__ import annotations

import threading
import weakref
from typing import Any, Callable, Optional

import numpy as np
import viser

from ..geometry import quaternion_matrix, unit
from ..view_state import Arrows, ForceFrame, ViewState
from .arrows import ArrowRule, arrow_rule
from .camera import Camera, CameraView, camera_watchdog
from .forces import Forces, arrow_unit
from .labels import Labels, label_items, label_obstacles, resend_labels
from .mechanism import Mechanism
from .nodes import NodeSet, alive
from .source import SceneSource
from .style import COLORS, COST_TIE, STYLE, SceneStyle

Guard = Callable[[Callable[..., None]], Callable[..., None]]


class Scene:
    """``client.scene`` drawn for ``source``, its labels as ``view`` says; clicks on the object go to
    ``on_object_click``.  ``guarded`` wraps the scene's callbacks (see
    :meth:`grasp_explorer.frontend.tab.Tab.guarded`)."""

    #: The parts of the scene graph this class owns (the sweep and the gizmo have their own).
    ROOTS = ("/world/links", "/world/robot", "/world/contacts", "/world/joints", "/world/fixed", "/world/ghost", "/world/forces",
             "/world/torques", "/world/force_labels", "/world/object", "/world/axes")

    def __init__(self, client: viser.ClientHandle, source: SceneSource, view: ViewState, guarded: Guard,
                 on_object_click: Callable[[viser.SceneNodePointerEvent], None], style: SceneStyle = STYLE) -> None:
        self.client, self.source, self.view, self.guarded, self.style = client, source, view, guarded, style
        self.scale = 0.2
        self.gizmo: Optional[viser.TransformControlsHandle] = None
        self._nodes = NodeSet(client)
        self.mech = Mechanism(self._nodes, style, guarded, on_object_click)
        self.forces = Forces(self._nodes, style)
        self._labels = Labels(self._nodes, style)
        self.camera = Camera(client, style)
        self.rule: Optional[ArrowRule] = None
        self._ready = False
        #: The tab has closed (set by Tab.close): the scene's own threads send nothing more.
        self.closed = False
        self._lit = False  # the client's default lights and environment map switched off
        if self._real_client():
            threading.Thread(target=camera_watchdog, args=(weakref.ref(self),), daemon=True,
                             name=f"camera-{getattr(client, 'client_id', '?')}").start()

    def _real_client(self) -> bool:
        """A browser's client (tests and the export use stand-ins without camera reports)."""
        return getattr(self.client.camera, "on_update", None) is not None

    # ------------------------------------------------------------- what is drawn
    mesh = property(lambda self: self.mech.mesh, doc="The object's trimesh (model units).")
    k = property(lambda self: self.mech.k, doc="Display units per model length unit.")
    obj_handle = property(lambda self: self.mech.obj_handle)
    contact_handles = property(lambda self: self.mech.contact_handles, doc="Each contact's ContactView, by name.")
    link_handles = property(lambda self: self.mech.link_handles)
    cone_handles = property(lambda self: self.mech.cone_handles)
    ghost_handles = property(lambda self: self.mech.ghost_handles)
    fixed_boxes = property(lambda self: self.mech.fixed_boxes, doc="(fixed link, box centre in display units).")
    labels = property(lambda self: self._labels.spots, doc="The LabelSpots of the mechanism's elements.")
    nodes = property(lambda self: self._nodes.nodes, doc="Every node of the current model, by name.")
    fresh = property(lambda self: self._nodes.fresh, doc="The nodes (re)created by the last drawing.")
    fitted = property(lambda self: self.camera.fitted, doc="The fitted view.")
    model_view = property(lambda self: self.camera.model_view, doc="The model's own view, fitted.")

    @property
    def object_center(self) -> np.ndarray:
        """The centre of the object's bounding box at rest, in display units."""
        return self.k * self.mesh.bounds.mean(0)

    @property
    def arrow_scale(self) -> Optional[float]:
        """The force units per scene unit the last picture's arrows were drawn at (None: none yet)."""
        return self.forces.scale

    @property
    def extent(self) -> float:
        """The scene's bounding-box diagonal in display units."""
        return 2.0

    # -------------------------------------------------------------------- static
    def draw_static(self, camera: bool) -> None:
        """Draw the object, contacts and mechanism at rest for the source's model; nodes of the previous
        model that this one lacks are removed.  With ``camera``: fit the camera to the model."""
        s, mech = self.source, self.mech
        old = self._nodes.begin()
        self._labels.spots = []
        self.forces.reset()
        self.remove_gizmo()
        mech.measure(s, keep=not camera)  # an edit: the same size on the screen (the camera is kept)
        self.scale = 0.2
        if camera:  # a new model: joint labels by default only where they do not crowd the picture
            self.view.labels["joints"] = len(mech.joints) <= self.style.max_joint_labels
        self._nodes.add("grid", "/world/grid", width=6.0, height=6.0, cell_size=0.25, section_size=1.0,
                        cell_color=(215, 215, 215), section_color=(170, 170, 170), fade_distance=12.0,
                        position=(float(mech.center[0]), float(mech.center[1]), float(mech.low[2] - 0.15)))
        mech.draw()
        self.camera.fit(s.model, s.planar, mech.thin, mech.fit_points())
        self._layout_labels(self._draw_axes(kept=not camera))
        made = self._nodes.made([spot.handle for spot in self.labels])
        if made and self._real_client():  # see resend_labels
            threading.Thread(target=resend_labels, args=(weakref.ref(self), made), daemon=True,
                             name=f"labels-{getattr(self.client, 'client_id', '?')}").start()
        self._draw_lights()
        self._nodes.finish(old, self.ROOTS)
        mech.prune_ghosts()
        self._ready = True
        mech.pose(np.zeros(len(mech.joints)), np.zeros(6))
        if camera:
            self.set_camera(self.fitted, reset=True)

    def _layout_labels(self, axes: np.ndarray) -> None:
        """Every label near its element and apart from the others on the fitted view's screen, off the
        arrows, cones, blocks and the axis triad's points ``axes``."""
        s, mech = self.source, self.mech
        view_dir = unit(np.subtract(self.fitted.position, self.fitted.target))  # towards the camera
        self.rule = arrow_rule(mech.friction, mech.contact_box, mech.link_dirs, view_dir, self.style)
        if s.decomposition is None:  # a draft (Build tab): no contacts, no forces
            t = t_p = np.zeros(0)
        else:
            t, t_p = s.response().t, s.load_share()
        proj = self.camera.projector()
        peak = max(float(np.abs(t).max(initial=0.0)), float(np.abs(t_p).max(initial=0.0)), 1e-12)
        per_force = arrow_unit(self.style, self.view.arrows, peak)
        self._labels.layout(label_items(mech), self.view.label_on, proj, self.camera.bounds(self.style.label_margin_px),
                            mech.center, lambda a, r: label_obstacles(mech, self.rule, t, t_p, proj, a, r, per_force, axes))

    def axes_corner(self, kept: bool) -> np.ndarray:
        """Where the axis triad starts: the corner of the model's box (just outside it) that the camera
        (``kept``: the client's as the user left it, else the fitted view) shows lowest on the left among
        those on the canvas, away from the labels and arrows in the middle."""
        pts = self.mech.fit_points()
        lo, hi = pts.min(0) - self.style.axes_gap, pts.max(0) + self.style.axes_gap
        corners = np.array([[(lo, hi)[b >> i & 1][i] for i in range(3)] for b in range(8)])
        q, z = self.camera.projector(self.camera.current() if kept else None).project(corners)
        lo_px, hi_px = self.camera.bounds(self.style.axes_margin_px)
        seen = np.all((q >= lo_px) & (q <= hi_px), axis=1) & (z > 1e-3)  # on the canvas, in front
        cost = q[:, 0] + q[:, 1] + np.where(seen, 0.0, 1e6) + COST_TIE * np.arange(8)
        return corners[int(np.argmin(cost))]

    def _draw_axes(self, kept: bool) -> np.ndarray:
        """A small axis triad (thin lines, labelled x, y, z) at :meth:`axes_corner`, so that a face (the
        −x face) can be found by sight; in muted colours, apart from the forces' (lines, not arrows).
        Returns its points (the corner, the tips and the letters), which the labels keep off."""
        st = self.style
        corner = self.axes_corner(kept)
        segs, colors, pts = [], [], [corner]
        for i, axis in enumerate("xyz"):
            tip = corner.copy()
            tip[i] += st.axes_length  # (always along +x, +y, +z)
            at = corner + (tip - corner) * 1.18
            segs.append([corner, tip])
            colors.append([COLORS[f"axis_{axis}"]] * 2)
            pts += [0.5 * (corner + tip), tip, at]
            self._nodes.add("label", f"/world/axes/{axis}", axis, position=tuple(at),
                            font_screen_scale=st.label_scale, anchor="center-center")
        self._nodes.add("line_segments", "/world/axes/lines", np.array(segs, np.float32), np.array(colors, np.uint8),
                        thickness=st.axes_thickness, thickness_units="screen")
        return np.array(pts)

    def _draw_lights(self) -> None:
        """Lights set from the fitted view, so that the object's faces and edges read: a key light from
        the upper left in front, a weaker fill from the lower right, a back light that rims the edges,
        and a soft sky/ground ambient (viser's default lights and environment map are switched off)."""
        if not self._lit:
            scene = self.client.scene
            scene.configure_default_lights(enabled=False, cast_shadow=False)
            scene.configure_environment_map(hdri=None)
            self._lit = True
        view, lights = self.fitted, self.style.lights
        d = unit(np.subtract(view.position, view.target))
        up = unit(np.asarray(view.up, float) - (np.asarray(view.up, float) @ d) * d)
        right = np.cross(-d, up)
        for name, towards in (("key", 0.8 * d + 1.0 * up - 0.9 * right), ("fill", 0.8 * d - 0.4 * up + 1.0 * right),
                              ("back", -d + 0.8 * up + 0.3 * right)):
            self._nodes.add("light_directional", f"/world/lights/{name}", intensity=lights[name],
                            position=tuple(float(v) for v in 10.0 * unit(towards)))
        self._nodes.add("light_hemisphere", "/world/lights/sky", sky_color=(255, 255, 255),
                        ground_color=(150, 140, 130), intensity=lights["sky"], position=(0.0, 0.0, 10.0))
        self._nodes.add("light_ambient", "/world/lights/ambient", intensity=lights["ambient"])

    # -------------------------------------------------------------------- labels
    def set_labels(self, group: str, on: bool) -> None:
        """Show or hide a group of labels (``LABEL_GROUPS``); the tab's view state remembers it."""
        self.view.labels[group] = bool(on)
        self._labels.set_visible(group, on)
        if group in ("forces", "magnitudes"):
            self.forces.set_visible(group, on)

    def label_points(self) -> list[tuple[str, str, np.ndarray]]:
        """The labels shown now, as ``(group, text, world position)`` (display units; a label on a
        moving link where the link is now): for drawing them on a figure (frontend/figure.py)."""
        return self._labels.points(self.client) + self.forces.label_points(self.client)

    # -------------------------------------------------------------------- camera
    def fit_view(self, direction: tuple[np.ndarray, np.ndarray]) -> CameraView:
        """The camera looking from ``direction = (towards the camera, up)`` with the model in view."""
        return self.camera.fit_view(direction, self.mech.fit_points())

    def named_view(self, which: str) -> CameraView:
        """``fit`` (the fitted view), ``front`` (from −y), ``side`` (from +x), ``top`` (from +z) or ``model``."""
        return self.camera.named_view(which, self.mech.fit_points())

    def set_camera(self, view: Optional[CameraView], reset: bool = False) -> None:
        """Move the camera to ``view``; with ``reset``, also make it viser's "Reset View" pose."""
        self.camera.set_camera(view, reset)

    # ----------------------------------------------------------------- mechanism
    def draw_rest(self) -> None:
        """The mechanism and the object where the model puts them."""
        self.draw_mechanism(np.zeros(len(self.mech.joints)), np.zeros(6))

    def draw_mechanism(self, dq: np.ndarray, du: np.ndarray) -> dict[str, np.ndarray]:
        """Pose the links, contacts (with their cones and labels) after the joint motion ``dq`` and the
        object after ``du``.  Returns where each contact is drawn, in display units."""
        self.mech.pose(np.asarray(dq, float), np.asarray(du, float))
        return {c["name"]: self.mech.where[i] for i, c in enumerate(self.mech.contacts)}

    def show_pose(self, dq: np.ndarray, du: np.ndarray, frame: ForceFrame, arrows: Arrows,
                  ghost: Optional[np.ndarray] = None, peak: Optional[float] = None) -> None:
        """Draw the mechanism displaced by ``(dq, du)`` (already magnified by the caller), with everything
        attached to a link (contact spheres, friction cones, the arrows of ``frame``, labels) moved with
        it, and the object moved by ``du``; ``ghost``: the set-point links' Δq drawn as a translucent
        ghost (None: no ghost).  A frame only moves existing nodes and updates the arrows' points."""
        self.mech.pose(np.asarray(dq, float), np.asarray(du, float))
        if ghost is None:
            self.clear_ghost()
        else:
            self.mech.show_ghost(np.asarray(ghost, float))
        self.draw_forces(frame, arrows, peak=peak)

    def clear_ghost(self) -> None:
        """Hide the set-point ghost of :meth:`show_pose`."""
        self.mech.clear_ghost()

    def draw_forces(self, frame: ForceFrame, arrows: Arrows, where: Optional[dict[str, np.ndarray]] = None,
                    peak: Optional[float] = None) -> None:
        """Arrows and cones of ``frame`` at the contacts where they are drawn (``where`` overrides that),
        the arrows scaled to ``peak`` (default: the largest of t and t_p), ``frame.compare_t`` (the
        optimum over ker G) in thinner green arrows, the cones coloured by ``frame.rows``."""
        if not self._ready:
            self.draw_static(camera=False)
        mech = self.mech
        at = mech.where  # read only (a copy when ``where`` overrides it)
        if where is not None:
            at = at.copy()
            for i, c in enumerate(mech.contacts):
                if c["name"] in where:
                    at[i] = where[c["name"]]
        self.forces.draw(frame, arrows, mech, self.rule, at, self.view.label_on, self.source.system.units["force"],
                         peak)

    # --------------------------------------------------------------------- gizmo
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
        """Remove the gizmo, if one is shown."""
        if self.gizmo is not None:
            if alive(self.gizmo):
                self.gizmo.remove()
            self.gizmo = None
