"""The *View* and *Labels* folders at the top of the panel: camera presets and which labels the scene shows
(the label groups of the tab's view state, ``labels``)."""

from __future__ import annotations

from ..scene import NAMED_VIEWS
from ..view_state import LABEL_GROUPS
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
                box = gui.add_checkbox(f"Label {label}", initial_value=ctx.view_state.label_on(key))
                box.on_update(ctx.guarded(lambda ev, key=key: self.labels(key, bool(ev.target.value))))
                self.boxes[key] = box

    def refresh(self) -> None:
        """The checkboxes show which label groups the scene draws (a new model sets its defaults)."""
        view = self.ctx.view_state
        for key, box in self.boxes.items():
            if box.value != view.label_on(key):
                box.value = view.label_on(key)

    def view(self, which: str) -> None:
        """Move the camera to one of VIEWS."""
        with self.ctx.lock:
            scene = self.ctx.scene
            scene.set_camera(scene.named_view(which.lower()))

    def labels(self, group: str, on: bool) -> None:
        """Show or hide a label group (magnitudes are drawn with the forces)."""
        ctx = self.ctx
        with ctx.lock:
            if ctx.view_state.label_on(group) == on:
                return
            ctx.scene.set_labels(group, on)  # the nodes shown or hidden, and the tab's view state written
            if group in ("forces", "magnitudes"):
                ctx.redraw_forces()  # the force labels (a presenter passes them on from there)
                return
        ctx.view_changed()  # a presenter passes the labels on
