"""Engine work in worker processes: a bounded pool, a deadline per task, cancellation (:class:`WorkerPool`).

Why processes: a long engine call (an optimisation over all of ker G with 64 facets
on a 200-contact model runs for minutes) cannot be interrupted inside a thread, and
while it runs it holds the GIL that the server's event loop needs.  A worker process
can be killed, and its memory goes back to the system with it.

* The pool owns ``processes`` workers, started with its first task (or by
  :meth:`WorkerPool.start`) from a ``forkserver`` (``spawn`` where there is none):
  never a fork of the multi-threaded server.  The fork server imports the engine
  once (:data:`PRELOAD`), so a worker is ready in milliseconds and replacing a
  killed one is cheap.
* :meth:`WorkerPool.run` sends one task (a top-level function and plain arguments)
  to an idle worker and waits for it on the event loop, which it never blocks: the
  pipe I/O is done by the pool's own threads (never Starlette's thread pool), and
  workers are started, replaced and reaped by its keeper thread.  Past its
  ``timeout`` (:class:`DeadlineExceeded`), or when ``cancelled()`` says the client
  went away (:class:`ClientGone`), or if the awaiting task is cancelled, the worker
  is killed (SIGKILL) and replaced.  A worker that dies (a crash, the kernel's
  out-of-memory killer) is :class:`WorkerDied`.
* A worker retires after ``max_tasks`` tasks or when its resident memory exceeds
  ``max_rss_bytes`` after a task, and is replaced: memory returns to about its
  idle level after a burst of large systems.  Workers run at a lower CPU priority
  (``nice`` 10), so that when they fill the cores the server still answers at
  once; they ignore SIGINT (the server's shutdown stops them) and exit as soon as
  the server's process dies, even mid-task (a lifeline pipe).  Each computes in one
  thread, so it needs one malloc arena (``MALLOC_ARENA_MAX`` matters for the
  server's own threads, not for them).
* Exceptions travel back as plain data: :class:`~grasp_explorer.engine.ModelError`
  and :class:`~grasp_explorer.engine.PhysicsError` are re-raised in the server as
  themselves, anything else as :class:`WorkerError`.

The pipes carry Python objects (multiprocessing pickles them) between the server
and the processes it started, and nothing else: requests reach a worker as the
validated body's bytes and plain values, never as objects from a client.
"""

from __future__ import annotations

import asyncio
import multiprocessing
import os
import queue
import signal
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from typing import Any, Awaitable, Callable, Optional

from ..engine import ModelError, PhysicsError

#: Modules the fork server imports once, so that workers forked from it start ready.
PRELOAD = ["grasp_explorer.api.routes", "trimesh"]  # trimesh: an uploaded robot's meshes (POST /api/robots/inspect)
#: How often a waiting request checks its deadline and its client (seconds).
POLL_SECONDS = 0.05
_PAGE = os.sysconf("SC_PAGE_SIZE") if hasattr(os, "sysconf") else 4096


class PoolError(RuntimeError):
    """The pool could not compute a task (see the subclasses)."""


class DeadlineExceeded(PoolError):
    """The task ran (or waited for a worker) past its deadline; its worker was killed."""

    def __init__(self, started: bool):
        #: False when no worker became free before the deadline (the task never started).
        self.started = started
        super().__init__("past the deadline" + ("" if started else " (waiting for a free worker)"))


class ClientGone(PoolError):
    """The client disconnected while its task ran; the worker was killed."""


class WorkerDied(PoolError):
    """The worker computing the task died (a crash, or killed by the system)."""


class WorkerError(PoolError):
    """An unexpected exception inside a worker (its type and message)."""


class PoolClosed(PoolError):
    """The pool was shut down."""


# -- In the worker. --

def rss_bytes(pid: Optional[int] = None) -> Optional[int]:
    """Resident memory of a process (this one by default), from ``/proc``; None where unavailable."""
    try:
        with open(f"/proc/{pid or 'self'}/statm") as f:
            return int(f.read().split()[1]) * _PAGE
    except (OSError, ValueError, IndexError):
        return None


def _watch_lifeline(lifeline: Any) -> None:
    """Exit as soon as the server is gone (it died without stopping this worker, mid-task perhaps): the
    server holds the only write end of the lifeline, so its death is the end of the pipe here.  (The
    worker's parent is no sign: a fork server lives on while any of its children does.)"""
    try:
        while True:
            lifeline.recv_bytes()
    except (EOFError, OSError):
        os._exit(0)


def _portable(exc: BaseException) -> tuple:
    if isinstance(exc, ModelError):
        return ("model_error", exc.errors)
    if isinstance(exc, PhysicsError):
        return ("physics_error", exc.field, exc.msg)
    return ("error", f"{type(exc).__name__}: {exc}")


def _worker_main(conn: Any, lifeline: Any, max_tasks: int, max_rss_bytes: Optional[int], nice: int) -> None:
    """A worker's loop: receive ``(function, args)``, reply ``(outcome, retiring)``, until told or retired."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if nice:
        try:
            os.nice(nice)
        except OSError:  # pragma: no cover - not permitted here
            pass
    threading.Thread(target=_watch_lifeline, args=(lifeline,), daemon=True, name="lifeline").start()
    done = 0
    while True:
        try:
            task = conn.recv()
        except (EOFError, OSError):
            return
        if task is None:
            return
        fn, args = task
        try:
            outcome: tuple = ("ok", fn(*args))
        except Exception as exc:  # every engine error, and any bug, goes back to the server
            outcome = _portable(exc)
        done += 1
        rss = rss_bytes()
        retiring = done >= max_tasks or (max_rss_bytes is not None and rss is not None and rss > max_rss_bytes)
        try:
            conn.send((outcome, retiring))
        except (OSError, EOFError):
            return
        except Exception as exc:  # a result that cannot be sent
            conn.send((("error", f"unsendable result: {exc}"), retiring))
        if retiring:
            return


def _unwrap(outcome: tuple) -> Any:
    kind = outcome[0]
    if kind == "ok":
        return outcome[1]
    if kind == "model_error":
        raise ModelError(outcome[1])
    if kind == "physics_error":
        raise PhysicsError(outcome[1], outcome[2])
    raise WorkerError(outcome[1])


# -- In the server. --

class _Worker:
    """One worker process and the server's end of its pipe."""

    def __init__(self, ctx: Any, lifeline: Any, max_tasks: int, max_rss_bytes: Optional[int], nice: int):
        self.conn, child = ctx.Pipe(duplex=True)
        self.process = ctx.Process(target=_worker_main, args=(child, lifeline, max_tasks, max_rss_bytes, nice),
                                   name="grasp-explorer-worker", daemon=True)
        self.process.start()
        child.close()
        self.tasks = 0

    @property
    def pid(self) -> Optional[int]:
        return self.process.pid

    def roundtrip(self, task: tuple) -> tuple:
        """Send a task and wait for its reply (blocking; runs in one of the pool's I/O threads)."""
        self.conn.send(task)
        return self.conn.recv()

    def kill(self) -> None:
        if self.process.is_alive():
            self.process.kill()

    def reap(self, timeout: float = 5.0) -> None:
        """Wait for the process to end (after :meth:`kill`, or a retirement) and close the pipe."""
        self.process.join(timeout)
        if self.process.is_alive():  # pragma: no cover - a worker that ignores its retirement
            self.process.kill()
            self.process.join(timeout)
        self.conn.close()
        self.process.close()


def _context() -> Any:
    methods = multiprocessing.get_all_start_methods()
    if "forkserver" in methods:
        ctx = multiprocessing.get_context("forkserver")
        ctx.set_forkserver_preload(PRELOAD)
        return ctx
    return multiprocessing.get_context("spawn")


class WorkerPool:
    """``processes`` worker processes computing tasks with deadlines (see the module docstring).

    Thread-safe and not bound to an event loop: :meth:`run` may be awaited from any
    loop, and never blocks it: processes are started, replaced and reaped by the pool's
    own keeper thread, and pipes are read by its I/O threads.  :meth:`close` kills the
    workers; the pool can be started again after it.
    """

    def __init__(self, processes: int = 2, *, max_tasks: int = 500, max_rss_bytes: Optional[int] = 1 << 30,
                 nice: int = 10):
        if processes < 1:
            raise ValueError("a worker pool needs at least one process")
        self.processes = processes
        self.max_tasks = max_tasks
        self.max_rss_bytes = max_rss_bytes
        self.nice = nice
        self._lock = threading.Lock()
        self._ctx: Any = None
        self._idle: list[_Worker] = []
        self._all: list[_Worker] = []
        self._leaving: set[_Worker] = set()  # killed or retired, not reaped yet (close() waits for them too)
        self._io: Optional[ThreadPoolExecutor] = None
        self._jobs: Optional[queue.SimpleQueue] = None
        self._lifeline: Optional[tuple[Any, Any]] = None  # (read end for the workers, write end kept here)
        #: Workers started, killed (deadline, disconnect, cancellation), died and retired since creation.
        self.counts = {"started": 0, "killed": 0, "died": 0, "retired": 0}

    # -- lifecycle --

    @property
    def started(self) -> bool:
        return self._io is not None

    def start(self) -> None:
        """Start the workers and wait until they are (idempotent; blocking, so :meth:`run` calls it in a
        thread)."""
        with self._lock:
            if self._io is not None:
                return
            if self._ctx is None:
                self._ctx = _context()
            # One thread per task in flight, and as many for the replaced workers' last reads.
            self._io = ThreadPoolExecutor(max_workers=2 * self.processes, thread_name_prefix="worker-io")
            self._jobs = jobs = queue.SimpleQueue()
            self._lifeline = self._ctx.Pipe(duplex=False)
            threading.Thread(target=self._keep, args=(jobs,), daemon=True, name="worker-keeper").start()
        for _ in range(self.processes):
            self._add_worker()

    def close(self) -> None:
        """Kill every worker and wait for them, those being replaced too (idempotent)."""
        with self._lock:
            io, self._io = self._io, None
            jobs, self._jobs = self._jobs, None
            lifeline, self._lifeline = self._lifeline, None
            workers, self._all, self._idle = self._all, [], []
            leaving = list(self._leaving)
        if jobs is not None:
            jobs.put(None)
        for w in workers + leaving:
            w.kill()
        for w in workers:
            _reap(w)
        for w in leaving:  # their pipes are closed once their readers are done (_replace); the process ends now
            _wait(w)
        if lifeline is not None:  # (workers being started now see its end and exit)
            for end in lifeline:
                end.close()
        if io is not None:
            io.shutdown(wait=False, cancel_futures=True)

    def pids(self) -> list[int]:
        """The workers' process ids."""
        with self._lock:
            return [w.pid for w in self._all if w.pid is not None]

    def rss(self) -> int:
        """The workers' resident memory (bytes, summed)."""
        return sum(rss_bytes(pid) or 0 for pid in self.pids())

    def _add_worker(self) -> None:
        """Start one worker (blocking: the fork server forks it) and make it available."""
        lifeline = self._lifeline
        if lifeline is None:  # closed meanwhile
            return
        try:
            w = _Worker(self._ctx, lifeline[0], self.max_tasks, self.max_rss_bytes, self.nice)
        except (OSError, ValueError):  # closed meanwhile (the lifeline's ends are closed)
            return
        with self._lock:
            kept = self._io is not None
            if kept:
                self._all.append(w)
                self._idle.append(w)
                self.counts["started"] += 1
        if not kept:  # closed meanwhile
            w.kill()
            _reap(w)

    def _keep(self, jobs: queue.SimpleQueue) -> None:
        """The keeper thread: replaces and reaps workers, off the event loop."""
        while (job := jobs.get()) is not None:
            try:
                job()
            except Exception:  # pragma: no cover - keep keeping
                pass

    # -- tasks --

    async def run(self, fn: Callable[..., Any], *args: Any, timeout: float,
                  cancelled: Optional[Callable[[], Awaitable[bool]]] = None) -> Any:
        """``fn(*args)`` in a worker, within ``timeout`` seconds (from when the pool is up).

        ``fn`` must be a top-level function and ``args`` plain data.  Raises what ``fn``
        raised (:class:`ModelError`, :class:`PhysicsError`, else :class:`WorkerError`),
        or :class:`DeadlineExceeded`, :class:`ClientGone`, :class:`WorkerDied`.
        """
        loop = asyncio.get_running_loop()
        if not self.started:  # the first task starts the pool (in a thread: it waits for the fork server)
            await loop.run_in_executor(None, self.start)
        deadline = time.monotonic() + timeout
        worker = await self._acquire(deadline, cancelled)
        io = self._io
        if io is None:
            raise PoolClosed("the worker pool was shut down")
        future = loop.run_in_executor(io, worker.roundtrip, (fn, args))
        healthy = False
        try:
            while not future.done():
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    raise DeadlineExceeded(started=True)
                await asyncio.wait({future}, timeout=min(POLL_SECONDS, remaining))
                if not future.done() and cancelled is not None and await cancelled():
                    raise ClientGone("the client disconnected")
            try:
                outcome, retiring = future.result()
            except (EOFError, OSError) as exc:
                raise WorkerDied(f"the worker process ended ({type(exc).__name__})") from None
            worker.tasks += 1
            healthy = not retiring
            if retiring:
                self.counts["retired"] += 1
            return _unwrap(outcome)
        except (DeadlineExceeded, ClientGone, asyncio.CancelledError):
            self.counts["killed"] += 1
            raise
        except WorkerDied:
            self.counts["died"] += 1
            raise
        finally:
            if healthy:
                self._release(worker)
            else:
                self._replace(worker, future)

    async def _acquire(self, deadline: float, cancelled: Optional[Callable[[], Awaitable[bool]]]) -> _Worker:
        """An idle worker (waiting, without holding a thread, until one is free or the deadline)."""
        while True:
            with self._lock:
                if self._io is None:
                    raise PoolClosed("the worker pool was shut down")
                if self._idle:
                    return self._idle.pop()
            if time.monotonic() >= deadline:
                raise DeadlineExceeded(started=False)
            if cancelled is not None and await cancelled():
                raise ClientGone("the client disconnected")
            await asyncio.sleep(POLL_SECONDS / 5)

    def _release(self, worker: _Worker) -> None:
        with self._lock:
            if worker in self._all:
                self._idle.append(worker)

    def _replace(self, worker: _Worker, future: asyncio.Future) -> None:
        """Kill ``worker`` (if alive) and have the keeper start another in its place, then reap it once
        its I/O thread has seen the end of its pipe (the pipe is never closed under a reader)."""
        worker.kill()
        with self._lock:
            replace = worker in self._all and self._io is not None
            if worker in self._all:
                self._all.remove(worker)
            self._leaving.add(worker)
            jobs = self._jobs

        def reap() -> None:
            _reap(worker)
            with self._lock:
                self._leaving.discard(worker)

        def done(f: asyncio.Future) -> None:
            if not f.cancelled():
                f.exception()  # the end of the pipe (EOFError) is expected here: retrieved, not logged
            with self._lock:  # the keeper of this pool's generation still runs: it replaces and reaps
                if jobs is not None and self._jobs is jobs:
                    if replace:
                        jobs.put(self._add_worker)
                    jobs.put(reap)
                    return
            threading.Thread(target=reap, daemon=True).start()  # closed meanwhile

        future.add_done_callback(done)


def _reap(worker: _Worker) -> None:
    try:
        worker.reap()
    except Exception:  # pragma: no cover - already reaped
        pass


def _wait(worker: _Worker, timeout: float = 5.0) -> None:
    """Wait for a killed worker's process to end, leaving its pipe to :func:`_reap`."""
    try:
        worker.process.join(timeout)
    except Exception:  # pragma: no cover - reaped meanwhile (the process object is closed)
        pass
