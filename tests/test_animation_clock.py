"""The one frame clock that draws every tab's animations (frontend/animation.py): a busy tab or a slow
``done()`` holds up no other tab's animation, a last frame waits for its tab, every animation gets its
share of the budget.  No browser; functional checks with generous deadlines, no timing asserted."""

from __future__ import annotations

import contextlib
import threading
import time

from grasp_explorer.frontend.animation import CLOCK, FRAME_BUDGET, FRAME_DT, Animator
from support import wait_for


def animator(lock=None):
    errors: list[str] = []
    return Animator("test", lock or threading.RLock(), contextlib.nullcontext, lambda: False, errors.append), errors


def test_a_busy_tab_holds_up_no_other_animation_and_gets_its_last_frame():
    lock = threading.RLock()
    a, errors_a = animator(lock)
    b, errors_b = animator()
    frames_a, frames_b = [], []
    held, release = threading.Event(), threading.Event()

    def edit():  # a long edit in tab A holds its lock
        with lock:
            held.set()
            release.wait(20)
    editor = threading.Thread(target=edit, daemon=True)
    editor.start()
    assert held.wait(5)
    a.start(0.3, frames_a.append)
    b.start(0.3, frames_b.append)
    assert wait_for(lambda: not b.busy), "tab B's animation must end while tab A is busy"
    assert frames_b and frames_b[-1] == 1.0
    assert a.busy and not frames_a, "no frame of tab A while its lock is held"
    release.set()
    assert wait_for(lambda: not a.busy)
    assert frames_a[-1] == 1.0, "tab A's last frame (the rest pose) is drawn once it is free"
    assert not errors_a and not errors_b


def test_a_slow_done_runs_outside_the_clock():
    a, _ = animator()
    b, _ = animator()
    gate = threading.Event()
    finished_b = []
    a.start(0.05, lambda phase: None, done=lambda: gate.wait(20))
    assert wait_for(lambda: a.thread is not None and CLOCK.thread is not None)
    time.sleep(0.2)  # A's done() is now waiting
    b.start(0.2, lambda phase: None, done=lambda: finished_b.append(True))
    assert wait_for(lambda: finished_b), "B plays and ends while A's done() still waits"
    assert a.busy, "A is busy until its done() has run"
    gate.set()
    assert wait_for(lambda: not a.busy)


def test_frames_are_shared_fairly_and_errors_end_only_their_animation():
    saved = FRAME_BUDGET.rate
    FRAME_BUDGET.rate = 1e6  # no budget limit: every animation at its full rate
    try:
        plays = [animator() for _ in range(6)]
        counts = [[] for _ in plays]
        for (a, _), frames in zip(plays, counts):
            a.start(0.6, frames.append)
        bad, errors = animator()

        def broken(phase):
            raise ValueError("no such frame")
        bad.start(10.0, broken)
        assert wait_for(lambda: not any(a.busy for a, _ in plays) and not bad.busy)
        assert errors and "ValueError" in errors[0]
        # Every animation drew frames all along (each ends on phase 1), none was starved by the others.
        full = 0.6 / FRAME_DT
        for frames in counts:
            assert frames[-1] == 1.0 and len(frames) >= 3, (len(frames), full)
    finally:
        FRAME_BUDGET.rate = saved
