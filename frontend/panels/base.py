"""What a panel may use of its tab (:class:`TabContext`), and the flag a panel raises while it writes its own widgets.

Each module of this package builds one tab of the panel (inside the tab's container) and owns
its widgets and callbacks; it reaches the rest of the explorer only through a
:class:`TabContext` (the tab, :class:`grasp_explorer.frontend.tab.Tab`, is one) and its
:class:`~grasp_explorer.frontend.view_state.ViewState`: no panel imports the tab or another panel
(tests/test_packaging.py checks it).
"""

from __future__ import annotations

import threading
from contextlib import contextmanager
from typing import Any, Callable, Iterator, Optional, Protocol

import numpy as np
import viser

from ..animation import Animator
from ..compute import Compute
from ..scene import Scene
from ..session import Session
from ..view_state import ViewState


class TabContext(Protocol):
    """One tab as its panels see it."""

    @property
    def client(self) -> viser.ClientHandle: ...

    @property
    def session(self) -> Session: ...

    @property
    def lock(self) -> threading.RLock:
        """Held by every callback that reads or changes the session."""

    @property
    def scene(self) -> Scene: ...

    @property
    def view_state(self) -> ViewState:
        """What the tab shows besides the system (arrows, labels, comparison, coordinates): a panel
        writes its part when its widgets change; the tab and the other panels read it."""

    @property
    def closed(self) -> bool:
        """The browser tab has gone."""

    @property
    def animator(self) -> Animator: ...

    def guarded(self, fn: Callable[..., None]) -> Callable[..., None]:
        """``fn`` as a widget callback: an error is shown in the panel, never raised."""

    def do(self, action: Callable[[], object], camera: bool = False) -> None:
        """Run an edit of the session; redraw everything on success, show the engine's message otherwise."""

    def load_new_model(self, action: Callable[[], object]) -> None:
        """Run an edit that loads another model (a preset, an upload): the sweep is unloaded."""

    def show_error(self, text: Optional[str], edit: bool = True, sticky: bool = False) -> None:
        """Show (``None``: hide) a message about an edit (``edit``) or a callback (``sticky``: it stays
        until the next edit or message)."""

    def redraw_forces(self, t: Optional[np.ndarray] = None, where: Optional[dict[str, np.ndarray]] = None,
                      peak: Optional[float] = None) -> None:
        """Arrows, cones and tables for the sliders' t, or for ``t`` drawn at ``where`` scaled to ``peak``."""

    def set_y(self, y: np.ndarray) -> None:
        """Set the active internal forces y (the sliders follow) and redraw the forces."""

    def show_state(self, wrench: bool = False) -> None:
        """The session's y and z (with ``wrench``: and w) were set from outside the sliders: the sliders
        (and the wrench fields) show them and the forces are redrawn."""

    def show_view(self, view: ViewState) -> None:
        """Show ``view`` (another view state: a presenter's): the panels' widgets and the scene show it,
        the forces are redrawn."""

    def view_changed(self) -> None:
        """A panel changed the view state without redrawing the forces (a label group): a presenter
        passes it on."""

    @property
    def compute(self) -> Compute:
        """Where heavy work runs (:mod:`grasp_explorer.frontend.compute`)."""

    def bounded(self, what: str, fn: Callable[..., Any], *args: Any, ask: str) -> Any:
        """``fn(*args)`` in a worker under the server's bounds, the panel saying "Computing ``what``"
        with a *Cancel* button; raises ComputeRefused (refused, past the deadline, cancelled)."""

    def export(self, request: Any) -> Any:
        """The HTML export of ``request`` (an ExportRequest), made in a worker under the bounds."""

    def presented(self, what: str, **info: object) -> None:
        """An animation started, stopped or paused (play, motion, transient, stop, pause; ``info``: the
        settings it plays with, as the panel's :meth:`settings` gives them): a presenter's followers do
        the same."""

    def replay(self, what: str, settings: dict) -> None:
        """Start the animation ``what`` (play, motion, transient) with a presenter's ``settings``."""

    def show_sample(self, time: float) -> None:
        """Show the instant ``time`` (s) of the transient played last (none: nothing), its *Time* slider too."""


class Quiet:
    """On while a panel writes its own widgets: viser calls ``on_update`` for those writes too, and
    the panel's callbacks ignore them."""

    def __init__(self) -> None:
        self.on = False

    @contextmanager
    def __call__(self) -> Iterator[None]:
        before, self.on = self.on, True
        try:
            yield
        finally:
            self.on = before


class DraftHold:
    """The buttons a panel disables while the model is a draft (Build tab: no contacts yet, nothing
    decomposed): :meth:`hold` disables those enabled, :meth:`release` enables again just those."""

    def __init__(self) -> None:
        self._held: list = []

    def hold(self, *buttons) -> None:
        for b in buttons:
            if not b.disabled:
                b.disabled = True
                self._held.append(b)

    def release(self) -> None:
        for b in self._held:
            b.disabled = False
        self._held = []

