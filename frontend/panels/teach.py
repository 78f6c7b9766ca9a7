"""The *Teach* tab: a link to the current state, presenting and following, and presentation mode.

- **Copy link** puts the URL of the tab's state on the clipboard (and shows it): the preset (or the
  hash of an edited model, stored by the server, :mod:`grasp_explorer.frontend.model_store`),
  y and z in the basis the sliders show (see :func:`~grasp_explorer.frontend.state.link_basis`), and the wrench (:mod:`grasp_explorer.frontend.state`).  A tab
  opened on such a URL starts in that state (:meth:`TeachPanel.open_link`).
- **Present / Follow / Detach**: a presenting tab passes its model, sliders, wrench, arrows,
  camera and animations to the tabs that follow it, through the server's
  :class:`~grasp_explorer.frontend.presenter.PresenterRegistry` (the presenter token, when the
  server has one, is needed to present).
- **Presentation mode**: dark theme, larger panel text, and the advanced tabs (:data:`ADVANCED`:
  Build and Sweep) hidden; unticked, everything is as before.
"""

from __future__ import annotations

import html
import json
import logging
from dataclasses import dataclass
from typing import Any, ClassVar, Optional

import numpy as np

from ..compute import Compute
from ..inputs import InputError, number
from ..model_store import ModelStore, ModelStoreError
from ..page import run_js
from ..presenter import PresenterError, PresenterRegistry
from ..scene import CameraView
from ..state import apply, capture, format_query, link_problems_text, parse_query
from ..text import MAX_MESSAGE, md_text, plain_text
from .base import TabContext

LOG = logging.getLogger("grasp_explorer.explorer")

#: The tabs presentation mode hides (their labels in the panel).
ADVANCED = ("Build", "Sweep")
NO_ONE = "(no one presents)"
#: The panel's theme outside presentation mode (every tab's, set by grasp_explorer.frontend.app).
THEME = {"control_width": "large", "show_logo": False}

# Presentation mode in the page: larger panel text (Mantine sizes are in rem), the ADVANCED tabs
# hidden while it is on (a MutationObserver keeps them hidden as the panel re-renders).
_PRESENT_JS = """
(function(on, hidden){
  var id = "grasp-explorer-presentation";
  var old = document.getElementById(id);
  if (old) old.remove();
  if (window.__graspExplorerPresent) { window.__graspExplorerPresent.disconnect(); window.__graspExplorerPresent = null; }
  var tabs = function(){ return Array.prototype.slice.call(document.querySelectorAll("[role=tab]")); };
  if (!on) { tabs().forEach(function(b){ if (b.dataset.geHidden) { b.style.display = ""; delete b.dataset.geHidden; } }); return; }
  var style = document.createElement("style");
  style.id = id;
  style.textContent = "html{font-size:21px !important} [role=tab]{font-weight:600}";
  document.head.appendChild(style);
  var hide = function(){
    tabs().forEach(function(b){
      var label = (b.textContent || "").trim();
      if (hidden.indexOf(label) >= 0 && !b.dataset.geHidden) {
        b.dataset.geHidden = "1"; b.style.display = "none";
        if (b.getAttribute("aria-selected") === "true") {
          var first = tabs().filter(function(t){ return !t.dataset.geHidden; })[0];
          if (first) first.click();
        }
      }
    });
  };
  hide();
  var obs = new MutationObserver(hide);
  obs.observe(document.body, {childList: true, subtree: true});
  window.__graspExplorerPresent = obs;
})(%s, %s);
"""

# Copy a URL (the page's own address with a new query) to the clipboard; without the asynchronous
# clipboard (a non-secure context: http on another machine than localhost) a selected textarea
# and execCommand("copy"). The address bar then shows the link too.
_COPY_JS = """
(function(query){
  var url = location.origin + location.pathname + query;
  window.__graspExplorerLink = url;
  var fallback = function(){
    var t = document.createElement("textarea");
    t.value = url; t.setAttribute("readonly", ""); t.style.position = "fixed"; t.style.top = "-1000px";
    document.body.appendChild(t); t.select();
    try { document.execCommand("copy"); } catch (e) {}
    document.body.removeChild(t);
  };
  if (navigator.clipboard && window.isSecureContext) { navigator.clipboard.writeText(url).catch(fallback); }
  else { fallback(); }
  try { history.replaceState(history.state, "", url); } catch (e) {}
})(%s);
"""


@dataclass
class Classroom:
    """What the tabs of one server share: the presenters, the stored models, and where heavy work runs
    (the server's bounds, :mod:`grasp_explorer.frontend.compute`)."""

    presenters: PresenterRegistry
    models: ModelStore
    #: Where heavy work runs (None: in this process, see :meth:`grasp_explorer.frontend.tab.Tab.compute`).
    compute: Optional[Compute] = None

    _default: ClassVar[Optional["Classroom"]] = None

    @classmethod
    def default(cls) -> "Classroom":
        """One for tabs built without an Explorer (tests' fake clients)."""
        if cls._default is None:
            cls._default = cls(PresenterRegistry(), ModelStore())
        return cls._default

    def close(self) -> None:
        self.presenters.close()


def _same_wrench(a: Optional[np.ndarray], b: Optional[list]) -> bool:
    if a is None or b is None:
        return a is None and b is None
    return len(a) == len(b) and bool(np.array_equal(np.asarray(a, float), np.asarray(b, float)))


class TeachPanel:
    """The Teach tab of one tab (build it inside the tab's container).  Unlike the other panels it
    drives the whole tab (:class:`grasp_explorer.frontend.tab.Tab`: its Explore, Animate and Dynamics
    panels) when it follows a presenter, so ``tab`` is the Tab itself, not only its TabContext."""

    def __init__(self, tab: TabContext) -> None:
        self.tab = tab
        self.classroom: Classroom = getattr(tab, "classroom", None) or Classroom.default()
        self.origin: str = getattr(tab, "origin", "") or ""
        self.id = int(getattr(tab.client, "client_id", id(self)))
        self.presenting = False
        self.presentation = False
        self._notice: Any = None  # the "Following …" notification
        self._published: dict[str, Any] = {}
        self._published_model: Optional[dict] = None
        gui = tab.client.gui
        reg = self.classroom.presenters
        with gui.add_folder("Link to this state", expand_by_default=True):
            self.copy_button = gui.add_button("Copy link",
                                              hint="The URL of this tab's state: preset (or edited model), y, z, w")
            self.copy_button.on_click(tab.guarded(lambda _: self.copy_link()))
            self.link_md = gui.add_markdown(
                "*Copy link* gives the URL of what this tab shows: the preset, y and z (in the basis the sliders show) "
                "and the wrench w. An edited or uploaded model is kept by the server under its hash "
                f"(at most {self.classroom.models.max_models} models, {self.classroom.models.max_bytes >> 20} MiB; "
                "in memory only: a restart forgets them).")
        with gui.add_folder("Present", expand_by_default=True):
            self.name_in = gui.add_text("Presenter name", f"Presenter {self.id}")
            self.token_in = gui.add_text("Presenter token", "", visible=reg.protected,
                                         hint="Printed when the server started")
            self.present_button = gui.add_button("Start presenting",
                                                 hint="Tabs that follow this one see its model, sliders, camera "
                                                      "and animations")
            self.present_button.on_click(tab.guarded(lambda _: self.toggle_presenting()))
            self.present_md = gui.add_markdown("Not presenting.")
        with gui.add_folder("Follow", expand_by_default=True):
            self.presenter_pick = gui.add_dropdown("Presenter", [NO_ONE], initial_value=NO_ONE)
            self.follow_button = gui.add_button("Follow presenter")
            self.follow_button.on_click(tab.guarded(lambda _: self.follow()))
            self.detach_button = gui.add_button("Detach", disabled=True,
                                                hint="Stop following and explore on your own")
            self.detach_button.on_click(tab.guarded(lambda _: self.detach()))
            self.follow_md = gui.add_markdown("Not following anyone.")
        with gui.add_folder("For a projector", expand_by_default=True):
            self.presentation_box = gui.add_checkbox(
                "Presentation mode", initial_value=False,
                hint="Dark theme, larger text, the Build and Sweep tabs hidden (for a projector)")
            self.presentation_box.on_update(tab.guarded(lambda _: self.set_presentation(bool(self.presentation_box.value))))
            gui.add_markdown("For a projector: a dark theme, larger panel text, and the "
                             f"{' and '.join(ADVANCED)} tabs hidden. Untick to get them back.")
        reg.watch(self.id, self)
        self.presenters_changed()
        camera = getattr(tab.client, "camera", None)
        if getattr(camera, "on_update", None) is not None:
            camera.on_update(lambda cam: self._camera_moved(cam))

    # ----------------------------------------------------------------- links
    def open_link(self, query: str) -> None:
        """Start the tab in the state a URL's query names (before the first drawing); problems are
        shown in the panel, the tab opens on whatever could be applied."""
        state, problems = parse_query(query or "")
        if not state.empty:
            problems += apply(self.tab.session, state, self.classroom.models)
        if problems:
            self.tab.show_error(link_problems_text(problems), edit=False, sticky=True)

    def link(self) -> str:
        """The query (with its ``?``, or empty) of the tab's current state."""
        try:
            with self.tab.lock:
                state = capture(self.tab.session, self.classroom.models)
        except ModelStoreError as exc:
            raise InputError(f"Copy link: this model cannot be linked: {exc}") from None
        query = format_query(state)
        return f"?{query}" if query else ""

    def copy_link(self) -> None:
        query = self.link()
        url = (self.origin.rstrip("/") if self.origin else "") + "/" + query
        stored = "" if "model=" not in query else (
            "  \nThe edited model is kept by this server in memory (until it restarts, or until "
            f"{getattr(self.classroom.models, 'store', self.classroom.models).max_owner_models} newer models of "
            "this tab, or the other tabs' "
            "once the store is full, push it out).")
        copied = run_js(self.tab.client, _COPY_JS % json.dumps(query))
        shown = html.escape(url, quote=True)
        self.link_md.content = (("Copied to the clipboard" if copied else "The link") +
                                (" (y, z in the paper's basis)" if "basis=paper" in query
                                 else " (y, z in the engine's basis of E and P)") + ":\n\n"
                                f"<div style='font-family:monospace;word-break:break-all'>{shown}</div>" + stored)

    # ------------------------------------------------------------ presenting
    def toggle_presenting(self) -> None:
        reg = self.classroom.presenters
        if self.presenting:
            self.presenting = False
            reg.stop(self.id)
            self.present_button.label = "Start presenting"
            self.present_md.content = "Not presenting."
            return
        try:
            reg.start(self.id, str(self.name_in.value), self, token=str(self.token_in.value))
        except PresenterError as exc:
            self.present_md.content = f"**Cannot present:** {md_text(exc, MAX_MESSAGE)}."
            raise InputError(f"Present: {exc}") from None
        self.presenting = True
        self._published.clear()
        self._published_model = None
        self.present_button.label = "Stop presenting"
        self.present_md.content = ("**Presenting** to 0 following tabs: they see your model, sliders, wrench, "
                                   "arrows, labels, camera and animations.")
        self.changed()
        self._camera_moved(self.tab.client.camera)

    def changed(self) -> None:
        """The tab's picture changed (called after every drawing of the sliders' forces): a presenter
        passes its model, sliders and arrows on."""
        if not self.presenting:
            return
        tab, reg = self.tab, self.classroom.presenters
        with tab.lock:
            s = tab.session
            if s.model is not self._published_model:
                self._published_model = s.model
                reg.publish(self.id, "model", {"preset": s.preset, "model": s.model})
                self._published.pop("state", None)
            state = {"y": [float(v) for v in s.y], "z": [float(v) for v in s.z],
                     "w": None if s.wrench is None else [float(v) for v in s.wrench]}
            a = tab.explore.arrows()
            arrows = {"shown": sorted(a.shown), "basis": a.basis, "gain": a.gain,
                      "coordinates": s.shown_basis, "labels": dict(sorted(tab.view_state.labels.items())),
                      "compare": None if tab.optimize.compare_t is None else [float(v) for v in tab.optimize.compare_t]}
        for kind, payload in (("state", state), ("arrows", arrows)):
            if self._published.get(kind) != payload:
                self._published[kind] = payload
                reg.publish(self.id, kind, payload)

    def _camera_moved(self, camera: Any) -> None:
        if not self.presenting:
            return
        try:
            view = {"position": tuple(map(float, camera.position)), "target": tuple(map(float, camera.look_at)),
                    "up": tuple(map(float, camera.up_direction))}
        except Exception:  # noqa: BLE001 - no camera report from the client yet
            return
        self.classroom.presenters.publish(self.id, "camera", view)

    def animation(self, what: str, **info: Any) -> None:
        """The presenter started (or stopped, paused) an animation: its followers do the same."""
        if not self.presenting:
            return
        if what == "sample":  # the transient's Time slider (coalesced like the camera)
            self.classroom.presenters.publish(self.id, "sample", {"time": float(info["time"])})
            return
        tab = self.tab
        payload: dict[str, Any] = {"what": what, **info}
        if what == "play":
            a = tab.animate
            payload.update(motion_kind=a.motion_kind.value, auto=bool(a.auto.value),
                           magnify=float(a.magnify.value), **a.playback.options())
        elif what == "motion":
            payload.update(tab.dynamics.playback.options())
        elif what == "transient":
            d = tab.dynamics
            payload.update(step_kind=d.step_kind.value, step_force=tuple(d.step_force.value),
                           step_moment=tuple(d.step_moment.value), horizon=float(d.horizon.value),
                           samples=int(d.samples.value), **d.playback.options())
        self.classroom.presenters.publish(self.id, "animation", payload)

    # ------------------------------------------------------------- following
    def presenters_changed(self) -> None:
        """The list of presenters changed: the Presenter box shows who presents."""
        reg = self.classroom.presenters
        everyone = reg.presenters()
        others = [p for p in everyone if p.tab != self.id]
        names = [p.name for p in others] or [NO_ONE]
        self._by_name = {p.name: p.tab for p in others}
        current = self.presenter_pick.value
        if list(self.presenter_pick.options) != names:
            self.presenter_pick.options = names
        if current in names:
            self.presenter_pick.value = current
        following = reg.following(self.id)
        for button, off in ((self.follow_button, not others or self.presenting),
                            (self.detach_button, following is None)):
            if button.disabled != off:
                button.disabled = off
        if self.presenting:
            n = next((p.followers for p in everyone if p.tab == self.id), 0)
            self.present_md.content = (f"**Presenting** to {n} following tab{'s' if n != 1 else ''}: they see your "
                                       "model, sliders, wrench, arrows, labels, camera and animations.")

    def follow(self) -> None:
        reg = self.classroom.presenters
        name = str(self.presenter_pick.value)
        target = self._by_name.get(name)
        if target is None:
            raise InputError("Follow: no one presents at the moment")
        try:
            shown = reg.follow(self.id, target, self)
        except PresenterError as exc:
            raise InputError(f"Follow: {exc}") from None
        self.follow_md.content = (f"**Following {md_text(shown)}**: you see what they show. *Detach* to explore "
                                  "on your own (from where you are).")
        self.detach_button.disabled = False
        self._notify(f"Following {shown}", "You see what the presenter shows. Teach tab → Detach to explore "
                                           "on your own.")

    def _notify(self, title: Optional[str], body: str = "", color: str = "blue") -> None:
        """Show (title None: remove) the notification that says whom this tab follows."""
        if self._notice is not None:
            try:
                self._notice.remove()
            except Exception:  # noqa: BLE001 - the client has gone
                pass
            self._notice = None
        add = getattr(self.tab.client, "add_notification", None)
        if title is not None and add is not None:
            self._notice = add(plain_text(title), plain_text(body, limit=0), with_close_button=True,
                               auto_close_seconds=None, color=color)

    def detach(self) -> None:
        self.classroom.presenters.detach(self.id)
        self.follow_md.content = "Not following anyone (detached: the picture is yours to explore)."
        self.detach_button.disabled = True
        self._notify(None)

    def released(self, message: str) -> None:
        """The presenter this tab followed has stopped."""
        if self.tab.closed:
            return
        self.follow_md.content = f"Not following anyone: {md_text(message, MAX_MESSAGE)}."
        self.detach_button.disabled = True
        self._notify("No longer following", f"{message[:1].upper()}{message[1:]}: the picture is yours to explore.",
                     color="orange")
        self.tab.show_error(f"{message[:1].upper()}{message[1:]}: this tab no longer follows; "
                            "the picture is yours to explore.", edit=False, sticky=True)

    def receive(self, kind: str, payload: Any) -> None:
        """Apply a presenter's change to this (following) tab."""
        tab = self.tab
        if tab.closed:
            return
        try:
            getattr(self, f"_receive_{kind}")(payload)
        except Exception as exc:  # noqa: BLE001 - shown in this tab; the next change may apply
            LOG.exception("following the presenter failed")
            tab.show_error(f"Following the presenter: {kind} not applied ({type(exc).__name__}: {exc})", edit=False)

    def _receive_model(self, payload: dict) -> None:
        tab = self.tab
        with tab.lock:
            s = tab.session
            if s.model == payload["model"] and s.preset == payload["preset"]:
                return
            tab.animator.stop()
            tab.load_new_model(lambda: s.load_model_dict(payload["model"], preset=payload["preset"]))

    def _receive_state(self, payload: dict) -> None:
        tab = self.tab
        with tab.lock:
            s = tab.session
            y, z = np.asarray(payload["y"], float), np.asarray(payload["z"], float)
            if y.size != s.dims["e"] or z.size != s.dims["p"]:
                return  # the state of another model (its model comes first)
            w = payload["w"]
            if w is not None and len(w) != s.system.G.shape[0]:
                return
            wrench_changed = not _same_wrench(s.wrench, w)
            if not wrench_changed and np.array_equal(y, s.y) and np.array_equal(z, s.z):
                return  # nothing new (a late copy): a transient's sample this tab shows stays
            s.y, s.z = y.copy(), z.copy()
            s.wrench = None if w is None else np.asarray(w, float)
            with tab.client.atomic():
                if wrench_changed:
                    tab.explore.refresh()  # the wrench fields
                tab.explore.rebuild_sliders()
                tab.redraw_forces()

    def _arrows_seen(self) -> tuple:
        """What :meth:`_receive_arrows` sets, as it stands (to tell whether a message changed it)."""
        tab, ex = self.tab, self.tab.explore
        compare = tab.optimize.compare_t
        return (tuple(bool(b.value) for b in ex.show.values()), ex.basis_pick.value, float(ex.gain.value),
                tuple(sorted(tab.view_state.labels.items())), None if compare is None else tuple(map(float, compare)),
                tab.session.shown_basis)

    def _receive_arrows(self, payload: dict) -> None:
        tab = self.tab
        ex = tab.explore
        with tab.lock:
            before = self._arrows_seen()
        with tab.lock, ex.quiet():
            for key, box in ex.show.items():
                on = key in payload["shown"]
                if bool(box.value) != on:
                    box.value = on
            if payload["basis"] in ex.basis_pick.options:
                ex.basis_pick.value = payload["basis"]
            ex.gain.value = float(number(payload["gain"], "Arrow scale", 0.1, 5.0))
            for group, on in payload.get("labels", {}).items():
                if group in tab.view_state.labels and tab.view_state.labels[group] != bool(on):
                    tab.scene.set_labels(group, bool(on))
            tab.view.refresh()
            compare = payload.get("compare")  # the Optimise tab's optimum over ker G (cyan arrows)
            tab.optimize.compare_t = (np.asarray(compare, float) if compare is not None
                                      and len(compare) == tab.session.dims["t"] else None)
            coordinates = payload.get("coordinates", "engine")
            if coordinates in ("engine", "paper") and tab.session.shown_basis != coordinates:
                tab.session.shown_basis = coordinates  # the sliders in the presenter's basis (t stays)
                ex.refresh()
                ex.rebuild_sliders()
        with tab.lock:
            if self._arrows_seen() != before:  # (unchanged: a transient's sample this tab shows stays)
                tab.redraw_forces()

    def _receive_camera(self, payload: dict) -> None:
        tab = self.tab
        with tab.lock:
            tab.scene.set_camera(CameraView(tuple(payload["position"]), tuple(payload["target"]), tuple(payload["up"])))

    def _receive_animation(self, payload: dict) -> None:
        tab = self.tab
        what = payload["what"]
        animator = tab.animator
        if what == "pause":
            (animator.pause if payload.get("paused") else animator.resume)()
            return
        if what == "stop":
            animator.stop()
            return
        self._stop_animation()
        if what == "play":
            a = tab.animate
            with a.quiet():
                a.motion_kind.value = payload["motion_kind"]
                a.auto.value = payload["auto"]
                a.magnify.value = payload["magnify"]
            self._playback(a.playback, payload)
            a.play()
        elif what == "motion":
            self._playback(tab.dynamics.playback, payload)
            with tab.lock:
                motions = {m.label: m for m in tab.session.dynamics().basis_motions()}
            if payload.get("label") in motions:
                tab.dynamics.play_motion(motions[payload["label"]])
        elif what == "transient":
            d = tab.dynamics
            d.step_kind.value = payload["step_kind"]
            d.step_force.value = tuple(payload["step_force"])
            d.step_moment.value = tuple(payload["step_moment"])
            d.horizon.value = payload["horizon"]
            d.samples.value = payload["samples"]
            self._playback(d.playback, payload)
            d.play_transient()

    def _receive_sample(self, payload: dict) -> None:
        """The presenter scrubbed its transient's *Time* slider: this tab shows the same instant of
        the transient it played with the presenter (a tab that has none ignores it)."""
        tab = self.tab
        d = tab.dynamics
        if d.run is None:
            return
        if d.playing:  # still playing its copy of the presenter's transient: the presenter has stopped
            self._stop_animation()
        d.show_time(float(payload["time"]), slider=True)

    def _stop_animation(self) -> None:
        """Stop this tab's animation and wait (at most 2 s) until its last frame is drawn."""
        animator = self.tab.animator
        animator.stop()
        if animator.thread is not None:
            animator.thread.join(timeout=2.0)

    @staticmethod
    def _playback(controls: Any, payload: dict) -> None:
        controls.loop.value = bool(payload.get("loop", False))
        controls.speed.value = float(payload.get("speed", 1.0))

    # ------------------------------------------------------ presentation mode
    def set_presentation(self, on: bool) -> None:
        """Presentation mode on or off (this tab only)."""
        if on == self.presentation:
            return
        self.presentation = on
        self.tab.client.gui.configure_theme(dark_mode=on, **THEME)
        run_js(self.tab.client, _PRESENT_JS % (json.dumps(on), json.dumps(list(ADVANCED))))

    # ------------------------------------------------------------------ end
    def close(self) -> None:
        """The tab has closed: it stops presenting and following."""
        self.presenting = False
        self.classroom.presenters.forget(self.id)
