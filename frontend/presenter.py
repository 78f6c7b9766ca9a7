"""Follow the presenter: which tabs present, which follow whom, and the presenter's changes passed on.

A tab that presents (:meth:`PresenterRegistry.start`, with the presenter token when the server has
one) publishes what it shows: its ``model``, its ``state`` (y, z, wrench), its ``arrows`` choice
(with the label groups shown and the basis the sliders use), its ``camera``, its ``animation``
events (Play Δq/Δu, a basis motion, the transient, stop) and the ``sample`` of the transient its
*Time* slider shows. Tabs that follow it (:meth:`~PresenterRegistry.follow`) get each of these
through their :class:`Listener`; a tab that follows no one gets nothing, and a follower that
detaches gets nothing more.

Bounded and coalesced, so a dragged slider does not flood a class:

- a presenter's changes of one kind are sent at most every :data:`INTERVALS` seconds (camera
  and transient sample 0.1 s, the rest 0.2 s); a newer change replaces one not yet sent, and the
  last change is always sent (at the end of its interval);
- an animation event is sent at once, after whatever is still waiting (so a follower plays with
  the presenter's sliders);
- each follower has a mailbox holding the latest change of each kind: a slow follower skips
  intermediate states instead of queueing them; mailboxes are emptied by a small pool of threads;
- at most ``max_presenters`` presenters and ``max_followers`` followers each.

A presenter that stops (or whose tab closes) releases its followers, each told why
(:meth:`Listener.released`).  Thread-safe: tabs call in from Viser's callback threads.
"""

from __future__ import annotations

import hmac
import logging
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Any, Optional, Protocol

LOG = logging.getLogger("grasp_explorer.presenter")

#: What a presenter publishes, in the order a follower applies it (the model before the sliders).
KINDS = ("model", "state", "arrows", "camera", "sample", "animation")
#: Kinds a new follower gets at once (the presenter's latest); ``animation`` is an event, not a state.
SNAPSHOT = ("model", "state", "arrows", "camera")
#: The least time (s) between two changes of one kind sent to followers.
INTERVALS = {"model": 0.2, "state": 0.2, "arrows": 0.2, "camera": 0.1, "sample": 0.1, "animation": 0.0}
MAX_NAME = 40


class PresenterError(Exception):
    """A presenting or following request refused (the message is for the panel)."""


class Listener(Protocol):
    """A tab as the registry sees it."""

    def receive(self, kind: str, payload: Any) -> None:
        """Apply a presenter's change (called from a delivery thread, never two at once for one tab)."""

    def released(self, message: str) -> None:
        """The tab followed a presenter that stopped: it no longer follows (``message`` says why)."""

    def presenters_changed(self) -> None:
        """The list of presenters changed (a tab shows whom it could follow)."""


@dataclass
class _Mailbox:
    listener: Listener
    pending: dict[str, Any] = field(default_factory=dict)
    scheduled: bool = False
    closed: bool = False
    #: The last payload of each kind put in this mailbox (by identity): a new follower gets the
    #: presenter's latest at once, and the dispatcher then does not hand it the same change again.
    given: dict[str, Any] = field(default_factory=dict)


@dataclass
class _Presenter:
    tab: int
    name: str
    listener: Listener
    followers: dict[int, _Mailbox] = field(default_factory=dict)
    latest: dict[str, Any] = field(default_factory=dict)  # the last change of each SNAPSHOT kind
    pending: dict[str, Any] = field(default_factory=dict)  # published, not yet sent
    sent: dict[str, float] = field(default_factory=dict)  # when each kind was last sent (monotonic)


@dataclass(frozen=True)
class PresenterInfo:
    tab: int
    name: str
    followers: int


class PresenterRegistry:
    """Presenters and their followers (see the module docstring).  ``token``: what a tab must give
    to present (None: presenting is open)."""

    def __init__(self, token: Optional[str] = None, max_presenters: int = 16, max_followers: int = 200,
                 workers: int = 4, intervals: Optional[dict[str, float]] = None) -> None:
        self.token = token
        self.max_presenters = max_presenters
        self.max_followers = max_followers
        self.intervals = dict(INTERVALS if intervals is None else intervals)
        self._presenters: dict[int, _Presenter] = {}
        self._following: dict[int, int] = {}  # follower tab -> presenter tab
        self._watchers: dict[int, Listener] = {}  # every tab that shows the list of presenters
        self._lock = threading.Lock()
        self._wake = threading.Condition(self._lock)
        self._pool = ThreadPoolExecutor(max_workers=workers, thread_name_prefix="presenter")
        self._closed = False
        self._thread = threading.Thread(target=self._run, name="presenter-dispatch", daemon=True)
        self._thread.start()
        #: Changes handed to followers' listeners, since the start (a measure of the traffic).
        self.delivered = 0

    # ----------------------------------------------------------- who presents
    @property
    def protected(self) -> bool:
        return self.token is not None

    def watch(self, tab: int, listener: Listener) -> None:
        """``listener`` is told when the list of presenters changes (until :meth:`forget`)."""
        with self._lock:
            self._watchers[tab] = listener

    def start(self, tab: int, name: str, listener: Listener, token: Optional[str] = None) -> None:
        """Tab ``tab`` presents as ``name``; PresenterError if the token is wrong, the tab follows
        someone, or too many present."""
        if self.token is not None:
            given = (token or "").strip().encode("utf-8", "replace")
            if not given:
                raise PresenterError("presenting needs the presenter token (printed when the server started)")
            if not hmac.compare_digest(given, self.token.encode("utf-8")):
                raise PresenterError("wrong presenter token: this tab cannot present")
        name = " ".join(str(name).split())[:MAX_NAME] or f"tab {tab}"
        with self._lock:
            if tab in self._following:
                raise PresenterError("this tab follows a presenter: detach first")
            if tab in self._presenters:
                return
            if len(self._presenters) >= self.max_presenters:
                raise PresenterError(f"{self.max_presenters} tabs present already, the most this server allows")
            if any(p.name == name for p in self._presenters.values()):
                name = f"{name} ({tab})"
            self._presenters[tab] = _Presenter(tab, name, listener)
            watchers = list(self._watchers.values())
        self._tell(watchers)

    def stop(self, tab: int, reason: str = "the presenter stopped presenting") -> None:
        """Tab ``tab`` no longer presents; its followers are released and told ``reason``."""
        with self._lock:
            p = self._presenters.pop(tab, None)
            if p is None:
                return
            for follower, box in p.followers.items():
                box.closed = True
                self._following.pop(follower, None)
            released = [box.listener for box in p.followers.values()]
            watchers = list(self._watchers.values())
        for listener in released:
            self._submit(listener.released, reason)
        self._tell(watchers)

    def presenting(self, tab: int) -> bool:
        with self._lock:
            return tab in self._presenters

    def presenters(self) -> list[PresenterInfo]:
        with self._lock:
            return [PresenterInfo(p.tab, p.name, len(p.followers)) for p in self._presenters.values()]

    # ---------------------------------------------------------- who follows
    def follow(self, tab: int, presenter: int, listener: Listener) -> str:
        """Tab ``tab`` follows ``presenter`` (detaching from another first) and gets its latest state at
        once; returns the presenter's name.  PresenterError if it cannot."""
        with self._lock:
            p = self._presenters.get(presenter)
            if p is None:
                raise PresenterError("that presenter is no longer presenting")
            if tab == presenter or tab in self._presenters:
                raise PresenterError("a presenting tab cannot follow: stop presenting first")
            if self._following.get(tab) == presenter:
                return p.name
            if len(p.followers) >= self.max_followers:
                raise PresenterError(f"{p.name} has {self.max_followers} followers, the most allowed")
            self._detach_locked(tab)
            box = _Mailbox(listener)
            p.followers[tab] = box
            self._following[tab] = presenter
            for kind in SNAPSHOT:
                if kind in p.latest:
                    box.pending[kind] = box.given[kind] = p.latest[kind]
            self._schedule_locked(box)
            name, presenter_listener = p.name, p.listener
        self._tell([presenter_listener])  # its count of followers
        return name

    def detach(self, tab: int) -> None:
        """Tab ``tab`` follows no one (nothing more reaches it, not even changes already waiting)."""
        with self._lock:
            left = self._detach_locked(tab)
        if left is not None:
            self._tell([left])

    def _detach_locked(self, tab: int) -> Optional[Listener]:
        """Tab ``tab`` no longer follows; the listener of the presenter it left (None: it followed no one)."""
        presenter = self._following.pop(tab, None)
        p = self._presenters.get(presenter) if presenter is not None else None
        box = p.followers.pop(tab, None) if p is not None else None
        if box is not None:
            box.closed = True
        return p.listener if p is not None else None

    def following(self, tab: int) -> Optional[int]:
        with self._lock:
            return self._following.get(tab)

    def forget(self, tab: int) -> None:
        """Tab ``tab`` has closed: it stops presenting (releasing its followers) and following."""
        self.stop(tab, reason="the presenter's tab has closed")
        with self._lock:
            self._watchers.pop(tab, None)
            left = self._detach_locked(tab)
        if left is not None:
            self._tell([left])

    # ------------------------------------------------------------ publishing
    def publish(self, tab: int, kind: str, payload: Any) -> None:
        """Presenter ``tab`` changed ``kind`` to ``payload`` (a no-op for a tab that does not present)."""
        if kind not in KINDS:
            raise ValueError(f"unknown kind {kind!r}")
        with self._lock:
            p = self._presenters.get(tab)
            if p is None:
                return
            if kind in SNAPSHOT:
                p.latest[kind] = payload
            p.pending[kind] = payload
            self._wake.notify()

    def _due_locked(self, p: _Presenter, now: float) -> tuple[dict[str, Any], float]:
        """What presenter ``p`` may send now (all pending if an event waits), and when the next is due."""
        flush = "animation" in p.pending
        out: dict[str, Any] = {}
        nxt = float("inf")
        for kind in KINDS:
            if kind not in p.pending:
                continue
            at = p.sent.get(kind, -1e9) + self.intervals.get(kind, 0.0)
            if flush or now >= at:
                out[kind] = p.pending.pop(kind)
                p.sent[kind] = now
            else:
                nxt = min(nxt, at)
        return out, nxt

    def _run(self) -> None:
        with self._lock:
            while not self._closed:
                now = time.monotonic()
                wait = None
                for p in list(self._presenters.values()):
                    out, nxt = self._due_locked(p, now)
                    if out:
                        for box in p.followers.values():
                            for kind in KINDS:
                                if kind in out and not (kind in SNAPSHOT and box.given.get(kind) is out[kind]):
                                    box.pending[kind] = box.given[kind] = out[kind]
                            self._schedule_locked(box)
                    if nxt != float("inf"):
                        wait = nxt - now if wait is None else min(wait, nxt - now)
                self._wake.wait(timeout=None if wait is None else max(wait, 0.001))

    def _schedule_locked(self, box: _Mailbox) -> None:
        if not box.scheduled and box.pending and not box.closed:
            box.scheduled = True
            self._pool.submit(self._drain, box)

    def _drain(self, box: _Mailbox) -> None:
        """Hand a follower its waiting changes, in KINDS order, until its mailbox is empty."""
        while True:
            with self._lock:
                if box.closed or not box.pending:
                    box.scheduled = False
                    box.pending.clear()
                    return
                batch = [(kind, box.pending.pop(kind)) for kind in KINDS if kind in box.pending]
            for kind, payload in batch:
                with self._lock:
                    if box.closed:
                        break
                try:
                    box.listener.receive(kind, payload)
                    with self._lock:
                        self.delivered += 1
                except Exception:  # noqa: BLE001 - one follower's failure stays in its tab
                    LOG.exception("a follower could not apply the presenter's %s", kind)

    def _submit(self, fn, *args: Any) -> None:
        def run() -> None:
            try:
                fn(*args)
            except Exception:  # noqa: BLE001 - a tab that has gone
                LOG.exception("presenter notification failed")
        try:
            self._pool.submit(run)
        except RuntimeError:  # the registry has closed
            pass

    def _tell(self, watchers: list[Listener]) -> None:
        """Tell ``watchers`` the presenters (or a presenter's followers) changed."""
        for w in watchers:
            self._submit(w.presenters_changed)

    def close(self) -> None:
        """Stop the dispatcher and the delivery threads (the server is stopping)."""
        with self._lock:
            self._closed = True
            self._wake.notify()
        self._pool.shutdown(wait=False, cancel_futures=True)
