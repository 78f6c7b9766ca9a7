"""Animations: frames on the clock, in a thread per tab, under budgets shared by every tab.

An :class:`Animator` plays one animation of its tab at a time: ``frame(phase)`` with
``phase`` from 0 to 1 over a duration of wall time.  Each frame takes a token of the
server-wide :data:`FRAME_BUDGET` (frames per second in all) and one of the
:data:`FRAME_SLOTS` (frames drawn at once), so many animating tabs lower each other's
frame rate instead of stalling the server.
"""

from __future__ import annotations

import logging
import os
import threading
import time
from typing import Callable, ContextManager, Optional

LOG = logging.getLogger("grasp_explorer.explorer")

#: Frames of a Δq/Δu playback (a rigid-body motion swings twice as long).
FRAMES = 48
FRAME_DT = 1 / 30
#: Frames of a transient's playback (about three seconds).
TRANSIENT_FRAMES = 90
#: Animation frames drawn at once across all tabs (the machine's cores): a frame that cannot get a
#: slot in time is skipped, so many animating tabs slow each other's frame rate, never the edits.
FRAME_SLOTS = threading.BoundedSemaphore(max(2, os.cpu_count() or 2))


class FrameBudget:
    """A token bucket shared by every animation: at most ``rate`` frames a second are drawn in all.

    One animating tab gets its full frame rate; thirty share the budget (a couple of frames a
    second each), so animations never take more than a bounded part of the process — the rest
    stays for edits and the REST API.
    """

    def __init__(self, rate: float, burst: float) -> None:
        self.rate, self.burst = float(rate), float(burst)
        self.tokens, self.last = float(burst), time.monotonic()
        self.lock = threading.Lock()
        self.drawn = self.skipped = 0

    def take(self) -> bool:
        with self.lock:
            now = time.monotonic()
            self.tokens = min(self.burst, self.tokens + (now - self.last) * self.rate)
            self.last = now
            if self.tokens >= 1.0:
                self.tokens -= 1.0
                self.drawn += 1
                return True
            self.skipped += 1
            return False


#: Frames per second drawn across all tabs (a frame costs 5-10 ms of one core: about 40 % of one).
FRAME_BUDGET = FrameBudget(rate=48.0, burst=6.0)


class Animator:
    """The animation thread of one tab.

    ``lock`` is the tab's; ``atomic`` groups a frame's scene messages (the client's ``atomic``);
    ``closed`` tells that the tab is gone (the animation stops); ``on_error`` shows why an
    animation stopped.
    """

    def __init__(self, name: str, lock: threading.RLock, atomic: Callable[[], ContextManager[object]],
                 closed: Callable[[], bool], on_error: Callable[[str], None]) -> None:
        self.name = name
        self.lock = lock
        self.atomic = atomic
        self.closed = closed
        self.on_error = on_error
        self.thread: Optional[threading.Thread] = None

    @property
    def busy(self) -> bool:
        """An animation is playing (a new one is not started meanwhile)."""
        return self.thread is not None and self.thread.is_alive()

    def start(self, duration: float, frame: Callable[[float], None],
              done: Optional[Callable[[], None]] = None) -> None:
        """Run ``frame(phase)``, phase from 0 to 1 over ``duration`` seconds, then ``done()``.

        Frames follow the clock (a late frame is skipped, the last one is always drawn).
        """
        def run() -> None:
            start = time.monotonic()
            try:
                while not self.closed():
                    phase = min((time.monotonic() - start) / duration, 1.0)
                    last = phase >= 1.0
                    if (last or FRAME_BUDGET.take()) and FRAME_SLOTS.acquire(timeout=None if last else FRAME_DT):
                        try:
                            with self.lock, self.atomic():
                                if not self.closed():
                                    frame(phase)
                        finally:
                            FRAME_SLOTS.release()
                    if last:
                        return
                    time.sleep(FRAME_DT)
            except Exception as exc:  # noqa: BLE001 - a client gone mid-frame, or a bug: the tab says so
                if not self.closed():
                    LOG.exception("explorer animation failed")
                    self.on_error(f"the animation stopped ({type(exc).__name__}: {exc})")
            finally:
                if done is not None:
                    done()
        self.thread = threading.Thread(target=run, daemon=True, name=self.name)
        self.thread.start()
