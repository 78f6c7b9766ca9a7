"""The *Teach* tab: a link to the current state, presenting and following, and presentation mode.

- **Copy link** puts the URL of the tab's state on the clipboard (and shows it): the preset (or the
  hash of an edited model, stored by the server, :mod:`grasp_explorer.frontend.model_store`),
  y and z in the basis the sliders show (see :func:`~grasp_explorer.frontend.state.link_basis`), and the wrench (:mod:`grasp_explorer.frontend.state`).  A tab
  opened on such a URL starts in that state (:meth:`TeachPanel.open_link`).
- **Present / Follow / Detach**: a presenting tab passes its model, sliders, wrench, arrows,
  camera and animations to the tabs that follow it, through the server's
  :class:`~grasp_explorer.frontend.presenter.PresenterRegistry` (the presenter token, when the
  server has one, is needed to present).  What is passed on and how a follower applies it is
  :mod:`grasp_explorer.frontend.follower` (:class:`~grasp_explorer.frontend.follower.Publisher`,
  :class:`~grasp_explorer.frontend.follower.Follower`); this panel holds their buttons and texts.
- **Presentation mode**: dark theme, larger panel text, each dropdown's box the panel's whole width,
  and the advanced tabs (:data:`ADVANCED`: Build and Sweep) hidden; unticked, everything is as before.
  In either mode the panel fits the window and scrolls inside itself
  (:mod:`grasp_explorer.frontend.page_layout`).
"""

from __future__ import annotations

import html
import json
from dataclasses import dataclass
from typing import Any, ClassVar, Optional

from ..compute import Compute
from ..follower import Follower, Publisher
from ..inputs import InputError
from ..model_store import ModelStore, ModelStoreError
from ..page import run_js
from ..page_layout import presentation_js
from ..presenter import PresenterError, PresenterRegistry
from ..state import apply, capture, format_query, link_basis, link_problems_text, parse_query
from ..text import MAX_MESSAGE, md_text, plain_text
from .base import TabContext

#: The tabs presentation mode hides (their labels in the panel).
ADVANCED = ("Build", "Sweep")
NO_ONE = "(no one presents)"
#: The panel's theme outside presentation mode (every tab's, set by grasp_explorer.frontend.app).
THEME = {"control_width": "large", "show_logo": False}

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


class TeachPanel:
    """The Teach tab of one tab (build it inside the tab's container): its link, its presenting and
    following buttons and presentation mode.  What a presenter publishes and how a follower applies it
    are its :attr:`publisher` and :attr:`follower`; it reaches the tab only through ``ctx``."""

    def __init__(self, ctx: TabContext) -> None:
        self.tab = ctx
        self.classroom: Classroom = getattr(ctx, "classroom", None) or Classroom.default()
        self.origin: str = getattr(ctx, "origin", "") or ""
        self.id = int(getattr(ctx.client, "client_id", id(self)))
        self.presentation = False
        self._notice: Any = None  # the "Following …" notification
        reg = self.classroom.presenters
        self.publisher = Publisher(reg, self.id, ctx)
        self.follower = Follower(ctx)
        self._build(ctx)
        reg.watch(self.id, self)
        self.presenters_changed()
        camera = getattr(ctx.client, "camera", None)
        if getattr(camera, "on_update", None) is not None:
            camera.on_update(lambda cam: self.publisher.camera_moved(cam))

    @property
    def presenting(self) -> bool:
        return self.publisher.presenting

    def _build(self, ctx: TabContext) -> None:
        gui = ctx.client.gui
        reg = self.classroom.presenters
        with gui.add_folder("Link to this state", expand_by_default=True):
            self.copy_button = gui.add_button("Copy link",
                                              hint="The URL of this tab's state: preset (or edited model), y, z, w")
            self.copy_button.on_click(ctx.guarded(lambda _: self.copy_link()))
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
            self.present_button.on_click(ctx.guarded(lambda _: self.toggle_presenting()))
            self.present_md = gui.add_markdown("Not presenting.")
        with gui.add_folder("Follow", expand_by_default=True):
            self.presenter_pick = gui.add_dropdown("Presenter", [NO_ONE], initial_value=NO_ONE)
            self.follow_button = gui.add_button("Follow presenter")
            self.follow_button.on_click(ctx.guarded(lambda _: self.follow()))
            self.detach_button = gui.add_button("Detach", disabled=True,
                                                hint="Stop following and explore on your own")
            self.detach_button.on_click(ctx.guarded(lambda _: self.detach()))
            self.follow_md = gui.add_markdown("Not following anyone.")
        with gui.add_folder("For a projector", expand_by_default=True):
            self.presentation_box = gui.add_checkbox(
                "Presentation mode", initial_value=False,
                hint="Dark theme, larger text, the Build and Sweep tabs hidden (for a projector)")
            self.presentation_box.on_update(ctx.guarded(lambda _: self.set_presentation(bool(self.presentation_box.value))))
            gui.add_markdown("For a projector: a dark theme, larger panel text, and the "
                             f"{' and '.join(ADVANCED)} tabs hidden. Untick to get them back.")

    # ----------------------------------------------------------------- links
    def open_link(self, query: str) -> None:
        """Start the tab in the state a URL's query names (before the first drawing); problems are
        shown in the panel, the tab opens on whatever could be applied."""
        state, problems = parse_query(query or "")
        if not state.empty:
            session = self.tab.session
            problems += apply(session, state, self.classroom.models)
            self.tab.view_state.coordinates = session.shown_basis  # the link's basis, if the sliders can show it
        if problems:
            self.tab.show_error(link_problems_text(problems), edit=False, sticky=True)

    def link(self) -> str:
        """The query (with its ``?``, or empty) of the tab's current state."""
        try:
            with self.tab.lock:
                s = self.tab.session
                state = capture(s, self.classroom.models, basis=link_basis(s, self.tab.view_state.coordinates))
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
        if self.presenting:
            self.publisher.stop()
            self.present_button.label = "Start presenting"
            self.present_md.content = "Not presenting."
            return
        try:
            self.publisher.start(str(self.name_in.value), str(self.token_in.value), self)
        except PresenterError as exc:
            self.present_md.content = f"**Cannot present:** {md_text(exc, MAX_MESSAGE)}."
            raise InputError(f"Present: {exc}") from None
        self.present_button.label = "Stop presenting"
        self.present_md.content = ("**Presenting** to 0 following tabs: they see your model, sliders, wrench, "
                                   "arrows, labels, camera and animations.")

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
        self.follower.attach()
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
        """Stop following: nothing more of the presenter's applies, and an animation of theirs still
        playing here stops (the picture is this tab's own state)."""
        self.classroom.presenters.detach(self.id)
        stopped = self.follower.let_go()
        self.follow_md.content = ("Not following anyone (detached: the picture is yours to explore"
                                  + ("; the presenter's animation was stopped)." if stopped else ")."))
        self.detach_button.disabled = True
        self._notify(None)

    def released(self, message: str) -> None:
        """The presenter this tab followed has stopped."""
        if self.tab.closed:
            return
        self.follower.let_go()
        self.follow_md.content = f"Not following anyone: {md_text(message, MAX_MESSAGE)}."
        self.detach_button.disabled = True
        self._notify("No longer following", f"{message[:1].upper()}{message[1:]}: the picture is yours to explore.",
                     color="orange")
        self.tab.show_error(f"{message[:1].upper()}{message[1:]}: this tab no longer follows; "
                            "the picture is yours to explore.", edit=False, sticky=True)

    def receive(self, kind: str, payload: Any) -> None:
        """A presenter's change (the registry's Listener): the :attr:`follower` applies it."""
        self.follower.receive(kind, payload)

    # ------------------------------------------------------ presentation mode
    def set_presentation(self, on: bool) -> None:
        """Presentation mode on or off (this tab only)."""
        if on == self.presentation:
            return
        self.presentation = on
        self.tab.client.gui.configure_theme(dark_mode=on, **THEME)
        run_js(self.tab.client, presentation_js(on, ADVANCED))

    # ------------------------------------------------------------------ end
    def close(self) -> None:
        """The tab has closed: it stops presenting and following."""
        self.publisher.presenting = False
        self.classroom.presenters.forget(self.id)
