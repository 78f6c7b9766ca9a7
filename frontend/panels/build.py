"""The *Build* tab: edit the model — undo, contacts (added by a click on the object, moved with a gizmo
or the fields), joints, fixed links, and the model's JSON file (upload, download)."""

from __future__ import annotations

import json
from typing import Any, Callable, Optional

import numpy as np
import viser

from grasp_explorer.engine.contacts import CONTACT_MODELS

from ..geometry import pick_surface
from .base import Quiet, TabContext

#: The contact models a dropdown offers, the default first.
MODEL_OPTIONS = ["hard_finger"] + [m for m in CONTACT_MODELS if m != "hard_finger"]
NONE = "(none)"


class ItemEditor:
    """The selected contact or joint (``kind`` "contacts" or "joints"): its dropdown, its field
    widgets (one per model field) and its Delete button; a changed field is one undoable edit."""

    def __init__(self, ctx: TabContext, quiet: Quiet, kind: str, pick: viser.GuiDropdownHandle,
                 fields: dict[str, viser.GuiInputHandle], delete_button: viser.GuiButtonHandle,
                 delete: Callable[[str], bool], on_select: Callable[[], None],
                 defaults: Optional[dict[str, Any]] = None) -> None:
        self.ctx, self.quiet, self.kind = ctx, quiet, kind
        self.pick, self.fields, self.defaults = pick, fields, defaults or {}
        self.delete, self.on_select = delete, on_select
        self.selected: Optional[str] = None
        pick.on_update(ctx.guarded(lambda _: self.select()))
        for key, widget in fields.items():
            widget.on_update(ctx.guarded(lambda _, key=key, widget=widget: self.field_changed(key, _model_value(widget))))
        delete_button.on_click(ctx.guarded(lambda _: self.delete_selected()))

    def item(self) -> Optional[dict]:
        """The selected item in the current model (None: none selected, or gone)."""
        return self.ctx.session.item(self.kind, self.selected)

    def select(self) -> None:
        """The dropdown changed: select that item, show its fields."""
        name = self.pick.value
        self.selected = None if name == NONE else name
        self.sync()
        self.on_select()

    def sync(self) -> None:
        """The fields show the selected item."""
        item = self.item()
        if item is None:
            return
        with self.quiet():
            for key, widget in self.fields.items():
                value = item.get(key, self.defaults.get(key))
                widget.value = tuple(value) if isinstance(value, list) else value

    def set_names(self, names: list[str]) -> None:
        """The model's items (after an edit): a selection that is gone is dropped."""
        options = [NONE] + names
        self.pick.options = options
        if self.selected not in options:
            self.selected = None
            self.pick.value = NONE

    def field_changed(self, key: str, value: Any) -> None:
        if self.quiet.on or self.selected is None:
            return
        current = self.item()
        if current is None or current.get(key) == value:
            return
        name = self.selected
        self.ctx.do(lambda: self.ctx.session.update_item(self.kind, name, **{key: value}))

    def delete_selected(self) -> None:
        if self.selected is not None:
            name, self.selected = self.selected, None
            self.ctx.do(lambda: self.delete(name))


class BuildPanel:
    """The Build tab of one tab (build it inside the tab's container)."""

    def __init__(self, ctx: TabContext) -> None:
        self.ctx = ctx
        self.quiet = Quiet()
        s = ctx.session
        gui = ctx.client.gui
        self.undo_button = gui.add_button("Undo last edit")
        self.undo_button.on_click(ctx.guarded(lambda _: ctx.do(s.undo)))
        with gui.add_folder("Contacts"):
            self.click_add = gui.add_checkbox("Add contact on click", initial_value=False)
            self.new_model = gui.add_dropdown("New contact model", MODEL_OPTIONS, initial_value=MODEL_OPTIONS[0])
            self.new_link = gui.add_dropdown("New contact link", ["ground"], initial_value="ground")
            contact_pick = gui.add_dropdown("Selected contact", [NONE], initial_value=NONE)
            contact_fields = {"model": gui.add_dropdown("Contact model", MODEL_OPTIONS),
                              "link": gui.add_dropdown("Contact link", ["ground"]),
                              "position": gui.add_vector3("Contact position", (0.0, 0.0, 0.0), step=0.001),
                              "normal": gui.add_vector3("Contact normal", (0.0, 0.0, 1.0), step=0.0001)}
            self.contacts = ItemEditor(ctx, self.quiet, "contacts", contact_pick, contact_fields,
                                       gui.add_button("Delete contact"), s.delete_contact, self.draw_gizmo)
        with gui.add_folder("Joints", expand_by_default=False):
            joint_pick = gui.add_dropdown("Selected joint", [NONE], initial_value=NONE)
            self.joint_parent = gui.add_dropdown("Joint parent", ["ground"])
            joint_fields = {"parent": self.joint_parent,
                            "origin": gui.add_vector3("Joint origin", (0.0, 0.0, 0.0), step=0.001),
                            "axis": gui.add_vector3("Joint axis", (1.0, 0.0, 0.0), step=0.0001)}
            self.joints = ItemEditor(ctx, self.quiet, "joints", joint_pick, joint_fields,
                                     gui.add_button("Delete joint"), s.delete_joint, self.draw_gizmo,
                                     defaults={"origin": [0, 0, 0]})
            self.add_joint_button = gui.add_button("Add joint (child of the joint parent)")
            self.add_joint_button.on_click(ctx.guarded(lambda _: self.add_joint()))
        with gui.add_folder("Links", expand_by_default=False):
            self.link_name = gui.add_text("New fixed link", "palm2")
            self.add_link_button = gui.add_button("Add fixed link")
            self.add_link_button.on_click(ctx.guarded(lambda _: ctx.do(lambda: s.add_link(self.link_name.value))))
            self.link_pick = gui.add_dropdown("Fixed link to delete", [NONE], initial_value=NONE)
            self.delete_link_button = gui.add_button("Delete link")
            self.delete_link_button.on_click(ctx.guarded(lambda _: ctx.do(lambda: s.delete_link(self.link_pick.value))))
        with gui.add_folder("Files", expand_by_default=False):
            self.upload = gui.add_upload_button("Upload model JSON", mime_type="application/json")
            self.upload.on_upload(ctx.guarded(lambda _: self.uploaded()))
            self.download = gui.add_button("Download model JSON")
            self.download.on_click(ctx.guarded(lambda _: self.send_model()))

    def refresh(self) -> None:
        """The dropdowns list the current model's links, contacts and joints."""
        s = self.ctx.session
        with self.quiet():
            links = s.link_names()
            self.new_link.options = links
            self.contacts.fields["link"].options = links
            self.joint_parent.options = links
            self.contacts.set_names(s.contact_names())
            self.joints.set_names(s.joint_names())
            self.link_pick.options = [NONE] + [link["name"] for link in s.model.get("links", [])]
        self.contacts.sync()

    # ------------------------------------------------------------- contacts
    def scene_click(self, event: viser.SceneNodePointerEvent) -> None:
        """A click on the object: with *Add contact on click*, a contact where the ray meets it."""
        ctx = self.ctx
        if not self.click_add.value or ctx.scene.mesh is None:
            return
        hit = pick_surface(ctx.scene.mesh, np.asarray(event.ray_origin) / ctx.scene.k, event.ray_direction)
        if hit is None:
            return
        point, normal = hit
        ctx.do(lambda: ctx.session.add_contact(point, normal, self.new_link.value, self.new_model.value))

    def draw_gizmo(self) -> None:
        """A gizmo on the selected contact (drag to move; the normal stays) or joint (drag to move the
        origin, rotate to turn the axis)."""
        scene = self.ctx.scene
        scene.remove_gizmo()
        if self.contacts.selected is not None:
            c = self.contacts.item()
            if c is not None:
                name = c["name"]
                scene.show_gizmo(name, np.asarray(c["position"], float), rotations=False,
                                 on_release=lambda p, _R: self._moved(name, position=p))
        elif self.joints.selected is not None:
            j = self.joints.item()
            if j is not None:
                name, axis0 = j["name"], np.asarray(j["axis"], float)
                scene.show_gizmo(name, np.asarray(j.get("origin", [0, 0, 0]), float), rotations=True,
                                 on_release=lambda p, R: self._moved(name, origin=p, axis=(R @ axis0).tolist()))

    def _moved(self, name: str, **fields: Any) -> None:
        """The gizmo of contact (``position``) or joint (``origin``, ``axis``) ``name`` was let go."""
        s = self.ctx.session
        point = fields.get("position", fields.get("origin"))
        if s.planar:  # a planar model's points stay in z = 0
            point[2] = 0.0
        kind = "contacts" if "position" in fields else "joints"
        self.ctx.do(lambda: s.update_item(kind, name, **fields))

    # ---------------------------------------------------------------- joints
    def add_joint(self) -> None:
        """A revolute joint from the joint parent to a new link, beside the object."""
        ctx = self.ctx
        parent = self.joint_parent.value
        existing = set(ctx.session.link_names())
        child = next(f"link{k}" for k in range(1, 10_000) if f"link{k}" not in existing)
        mesh = ctx.scene.mesh
        origin = mesh.bounds[0] - 0.2 * ctx.scene.scale if mesh is not None else np.zeros(3)
        ctx.do(lambda: ctx.session.add_joint(parent, child, origin, (1.0, 0.0, 0.0)))

    # ----------------------------------------------------------------- files
    def uploaded(self) -> None:
        """A model JSON was uploaded: load it (an edit, undoable)."""
        ctx = self.ctx
        f = self.upload.value
        try:
            model = json.loads(f.content.decode("utf-8"))
        except (UnicodeDecodeError, json.JSONDecodeError) as exc:
            ctx.show_error(f"{f.name}: not a JSON file ({exc})")
            return
        if not isinstance(model, dict):
            ctx.show_error(f"{f.name}: a model must be a JSON object")
            return
        ctx.load_new_model(lambda: ctx.session.load_model_dict(model))

    def send_model(self) -> None:
        """The current model to the browser, as a JSON file."""
        s = self.ctx.session
        name = (s.preset or s.model.get("name") or "model").replace(" ", "_")
        self.ctx.client.send_file_download(f"{name}.json", json.dumps(s.model, indent=2).encode(),
                                           save_immediately=True)


def _model_value(widget: viser.GuiInputHandle) -> Any:
    """A field widget's value as the model writes it (a list for a vector)."""
    value = widget.value
    return list(value) if isinstance(value, tuple) else value
