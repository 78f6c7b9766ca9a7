"""The *Animate* tab: plays the displacements Δq/Δu of the current y, magnified.

By default it plays the *actual* motion (Bicchi eq. 26): the joints move by
Δq_actual = Δq − C_q Jᵀ E y and the object by Δu, while the contact forces grow from the load
share t_p to t — the squeeze building up.  The set-point Δq, where the servos are told to go, can
be chosen: it is drawn as a translucent ghost of the links, the actual motion still shown.
The magnification is automatic (the largest displacement about 10 % of the scene, each contact as
drawn — finite motions included — within 3 % of the scene of the object's point under it, and no
distance between contacts changed by more: see :mod:`grasp_explorer.frontend.motion`) unless set by hand.
"""

from __future__ import annotations

import math
from typing import Callable, Optional

import numpy as np

from grasp_explorer.engine import Response
from grasp_explorer.engine.contacts import force_scale, zero_small

from ..animation import FRAME_DT, FRAMES
from ..inputs import number
from ..motion import DEFORMATION_FRACTION, swing_error, swing_gain
from ..text import md_text
from ..units import Units, joint_types, values_with_units
from .base import DraftHold, Quiet, TabContext
from .playback import PlaybackControls

MOTIONS = ["actual Δq − C_q Jᵀ E y", "set-point Δq (ghost) and actual"]
MAX_GAIN = 1e12


def fmt_vector(v: np.ndarray, scale: Optional[float] = None) -> str:
    """Numbers to 3 digits, rounding noise (below the rank tolerance of ``scale``, default the largest) as 0."""
    v = np.asarray(v, float)
    scale = force_scale(v) if scale is None else scale
    return ", ".join(f"{zero_small(x, scale):.3g}" for x in v)


class AnimatePanel:
    """The Animate tab of one tab (build it inside the tab's container)."""

    def __init__(self, ctx: TabContext) -> None:
        self.ctx = ctx
        self._draft = DraftHold()
        self.quiet = Quiet()
        gui = ctx.client.gui
        self.play_button = gui.add_button("Play Δq/Δu")
        self.play_button.on_click(ctx.guarded(lambda _: self.play()))
        self.motion_kind = gui.add_dropdown("Joint motion", MOTIONS, initial_value=MOTIONS[0])
        self.motion_kind.on_update(ctx.guarded(lambda _: self._settings_changed()))
        self.auto = gui.add_checkbox("Automatic magnification", initial_value=True,
                                     hint="The largest displacement about 10 % of the scene, every contact "
                                          "kept within 3 % of the scene of the object")
        self.auto.on_update(ctx.guarded(lambda _: self._settings_changed()))
        self.magnify = gui.add_number("Magnification", 1.0, min=0.0, max=MAX_GAIN, step=0.001)
        self.magnify.on_update(ctx.guarded(lambda _: self._magnify_typed()))
        self.playback = PlaybackControls(ctx)
        self.response_md = gui.add_markdown("")
        self._auto_value = 1.0

    # ------------------------------------------------------------- settings
    def _settings_changed(self) -> None:
        with self.ctx.lock:
            self.show_response(self.ctx.session.response())

    def _magnify_typed(self) -> None:
        if self.quiet.on:
            return
        # A value typed by hand turns the automatic magnification off.
        if self.auto.value and abs(float(self.magnify.value) - self._auto_value) > 1e-9 * max(self._auto_value, 1.0):
            with self.quiet():
                self.auto.value = False
        if not self.auto.value:  # the readout says whether the typed value keeps contact
            self._settings_changed()

    def set_point(self) -> bool:
        """The set-point Δq is chosen (drawn as a ghost)."""
        return self.motion_kind.value == MOTIONS[1]

    def motion(self, resp: Response) -> tuple[np.ndarray, np.ndarray, Optional[np.ndarray]]:
        """(Δq drawn, Δu, the ghost's Δq or None): the actual motion (the set-point when the model has no C_q)."""
        actual = resp.dq if resp.dq_actual is None else resp.dq_actual
        return actual, resp.du, (resp.dq if self.set_point() else None)

    def automatic_gain(self, resp: Response) -> float:
        """The magnification that shows the largest displacement as about 10 % of the scene (the
        set-point ghost's too, when shown) with the contacts' deformation small."""
        s, scene = self.ctx.session, self.ctx.scene
        dq, du, ghost = self.motion(resp)
        mesh = getattr(scene, "mesh", None)
        return swing_gain(s.drawn_model, s.system.geometry, s.spatial(du), dq, ghost,
                          None if mesh is None else mesh.vertices, scene.extent / scene.k)

    def gain(self, resp: Response) -> float:
        if self.auto.value:
            return self._auto_value if self._auto_value > 0 else self.automatic_gain(resp)
        return number(self.magnify.value, "Magnification", 0.0, MAX_GAIN)

    # ------------------------------------------------------------- playback
    def play(self) -> None:
        """Play Δq/Δu: out to the magnified displacement and back to rest, the forces growing from t_p to t."""
        ctx = self.ctx
        if ctx.animator.busy:
            return
        ctx.presented("play", **self.settings())
        frame, done, options = self.prepare()
        label = "Δq/Δu swing" + (" with the set-point ghost" if self.set_point() else "")
        ctx.animator.start(FRAMES * FRAME_DT, frame, done, label=label, **options)

    def settings(self) -> dict:
        """What a play uses of the panel (a presenter's followers play with the same): the joint motion,
        the magnification (automatic or typed) and the playback's loop and speed."""
        return dict(motion_kind=self.motion_kind.value, auto=bool(self.auto.value), magnify=float(self.magnify.value),
                    **self.playback.options())

    def replay(self, settings: dict) -> None:
        """Play Δq/Δu with a presenter's :meth:`settings`."""
        with self.quiet():
            self.motion_kind.value = settings["motion_kind"]
            self.auto.value = settings["auto"]
            self.magnify.value = settings["magnify"]
        self.playback.apply(settings)
        self.play()

    def prepare(self) -> tuple[Callable[[float], None], Callable[[], None], dict]:
        """Everything an animation of the current sliders needs, computed once: ``frame(phase)`` (phase
        0 -> 1: from rest out to the magnified displacement and back) only interpolates and draws;
        ``done()`` draws the sliders' picture again; the playback options."""
        ctx = self.ctx
        with ctx.lock:
            s = ctx.session
            resp = s.response()
            if self.auto.value:
                self._update_auto(resp)
            gain = self.gain(resp)
            dq, du, ghost = self.motion(resp)
            dq, du = gain * np.asarray(dq, float), gain * np.asarray(du, float)
            ghost = None if ghost is None else gain * np.asarray(ghost, float)
            t_end = np.asarray(resp.t, float)
            w = s.system.wrench if s.wrench is None else s.wrench
            t_p = -s.decomposition.GKR @ w
            dt = t_end - t_p
            peak = max(force_scale(t_end), force_scale(t_p), 1e-12)
            arrows = ctx.view_state.arrows
            options = self.playback.options()
        scene = ctx.scene

        def frame(phase: float) -> None:
            a = 0.5 * (1.0 - math.cos(2.0 * math.pi * phase))  # 0 -> 1 -> 0, smooth when looping
            scene.show_pose(a * dq, a * du, ctx.session.force_frame(t_p + a * dt), arrows, None if ghost is None else a * ghost, peak)

        def done() -> None:
            if ctx.animator.closed():
                return
            with ctx.lock:
                scene.clear_ghost()
                ctx.redraw_forces()  # the picture of the sliders again
        return frame, done, options

    # ---------------------------------------------------------------- texts
    def _update_auto(self, resp: Response) -> None:
        self._auto_value = self.automatic_gain(resp)
        with self.quiet():
            self.magnify.value = float(f"{self._auto_value:.4g}")

    def show_response(self, resp: Response) -> None:
        """The displacements of the current sliders, and the automatic magnification for them."""
        if self.auto.value:
            self._update_auto(resp)
        vectors = [resp.dq, resp.du] + ([] if resp.dq_actual is None else [resp.dq_actual])
        scale = max(force_scale(v) for v in vectors)  # noise is small against the largest displacement
        s = self.ctx.session
        units = Units.of(s.system.units)
        dq_units = [units.joint(t) for t in joint_types(s.drawn_model)]
        motion = units.object_motion(s.planar)

        def shown(v: np.ndarray, unit_list: list[str]) -> str:
            return md_text(values_with_units(fmt_vector(v, scale).split(", ") if np.size(v) else [], unit_list), 0)
        lines = [f"Δq (set-point) = {shown(resp.dq, dq_units)}"]
        if resp.dq_actual is not None:
            lines.append(f"Δq actual = {shown(resp.dq_actual, dq_units)}")
        lines.append(f"Δu = {shown(resp.du, [u for _, u in motion])} — "
                     f"({', '.join(n for n, _ in motion[:np.size(resp.du)])})")
        lines.append("Plays the actual motion" + (" with the set-point as a ghost" if self.set_point() else "")
                     + "; the arrows grow from t_p to t.")
        typed = self._typed_mismatch(resp)
        if typed is not None:
            lines.append(f"**At this magnification the contacts drawn leave the object by up to {100 * typed:.0f} % "
                         f"of the scene** (the automatic one keeps it within {100 * DEFORMATION_FRACTION:g} %).")
        self.response_md.content = "  \n".join(lines)

    def _typed_mismatch(self, resp: Response) -> Optional[float]:
        """A typed magnification's largest drawn contact mismatch as a fraction of the scene, when it is
        above the automatic magnification's bound (None: automatic, or within the bound)."""
        if self.auto.value:
            return None
        try:
            gain = number(self.magnify.value, "Magnification", 0.0, MAX_GAIN)
        except ValueError:
            return None
        s, scene = self.ctx.session, self.ctx.scene
        dq, du, _ = self.motion(resp)
        extent = scene.extent / scene.k
        err = swing_error(s.drawn_model, s.system.geometry, s.spatial(du), dq, gain) / extent
        return err if err > DEFORMATION_FRACTION else None

    # ----------------------------------------------------------------- draft
    def show_draft(self, line: str) -> None:
        """A draft (no contacts yet): no response; *Play Δq/Δu* waits for a contact."""
        self.response_md.content = line
        self._draft.hold(self.play_button)

    def end_draft(self) -> None:
        self._draft.release()
