"""Animations: frames on the clock, drawn by one thread for every tab, under budgets shared by every tab.

An :class:`Animator` plays one animation of its tab at a time: ``frame(phase)`` with
``phase`` from 0 to 1 over a duration of wall time.  Every playing animation of the server is
drawn by one thread, the :class:`FrameClock`, frame after frame: the server is one Python
process, so one thread draws frames as fast as thirty would, without thirty threads waking up,
contending for the interpreter and waking Viser's event loop one by one.

A tab draws at most 30 frames a second and, while others animate too, its fair share of the
server-wide :data:`FRAME_BUDGET` (frames per second in all): each animation's frames are
``playing / rate`` seconds apart, so thirty animating tabs get the same frame rate each.  Each
frame also takes a token of the budget (a backstop against bursts) and one of the
:data:`FRAME_SLOTS`.  A frame whose tab is busy (its lock held by an edit) is skipped, never
waited for, so a slow edit in one tab delays no other tab's animation; a tab's last frame (the
rest pose) is always drawn.  ``done()`` runs on a small pool of its own, outside the clock.
"""

from __future__ import annotations

import heapq
import logging
import os
import threading
import time
from collections import deque
from concurrent.futures import ThreadPoolExecutor
from typing import Callable, ContextManager, Optional

LOG = logging.getLogger("grasp_explorer.explorer")

#: Frames of a Δq/Δu playback (a rigid-body motion swings twice as long).
FRAMES = 48
FRAME_DT = 1 / 30
#: Frames of a transient's playback (about three seconds).
TRANSIENT_FRAMES = 90
#: Seconds before a last frame whose tab was busy is tried again.
RETRY_S = 0.005
#: Animation frames drawn at once across all tabs: the clock draws one at a time and holds a slot
#: while it does (a frame that finds none is skipped).
FRAME_SLOTS = threading.BoundedSemaphore(max(2, os.cpu_count() or 2))


class FrameBudget:
    """A token bucket shared by every animation: at most ``rate`` frames a second are drawn in all,
    shared fairly: each playing animation draws one frame every :meth:`interval` seconds.

    One animating tab gets its full frame rate (30 frames/s); n tabs get ``rate / n`` each (never
    more than 30), so animations never take more than a bounded part of the process — the rest
    stays for edits and the REST API.  ``drawn`` / ``skipped`` count frames (a skipped frame found
    no token, no slot or its tab busy), ``seconds`` the CPU time the drawn frames took.
    """

    def __init__(self, rate: float, burst: float) -> None:
        self.rate, self.burst = float(rate), float(burst)
        self.tokens, self.last = float(burst), time.monotonic()
        self.lock = threading.Lock()
        self.drawn = self.skipped = 0
        self.seconds = 0.0
        self.playing = 0  # animations playing (not paused), counted by the clock

    def take(self) -> bool:
        with self.lock:
            now = time.monotonic()
            self.tokens = min(self.burst, self.tokens + (now - self.last) * self.rate)
            self.last = now
            if self.tokens >= 1.0:
                self.tokens -= 1.0
                return True
            self.skipped += 1
            return False

    def interval(self) -> float:
        """Seconds between two frames of one animation: its share of the budget, at most 30 frames/s."""
        return max(FRAME_DT, self.playing / self.rate) if self.rate > 0 else FRAME_DT

    def spent(self, seconds: float) -> None:
        """A frame was drawn in ``seconds`` of CPU time."""
        with self.lock:
            self.drawn += 1
            self.seconds += seconds

    def missed(self) -> None:
        """A frame with a token was skipped (no slot, or its tab busy)."""
        with self.lock:
            self.skipped += 1


#: Frames per second drawn across all tabs: 30 animating tabs x 20 frames/s.  Chosen with
#: bench/bench_classroom.py on 2 cores (README, "Tests and benchmark"): a frame costs about 0.5 ms of
#: server CPU (1.1 ms with its serialising and the relay), and the REST p99 next to 30 animating tabs
#: was about as far from idle at 300 frames/s as at 600.
FRAME_BUDGET = FrameBudget(rate=600.0, burst=20.0)


class _Play:
    """One animation being played: its clock, and the end the clock waits for (``join``/``is_alive``
    like a thread's: finished once its last frame is drawn and ``done()`` has run)."""

    def __init__(self, animator: "Animator", duration: float, frame: Callable[[float], None],
                 done: Optional[Callable[[], None]]) -> None:
        self.animator, self.duration, self.frame, self.done = animator, duration, frame, done
        self.played = 0.0  # seconds of animation played (speed applied)
        self.last_clock = self.due = time.monotonic()
        self.finished = threading.Event()

    def join(self, timeout: Optional[float] = None) -> None:
        self.finished.wait(timeout)

    def is_alive(self) -> bool:
        return not self.finished.is_set()

    def step(self, interval: float) -> Optional[float]:
        """Draw this animation's frame if it is due: when to look again (None: it has ended)."""
        a = self.animator
        if a.closed():
            return None
        now = time.monotonic()
        if not a._paused.is_set():
            self.played += (now - self.last_clock) * max(a.speed, 0.0)
        self.last_clock = now
        if a._stop.is_set():
            return None if self._draw(1.0, final=True) else now + RETRY_S
        if a._paused.is_set():
            return now + FRAME_DT
        if now < self.due:
            return self.due
        phase = self.played / self.duration
        if phase >= 1.0 and a.loop:
            self.played %= self.duration
            phase = self.played / self.duration
        if phase >= 1.0:  # the last frame, always drawn (once its tab is free)
            return None if self._draw(1.0, final=True) else now + RETRY_S
        self._draw(phase, final=False)
        # The next frame one share of the budget after this one's: an animation a little late keeps
        # its rate, one far behind (a stall) does not catch up.
        self.due = max(self.due + interval, now - interval)
        return self.due

    def _draw(self, phase: float, final: bool) -> bool:
        """Draw ``frame(phase)`` unless there is no token (a last frame needs none), no slot or the tab is busy."""
        a = self.animator
        if not final and not FRAME_BUDGET.take():
            return False
        if not a.lock.acquire(blocking=False):
            FRAME_BUDGET.missed()
            return False
        try:
            if not FRAME_SLOTS.acquire(blocking=False):
                FRAME_BUDGET.missed()
                return False
            try:
                with a.atomic():
                    if not a.closed():
                        t0, c0 = time.perf_counter(), time.thread_time()
                        self.frame(phase)
                        a.frame_times.append(time.perf_counter() - t0)
                        a.frames_drawn += 1
                        FRAME_BUDGET.spent(time.thread_time() - c0)
            finally:
                FRAME_SLOTS.release()
        finally:
            a.lock.release()
        return True

    def end(self) -> None:
        """Run ``done()`` (on the pool, never on the clock), then mark the animation finished."""
        def finish() -> None:
            try:
                self.animator._paused.clear()
                if self.done is not None:
                    self.done()
            except Exception:  # noqa: BLE001 - a redraw failing after the animation: logged, the tab goes on
                LOG.exception("explorer animation: done() failed")
            finally:
                if self.animator.thread is self:  # the indicator goes (not if another has started meanwhile)
                    self.animator.label = None
                    self.animator.changed()
                self.finished.set()
        try:
            _DONE.submit(finish)
        except RuntimeError:  # the interpreter is shutting down
            self.finished.set()


#: Where the animations' ``done()`` run (a redraw under the tab's lock: never on the clock).
_DONE = ThreadPoolExecutor(max_workers=2, thread_name_prefix="animation-done")


class FrameClock:
    """The thread that draws every playing animation's frames (started with the first animation, ended
    when none plays): it sleeps until the next frame is due, draws every frame due by then, earliest
    first, and counts the animations playing (their share of the budget) every tenth of a second."""

    def __init__(self) -> None:
        self.cond = threading.Condition()
        self.plays: list[_Play] = []
        self.thread: Optional[threading.Thread] = None
        self._poked = False

    def add(self, play: _Play) -> None:
        with self.cond:
            self.plays.append(play)
            self._poked = True
            if self.thread is None:
                self.thread = threading.Thread(target=self._run, daemon=True, name="animation-clock")
                self.thread.start()
            self.cond.notify()

    def poke(self) -> None:
        """Look at every animation now (one was stopped, resumed or sped up)."""
        with self.cond:
            self._poked = True
            self.cond.notify()

    def _run(self) -> None:
        queue: list[tuple[float, int, _Play]] = []  # (when to look at it, tie-break, animation)
        counted = 0.0
        seq = 0
        while True:
            with self.cond:
                if not self.plays:
                    self.thread = None
                    return
                if self._poked:  # everything looked at now
                    self._poked = False
                    now = time.monotonic()
                    queue = [(now, k, p) for k, p in enumerate(self.plays)]
                    seq = len(queue)
            now = time.monotonic()
            if now - counted > 0.1:
                counted = now
                FRAME_BUDGET.playing = sum(1 for p in self.plays if not p.animator._paused.is_set())
            interval = FRAME_BUDGET.interval()
            while queue and queue[0][0] <= now:
                _, _, play = heapq.heappop(queue)
                try:
                    due = play.step(interval)
                except Exception as exc:  # noqa: BLE001 - a client gone mid-frame, or a bug: the tab says so
                    due = None
                    if not play.animator.closed():
                        LOG.exception("explorer animation failed")
                        try:
                            play.animator.on_error(f"the animation stopped ({type(exc).__name__}: {exc})")
                        except Exception:  # noqa: BLE001
                            LOG.exception("explorer animation: on_error failed")
                if due is None:
                    with self.cond:
                        self.plays.remove(play)
                    play.end()
                else:
                    seq += 1
                    heapq.heappush(queue, (due, seq, play))
            with self.cond:
                if not self._poked and self.plays:
                    delay = (queue[0][0] if queue else now + FRAME_DT) - time.monotonic()
                    if delay > 0:
                        self.cond.wait(min(delay, 0.1))


#: The one clock of the process.
CLOCK = FrameClock()


class Animator:
    """The animations of one tab, one at a time (drawn by the :data:`CLOCK`).

    ``lock`` is the tab's; ``atomic`` groups a frame's scene messages (the client's ``atomic``);
    ``closed`` tells that the tab is gone (the animation stops); ``on_error`` shows why an
    animation stopped.

    An animation plays once or, with ``loop``, until :meth:`stop`; :meth:`pause` holds it on its
    frame (:meth:`resume` goes on from there) and :attr:`speed` scales its clock (read at every
    frame, so it can change while it plays).  :attr:`thread` is the animation playing (or the last
    one): ``join()`` waits for its end, ``is_alive()`` tells whether it plays.

    :attr:`label` names the animation that plays (None: none); ``on_change(animator)`` is told when
    one starts, pauses, resumes and when it has ended (its ``done()`` run): the tab's playing
    indicator, the same for every kind of animation.
    """

    def __init__(self, name: str, lock: threading.RLock, atomic: Callable[[], ContextManager[object]],
                 closed: Callable[[], bool], on_error: Callable[[str], None],
                 on_change: Optional[Callable[["Animator"], None]] = None) -> None:
        self.name = name
        self.lock = lock
        self.atomic = atomic
        self.closed = closed
        self.on_error = on_error
        self.on_change = on_change
        #: What plays (as the playing indicator names it); None when nothing plays.
        self.label: Optional[str] = None
        self.thread: Optional[_Play] = None
        self.speed = 1.0
        self.loop = False
        self._paused = threading.Event()
        self._stop = threading.Event()
        #: Server time (s) of each frame of the current (or last) animation, at most the last 1000.
        self.frame_times: deque[float] = deque(maxlen=1000)
        #: Frames this tab has drawn (every animation).
        self.frames_drawn = 0

    @property
    def busy(self) -> bool:
        """An animation is playing (a new one is not started meanwhile)."""
        return self.thread is not None and self.thread.is_alive()

    @property
    def paused(self) -> bool:
        return self._paused.is_set()

    def changed(self) -> None:
        """Tell ``on_change`` that the animation started, paused, resumed or ended (a failure is logged)."""
        if self.on_change is None:
            return
        try:
            self.on_change(self)
        except Exception:  # noqa: BLE001 - the indicator failing stops no animation
            LOG.exception("explorer animation: on_change failed")

    def pause(self) -> None:
        """Hold the animation on its current frame."""
        if self.busy:
            self._paused.set()
            self.changed()

    def resume(self) -> None:
        was = self._paused.is_set()
        self._paused.clear()
        CLOCK.poke()
        if was and self.busy:
            self.changed()

    def stop(self) -> None:
        """End the animation (its last frame, phase 1, is drawn: the rest pose); a no-op when idle."""
        self._stop.set()
        self._paused.clear()
        CLOCK.poke()

    def start(self, duration: float, frame: Callable[[float], None],
              done: Optional[Callable[[], None]] = None, loop: Optional[bool] = None,
              speed: Optional[float] = None, label: str = "an animation") -> None:
        """Play ``frame(phase)``, phase from 0 to 1 over ``duration`` seconds (divided by :attr:`speed`),
        then ``done()``; with ``loop``, again from 0 until :meth:`stop` (or the tab closes).  ``label``
        names it in the playing indicator (:attr:`label`, ``on_change``).

        Frames follow the clock (a late frame is skipped, the last one is always drawn).
        """
        if loop is not None:
            self.loop = bool(loop)
        if speed is not None:
            self.speed = float(speed)
        self._stop.clear()
        self._paused.clear()
        self.frame_times.clear()
        self.thread = _Play(self, duration, frame, done)
        self.label = label
        self.changed()
        CLOCK.add(self.thread)
