"""A tab that presents and a tab that follows: what a presenter publishes (:class:`Publisher`) and how
a follower applies it (:class:`Follower`), beside the registry that carries it between them
(:mod:`grasp_explorer.frontend.presenter`).

Both work through a protocol, not the concrete :class:`~grasp_explorer.frontend.tab.Tab`:
:class:`PresentedTab` is what a publisher reads of its tab (the session, the view state, the
camera), :class:`FollowedTab` what a follower asks of its tab (set the session's state, show a view
state, replay an animation, show a transient's instant).  What is published, by kind:

- ``model``: the preset and the model document;
- ``state``: y, z and the wrench w (Bicchi eq. 31's coordinates, in the engine's basis);
- ``arrows``: the view state (:class:`~grasp_explorer.frontend.view_state.ViewState`): the arrow
  families, the basis vector, the arrow scale (and the fixed one), the label groups, the optimum compared with (over
  ker G) and the basis the sliders show;
- ``camera``; ``sample`` (the transient's *Time* slider); ``animation`` (play, motion, transient,
  stop, pause, with the settings the presenter's panel played it with).
"""

from __future__ import annotations

import logging
import threading
from typing import Any, Callable, Optional, Protocol

import numpy as np
import viser

from .animation import Animator
from .inputs import MAX_MAGNITUDE, number
from .presenter import PresenterRegistry
from .scene import CameraView
from .session import Session
from .view_state import COORDINATES, FAMILIES, MIN_ARROW_SCALE, Arrows, ViewState, basis_choices

LOG = logging.getLogger("grasp_explorer.explorer")
#: Seconds a follower waits for the last frame of an animation it stops (a presenter's next one starts).
STOP_WAIT_S = 2.0


class Aimed(Protocol):
    """What a follower uses of its tab's scene: the camera."""

    def set_camera(self, view: CameraView, reset: bool = False) -> None: ...


class PresentedTab(Protocol):
    """What a :class:`Publisher` reads of the tab that presents."""

    @property
    def client(self) -> viser.ClientHandle: ...

    @property
    def session(self) -> Session: ...

    @property
    def lock(self) -> threading.RLock:
        """Held by every callback that reads or changes the session."""

    @property
    def view_state(self) -> ViewState:
        """What the tab shows besides the system (arrows, labels, comparison, coordinates): its panels
        write their part when their widgets change; the tab reads it."""


class FollowedTab(PresentedTab, Protocol):
    """What a :class:`Follower` asks of the tab that follows (the Tab is one; tests use others)."""

    @property
    def closed(self) -> bool:
        """The browser tab has gone."""

    @property
    def animator(self) -> Animator: ...

    @property
    def scene(self) -> Aimed: ...

    def show_error(self, text: Optional[str], edit: bool = True, sticky: bool = False) -> None: ...

    def load_new_model(self, action: Callable[[], object]) -> None:
        """Load another model (an edit that unloads the sweep; redraws on success)."""

    def show_state(self, wrench: bool = False) -> None:
        """The session's y, z (and with ``wrench`` its w) were set: the sliders show them, forces redrawn."""

    def show_view(self, view: ViewState) -> None:
        """Show ``view`` (the tab's view state becomes it; the widgets follow; the forces are redrawn)."""

    def replay(self, what: str, settings: dict) -> None:
        """Start the animation ``what`` (play, motion, transient) with the presenter's ``settings``."""

    def show_sample(self, time: float) -> None:
        """Show the instant ``time`` of the transient played last (none: nothing)."""


def stop_and_wait(animator: Animator, timeout: float = STOP_WAIT_S) -> None:
    """Stop ``animator``'s animation and wait (at most ``timeout`` s) until its last frame is drawn."""
    animator.stop()
    if animator.thread is not None:
        animator.thread.join(timeout=timeout)


# ------------------------------------------------------------------- view state
def arrows_payload(view: ViewState) -> dict[str, Any]:
    """The ``arrows`` a presenter publishes: its view state as JSON-like data."""
    a = view.arrows
    return {"shown": sorted(a.shown), "basis": a.basis, "gain": a.gain, "scale": a.scale, "coordinates": view.coordinates,
            "labels": dict(sorted(view.labels.items())),
            "compare": None if view.compare_t is None else [float(v) for v in view.compare_t]}


def followed_view(payload: dict, current: ViewState, dims: dict[str, int]) -> ViewState:
    """The view state a follower shows for a presenter's ``arrows`` ``payload``: what of it fits this
    tab's system (``dims``: its t, e, p) replaces ``current``; the rest of ``current`` stays.

    The basis vector must be one of this system's (E1 … Ee, P1 … Pp, Bicchi eq. 25, 27), the optimum
    over ker G one entry per contact-force component; an unknown label group or basis is ignored."""
    shown = frozenset(key for key, _ in FAMILIES if key in payload["shown"])
    basis = payload["basis"] if payload["basis"] in basis_choices(dims["e"], dims["p"]) else current.arrows.basis
    gain = float(number(payload["gain"], "Arrow scale", 0.1, 5.0))
    scale = payload.get("scale")
    scale = None if scale is None else float(number(scale, "Fixed arrow scale", MIN_ARROW_SCALE, MAX_MAGNITUDE))
    labels = dict(current.labels)
    for group, on in payload.get("labels", {}).items():
        if group in labels:
            labels[group] = bool(on)
    compare = payload.get("compare")
    compare_t = np.asarray(compare, float) if compare is not None and len(compare) == dims["t"] else None
    coordinates = payload.get("coordinates", "engine")
    return ViewState(arrows=Arrows(shown=shown, basis=basis, gain=gain, scale=scale), labels=labels, compare_t=compare_t,
                     coordinates=coordinates if coordinates in COORDINATES else current.coordinates)


def view_key(view: ViewState) -> tuple:
    """``view`` as a comparable value (whether a presenter's message changes what a follower shows)."""
    a = view.arrows
    return (tuple(sorted(a.shown)), a.basis, float(a.gain), a.scale, tuple(sorted(view.labels.items())),
            None if view.compare_t is None else tuple(map(float, view.compare_t)), view.coordinates)


def _same_wrench(a: Optional[np.ndarray], b: Optional[list]) -> bool:
    if a is None or b is None:
        return a is None and b is None
    return len(a) == len(b) and bool(np.array_equal(np.asarray(a, float), np.asarray(b, float)))


# --------------------------------------------------------------------- publisher
class Publisher:
    """What a presenting tab publishes to its followers through ``registry`` (as tab ``tab_id``):
    each change once (a kind's payload equal to the last published is not sent again)."""

    def __init__(self, registry: PresenterRegistry, tab_id: int, tab: PresentedTab) -> None:
        self.registry, self.id, self.tab = registry, tab_id, tab
        self.presenting = False
        #: The last payload published of each kind (``state``, ``arrows``).
        self.published: dict[str, Any] = {}
        self._model: Optional[dict] = None

    def start(self, name: str, token: str, listener: Any) -> None:
        """Present as ``name`` (PresenterError if the registry refuses) and publish the picture at once."""
        self.registry.start(self.id, name, listener, token=token)
        self.presenting = True
        self.published.clear()
        self._model = None
        self.changed()
        self.camera_moved(self.tab.client.camera)

    def stop(self) -> None:
        self.presenting = False
        self.registry.stop(self.id)

    def changed(self) -> None:
        """The tab's picture changed (after every drawing of the sliders' forces): the model (when it is
        another), y, z, w and the view state go to the followers."""
        if not self.presenting:
            return
        tab = self.tab
        with tab.lock:
            s = tab.session
            if s.model is not self._model:
                self._model = s.model
                self.registry.publish(self.id, "model", {"preset": s.preset, "model": s.model})
                self.published.pop("state", None)
            state = {"y": [float(v) for v in s.y], "z": [float(v) for v in s.z],
                     "w": None if s.wrench is None else [float(v) for v in s.wrench]}
            arrows = arrows_payload(tab.view_state)
        for kind, payload in (("state", state), ("arrows", arrows)):
            if self.published.get(kind) != payload:
                self.published[kind] = payload
                self.registry.publish(self.id, kind, payload)

    def camera_moved(self, camera: Any) -> None:
        if not self.presenting:
            return
        try:
            view = {"position": tuple(map(float, camera.position)), "target": tuple(map(float, camera.look_at)),
                    "up": tuple(map(float, camera.up_direction))}
        except Exception:  # noqa: BLE001 - no camera report from the client yet
            return
        self.registry.publish(self.id, "camera", view)

    def animation(self, what: str, **info: Any) -> None:
        """The presenter started (or stopped, paused) an animation (``info``: its settings), or scrubbed
        its transient (``what`` "sample", ``info``: its ``time``): its followers do the same."""
        if not self.presenting:
            return
        if what == "sample":  # the transient's Time slider (coalesced like the camera)
            self.registry.publish(self.id, "sample", {"time": float(info["time"])})
            return
        self.registry.publish(self.id, "animation", {"what": what, **info})


# ---------------------------------------------------------------------- follower
class Follower:
    """Applies a presenter's changes to ``tab`` (:meth:`receive`, from the registry's delivery threads)
    until it lets go (:meth:`let_go`: the tab detached, or its presenter stopped)."""

    def __init__(self, tab: FollowedTab) -> None:
        self.tab = tab
        #: Let go (:meth:`let_go`): a change still on its way is not applied (until :meth:`attach`).
        self.let_gone = False
        #: The presenter's animation this tab plays (the animator's play, None: none was replayed).
        self.played: Any = None
        self._starting = False  # a presenter's animation is being started here
        self._lock = threading.RLock()  # one change at a time; let_go waits for the one being applied

    def attach(self) -> None:
        """The tab follows (again): the presenter's changes apply."""
        with self._lock:
            self.let_gone = False

    def replaying(self, animator: Animator) -> bool:
        """Whether the animation ``animator`` plays is the presenter's (replayed here)."""
        return self._starting or (self.played is not None and getattr(animator, "thread", None) is self.played)

    def let_go(self) -> bool:
        """Follow no more: no change still on its way applies; the presenter's animation, if it still
        plays here, stops and the tab shows its own state (the scene that of its panel).  True: an
        animation was stopped."""
        with self._lock:
            self.let_gone = True
            played, self.played = self.played, None
        tab = self.tab
        animator = tab.animator
        if played is None or getattr(animator, "thread", None) is not played or not played.is_alive():
            return False
        stop_and_wait(animator)
        if not tab.closed:
            tab.show_state()  # the sliders' picture: a transient's last sample, too, gives way to rest
        return True

    def receive(self, kind: str, payload: Any) -> None:
        """Apply a presenter's change of ``kind``; a failure is shown in the tab (the next may apply)."""
        tab = self.tab
        with self._lock:
            if tab.closed or self.let_gone:
                return
            try:
                getattr(self, f"_receive_{kind}")(payload)
            except Exception as exc:  # noqa: BLE001 - shown in this tab; the next change may apply
                LOG.exception("following the presenter failed")
                tab.show_error(f"Following the presenter: {kind} not applied ({type(exc).__name__}: {exc})",
                               edit=False)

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
            tab.show_state(wrench=wrench_changed)

    def _receive_arrows(self, payload: dict) -> None:
        tab = self.tab
        with tab.lock:
            view = followed_view(payload, tab.view_state, tab.session.dims)
            if view_key(view) != view_key(tab.view_state):  # (unchanged: a transient's sample shown stays)
                tab.show_view(view)

    def _receive_camera(self, payload: dict) -> None:
        tab = self.tab
        with tab.lock:
            tab.scene.set_camera(CameraView(tuple(payload["position"]), tuple(payload["target"]), tuple(payload["up"])))

    def _receive_animation(self, payload: dict) -> None:
        what, animator = payload["what"], self.tab.animator
        if what == "pause":
            (animator.pause if payload.get("paused") else animator.resume)()
            return
        if what == "stop":
            animator.stop()
            return
        stop_and_wait(animator)
        self._starting = True
        try:
            self.tab.replay(what, payload)
        finally:
            self._starting = False
        thread = getattr(animator, "thread", None)
        self.played = thread if thread is not None and thread.is_alive() else None

    def _receive_sample(self, payload: dict) -> None:
        """The presenter scrubbed its transient's *Time* slider: this tab shows the same instant of the
        transient it played with the presenter (a tab that has none ignores it)."""
        self.tab.show_sample(float(payload["time"]))
