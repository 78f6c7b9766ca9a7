"""The *Build* tab: make a model — a new one (object shape, size, mass, load, units), fingers, contacts
and joints added by a click on the object (a hover preview shows where a click lands), the selected
contact's or joint's every field, fixed links, undo, and the model's JSON file (upload, download)."""

from __future__ import annotations

from typing import Any, Callable, Optional

import numpy as np
import viser

from grasp_explorer.engine.contacts import CONTACT_MODELS, has_friction, transmits_torsion

from ..build_hover import HoverPreview
from ..edits import (DEFAULT_COMPLIANCE, DEFAULT_FRICTION, LENGTH_UNITS, LOADS, SHAPES, blank_model, free_origin,
                     new_contact_options)
from ..geometry import pick_surface
from ..inputs import InputError, number
from ..item_editor import BLANK, NONE, ItemEditor
from ..field_units import CONTACT_UNITS, JOINT_UNITS, relabel
from ..robot_picking import link_ray_point, nearest_object_point
from ..rounding import json_bytes
from ..session import Session
from ..units import Units
from ..uploads import UPLOAD_ACCEPT, clear_notice, load_upload, read_model_upload, refused_notice
from ..robot_sliders import RobotFolder
from .base import Quiet, TabContext

__all__ = ["BuildPanel", "ItemEditor", "BLANK", "NEAREST", "NONE", "move_item", "set_compliance"]

#: The contact models a dropdown offers, the default first.
MODEL_OPTIONS = ["hard_finger"] + [m for m in CONTACT_MODELS if m != "hard_finger"]
NEAREST = "(nearest link)"
JOINT_TYPES = ["revolute", "prismatic"]
HINT = ("**Build a grasp:** *New model* (object, mass, load) → tick *Add finger on click* and click the object: "
        "each click adds a contact and a finger of *Joints per finger* joints reaching it. The orange dot and "
        "arrow follow the pointer: where a click lands and the inward normal it uses. Select a contact or "
        "joint to edit it; *Download model JSON* saves it.")
#: Shown while no contact of a grasp is strictly inside its friction cone (a fresh grasp carries no force).
CONE_HINT = ("**No contact is inside its friction cone yet:** squeeze with the preload sliders *z* (Explore tab, "
             "*Preload forces z*) or press *Optimise y* (Optimise tab).")
#: The click modes (checkboxes: ticking one unticks the others).
MODES = ("finger", "contact", "joint")


def _vec(value) -> tuple[float, ...]:
    return tuple(float(v) for v in value)


def move_item(session: Session, name: str, **fields: Any) -> bool:
    """Contact (``position``) or joint (``origin``, ``axis``) ``name`` moved (gizmo or field), as one edit; a
    planar model's points stay in z = 0."""
    point = list(fields.get("position", fields.get("origin")))
    if session.planar:
        point[2] = 0.0
    kind = "contacts" if "position" in fields else "joints"
    fields["position" if kind == "contacts" else "origin"] = point
    return session.update_item(kind, name, **fields)


def set_compliance(session: Session, name: str, which: str, value) -> bool:
    """Contact ``name``'s compliance ``which`` ("force" or "torque") set to ``value``, as one edit."""
    comp = dict(session.item("contacts", name).get("compliance") or {})
    comp[which] = float(number(value, f"Compliance {which}", 1e-12))
    return session.update_item("contacts", name, compliance=comp)


def click_modes(gui: Any) -> dict[str, viser.GuiCheckboxHandle]:
    """The click modes' checkboxes (see :data:`MODES`): what a click on the object adds."""
    return {
        "finger": gui.add_checkbox("Add finger on click", initial_value=False,
                                   hint="A click on the object adds a contact there and a finger of "
                                        "'Joints per finger' revolute joints reaching it from outside"),
        "contact": gui.add_checkbox("Add contact on click", initial_value=False,
                                    hint="A click on the object adds a contact on 'New contact link'"),
        "joint": gui.add_checkbox("Add joint on click", initial_value=False,
                                  hint="A click on the object adds a joint outside it, above the point "
                                       "clicked, as a child of 'New joint parent'"),
    }


class NewModelFolder:
    """The *New model* folder: a blank model's name, object shape and size, length unit, mass and load."""

    def __init__(self, gui: Any, create: Callable[[Any], None]) -> None:
        with gui.add_folder("New model"):
            self.name = gui.add_text("Model name", "box grasp")
            self.shape = gui.add_dropdown("Object shape", list(SHAPES), initial_value="box")
            self.size = gui.add_vector3("Size (x, y, z)", (100.0, 100.0, 100.0), step=1.0,
                                        hint="box: its edges; sphere: x is the diameter; cylinder: x the "
                                             "diameter and z the height (axis z)")
            self.length = gui.add_dropdown("Length unit", list(LENGTH_UNITS), initial_value="mm")
            self.length.on_update(lambda _: self.show_unit())
            self.show_unit()
            self.mass = gui.add_number("Mass (kg)", 0.5, min=1e-9, max=1e9, step=0.001)
            self.load = gui.add_dropdown("Load", list(LOADS), initial_value=LOADS[0],
                                         hint="gravity: the weight m·g (N, g = 9.81 m/s²) along −z through the "
                                              "object's centre; the Explore tab's wrench can change it")
            self.button = gui.add_button("Create new model")
            self.button.on_click(create)

    def show_unit(self) -> None:
        """The size's label names the length unit chosen."""
        relabel(self.size, f"Size (x, y, z) ({self.length.value})")

    def model(self) -> dict:
        """The blank model the fields describe (:func:`~grasp_explorer.frontend.edits.blank_model`)."""
        mass = float(number(self.mass.value, "Mass (kg)", 1e-12))
        try:
            return blank_model(self.name.value, self.shape.value, number(self.size.value, "Size"), mass,
                               self.load.value, self.length.value)
        except ValueError as exc:
            raise InputError(str(exc)) from None


class NewItemsFolder:
    """The *New contacts and fingers* folder: the contact model, link, friction and compliance of what a
    click adds, and a new finger's joints, base link and stiffness."""

    def __init__(self, gui: Any) -> None:
        with gui.add_folder("New contacts and fingers"):
            self.model = gui.add_dropdown("New contact model", MODEL_OPTIONS, initial_value=MODEL_OPTIONS[0])
            self.link = gui.add_dropdown("New contact link", [NEAREST], initial_value=NEAREST,
                                         hint="(nearest link): the moving link with a joint nearest the click (a robot: "
                                              "the link whose mesh is nearest)")
            self.mu = gui.add_number("Friction μ (new)", DEFAULT_FRICTION, min=0.0, max=1e6, step=0.01)
            self.torsion = gui.add_number("Torsional friction (new)", 1.0, min=0.0, max=1e12, step=0.01,
                                          hint="soft fingers: the largest torsion per unit normal force "
                                               "(length units)")
            self.cf = gui.add_number("Compliance force (new)", DEFAULT_COMPLIANCE["force"], min=1e-12, max=1e12,
                                     step=1e-4, hint="length per force of each linear contact spring")
            self.ct = gui.add_number("Compliance torque (new)", DEFAULT_COMPLIANCE["torque"], min=1e-12, max=1e12,
                                     step=1e-4, hint="rad per (force·length) of each rotational contact spring")
            self.joints = gui.add_number("Joints per finger", 2, min=1, max=6, step=1)
            self.base = gui.add_dropdown("Finger base", ["ground"], initial_value="ground",
                                         hint="the fixed link new fingers are mounted on")
            self.stiffness = gui.add_number("Joint stiffness (new)", 100.0, min=1e-12, max=1e12, step=1.0,
                                            hint="k_p of each new joint's servo (force·length per rad)")

    def refresh(self, session: Session) -> None:
        """The links a new contact can go on, and the fixed links a finger can be mounted on (base first)."""
        self.link.options = [NEAREST] + session.link_names()
        if self.link.value not in self.link.options:
            self.link.value = NEAREST
        base = session.base_link()
        fixed = [base] + [n for n in session.fixed_link_names() if n != base]
        if list(self.base.options) != fixed:  # another model: its base link (a new model's palm)
            self.base.options = fixed
            self.base.value = base

    def contact(self) -> dict[str, Any]:
        """The new contact's model, friction, torsional friction and compliance (what applies to its model)."""
        model = self.model.value
        opts: dict[str, Any] = {"model": model, "friction": float(number(self.mu.value, "Friction μ (new)", 0.0))}
        compliance = {"force": float(number(self.cf.value, "Compliance force (new)", 1e-12))}
        if transmits_torsion(model):
            compliance["torque"] = float(number(self.ct.value, "Compliance torque (new)", 1e-12))
            opts["torsional_friction"] = float(number(self.torsion.value, "Torsional friction (new)", 0.0))
        opts["compliance"] = compliance
        if not has_friction(model):
            opts["friction"] = 0.0
        return opts

    def show_units(self, units: Units, joint_type: str = "revolute") -> None:
        """The fields' labels name the current model's units (a new finger's joints are revolute; a joint
        added by *Add joint* has ``joint_type``)."""
        relabel(self.torsion, f"Torsional friction (new, {units.torsional_friction})")
        relabel(self.cf, f"Compliance force (new, {units.compliance_force})")
        relabel(self.ct, f"Compliance torque (new, {units.compliance_torque})")
        relabel(self.stiffness, f"Joint stiffness (new, {units.stiffness(joint_type)})")

    def joint_stiffness(self) -> float:
        return float(number(self.stiffness.value, "Joint stiffness (new)", 1e-12))

    def finger_joints(self) -> int:
        return int(number(self.joints.value, "Joints per finger", 1, 6))


def contact_fields(gui: Any, ctx: TabContext) -> dict[str, tuple]:
    """The *Selected contact* folder's fields, as :class:`ItemEditor` takes them."""
    def upd(name: str, **f: Any) -> bool:
        return ctx.session.update_item("contacts", name, **f)
    return {
        "name": (gui.add_text("Contact name", ""), lambda c: c["name"], lambda n, v: upd(n, name=v), ""),
        "link": (gui.add_dropdown("Contact link", [BLANK]), lambda c: c["link"], lambda n, v: upd(n, link=v), BLANK),
        "model": (gui.add_dropdown("Contact model", MODEL_OPTIONS), lambda c: c["model"],
                  lambda n, v: upd(n, model=v), BLANK),
        "friction": (gui.add_number("Friction μ", 0.0, min=0.0, max=1e6, step=0.01),
                     lambda c: float(c.get("friction") or 0.0),
                     lambda n, v: upd(n, friction=float(number(v, "Friction μ", 0.0))), 0.0),
        "torsional_friction": (gui.add_number("Torsional friction", 0.0, min=0.0, max=1e12, step=0.01),
                               lambda c: float(c.get("torsional_friction") or 0.0),
                               lambda n, v: upd(n, torsional_friction=float(number(v, "Torsional friction", 0.0))),
                               0.0),
        "compliance_force": (gui.add_number("Compliance force", 0.0, min=0.0, max=1e12, step=1e-4),
                             lambda c: float((c.get("compliance") or {}).get("force") or 0.0),
                             lambda n, v: set_compliance(ctx.session, n, "force", v), 0.0),
        "compliance_torque": (gui.add_number("Compliance torque", 0.0, min=0.0, max=1e12, step=1e-4),
                              lambda c: float((c.get("compliance") or {}).get("torque") or 0.0),
                              lambda n, v: set_compliance(ctx.session, n, "torque", v), 0.0),
        "position": (gui.add_vector3("Contact position", (0.0, 0.0, 0.0), step=0.001),
                     lambda c: _vec(c["position"]), lambda n, v: move_item(ctx.session, n, position=list(v)),
                     (0.0, 0.0, 0.0)),
        "normal": (gui.add_vector3("Contact normal", (0.0, 0.0, 0.0), step=0.0001),
                   lambda c: _vec(c["normal"]), lambda n, v: upd(n, normal=list(v)), (0.0, 0.0, 0.0)),
    }


def joint_fields(gui: Any, ctx: TabContext) -> dict[str, tuple]:
    """The *Joints* folder's fields of the selected joint, as :class:`ItemEditor` takes them."""
    def upd(name: str, **f: Any) -> bool:
        return ctx.session.update_item("joints", name, **f)

    def child_of(joint: str, new: str) -> bool:
        return ctx.session.rename_link(ctx.session.item("joints", joint)["child"], str(new))
    return {
        "name": (gui.add_text("Joint name", ""), lambda j: j["name"], lambda n, v: upd(n, name=v), ""),
        "type": (gui.add_dropdown("Joint type", [BLANK]), lambda j: j.get("type", "revolute"),
                 lambda n, v: upd(n, type=v), BLANK),
        "parent": (gui.add_dropdown("Joint parent", [BLANK]), lambda j: j.get("parent", "ground"),
                   lambda n, v: upd(n, parent=v), BLANK),
        "child": (gui.add_text("Joint child link", ""), lambda j: j["child"], child_of, ""),
        "origin": (gui.add_vector3("Joint origin", (0.0, 0.0, 0.0), step=0.001),
                   lambda j: _vec(j.get("origin", [0, 0, 0])), lambda n, v: move_item(ctx.session, n, origin=list(v)),
                   (0.0, 0.0, 0.0)),
        "axis": (gui.add_vector3("Joint axis", (0.0, 0.0, 0.0), step=0.0001), lambda j: _vec(j["axis"]),
                 lambda n, v: upd(n, axis=list(v)), (0.0, 0.0, 0.0)),
        "stiffness": (gui.add_number("Joint stiffness", 0.0, min=0.0, max=1e12, step=1.0),
                      lambda j: float(j["stiffness"]),
                      lambda n, v: upd(n, stiffness=float(number(v, "Joint stiffness", 1e-12))), 0.0),
    }


class LinksFolder:
    """The *Links* folder: add a fixed link by name, delete one."""

    def __init__(self, gui: Any, ctx: TabContext) -> None:
        with gui.add_folder("Links", expand_by_default=False):
            self.name = gui.add_text("New fixed link", "palm2")
            self.add_button = gui.add_button("Add fixed link")
            self.add_button.on_click(ctx.guarded(lambda _: ctx.do(lambda: ctx.session.add_link(self.name.value))))
            self.pick = gui.add_dropdown("Fixed link to delete", [NONE], initial_value=NONE)
            self.delete_button = gui.add_button("Delete link")
            self.delete_button.on_click(ctx.guarded(lambda _: ctx.do(lambda: ctx.session.delete_link(self.pick.value))))

    def refresh(self, session: Session) -> None:
        self.pick.options = [NONE] + [link["name"] for link in session.model.get("links", [])]


class BuildPanel:
    """The Build tab of one tab (build it inside the tab's container): a hint, Undo and the click modes,
    then one folder each (:class:`NewModelFolder`, :class:`NewItemsFolder`, the selected contact's and
    joint's :class:`ItemEditor`, :class:`LinksFolder`, the files)."""

    def __init__(self, ctx: TabContext) -> None:
        self.ctx = ctx
        self.quiet = Quiet()
        self.hover = HoverPreview(ctx.client)
        gui = ctx.client.gui
        gui.add_markdown(HINT)
        self.cone_hint = gui.add_markdown(CONE_HINT, visible=False)
        self.undo_button = gui.add_button("Undo last edit")
        self.undo_button.on_click(ctx.guarded(lambda _: ctx.do(ctx.session.undo)))
        self.mode = click_modes(gui)
        self.click_add = self.mode["contact"]
        for key, box in self.mode.items():
            box.on_update(ctx.guarded(lambda _, key=key: self._mode_changed(key)))
        self.robot = RobotFolder(gui, ctx, self.quiet)
        self.new = NewModelFolder(gui, ctx.guarded(lambda _: self.new_model()))
        self.adding = NewItemsFolder(gui)
        with gui.add_folder("Selected contact"):
            contact_pick = gui.add_dropdown("Selected contact", [NONE], initial_value=NONE)
            self.contacts = ItemEditor(ctx, self.quiet, "contacts", contact_pick, contact_fields(gui, ctx),
                                       gui.add_button("Delete contact"), lambda n: ctx.session.delete_contact(n),
                                       self.draw_gizmo)
            self.contacts.set_options("model", MODEL_OPTIONS)
            self.contacts.applies = {"friction": lambda c: has_friction(c["model"]),
                                     "torsional_friction": lambda c: transmits_torsion(c["model"]),
                                     "compliance_torque": lambda c: transmits_torsion(c["model"])}
        self._joints_folder(gui)
        self.links = LinksFolder(gui, ctx)
        self.robot.locked = [self.add_joint_button, self.joint_parent, self.new_joint_type, self.joints.pick,
                             self.mode["finger"], self.mode["joint"], self.links.add_button, self.links.delete_button]
        with gui.add_folder("Files", expand_by_default=False):
            self.upload = gui.add_upload_button("Upload model JSON, URDF or zip", mime_type=UPLOAD_ACCEPT,
                                                hint="a model's JSON, a robot's .urdf, or a .zip of a URDF with its meshes")
            self.upload.on_upload(ctx.guarded(lambda _: self.uploaded()))
            self.download = gui.add_button("Download model JSON")
            self.download.on_click(ctx.guarded(lambda _: self.send_model()))

    def _joints_folder(self, gui: Any) -> None:
        """The *Joints* folder: the selected joint's fields, and where a new joint goes."""
        ctx = self.ctx
        with gui.add_folder("Joints"):
            joint_pick = gui.add_dropdown("Selected joint", [NONE], initial_value=NONE)
            self.joints = ItemEditor(ctx, self.quiet, "joints", joint_pick, joint_fields(gui, ctx),
                                     gui.add_button("Delete joint"), lambda n: ctx.session.delete_joint(n),
                                     self._joint_selected)
            self.joints.set_options("type", JOINT_TYPES)
            self.joint_parent = gui.add_dropdown("New joint parent", ["ground"], initial_value="ground",
                                                 hint="the link a new joint is added to (after a finger: its tip)")
            self.new_joint_type = gui.add_dropdown("New joint type", JOINT_TYPES, initial_value="revolute")
            self.new_joint_type.on_update(ctx.guarded(lambda _: self.show_units()))
            self.add_joint_button = gui.add_button("Add joint at the parent link's end")
            self.add_joint_button.on_click(ctx.guarded(lambda _: self.add_joint()))

    # ---------------------------------------------------------------- panel
    def show_cones(self, states: Optional[list[str]]) -> None:
        """The cone hint shown while a grasp has contacts and none is inside its cone (``states``: the
        contacts' cone states, ContactRow.state; None: no forces, a draft)."""
        show = bool(states) and "inside" not in states
        if bool(self.cone_hint.visible) != show:
            self.cone_hint.visible = show

    def refresh(self) -> None:
        """The dropdowns list the current model's links, contacts and joints; the fields show the selection."""
        s = self.ctx.session
        with self.quiet():
            links = s.link_names()
            self.adding.refresh(s)
            self.joint_parent.options = links
            if self.joint_parent.value not in links:
                self.joint_parent.value = links[-1]
            self.contacts.set_options("link", links)
            self.joints.set_options("parent", links)
            self.contacts.set_names(s.contact_names())
            self.joints.set_names(s.joint_names())
            self.links.refresh(s)
            self.robot.refresh()
        self._robot_modes(bool(s.model.get("robot")))
        self.contacts.sync()
        self.joints.sync()
        self.show_units()
        if self.hover.enabled:  # a planar model's preview keeps to the plane
            self.hover.configure(True, s.planar)

    def show_units(self) -> None:
        """Every field with a unit names it, in the current model's units (a joint's stiffness in its
        type's: the selected joint's, and for a new one *New joint type*)."""
        units = Units.of_model(self.ctx.session.model)
        self.adding.show_units(units, self.new_joint_type.value)
        for key, label in CONTACT_UNITS.items():
            relabel(self.contacts.fields[key][0], label(units))
        joint = self.joints.item()
        joint_type = str((joint or {}).get("type", "revolute"))
        for key, label in JOINT_UNITS.items():
            relabel(self.joints.fields[key][0], label(units, joint_type))

    def _mode_changed(self, key: str) -> None:
        if self.quiet.on:
            return
        on = self.mode[key].value
        with self.quiet():
            if on:
                for other, box in self.mode.items():
                    if other != key and box.value:
                        box.value = False
        self.hover.configure(any(b.value for b in self.mode.values()), self.ctx.session.planar)
        self.draw_gizmo()

    def _segment(self) -> float:
        """The length of a new finger's segments: a quarter of the scene's size."""
        scene = self.ctx.scene
        return 0.25 * (float(np.linalg.norm(scene.mesh.extents)) if scene.mesh is not None else 1.0)

    def new_model(self) -> None:
        """The *New model* folder's model replaces the current one (undoable)."""
        model = self.new.model()
        self.ctx.load_new_model(lambda: self.ctx.session.new_model(model))

    # ---------------------------------------------------------------- clicks
    def scene_click(self, event: viser.SceneNodePointerEvent) -> None:
        """A click on the object: a finger, a contact or a joint where the ray meets it (the mode ticked)."""
        ctx = self.ctx
        mode = next((k for k, box in self.mode.items() if box.value), None)
        if mode is None or ctx.scene.mesh is None:
            return
        hit = pick_surface(ctx.scene.mesh, np.asarray(event.ray_origin) / ctx.scene.k, event.ray_direction)
        if hit is None:
            return
        point, normal = hit
        s = ctx.session
        before = set(s.link_names())
        if mode == "finger":
            joints, stiffness = self.adding.finger_joints(), self.adding.joint_stiffness()
            ctx.do(lambda: s.add_finger(point, normal, joints, self._segment(), self.adding.base.value,
                                        self.adding.contact(), stiffness))
        elif mode == "contact":
            self._add_contact(point, normal, s.nearest_link(point) if self.adding.link.value == NEAREST
                              else self.adding.link.value)
        else:
            seg = self._segment()
            origin = np.asarray(point, float) - seg * np.asarray(normal, float)
            taken = [j.get("origin", [0, 0, 0]) for j in s.model.get("joints", [])]
            origin = free_origin(origin, taken, seg, -np.asarray(normal, float))
            self._add_joint_at(origin)
        self._after_add(before)

    def _add_contact(self, point, normal, link: str) -> None:
        """A contact at ``point`` (inward ``normal``) on ``link`` with the *New contacts* values (a robot
        model's: its other contacts' friction and compliance, :func:`~..edits.new_contact_options`)."""
        s = self.ctx.session
        opts = new_contact_options(s.model, self.adding.contact())
        self.ctx.do(lambda: s.add_contact(point, normal, link, opts["model"], friction=opts["friction"],
                                          torsional_friction=opts.get("torsional_friction"),
                                          compliance=opts["compliance"]))

    def contact_from_link_click(self, link: str, point: np.ndarray) -> None:
        """A click on a robot's link ``link`` at ``point`` (world, model units): a contact on ``link`` at the
        object's surface point nearest ``point``, its normal the object's inward normal there
        (:func:`~..robot_picking.nearest_object_point`), one undoable edit; the new contact is selected."""
        s = self.ctx.session
        if self.ctx.scene.mesh is None:
            return
        if link not in s.link_names():
            raise InputError(f"no link named {link!r} to put a contact on")
        on_object, normal = nearest_object_point(self.ctx.scene.mesh, point)
        before = set(s.link_names())
        self._add_contact(on_object, normal, link)
        self._after_add(before)

    def link_click(self, link: str, event: viser.SceneNodePointerEvent) -> None:
        """A click on the mesh of a robot's link ``link`` (its node's on_click; scene units) while *Add
        contact on click* is ticked: :meth:`contact_from_link_click` where the ray meets the link."""
        posed = self.ctx.session.robot
        if not self.mode["contact"].value or posed is None or link not in posed.poses:
            return
        origin = np.asarray(event.ray_origin, float) / self.ctx.scene.k
        self.contact_from_link_click(link, link_ray_point(posed, link, origin, event.ray_direction))

    def _robot_modes(self, robot: bool) -> None:
        """A robot model's joints are its URDF's: a click adds contacts only (no finger, no joint)."""
        for key in ("finger", "joint"):
            if robot and self.mode[key].value:
                self.mode[key].value = False
            self.mode[key].disabled = robot
        self.add_joint_button.disabled = robot

    def _after_add(self, links_before: set) -> None:
        """After an addition: the new contact is selected, and new joints chain onto the newest link."""
        s = self.ctx.session
        new_links = [n for n in s.link_names() if n not in links_before]
        if new_links:
            with self.quiet():
                self.joint_parent.value = new_links[-1]
        names = s.contact_names()
        if names and self.contacts.selected != names[-1] and self.mode["joint"].value is False:
            self.contacts.select(names[-1])

    # ---------------------------------------------------------------- joints
    def _new_axis(self, parent: str) -> list[float]:
        """A new joint's axis: its parent joint's (a chain bends in one plane), else z on a planar model,
        else perpendicular to the screen (along the camera's view)."""
        s = self.ctx.session
        own = [j for j in s.model.get("joints", []) if j["child"] == parent]
        if own:
            return list(own[0]["axis"])
        if s.planar:
            return [0.0, 0.0, 1.0]
        try:
            cam = self.ctx.client.camera
            d = np.subtract(cam.position, cam.look_at)
        except Exception:  # noqa: BLE001 - before the client's first camera message
            d = np.array([1.0, 0.0, 0.0])
        d = np.asarray(d, float)
        if np.linalg.norm(d) < 1e-12:
            d = np.array([1.0, 0.0, 0.0])
        return (d / np.linalg.norm(d)).tolist()

    def _add_joint_at(self, origin) -> None:
        s = self.ctx.session
        parent = self.joint_parent.value
        stiffness = self.adding.joint_stiffness()
        axis = self._new_axis(parent)
        self.ctx.do(lambda: s.add_chained_joint(parent, origin, axis, self.new_joint_type.value, stiffness))

    def add_joint(self) -> None:
        """A joint from *New joint parent* to a new link, at the parent link's end (never on another joint)."""
        ctx = self.ctx
        s = ctx.session
        before = set(s.link_names())
        center = ctx.scene.mesh.bounds.mean(0) if ctx.scene.mesh is not None else np.zeros(3)
        origin = s.chained_joint_origin(self.joint_parent.value, self._segment(), center)
        self._add_joint_at(origin)
        self._after_add(before)

    def _joint_selected(self) -> None:
        """A joint was selected: new joints chain onto its child link; its gizmo."""
        j = self.joints.item()
        if j is not None and j["child"] in self.joint_parent.options:
            with self.quiet():
                self.joint_parent.value = j["child"]
        self.show_units()
        self.draw_gizmo()

    def draw_gizmo(self) -> None:
        """A gizmo on the selected contact (drag to move; the normal stays) or joint (drag to move the
        origin, rotate to turn the axis)."""
        scene, s = self.ctx.scene, self.ctx.session
        scene.remove_gizmo()
        if any(box.value for box in self.mode.values()):  # adding on click: a gizmo would catch the clicks
            return
        if self.contacts.selected is not None:
            c = self.contacts.item()
            if c is not None:
                name = c["name"]
                scene.show_gizmo(name, np.asarray(c["position"], float), rotations=False,
                                 on_release=lambda p, _R: self.ctx.do(lambda: move_item(s, name, position=p)))
        elif self.joints.selected is not None:
            j = self.joints.item()
            if j is not None:
                name, axis0 = j["name"], np.asarray(j["axis"], float)
                scene.show_gizmo(name, np.asarray(j.get("origin", [0, 0, 0]), float), rotations=True,
                                 on_release=lambda p, R: self.ctx.do(
                                     lambda: move_item(s, name, origin=p, axis=(R @ axis0).tolist())))

    # ----------------------------------------------------------------- files
    def uploaded(self) -> None:
        """A model JSON, a URDF or a zip of one was uploaded: load it (an edit, undoable)."""
        ctx = self.ctx
        f = self.upload.value
        clear_notice(getattr(self, "refused", None))  # an earlier refusal's notification
        try:
            model, robot = read_model_upload(f.content, f.name)
        except InputError as exc:  # not JSON, nested too deeply, not a robot that can be read
            ctx.show_error(str(exc))
            self.refused = refused_notice(ctx.client, str(exc))
            return
        ctx.load_new_model(lambda: load_upload(ctx.session, model, robot))

    def send_model(self) -> None:
        """The current model to the browser, as a JSON file under its own name, its numbers as the
        fields show them (:func:`~grasp_explorer.frontend.rounding.json_bytes`: no −0.0, no rounding noise)."""
        s = self.ctx.session
        self.ctx.client.send_file_download(s.file_name(), json_bytes(s.model),
                                           save_immediately=True)
