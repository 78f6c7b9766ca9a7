"""The *View* and *Labels* folders at the top of the panel: camera presets, the fixed arrow scale (the tab's
view state's ``arrows.scale``) and which labels the scene shows (the label groups of the view state,
``labels``)."""

from __future__ import annotations

from dataclasses import replace
from typing import Optional

from ..field_units import relabel
from ..inputs import MAX_MAGNITUDE, number
from ..scene import NAMED_VIEWS
from ..units import Units
from ..view_state import LABEL_GROUPS, MIN_ARROW_SCALE
from .base import Quiet, TabContext

VIEWS = tuple(name.capitalize() for name in NAMED_VIEWS)


class ViewPanel:
    """Camera buttons (fit, front, side, top, the model's view) and a checkbox per label group."""

    def __init__(self, ctx: TabContext) -> None:
        self.ctx = ctx
        self.quiet = Quiet()
        gui = ctx.client.gui
        with gui.add_folder("View", expand_by_default=True):
            self.views = gui.add_button_group("Camera", VIEWS)
            self.views.on_click(ctx.guarded(lambda ev: self.view(str(ev.target.value))))
            self.fixed = gui.add_checkbox(
                "Fixed arrow scale", initial_value=False,
                hint="On: t, t_p and the optimum are drawn at the force per scene unit below in every picture, "
                     "so that a slider's change shows as a change of length. Off: each picture is scaled to "
                     "its largest force (the Explore tab's Arrow scale).")
            self.fixed.on_update(ctx.guarded(lambda _: self.scale_changed()))
            self.scale_in = gui.add_number(
                "Force per scene unit (N)", initial_value=1.0, min=MIN_ARROW_SCALE, max=MAX_MAGNITUDE, step=0.001,
                hint="The fixed arrow scale: force (the model's unit, e.g. N) per scene unit of arrow beyond "
                     "its short stub; the scene is 2 units across.")
            self.scale_in.on_update(ctx.guarded(lambda _: self.scale_changed()))
            self.fix_button = gui.add_button("Fix the current scale",
                                             hint="Keep the scale the arrows are drawn at now, for every picture")
            self.fix_button.on_click(ctx.guarded(lambda _: self.fix_current()))
        with gui.add_folder("Labels", expand_by_default=False):
            self.boxes = {}
            for key, label in LABEL_GROUPS:
                box = gui.add_checkbox(f"Label {label}", initial_value=ctx.view_state.label_on(key))
                box.on_update(ctx.guarded(lambda ev, key=key: self.labels(key, bool(ev.target.value))))
                self.boxes[key] = box

    def refresh(self) -> None:
        """The checkboxes show which label groups the scene draws (a new model sets its defaults) and the
        fixed arrow scale (a presenter's)."""
        view = self.ctx.view_state
        scale = view.arrows.scale
        system = getattr(self.ctx.session, "system", None)
        if system is not None:  # the force unit of the model shown
            relabel(self.scale_in, f"Force per scene unit ({Units.of(system.units).force})")
        with self.quiet():
            if bool(self.fixed.value) != (scale is not None):
                self.fixed.value = scale is not None
            if scale is not None and float(self.scale_in.value) != scale:
                self.scale_in.value = scale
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

    # ------------------------------------------------------------ arrow scale
    def scale_changed(self) -> None:
        """The fixed-scale checkbox or its number changed: the view state's ``arrows.scale`` follows."""
        if self.quiet.on:
            return
        scale = float(number(self.scale_in.value, "Force per scene unit", MIN_ARROW_SCALE, MAX_MAGNITUDE))
        self.set_scale(scale if self.fixed.value else None)

    def fix_current(self) -> None:
        """*Fix the current scale*: the scale of the picture shown now, for every picture."""
        scale = self.ctx.scene.arrow_scale
        if scale is None:  # nothing drawn yet (a draft)
            return
        with self.quiet():
            self.scale_in.value = float(f"{scale:.4g}")
            self.fixed.value = True
        self.set_scale(float(self.scale_in.value))

    def set_scale(self, scale: Optional[float]) -> None:
        """Draw the arrows at ``scale`` force units per scene unit (None: each picture to its largest force)."""
        ctx = self.ctx
        with ctx.lock:
            if ctx.view_state.arrows.scale == scale:
                return
            ctx.view_state.arrows = replace(ctx.view_state.arrows, scale=scale)
            ctx.redraw_forces()  # (a presenter passes the view state on from there)
