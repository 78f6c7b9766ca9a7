"""The *Dynamics* tab (Prattichizzo & Bicchi 1996): the classification of the system, its rigid-body
motions (animated), and the closed loop's step response played in the scene and plotted."""

from __future__ import annotations

import math
from typing import Optional, Union

import numpy as np
import viser

from grasp_explorer.engine.contacts import zero_small
from grasp_explorer.engine.linalg import matrix_norm, numerical_rank, same_span
from grasp_explorer.engine.errors import error_text

from ..animation import FRAME_DT, FRAMES, TRANSIENT_FRAMES
from ..dynamics_plots import axis_size, axis_ticks, charts, series_csv
from ..units import Units, joint_types, values_with_units
from ..inputs import number
from ..motion import DEFORMATION_FRACTION, session_sample_magnification
from ..session import DynamicsSummary, Motion, Session, TransientRun
from ..text import MAX_MESSAGE, md_text, plain_text
from .base import DraftHold, Quiet, TabContext
from .playback import PlaybackControls

#: Colours of the plots' series.
PALETTE = ("#dc2828", "#285adc", "#14a03c", "#c87800", "#9628be", "#00a0b4", "#787878", "#e6409b", "#6e8c00",
           "#8c5a28", "#3c3cb4", "#b4b400")
STEPS = ["joint set-points Δq(y)", "wrench Δw", "both"]


class DynamicsPanel:
    """The Dynamics tab of one tab (build it inside the tab's container)."""

    def __init__(self, ctx: TabContext) -> None:
        self.ctx = ctx
        self._draft = DraftHold()
        self.motion_buttons: list[Union[viser.GuiButtonHandle, viser.GuiMarkdownHandle]] = []
        self.plots: list[viser.GuiUplotHandle] = []
        self._motions: list = []  # the motions the buttons play (Motion)
        self._motion_shape: Optional[list[bool]] = None  # which motion rows have a button
        self.run: Optional[TransientRun] = None  # the last transient
        self.playing = False  # a transient is being played
        self.quiet = Quiet()
        self.at_sample = False  # the mechanism is drawn at a transient's sample, not at rest
        self._gain, self._peak = 1.0, 1.0  # the displacements' magnification and the arrows' scale of `run`
        gui = ctx.client.gui
        self.summary_md = gui.add_markdown("")
        self.motion_folder = gui.add_folder("Rigid-body motions Γ = ker[J −Gᵀ]")
        with gui.add_folder("Transient: step response of the closed loop"):
            self.step_kind = gui.add_dropdown("Step", STEPS, initial_value=STEPS[0])
            self.step_force = gui.add_vector3("Δw force", (0.0, 0.0, 0.0), step=0.001)
            self.step_moment = gui.add_vector3("Δw moment", (0.0, 0.0, 0.0), step=0.001)
            self.horizon = gui.add_number("Horizon (s)", 10.0, min=1e-3, max=1e4, step=0.01)
            self.samples = gui.add_slider("Samples", min=20, max=2000, step=10, initial_value=300)
            self.play_button = gui.add_button("Play transient")
            self.play_button.on_click(ctx.guarded(lambda _: self.play_transient()))
            self.time_slider = gui.add_slider("Time (s)", min=0.0, max=1.0, step=0.001, initial_value=0.0,
                                              disabled=True)
            self.time_slider.on_update(ctx.guarded(lambda _: self._time_changed()))
            self.transient_md = gui.add_markdown("")
        with gui.add_folder("Playback"):
            self.playback = PlaybackControls(ctx)
        self.plot_folder = gui.add_folder("Plots")
        with self.plot_folder:
            self.csv_button = gui.add_button("Download CSV", disabled=True,
                                             hint="The transient's time series: time, contact normal forces, "
                                                  "Δu and Δq, each column with its unit")
            self.csv_button.on_click(ctx.guarded(lambda _: self.send_csv()))
            self.csv_md = gui.add_markdown("")

    # ------------------------------------------------------------ new system
    def refresh(self) -> None:
        """The tab shows a new system: classification, stability, motion buttons; no transient."""
        from grasp_explorer.engine import ModelError, PhysicsError

        ctx = self.ctx
        for handle in self.plots:
            handle.remove()
        self.plots, self.run = [], None
        self.csv_button.disabled, self.csv_md.content = True, ""
        self.time_slider.disabled = True
        self.transient_md.content = "Press *Play transient* for the response to a step (set y on the Explore tab first)."
        s = ctx.session
        try:
            dyn = s.dynamics()
        except (ModelError, PhysicsError) as exc:
            self.summary_md.content = f"**The dynamics cannot be built:** {md_text(error_text(exc), MAX_MESSAGE)}"
            self._motions = []
            self._show_motion_rows([])
            return
        self.summary_md.content = dynamics_markdown(s, dyn)
        units = Units.of(s.system.units)
        self.step_force.label = plain_text(f"Δw force ({units.force})")
        self.step_moment.label = plain_text(f"Δw moment ({units.torque})")
        self.horizon.value = float(f"{dyn.horizon:.3g}")
        self._motions = dyn.basis_motions()
        rows: list[tuple[Optional[str], str]] = []
        for m in self._motions:
            what = ("links move, the contacts and the object stay" if m.kind == "redundant"
                    else "links and object move together, no contact deforms")
            rows.append((f"Animate {m.label} ({m.kind})", f"{m.label}: {what}. {motion_text(s, m.dq, m.du)}"))
        self._show_motion_rows(rows or [(None, "Γ = 0: nothing can move without deforming a contact.")])

    def _show_motion_rows(self, rows: list[tuple[Optional[str], str]]) -> None:
        """The motion folder's buttons (label, or None for none) and their lines: the widgets of the last
        system kept and relabelled when there are as many (an edit such as a joint slider's changes the
        numbers, not the list), made again otherwise.  Button i plays ``self._motions[i]``."""
        shape = [label is not None for label, _ in rows]
        if shape == self._motion_shape:
            handles = iter(self.motion_buttons)
            for label, text in rows:
                if label is not None and (b := next(handles)).label != label:
                    b.label = label
                if (md := next(handles)).content != text:
                    md.content = text
            return
        for handle in self.motion_buttons:
            handle.remove()
        self.motion_buttons, self._motion_shape = [], shape
        gui, ctx = self.ctx.client.gui, self.ctx
        with self.motion_folder:
            for i, (label, text) in enumerate(rows):
                if label is not None:
                    b = gui.add_button(label)
                    b.on_click(ctx.guarded(lambda _, i=i: self.play_motion(self._motions[i])))
                    self.motion_buttons.append(b)
                self.motion_buttons.append(gui.add_markdown(text))

    def leave_sample(self) -> bool:
        """Whether the mechanism should go back to rest: it shows a transient's sample and none plays."""
        if self.at_sample and not self.playing:
            self.at_sample = False
            return True
        return False

    # ------------------------------------------------------------- playback
    def play_motion(self, motion: Motion) -> None:
        """Animate one rigid-body (or redundant) motion basis vector, swinging back and forth twice."""
        ctx = self.ctx
        if ctx.animator.busy:
            return
        ctx.presented("motion", label=motion.label, **self.playback.options())
        with ctx.lock:
            amp = self._amplitude(motion.dq[None, :], motion.du[None, :], swing=True)
            dq, du = amp * np.asarray(motion.dq, float), amp * np.asarray(motion.du, float)
            t = np.asarray(ctx.session.response().t, float)  # a rigid-body motion changes no force
            arrows = ctx.view_state.arrows
            options = self.playback.options()
        scene = ctx.scene

        def frame(phase: float) -> None:
            a = math.sin(4 * math.pi * phase)
            scene.show_pose(a * dq, a * du, ctx.session.force_frame(t), arrows)

        def done() -> None:
            if not ctx.animator.closed():
                ctx.redraw_forces()
        ctx.animator.start(2 * FRAMES * FRAME_DT, frame, done, label=f"motion {motion.label} ({motion.kind})", **options)

    def play_transient(self) -> None:
        """Compute the step response chosen in the panel, show its summary and plots, and play it."""
        from grasp_explorer.engine import ModelError, PhysicsError

        ctx = self.ctx
        if ctx.animator.busy:
            return
        ctx.presented("transient", **self.transient_settings())
        with ctx.lock:
            s = ctx.session
            kind = self.step_kind.value
            dw = s.wrench_coordinates(number(self.step_force.value, "Δw force"),
                                      number(self.step_moment.value, "Δw moment"))
            horizon = number(self.horizon.value, "Horizon (s)", 1e-3, 1e4)
            samples = int(number(self.samples.value, "Samples", 20, 2000))
            try:
                run = s.transient(horizon=horizon, samples=samples, set_points=kind != STEPS[1],
                                  wrench_step=dw if kind != STEPS[0] else None)
            except (ModelError, PhysicsError) as exc:
                self.transient_md.content = f"**No transient:** {md_text(error_text(exc), MAX_MESSAGE)}"
                return
            self.run = run
            tr = run.transient
            still = not np.any(run.dq_ref) and not np.any(run.wrench_step)
            self._gain = self._amplitude(tr.dq, tr.du) if not still else 1.0
            self._peak = max(float(np.abs(tr.t).max(initial=0.0)), 1e-12)
            err = float(np.abs(tr.final["t"] - run.quasi_static_t).max(initial=0.0))
            end = float(np.abs(tr.t[-1] - run.quasi_static_t).max(initial=0.0))
            lines = []
            if still:
                lines.append("**The step is zero**: move a y slider (Explore tab) or set Δw, then play again.")
            units = Units.of(s.system.units)
            dq_step = values_with_units([f"{x:.3g}" for x in run.dq_ref], [units.joint(t) for t in joint_types(s.drawn_model)])
            dw_text = values_with_units([f"{x:.3g}" for x in run.wrench_step], units.wrench(s.planar))
            lines += [f"Δq set-point step = {md_text(dq_step, 0)}; Δw = {md_text(dw_text, 0)}",
                      f"{tr.time.size} samples over {tr.time[-1]:.4g} s (exact discretisation, e^(A h)); "
                      f"displacements drawn ×{self._gain:.3g} (every contact within "
                      f"{100 * DEFORMATION_FRACTION:g} % of the scene of the object); at the end the scene "
                      f"shows the sliders' state again, drag *Time* for an instant",
                      f"steady state = quasi-static t of eq. (31): max difference {err:.2g} {md_text(s.system.units['force'])}; "
                      f"at the last sample {end:.2g} {md_text(s.system.units['force'])}"]
            self.transient_md.content = "  \n".join(lines)
            self._build_plots(run)
            self.playing = True
            self.time_slider.max = float(tr.time[-1])
            self.time_slider.step = float(tr.time[-1]) / 1000
            self.time_slider.disabled = False
            arrows = ctx.view_state.arrows
            options = self.playback.options()
            gain, peak = self._gain, self._peak
            dqs, dus, ts = gain * tr.dq, gain * tr.du, tr.t  # precomputed: a frame only picks a sample
        scene = ctx.scene

        times = tr.time.tolist()
        shown = [-1]  # the sample drawn last (a frame that lands on it again sends nothing)

        def frame(phase: float) -> None:
            if self.run is not run:
                return
            k = int(round(phase * (len(times) - 1)))
            if k == shown[0]:
                return
            shown[0] = k
            self.time_slider.value = times[k]
            self.at_sample = True
            scene.show_pose(dqs[k], dus[k], ctx.session.force_frame(ts[k]), arrows, None, peak)

        def done() -> None:  # ended or stopped: the sliders' picture again (the Time slider shows an instant)
            self.playing = False
            if self.run is run and not ctx.animator.closed():
                with ctx.lock:
                    ctx.redraw_forces()  # at a sample and not playing: back to rest (Tab.redraw_forces)
        ctx.animator.start(TRANSIENT_FRAMES * FRAME_DT, frame, done, label="transient (step response)", **options)

    def transient_settings(self) -> dict:
        """What a transient uses of the panel (a presenter's followers play the same): the step, its
        wrench, the horizon, the samples and the playback's loop and speed."""
        return dict(step_kind=self.step_kind.value, step_force=tuple(self.step_force.value),
                    step_moment=tuple(self.step_moment.value), horizon=float(self.horizon.value),
                    samples=int(self.samples.value), **self.playback.options())

    def replay(self, what: str, settings: dict) -> None:
        """Play what a presenter played: a rigid-body motion (``what`` "motion", by its ``label``) or the
        transient (``what`` "transient", with its :meth:`transient_settings`)."""
        if what == "motion":
            self.playback.apply(settings)
            with self.ctx.lock:
                motions = {m.label: m for m in self.ctx.session.dynamics().basis_motions()}
            if settings.get("label") in motions:
                self.play_motion(motions[settings["label"]])
            return
        self.step_kind.value = settings["step_kind"]
        self.step_force.value = tuple(settings["step_force"])
        self.step_moment.value = tuple(settings["step_moment"])
        self.horizon.value = settings["horizon"]
        self.samples.value = settings["samples"]
        self.playback.apply(settings)
        self.play_transient()

    def _time_changed(self) -> None:
        if self.playing or self.run is None or self.quiet.on:
            return
        at = number(self.time_slider.value, "Time (s)")
        self.show_time(at)
        self.ctx.presented("sample", time=at)  # a presenter's followers scrub with it

    def show_time(self, at: float, slider: bool = False) -> None:
        """The transient played last, at time ``at`` (s; the nearest later sample): the mechanism and
        its forces, and with ``slider`` the *Time* slider too (a follower, scrubbed by its presenter)."""
        with self.ctx.lock:
            if self.run is None:
                return
            tr = self.run.transient
            k = int(np.clip(np.searchsorted(tr.time, at), 0, tr.time.size - 1))
            self._show_sample(self.run, k)
            if slider:  # after the drawing: a slider that shows the time shows its picture
                with self.quiet():
                    self.time_slider.value = float(at)

    def _show_sample(self, run: TransientRun, k: int) -> None:
        tr = run.transient
        self.at_sample = True
        where = self.ctx.scene.draw_mechanism(self._gain * tr.dq[k], self._gain * tr.du[k])
        self.ctx.redraw_forces(t=tr.t[k], where=where, peak=self._peak)

    def _amplitude(self, dq: np.ndarray, du: np.ndarray, swing: bool = False) -> float:
        """Magnification that shows the largest displacement in ``dq``/``du`` (rows: samples) as about
        a tenth of the scene (translations) or 0.35 rad (rotations), lowered until every sample drawn
        keeps its contacts (with ``swing``: the one row drawn at every amplitude in [−1, 1]):
        :func:`~grasp_explorer.frontend.motion.session_sample_magnification`."""
        return session_sample_magnification(self.ctx.session, dq, du, self.ctx.scene.extent / self.ctx.scene.k,
                                            swing=swing)

    def _build_plots(self, run: TransientRun) -> None:
        """One chart per quantity (:func:`~grasp_explorer.frontend.dynamics_plots.charts`), its y axis
        labelled with its unit and its ticks written here (signed, in a strip wide enough for them)."""
        from viser import uplot

        for handle in self.plots:
            handle.remove()
        self.plots = []
        tr = run.transient
        time_series = uplot.Series(label="time (s)")
        with self.plot_folder:
            for chart in charts(self.ctx.session, run):
                lo, hi, ticks, labels = axis_ticks(chart.columns)
                series = (time_series,) + tuple(
                    uplot.Series(label=plain_text(lab), stroke=PALETTE[i % len(PALETTE)], width=2)
                    for i, lab in enumerate(chart.labels))
                y_axis = uplot.Axis(label=plain_text(chart.axis_label), splits=ticks, values=labels,
                                    size=axis_size(labels))
                self.plots.append(self.ctx.client.gui.add_uplot(
                    (tr.time,) + tuple(np.asarray(c, float) for c in chart.columns), series,
                    title=plain_text(chart.title), aspect=1.6,
                    scales={"x": uplot.Scale(time=False), "y": uplot.Scale(range=(lo, hi))},
                    axes=(uplot.Axis(label="time (s)"), y_axis)))
        self.csv_button.disabled = False

    def send_csv(self) -> None:
        """The last transient's series to the browser as a CSV file (time, each plotted series, with
        its unit in the header), through the same download as the other files."""
        with self.ctx.lock:
            run = self.run
            if run is None:
                self.csv_md.content = "Play a transient first: the CSV holds its series."
                return
            data, rows, every = series_csv(self.ctx.session, run)
            name = f"{self.ctx.session.file_name().rsplit('.', 1)[0]}_transient.csv"
        self.ctx.client.send_file_download(name, data, save_immediately=True)
        thinned = f", every {every}th sample" if every > 1 else ""
        self.csv_md.content = f"Saved **{md_text(name)}** ({rows} rows{thinned}, {len(data) / 1024:.0f} KiB)."

    # ----------------------------------------------------------------- draft
    def show_draft(self, line: str) -> None:
        """A draft (no contacts yet): no motions, no transient; *Play transient* waits for a contact."""
        for handle in self.motion_buttons + self.plots:
            handle.remove()
        self.motion_buttons, self.plots, self.run, self._motion_shape = [], [], None, None
        self.csv_button.disabled, self.csv_md.content = True, ""
        self.summary_md.content = line
        self.transient_md.content = ""
        self._draft.hold(self.play_button)

    def end_draft(self) -> None:
        self._draft.release()


def dynamics_markdown(s: Session, dyn: DynamicsSummary) -> str:
    """The Dynamics tab's summary: Γ split (eq. 4), Theorem 1's count and output matrix, stability."""
    rb, rp, st = dyn.motions, dyn.reproducible, dyn.stability
    d = s.system.G.shape[0]
    g, r, c = rb.Gamma.shape[1], rb.Gamma_r.shape[1], rb.Gamma_uc.shape[1]
    e, q = rp.F_hr.shape[1], s.dims["q"]
    # [Γ_qc; Γ_uc] is orthonormal: Γ_uc's rank is decided against that basis's norm.
    rank_uc = numerical_rank(rb.Gamma_uc, matrix_norm(np.vstack([rb.Gamma_qc, rb.Gamma_uc])))
    count = rp.checks["count"]
    closed = st.eigenvalues_closed
    slow = float(-closed.real.max()) if closed.size else float("nan")
    lemma = st.lemma_1
    dm = dyn.model
    lines = [
        f"**Rigid-body motions** Γ = ker[J −Gᵀ] (eq. 4): {g} — redundant Γ_r = ker J: {r}; coordinated "
        f"[Γ_qc; Γ_uc]: {c}, moving the object in {rank_uc} of its {d} freedoms.",
        f"**Theorem 1**: #Γ_uc + #E + #Γ_r = {c} + {e} + {r} = {c + e + r} {'=' if count['holds'] else '≠'} q = {q} "
        f"{_check(count['holds'])}; Z_C(0) of full row rank {_check(rp.checks['Z_C0_full_row_rank'])}. "
        f"C has {rp.C.shape[0]} rows: {c} object motions (Γ_uc⁺ Δu), {e} internal forces (E⁺ Δt), "
        f"{r} redundant motions (Γ_r⁺ Δq) — the outputs the joints can steer independently.",
        f"**Stability**: closed loop {'asymptotically stable ' + _check(True) if st.closed_loop_asymptotically_stable else 'NOT asymptotically stable ' + _check(False)}"
        f" (slowest mode Re λ = −{slow:.3g}/s; suggested horizon {dyn.horizon:.3g} s); open loop "
        f"{'marginal' if st.open_loop_marginal else 'unstable'}. Lemma 1: G of full row rank "
        f"{_check(lemma.G_full_row_rank)}, R_q ≻ 0 {_check(lemma.Rq_positive_definite)}, R_q̇ ≻ 0 "
        f"{_check(lemma.Rqd_positive_definite)}.",
        f"F_hr = range Z_t,τ(0) (eq. 2) is the quasi-static E: {_check(same_span(rp.F_hr, s.decomposition.E))}. "
        f"Model: M_h {_diag_text(dm.M[:q, :q])}, object mass {dm.M[q, q]:.3g}, contact damping B, servo R_q "
        f"{_diag_text(dm.Rq)}, R_q̇ {_diag_text(dm.Rqd)} (the model's *dynamics* field, or its defaults).",
    ]
    return "  \n".join(lines)


def motion_text(s: Session, dq: np.ndarray, du: np.ndarray) -> str:
    """Δq and Δu with their units (a motion basis vector is a direction: its scale is arbitrary, its
    units are those of the displacements), Δu named component by component."""
    units = Units.of(s.system.units)
    dq_units = [units.joint(t) for t in joint_types(s.drawn_model)]
    du_names = units.object_motion(s.planar)
    scale = max(float(np.abs(dq).max(initial=0.0)), float(np.abs(du).max(initial=0.0)))  # noise next to it: 0
    dq_text = values_with_units([f"{zero_small(x, scale) + 0.0:.3g}" for x in np.asarray(dq, float)], dq_units)
    du_text = values_with_units([f"{zero_small(x, scale) + 0.0:.3g}" for x in np.asarray(du, float)],
                                [u for _, u in du_names])
    return (f"Δq = {md_text(dq_text, 0)}; Δu = {md_text(du_text, 0)} "
            f"({', '.join(n for n, _ in du_names[:np.asarray(du).size])})")


def _fmt(v: np.ndarray) -> str:
    return ", ".join(f"{x:.3g}" for x in np.asarray(v, float))


def _check(ok: bool) -> str:
    return "✓" if ok else "✗"


def _diag_text(m: np.ndarray) -> str:
    if m.size == 0:
        return "(none)"
    if np.allclose(m, np.diag(np.diag(m))):
        v = np.diag(m)
        return f"= {v[0]:.3g} I" if np.allclose(v, v[0]) else f"= diag({_fmt(v)})"
    return "(full matrix)"
