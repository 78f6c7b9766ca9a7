"""The *Animate* tab: plays the joint and object displacements Δq/Δu of the current y, magnified."""

from __future__ import annotations

import numpy as np

from grasp_explorer.engine import Response

from ..animation import FRAME_DT, FRAMES
from ..inputs import number
from .base import TabContext


class AnimatePanel:
    """The Animate tab of one tab (build it inside the tab's container)."""

    def __init__(self, ctx: TabContext) -> None:
        self.ctx = ctx
        gui = ctx.client.gui
        self.play_button = gui.add_button("Play Δq/Δu")
        self.play_button.on_click(ctx.guarded(lambda _: self.play()))
        self.magnify = gui.add_slider("Magnification", min=1.0, max=500.0, step=1.0, initial_value=5.0)
        self.motion_kind = gui.add_dropdown("Joint motion", ["set-point Δq", "actual Δq − C_q Jᵀ E y"],
                                            initial_value="set-point Δq")
        self.response_md = gui.add_markdown("")

    def play(self) -> None:
        """Play Δq/Δu: out to the magnified displacement and back to rest."""
        ctx = self.ctx
        if ctx.animator.busy:
            return
        with ctx.lock:
            resp = ctx.session.response()
            dq = resp.dq if self.motion_kind.value.startswith("set-point") or resp.dq_actual is None else resp.dq_actual
            du = resp.du
            gain = number(self.magnify.value, "Magnification", 1.0, 500.0)

        def frame(phase: float) -> None:
            a = gain * np.sin(np.pi * phase)
            ctx.scene.draw_mechanism(a * dq, a * du)
        ctx.animator.start(FRAMES * FRAME_DT, frame)

    def show_response(self, resp: Response) -> None:
        """The displacements of the current sliders."""
        dq = ", ".join(f"{v:.3g}" for v in resp.dq)
        du = ", ".join(f"{v:.3g}" for v in resp.du)
        self.response_md.content = f"Δq (set-point) = ({dq})  \nΔu = ({du})"
