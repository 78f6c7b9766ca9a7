"""The *View* and *Labels* folders at the top of the panel: camera presets and which labels the scene shows."""

from __future__ import annotations

from ..scene import LABEL_GROUPS, NAMED_VIEWS
from .base import TabContext

VIEWS = tuple(name.capitalize() for name in NAMED_VIEWS)


class ViewPanel:
    """Camera buttons (fit, front, side, top, the model's view) and a checkbox per label group."""

    def __init__(self, ctx: TabContext) -> None:
        self.ctx = ctx
        gui = ctx.client.gui
        with gui.add_folder("View", expand_by_default=True):
            self.views = gui.add_button_group("Camera", VIEWS)
            self.views.on_click(ctx.guarded(lambda ev: self.view(str(ev.target.value))))
        with gui.add_folder("Labels", expand_by_default=False):
            self.boxes = {}
            for key, label in LABEL_GROUPS:
                box = gui.add_checkbox(f"Label {label}", initial_value=ctx.view_state.labels[key])
                box.on_update(ctx.guarded(lambda ev, key=key: self.labels(key, bool(ev.target.value))))
                self.boxes[key] = box

    def refresh(self) -> None:
        """The checkboxes show which label groups the scene draws (a new model sets its defaults)."""
        for key, box in self.boxes.items():
            if box.value != self.ctx.view_state.labels[key]:
                box.value = self.ctx.view_state.labels[key]

    def view(self, which: str) -> None:
        """Move the camera to one of VIEWS."""
        with self.ctx.lock:
            scene = self.ctx.scene
            scene.set_camera(scene.named_view(which.lower()))

    def labels(self, group: str, on: bool) -> None:
        """Show or hide a label group (magnitudes are drawn with the forces)."""
        with self.ctx.lock:
            if self.ctx.view_state.labels[group] == on:
                return
            self.ctx.scene.set_labels(group, on)
            if group in ("forces", "magnitudes"):
                self.ctx.redraw_forces()  # the force labels (a presenter passes them on from there)
                return
        teach = getattr(self.ctx, "teach", None)
        if teach is not None:
            teach.changed()  # a presenter passes the labels on
