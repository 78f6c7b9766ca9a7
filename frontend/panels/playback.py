"""Playback controls shared by the panels that animate (Animate, Dynamics): loop, speed, pause, stop.

They act on the tab's one :class:`~grasp_explorer.frontend.animation.Animator`; the speed applies
at once to an animation that plays, the loop to the next one started from this panel.
"""

from __future__ import annotations

from ..inputs import number
from .base import TabContext

SPEEDS = (0.25, 4.0)


class PlaybackControls:
    """Loop checkbox, speed slider, Pause/Resume and Stop buttons (build them inside a panel's container)."""

    def __init__(self, ctx: TabContext) -> None:
        self.ctx = ctx
        gui = ctx.client.gui
        self.loop = gui.add_checkbox("Loop", initial_value=False, hint="Play again and again until Stop")
        self.speed = gui.add_slider("Speed", min=SPEEDS[0], max=SPEEDS[1], step=0.25, initial_value=1.0)
        self.speed.on_update(ctx.guarded(lambda _: self._speed_changed()))
        self.pause_button = gui.add_button("Pause / resume")
        self.pause_button.on_click(ctx.guarded(lambda _: self.toggle_pause()))
        self.stop_button = gui.add_button("Stop")
        self.stop_button.on_click(ctx.guarded(lambda _: self.stop()))

    def options(self) -> dict:
        """``loop`` and ``speed`` for :meth:`Animator.start`."""
        return {"loop": bool(self.loop.value), "speed": self.speed_value()}

    def apply(self, options: dict) -> None:
        """Set the loop and the speed from :meth:`options` (a presenter's; missing: no loop, speed 1)."""
        self.loop.value = bool(options.get("loop", False))
        self.speed.value = float(options.get("speed", 1.0))

    def speed_value(self) -> float:
        return float(number(self.speed.value, "Speed", *SPEEDS))

    def _speed_changed(self) -> None:
        if self.ctx.animator.busy:
            self.ctx.animator.speed = self.speed_value()

    def stop(self) -> None:
        """Stop the animation that plays."""
        self.ctx.animator.stop()
        self.ctx.presented("stop")

    def toggle_pause(self) -> None:
        """Pause a playing animation, or resume a paused one."""
        animator = self.ctx.animator
        if animator.paused:
            animator.resume()
        else:
            animator.pause()
        self.ctx.presented("pause", paused=animator.paused)
