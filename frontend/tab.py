"""One browser tab: its :class:`~grasp_explorer.frontend.session.Session`, its scene and its panel.

:class:`Tab` is the coordinator: it builds the panel's header and one panel per tab
(:mod:`grasp_explorer.frontend.panels`), owns the :class:`~grasp_explorer.frontend.scene.Scene`
and the :class:`~grasp_explorer.frontend.animation.Animator`, wraps every callback so that
an error is shown in the panel instead of taking the tab down, runs edits and orchestrates
the redraws.  The panels reach it through :class:`~grasp_explorer.frontend.panels.base.TabContext`
and write what they choose to show into its :class:`~grasp_explorer.frontend.view_state.ViewState`
(``view_state``), which the tab reads.

A redraw of the forces (:meth:`Tab.redraw_forces`) computes the response once (the engine's
``command``, Bicchi eq. 26, 31) and the :class:`~grasp_explorer.frontend.view_state.ForceFrame`
once (t, t_p = −G_K^R w, the contact rows), and hands that frame to the scene and the contact
table, the response to the Animate panel, and the picture to a presenter's followers.
"""

from __future__ import annotations

import dataclasses
import logging
import threading
from typing import Callable, Optional, TypeVar

import numpy as np
import viser

from grasp_explorer.presets import DEFAULT_MODEL, preset_ids

from .animation import Animator
from .compute import LIMITS, Cancel, Compute, ComputeCancelled, LocalCompute, decompose_model, model_components
from .export import export_html
from .follower import stop_and_wait
from .inputs import InputError
from .page import style_controls
from .panels.animate import AnimatePanel
from .panels.base import Quiet
from .panels.build import BuildPanel
from .panels.dynamics import DynamicsPanel
from .panels.explore import ExplorePanel
from .panels.optimize import OptimizePanel
from .panels.share import SharePanel
from .panels.sweep import SweepPanel
from .panels.teach import Classroom, TeachPanel
from .panels.view import ViewPanel
from .page_layout import fit_panel
from .playing import PlayingIndicator
from .scene import Scene
from .session import Session
from .text import MAX_MESSAGE, md_text
from .view_state import ViewState

LOG = logging.getLogger("grasp_explorer.explorer")
P = TypeVar("P")
T = TypeVar("T")
#: Seconds a tab's work in a worker may take before the panel says "Computing …" (with *Cancel*).
BUSY_DELAY_S = 0.3
#: A tab's compute without a server composing the explorer (tests' fake clients).
LOCAL = LocalCompute(export_html)


class BusyNotice:
    """While a tab waits for work in a worker: after :data:`BUSY_DELAY_S` (so that quick work does not
    flash), a modal over the page, wherever the user is in the panel, saying what is computed, its
    deadline, and a red *Cancel* (which sets ``cancel``; it does not wait for the tab's lock).  Viser's
    modals close only from the server: :meth:`close` does, at the end of the work."""

    def __init__(self, client: viser.ClientHandle, what: str, cancel: Cancel, deadline_s: Optional[float]) -> None:
        self.client, self.what, self.cancel, self.deadline_s = client, what, cancel, deadline_s
        self._lock = threading.Lock()
        self._modal = None
        self._closed = False
        self._timer = threading.Timer(BUSY_DELAY_S, self._show)
        self._timer.daemon = True
        self._timer.start()

    def _show(self) -> None:
        with self._lock:
            if self._closed:
                return
            gui = self.client.gui
            limit = f" (at most {self.deadline_s:g} s, this server's deadline)" if self.deadline_s else ""
            try:
                modal = gui.add_modal("Computing …")
                with modal:
                    gui.add_markdown(f"**Computing {md_text(self.what)}** in a worker process{limit}. "
                                     "The picture and the panel stay as they are until it is done.")
                    button = gui.add_button("Cancel", color="red", hint="Stop the computation (nothing changes)")
                    button.on_click(lambda _: self.cancel.set())
            except Exception:  # noqa: BLE001 - the tab disconnected meanwhile: nothing to show
                return
            self._modal = modal

    def close(self) -> None:
        with self._lock:
            self._closed = True
            self._timer.cancel()
            modal, self._modal = self._modal, None
        if modal is not None:
            try:
                modal.close()
            except Exception:  # noqa: BLE001 - the tab disconnected meanwhile
                pass


class Tab:
    """One browser tab: session + scene + panel."""

    def __init__(self, client: viser.ClientHandle, query: str = "", classroom: Optional[Classroom] = None,
                 origin: str = "") -> None:
        """``query``: the page URL's query (a link to a state, see :mod:`grasp_explorer.frontend.state`);
        ``classroom``: the presenters and stored models the server's tabs share; ``origin``: the page's
        scheme, host and port (for the links the Teach tab gives)."""
        self.client = client
        #: The shared classroom, its model store as this tab's: the models this tab stores for links
        #: count against this tab's quota (:mod:`grasp_explorer.frontend.model_store`).
        self.classroom = classroom if classroom is None else dataclasses.replace(
            classroom, models=classroom.models.for_owner(client.client_id))
        self.origin = origin
        self.session = Session.from_preset(DEFAULT_MODEL)
        self.session.analyser = self.analyse
        self.lock = threading.RLock()
        self.closed = False
        #: Set by the *Cancel* button and by closing the tab: the work this tab waits for stops.
        self.cancel = Cancel()
        self.quiet = Quiet()
        self._error_kind: Optional[str] = None  # what the message shown is about: "edit" or "callback"
        #: What this tab shows besides the system: its panels write it, the tab and the scene read it.
        self.view_state = ViewState()
        self.scene = Scene(client, self.session, self.view_state, self.guarded,
                           lambda event: self.build.scene_click(event))
        # A robot's link meshes take clicks too: a contact on that link (Build tab, Add contact on click).
        self.scene.mech.robot.on_click = self.guarded(lambda link, event: self.build.link_click(link, event))
        self.animator = Animator(f"animation-{client.client_id}", self.lock, client.atomic, lambda: self.closed,
                                 lambda text: self.show_error(text, edit=False))
        gui = client.gui
        gui.add_markdown("## Grasp Explorer\nForce decomposition in whole-limb manipulation: "
                         "**t = −G_K^R w + E y + P z**")
        self.preset = gui.add_dropdown("Preset", preset_ids(), initial_value=DEFAULT_MODEL)
        self.preset.on_update(self.guarded(lambda _: self._preset_chosen(self.preset.value)))
        self.error_md = gui.add_markdown("", visible=False)
        self.playing = PlayingIndicator(self)
        self.animator.on_change = self.playing.changed
        self.analysis_md = gui.add_markdown("")
        self.view = ViewPanel(self)
        tabs = gui.add_tab_group()

        def panel(label: str, make: Callable[[Tab], P]) -> P:
            with tabs.add_tab(label):
                return make(self)
        self.explore = panel("Explore", ExplorePanel)
        self.animate = panel("Animate", AnimatePanel)
        self.dynamics = panel("Dynamics", DynamicsPanel)
        self.optimize = panel("Optimise", OptimizePanel)
        self.build = panel("Build", BuildPanel)
        self.sweep = panel("Sweep", SweepPanel)
        self.share = panel("Share", SharePanel)
        self.teach = panel("Teach", TeachPanel)
        self.teach.open_link(query)
        style_controls(client)  # sliders large enough to hit (frontend/page.py)
        self.redraw(camera=True)
        fit_panel(client)  # the panel within the window, scrolling inside itself

    def close(self) -> None:
        """The tab is gone: stop its animation; the Explorer drops the Tab (and with it the session)."""
        self.closed = True
        cancel = getattr(self, "cancel", None)
        if cancel is not None:
            cancel.close()  # the work it waits for (a worker) is stopped
        scene = getattr(self, "scene", None)
        if scene is not None:
            scene.closed = True
        teach = getattr(self, "teach", None)
        if teach is not None:
            teach.close()

    # ------------------------------------------------------------ robustness
    def guarded(self, fn: Callable[..., None]) -> Callable[..., None]:
        """``fn`` as a GUI callback that cannot take the tab (or the server) down: any error is shown
        in this tab's panel and logged; the session keeps its last valid state."""
        def callback(*args: object) -> None:
            if self.closed:
                return
            try:
                fn(*args)
                if self._error_kind == "callback":  # the last callback's problem is behind us
                    self.show_error(None)
            except InputError as exc:
                self.show_error(str(exc), edit=False)
            except Exception as exc:  # noqa: BLE001 - shown to the user, the tab keeps working
                LOG.exception("explorer callback failed")
                self.show_error(f"internal error ({type(exc).__name__}): {exc}", edit=False)
        return callback

    def show_error(self, text: Optional[str], edit: bool = True, sticky: bool = False) -> None:
        """Show (or with None hide) a message at the top of the panel: about an edit (``edit``, nothing
        was changed) or about a callback; a ``sticky`` one (about a link, a presenter) stays until the
        next edit or message, not only until the next callback."""
        self._error_kind = None if not text else ("edit" if edit else ("notice" if sticky else "callback"))
        if not text:
            self.error_md.visible = False
            return
        shown = md_text(text, MAX_MESSAGE)  # a message may echo a name, a link, a file: never Markdown
        if edit:
            self.error_md.content = (f"**⚠ Invalid edit — nothing was changed.**\n\n{shown}\n\n"
                                     "The picture shows the last valid system; use *Undo* to step back.")
        else:
            self.error_md.content = f"**⚠ {shown}**"
        self.error_md.visible = True

    # ------------------------------------------------------- bounded work
    @property
    def compute(self) -> Compute:
        """Where this tab's heavy work runs (the server's :class:`~grasp_explorer.frontend.compute.Compute`)."""
        classroom = self.classroom
        return classroom.compute if classroom is not None and classroom.compute is not None else LOCAL

    def bounded(self, what: str, fn: Callable[..., T], *args: object, ask: str) -> T:
        """``fn(*args)`` under the server's bounds (a worker, a heavy slot, the deadline), the panel
        saying "Computing ``what`` …" with a *Cancel* button meanwhile.  Raises
        :class:`~grasp_explorer.frontend.compute.ComputeRefused` (refused, past the deadline,
        cancelled) and the engine's errors."""
        return self._waiting(what, lambda: self.compute.run(fn, *args, ask=ask, cancelled=self.cancel))

    def export(self, request: object) -> object:
        """The HTML export of ``request``, made in a worker under the bounds (see :meth:`bounded`)."""
        return self._waiting("the HTML export", lambda: self.compute.export(request, cancelled=self.cancel))

    def _waiting(self, what: str, work: Callable[[], T]) -> T:
        self.cancel.reset()
        if self.cancel():  # the tab closed
            raise ComputeCancelled("cancelled: the tab was closed")
        notice = BusyNotice(self.client, what, self.cancel, self.compute.deadline_seconds)
        try:
            return work()
        finally:
            notice.close()

    def analyse(self, model: dict):
        """The session's analyser: a model of at most the server's in-process size (every preset) is
        decomposed here, a larger one in a worker (:meth:`bounded`)."""
        t = model_components(model)
        if self.compute.in_process(t):
            return decompose_model(model, LIMITS)
        return self.bounded(f"the decomposition ({t} contact-force components)", decompose_model, model, LIMITS,
                            ask="fewer contacts")

    # ----------------------------------------------------------------- edits
    def do(self, action: Callable[[], object], camera: bool = False) -> None:
        """Run an edit (``action`` returns False, with the session's error, if it was refused); redraw
        on success (with ``camera``: aim the camera again), show the engine's message otherwise.

        Nothing a user does may take the tab down: an unexpected error is shown in
        the panel and the last valid state stays.
        """
        with self.lock:
            try:
                result = action()
                if result is False and self.session.error:
                    self.show_error(self.session.error)
                    return
                self.show_error(None)
                self.view_state.compare_t = None  # the optimum belongs to the system before the edit
                self.redraw(camera=camera)
            except Exception as exc:  # noqa: BLE001 - shown to the user, the tab keeps working
                self.show_error(f"internal error ({type(exc).__name__}): {exc}")

    def load_new_model(self, action: Callable[[], object]) -> None:
        """A preset or an uploaded model: loaded like an edit; if it loads, the sweep (Sweep tab),
        whose points belong to the sweep's model, is unloaded."""
        with self.lock:
            before = self.session.model
            self.do(action, camera=True)
            if self.session.model is not before:
                self.sweep.clear()

    def _preset_chosen(self, pid: str) -> None:
        if self.quiet.on:  # the panel showing the session's preset (after an undo, a sweep's base)
            return
        if pid == self.session.source_label():  # the entry naming the uploaded or new model shown
            return
        if pid not in preset_ids():
            raise InputError(f"Preset: no preset named {pid!r}")
        self.load_new_model(lambda: self.session.load_preset(pid))

    # ------------------------------------------------- presenting, following
    def presented(self, what: str, **info: object) -> None:
        """An animation was started, stopped or paused (``what``: play, motion, transient, stop, pause;
        ``info``: its settings): a presenting tab's followers do the same (see
        :mod:`grasp_explorer.frontend.presenter`)."""
        teach = getattr(self, "teach", None)
        if teach is not None:
            teach.publisher.animation(what, **info)

    def view_changed(self) -> None:
        """A panel changed the view state without a redraw of the forces (a label group): a presenter
        passes it on."""
        teach = getattr(self, "teach", None)
        if teach is not None:
            teach.publisher.changed()

    def replay(self, what: str, settings: dict) -> None:
        """Start the animation ``what`` (play: Animate tab; motion, transient: Dynamics tab) with the
        ``settings`` a presenter's panel played it with."""
        if what == "play":
            self.animate.replay(settings)
        elif what in ("motion", "transient"):
            self.dynamics.replay(what, settings)

    def show_sample(self, time: float) -> None:
        """The instant ``time`` (s) of the transient this tab played last (a tab that has none ignores
        it), its *Time* slider too; a copy still playing is stopped first (its presenter has)."""
        d = self.dynamics
        if d.run is None:
            return
        if d.playing:
            stop_and_wait(self.animator)
        d.show_time(float(time), slider=True)

    def show_view(self, view: ViewState) -> None:
        """Show ``view`` (a presenter's): its label groups, arrows, comparison and coordinates go into
        this tab's view state, the panels' widgets show them, and the forces are redrawn."""
        with self.lock, self.client.atomic():
            mine = self.view_state
            for group, on in view.labels.items():
                if group in mine.labels and mine.labels[group] != on:
                    self.scene.set_labels(group, on)  # the nodes, and mine.labels (the scene's view is mine)
            mine.arrows, mine.compare_t = view.arrows, view.compare_t
            self.explore.show_arrows(view.arrows)
            self.view.refresh()
            if view.coordinates != mine.coordinates:  # the sliders in the presenter's basis (t stays)
                mine.coordinates = view.coordinates
                self.explore.refresh()
                self.explore.rebuild_sliders()
            self.redraw_forces()

    # ----------------------------------------------------------------- state
    def set_y(self, y: np.ndarray) -> None:
        """Set the active internal forces y (the sliders follow) and redraw the forces."""
        with self.lock:
            self.session.y = y
            self.show_state()

    def show_state(self, wrench: bool = False) -> None:
        """The session's y and z (with ``wrench``: and its wrench) were set from outside the sliders
        (the Optimise tab, a presenter): the sliders and the wrench fields show them, the forces are
        redrawn."""
        with self.lock, self.client.atomic():
            if wrench:
                self.explore.refresh()  # the wrench fields
            self.explore.rebuild_sliders()
            self.redraw_forces()

    # ---------------------------------------------------------------- redraw
    def redraw(self, camera: bool = False) -> None:
        """Everything, for a new system: the panels, the scene (with ``camera``: aimed again), the forces."""
        with self.lock, self.client.atomic():
            if getattr(self, "teach", None) is not None:
                self.teach.publisher.changed()  # a presenter's followers start on the new system at once
            if camera and self.view_state.arrows.scale is not None:  # a new model: its own forces' scale
                self.view_state.arrows = dataclasses.replace(self.view_state.arrows, scale=None)
            self.refresh_panels()
            self.scene.draw_static(camera)
            self.view.refresh()
            self.sweep.draw_scene()  # the scene was reset: the sweep's points again
            self.redraw_forces()

    def refresh_panels(self) -> None:
        """The header and every panel show the current system (the sliders rebuilt, no transient)."""
        s = self.session
        self.analysis_md.content = analysis_markdown(s) if s.draft is None else draft_markdown(s)
        with self.quiet():  # the preset, or "(uploaded: name)" / "(new: name)"
            show_source(self.preset, s, preset_ids())
        self.build.refresh()
        drafted = (self.explore, self.animate, self.dynamics, self.optimize)
        if s.draft is not None:  # a model without contacts (Build tab): no panel shows another's forces
            line = f"Not decomposed yet — {s.draft.missing}."
            for panel in drafted:
                panel.show_draft(line)
            return
        for panel in drafted:
            panel.end_draft()
        self.explore.refresh()
        self.explore.rebuild_sliders()
        self.dynamics.refresh()
        self.optimize.refresh()

    def redraw_forces(self, t: Optional[np.ndarray] = None, where: Optional[dict[str, np.ndarray]] = None,
                      peak: Optional[float] = None) -> None:
        """Arrows, cones and the table for the sliders' t, or for ``t`` (a transient's sample) with
        the contacts drawn at ``where`` and the arrows scaled to ``peak``.

        The engine is asked once (the response: Δq, Δu and t, Bicchi eq. 26, 31) and the frame built
        once (t, t_p = −G_K^R w and the contact rows): the scene, the table, the Animate panel and a
        presenter's followers share them."""
        with self.lock:
            s, view = self.session, self.view_state
            if s.decomposition is None:  # a draft: no forces (the panels' show_draft said so)
                self.build.show_cones(None)
                return
            resp = s.response()
            frame = s.force_frame(resp.t if t is None else t, view.compare_t)
            if where is None and self.dynamics.leave_sample():  # back to rest after a transient
                self.scene.draw_rest()
            self.scene.draw_forces(frame, view.arrows, where, peak)
            self.explore.show_table(frame.rows, frame.t)
            if t is None:  # the sliders' state (not a transient's sample): the Build tab's cone hint
                self.build.show_cones([r.state for r in frame.rows])
            self.animate.show_response(resp)
            if t is None and getattr(self, "teach", None) is not None:
                self.teach.publisher.changed()  # a presenter passes the sliders' picture on


#: What each count of the header's "dims:" line is (Bicchi 1993; Prattichizzo & Bicchi 1996).
TERMS = (
    ("t", "contact-force components: the entries of the contact vector t = H t̃ that the contact models "
          "transmit (Bicchi §2; a hard finger 3, a soft finger 4: its force and the torque about its normal)"),
    ("q", "joints: the joint displacements q and torques τ = Jᵀ t (Bicchi §2)"),
    ("h", "dim ker G: the internal forces, contact forces in equilibrium with no external load, G t = 0 "
          "(Bicchi eq. 2)"),
    ("e", "dim E: the active internal forces F_hr, those the joints can change (Bicchi eq. 25); the y sliders"),
    ("p", "dim P: the preload internal forces F_ho, which no joint command changes (Bicchi eq. 27); "
          "the z sliders; e + p = h"),
)
#: Each property of Definition 1 (Prattichizzo & Bicchi 1996) in one line.
PROPERTIES = {
    "defective": "ker Jᵀ ≠ 0: some contact force loads no joint — a link touching the object has fewer "
                 "degrees of freedom than needed to move its contact in every direction",
    "indeterminate": "ker Gᵀ ≠ 0: some object motion is resisted by no contact (t_p is then a least-squares "
                     "solution)",
    "redundant": "ker J ≠ 0: some joint motion moves no contact",
    "graspable": "ker G ≠ 0: internal forces exist (the object can be squeezed)",
    "hyperstatic": "ker Jᵀ ∩ ker G ≠ 0: some internal forces load no joint — the preloads P (p > 0)",
}


def analysis_markdown(s: Session) -> str:
    """The header's summary of the system: dimensions, properties, units, warnings, and what they mean."""
    d = s.dims
    props = s.decomposition.properties
    yes = ", ".join(k for k, v in props.items() if v) or "—"
    warnings = "\n".join(f"- {md_text(w, MAX_MESSAGE)}" for w in s.decomposition.warnings) or "none"
    units = s.system.units
    f, length = md_text(units["force"]), md_text(units["length"])
    terms = "\n".join(f"- **{k}** = {d[k]}: {text}" for k, text in TERMS)
    holds = "\n".join(f"- {'✓' if props[k] else '✗'} **{k}**: {text}" for k, text in PROPERTIES.items())
    return (f"**{md_text(s.system.name)}**  \n"
            f"dims: t={d['t']} q={d['q']} h={d['h']} e={d['e']} p={d['p']}  \n"
            f"properties: {yes}  \nunits: {length}, {f}; y and z in the unit of their basis "
            f"vector's anchor ({f} for a force, {f}·{length} for a torque)  \n"
            f"<details><summary>what t, q, h, e, p and the properties mean</summary>\n\n{terms}\n\n"
            f"Properties (Prattichizzo & Bicchi 1996, Definition 1; ✓ holds here):\n\n{holds}\n\n"
            f"Units: lengths in {length}, forces in {f}, torques in {f}·{length}. Each y_k (z_k) has the unit of "
            f"the contact component its column of E (P) is anchored to, shown on its slider; in the paper's "
            f"basis, a printed column with a force entry gives y_k in {f}.\n\n</details>\n"
            f"<details><summary>warnings</summary>\n\n{warnings}\n\n</details>")


def draft_markdown(s) -> str:
    """The header of a draft (a model without contacts): its name, what it has, what is missing."""
    q = len(s.draft.geometry.joint_types)  # (a robot's: its actuated URDF joints, the model lists none)
    units = {k: md_text(v) for k, v in s.system.units.items()}
    return (f"**{md_text(s.system.name)}** (not decomposed yet)  \n"
            f"**{s.draft.missing}.**  \n"
            f"so far: the object, {q} joint{'s' if q != 1 else ''}, no contact — G has no column "
            f"(rank 0), so there is no t_p, E or P to show  \nunits: {units['length']}, {units['force']}")


def show_source(dropdown: viser.GuiDropdownHandle, s, presets: list[str]) -> None:
    """The preset box names what is shown: the preset, or an extra entry "(uploaded: name)", "(new: name)"."""
    label = s.source_label()
    value = s.preset if label is None else label
    options = list(presets) + ([label] if label is not None else [])
    if list(dropdown.options) != options:
        dropdown.options = options
    if value is not None and dropdown.value != value:
        dropdown.value = value
