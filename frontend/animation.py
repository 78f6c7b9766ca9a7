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
from collections import deque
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

    An animation plays once or, with ``loop``, until :meth:`stop`; :meth:`pause` holds it on its
    frame (:meth:`resume` goes on from there) and :attr:`speed` scales its clock (read at every
    frame, so it can change while it plays).
    """

    def __init__(self, name: str, lock: threading.RLock, atomic: Callable[[], ContextManager[object]],
                 closed: Callable[[], bool], on_error: Callable[[str], None]) -> None:
        self.name = name
        self.lock = lock
        self.atomic = atomic
        self.closed = closed
        self.on_error = on_error
        self.thread: Optional[threading.Thread] = None
        self.speed = 1.0
        self.loop = False
        self._paused = threading.Event()
        self._stop = threading.Event()
        #: Server time (s) of each frame of the current (or last) animation, at most the last 1000.
        self.frame_times: deque[float] = deque(maxlen=1000)

    @property
    def busy(self) -> bool:
        """An animation is playing (a new one is not started meanwhile)."""
        return self.thread is not None and self.thread.is_alive()

    @property
    def paused(self) -> bool:
        return self._paused.is_set()

    def pause(self) -> None:
        """Hold the animation on its current frame."""
        if self.busy:
            self._paused.set()

    def resume(self) -> None:
        self._paused.clear()

    def stop(self) -> None:
        """End the animation (its last frame, phase 1, is drawn: the rest pose); a no-op when idle."""
        self._stop.set()
        self._paused.clear()

    def start(self, duration: float, frame: Callable[[float], None],
              done: Optional[Callable[[], None]] = None, loop: Optional[bool] = None,
              speed: Optional[float] = None) -> None:
        """Run ``frame(phase)``, phase from 0 to 1 over ``duration`` seconds (divided by :attr:`speed`),
        then ``done()``; with ``loop``, again from 0 until :meth:`stop` (or the tab closes).

        Frames follow the clock (a late frame is skipped, the last one is always drawn).
        """
        if loop is not None:
            self.loop = bool(loop)
        if speed is not None:
            self.speed = float(speed)
        self._stop.clear()
        self._paused.clear()
        self.frame_times.clear()

        def draw(phase: float, wait: Optional[float]) -> None:
            if (wait is None or FRAME_BUDGET.take()) and FRAME_SLOTS.acquire(timeout=wait):
                try:
                    with self.lock, self.atomic():
                        if not self.closed():
                            t0 = time.perf_counter()
                            frame(phase)
                            self.frame_times.append(time.perf_counter() - t0)
                finally:
                    FRAME_SLOTS.release()

        def run() -> None:
            played, last_clock = 0.0, time.monotonic()  # seconds of animation played (speed applied)
            try:
                while not self.closed():
                    now = time.monotonic()
                    if not self._paused.is_set():
                        played += (now - last_clock) * max(self.speed, 0.0)
                    last_clock = now
                    if self._stop.is_set():
                        draw(1.0, None)
                        return
                    if self._paused.is_set():
                        time.sleep(FRAME_DT)
                        continue
                    phase = played / duration
                    if phase >= 1.0 and self.loop:
                        played %= duration
                        phase = played / duration
                    last = phase >= 1.0
                    draw(min(phase, 1.0), None if last else FRAME_DT)
                    if last:
                        return
                    time.sleep(FRAME_DT)
            except Exception as exc:  # noqa: BLE001 - a client gone mid-frame, or a bug: the tab says so
                if not self.closed():
                    LOG.exception("explorer animation failed")
                    self.on_error(f"the animation stopped ({type(exc).__name__}: {exc})")
            finally:
                self._paused.clear()
                if done is not None:
                    done()
        self.thread = threading.Thread(target=run, daemon=True, name=self.name)
        self.thread.start()
