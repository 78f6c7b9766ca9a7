"""The playing indicator: while an animation runs in a tab (its own Animate or Dynamics playback, or
a presenter's replayed), the tab says so, whatever it is and wherever the panel is scrolled.

- At the top of the panel: "▶ Playing: *what* (looping, ×speed)" and a red *Stop animation*
  button, both gone when it ends;
- over the scene (top left, readable from the back of a room): a notification with the same title.

It is told by the tab's :class:`~grasp_explorer.frontend.animation.Animator` (its ``on_change``),
which every kind of animation goes through, so no kind can play without it.
"""

from __future__ import annotations

import threading
from typing import Any, Optional

from .animation import Animator
from .text import md_text, plain_text


def playing_title(animator: Animator, whose: str = "") -> Optional[str]:
    """The indicator's title for what ``animator`` plays (None: nothing plays); ``whose``: e.g.
    "the presenter's " for a follower's replay."""
    label = animator.label
    if label is None:
        return None
    how = ["paused"] if animator.paused else []
    if animator.loop:
        how.append("looping")
    if abs(animator.speed - 1.0) > 1e-9:
        how.append(f"×{animator.speed:g} speed")
    return f"{'⏸ Paused' if animator.paused else '▶ Playing'}: {whose}{label}" + (f" ({', '.join(how)})" if how else "")


class PlayingIndicator:
    """The indicator of one tab (build it where it shows in the panel: under the header), told by the
    tab's animator (``tab.animator.on_change = indicator.changed``).  Of ``tab`` it uses the client,
    ``guarded`` (the button's callback), the animator, ``presented`` (a presenter's *Stop* reaches its
    followers), ``closed`` and, once built, ``teach`` (whether the animation is a presenter's)."""

    def __init__(self, tab: Any) -> None:
        self.tab = tab
        self.client = tab.client
        gui = self.client.gui
        self.md = gui.add_markdown("", visible=False)
        self.stop_button = gui.add_button("■ Stop animation", color="red", visible=False,
                                          hint="Stop the animation that plays (the scene goes back to the panel's state)")
        self.stop_button.on_click(tab.guarded(lambda _: self.stop()))
        self._notice: Any = None
        self._lock = threading.Lock()
        #: The title shown (None: hidden), for tests.
        self.shown: Optional[str] = None

    def stop(self) -> None:
        """*■ Stop animation*: as the playback's *Stop* (a presenter's followers stop too)."""
        self.tab.animator.stop()
        self.tab.presented("stop")

    def whose(self, animator: Animator) -> str:
        """The title's word for whose animation plays: "the presenter's " for one replayed here, else none."""
        teach = getattr(self.tab, "teach", None)
        return "the presenter's " if teach is not None and teach.follower.replaying(animator) else ""

    def changed(self, animator: Animator) -> None:
        """The animator started, paused, resumed or ended an animation: show (or hide) the indicator."""
        if self.tab.closed:
            return
        title = playing_title(animator, self.whose(animator))
        with self._lock:
            if title == self.shown:
                return
            self.shown = title
            if title is None:
                self.md.visible = False
                self.stop_button.visible = False
                self._drop_notice()
                return
            self.md.content = f"**{md_text(title)}** — *Stop animation* below ends it."
            self.md.visible = True
            self.stop_button.visible = True
            self._show_notice(title)

    def _show_notice(self, title: str) -> None:
        body = "Stop: the red button at the top of the panel."
        if self._notice is not None:
            self._notice.title = plain_text(title)
            return
        add = getattr(self.client, "add_notification", None)
        if add is not None:
            try:
                self._notice = add(plain_text(title), body, with_close_button=False, auto_close_seconds=None,
                                   color="blue")
            except Exception:  # noqa: BLE001 - the client has gone
                self._notice = None

    def _drop_notice(self) -> None:
        notice, self._notice = self._notice, None
        if notice is not None:
            try:
                notice.remove()
            except Exception:  # noqa: BLE001 - the client has gone
                pass
