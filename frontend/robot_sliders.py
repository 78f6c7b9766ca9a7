"""The *Robot joints* folder of the Build tab (a robot model only): one slider per actuated URDF joint, in the
URDF's units (rad, or m for a prismatic joint), over the joint's limits (±π without limits); moving
one poses the robot (:meth:`~grasp_explorer.frontend.session_items.SessionItems.set_robot_joints`: the
contacts move with their links, the object stays) as one undoable edit, and the scene is redrawn.
"""

from __future__ import annotations

import math
from typing import Any, Optional

from .panels.base import Quiet, TabContext
from .text import md_text, plain_text

#: At most this many joint sliders are shown (the first in the URDF's order).
MAX_SLIDERS = 40
#: A prismatic joint without limits slides this far either way (metres).
PRISMATIC_SPAN_M = 0.1
#: Slider steps per range.
STEPS = 200

NOTE = ("Joints come from the URDF: pose the robot with these sliders (each move is an edit: "
        "*Undo last edit* steps back; the contacts move with their links, the object stays).")


def slider_range(joint: Any) -> tuple[float, float]:
    """A URDF joint's slider range: its limits, else ±π (revolute) or ±:data:`PRISMATIC_SPAN_M`."""
    span = math.pi if joint.revolute else PRISMATIC_SPAN_M
    lo = joint.lower if joint.lower is not None else -span
    hi = joint.upper if joint.upper is not None else span
    if not hi > lo:
        lo, hi = lo - 0.5 * span, lo + 0.5 * span
    return float(lo), float(hi)


class RobotFolder:
    """The folder and its sliders, rebuilt when the robot or its actuated joints change."""

    def __init__(self, gui: Any, ctx: TabContext, quiet: Quiet) -> None:
        self.ctx, self.quiet, self.gui = ctx, quiet, gui
        self.folder = gui.add_folder("Robot joints", visible=False)
        with self.folder:
            self.note = gui.add_markdown(NOTE)
        self.sliders: dict[str, Any] = {}
        self._key: Optional[tuple] = None
        #: The Build tab's controls that add or edit joints and links: disabled for a robot model, whose
        #: joints and links come from its URDF.
        self.locked: list[Any] = []

    def _lock(self, robot: bool) -> None:
        for control in self.locked:
            if bool(control.disabled) != robot:
                control.disabled = robot

    def refresh(self) -> None:
        """Show the folder for a robot model (hide it otherwise), the sliders at the configuration."""
        posed = self.ctx.session.robot
        self._lock(posed is not None)
        if posed is None:
            if self.folder.visible:
                self.folder.visible = False
            return
        tree = posed.tree
        joints = [tree.joint(name) for name in posed.actuated]
        key = (tree.name, tuple(j.name for j in joints))
        if key != self._key:
            self._build(joints, tree.name)
            self._key = key
        config = (self.ctx.session.model.get("robot") or {}).get("configuration") or {}
        with self.quiet():
            for name, slider in self.sliders.items():
                v = min(max(float(config.get(name, 0.0)), slider.min), slider.max)
                if abs(float(slider.value) - v) > 1e-12 * max(1.0, abs(v)):
                    slider.value = v
        if not self.folder.visible:
            self.folder.visible = True

    def _build(self, joints: list, robot: str) -> None:
        for slider in self.sliders.values():
            slider.remove()
        self.sliders = {}
        shown = joints[:MAX_SLIDERS]
        more = len(joints) - len(shown)
        text = f"**{md_text(robot)}**: {len(joints)} actuated joints. {NOTE}"
        if more:
            text += f" The first {MAX_SLIDERS} are shown here; set the other {more} in the model's JSON."
        self.note.content = text
        with self.folder:
            for j in shown:
                lo, hi = slider_range(j)
                unit = "rad" if j.revolute else "m"
                slider = self.gui.add_slider(plain_text(f"{j.name} ({unit})"), min=lo, max=hi, step=(hi - lo) / STEPS,
                                             initial_value=min(max(0.0, lo), hi))
                slider.on_update(self.ctx.guarded(lambda _, name=j.name: self._moved(name)))
                self.sliders[j.name] = slider

    def _moved(self, name: str) -> None:
        if self.quiet.on:
            return
        value = float(self.sliders[name].value)
        self.ctx.do(lambda: self.ctx.session.set_robot_joints({name: value}))
