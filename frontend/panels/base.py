"""What a panel may use of its tab (:class:`TabContext`), and the flag a panel raises while it writes its own widgets.

Each module of this package builds one tab of the panel (inside the tab's container) and owns
its widgets and callbacks; it reaches the rest of the explorer only through a
:class:`TabContext` (the tab, :class:`grasp_explorer.frontend.tab.Tab`, is one) and its
:class:`~grasp_explorer.frontend.view_state.ViewState`: no panel imports the tab or another panel
(tests/test_packaging.py checks it).
"""

from __future__ import annotations

from contextlib import contextmanager
from typing import Any, Callable, Iterator, Optional, Protocol

import numpy as np

from ..compute import Compute
from ..follower import FollowedTab
from ..scene import Scene


class TabContext(FollowedTab, Protocol):
    """One tab as its panels see it: what a follower asks of a tab (:class:`~grasp_explorer.frontend.
    follower.FollowedTab`: ``client``, ``session``, ``lock`` (held by every callback that reads or
    changes the session), ``view_state``, ``closed``, ``animator``, ``show_error``, ``load_new_model``,
    ``show_state``, ``show_view``, ``replay``, ``show_sample``), and the following."""

    @property
    def scene(self) -> Scene: ...

    def guarded(self, fn: Callable[..., None]) -> Callable[..., None]:
        """``fn`` as a widget callback: an error is shown in the panel, never raised."""

    def do(self, action: Callable[[], object], camera: bool = False) -> None:
        """Run an edit of the session; redraw everything on success, show the engine's message otherwise."""

    def redraw_forces(self, t: Optional[np.ndarray] = None, where: Optional[dict[str, np.ndarray]] = None,
                      peak: Optional[float] = None) -> None:
        """Arrows, cones and tables for the sliders' t, or for ``t`` drawn at ``where`` scaled to ``peak``."""

    def set_y(self, y: np.ndarray) -> None:
        """Set the active internal forces y (the sliders follow) and redraw the forces."""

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
        settings it plays with, as the panel's ``settings`` gives them): a presenter's followers do
        the same."""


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

