"""Where a request's engine work runs, and whether it is admitted (:class:`Bounds`, :func:`engine_response`).

Every analysis route hands its validated body to :func:`engine_response`, which
sizes the system from the body alone (before building it: ``t`` contact-force
components, ``q`` joints; :meth:`Bounds.system_size`) and then

* computes it **in the server process**, in Starlette's thread pool, when it is
  small (``t <= ApiSettings.in_process_components``, 40 by default, which every
  preset is, and at most :data:`IN_PROCESS_VALUES` output values): the engine then
  takes at most about 35 ms (an optimisation with ``compare`` and 64 facets at
  t = 40; anything else under 10 ms).  Such requests are not admitted and never
  wait behind large ones: under any load of large systems a preset still answers
  in milliseconds.  (The hop to a worker itself costs only about 0.4 ms, see
  ``bench/bench_api.py``: the threshold is about which requests need a deadline
  and a slot, not about the hop.)
* Otherwise it **admits** it as heavy work (at most ``max_heavy`` at once; beyond
  that a 429 with ``Retry-After``, before any of it is computed; see also
  :class:`HeavyGate`) and computes it in the
  :class:`~grasp_explorer.api.workers.WorkerPool` under ``deadline_seconds``: past
  it a 504 that says what to ask for less of; a client that disconnects stops its
  computation (the worker is killed); a worker that dies is a 503.

Either way the response is the engine's JSON, refused with a 422 naming the limit
when it would exceed ``max_response_bytes`` (see :mod:`.responses`).  The function
a route passes (``compute(body, system, max_bytes) -> bytes``) is a top-level
function of its module, so that a worker can import it; what travels to the
worker is the request's body (bytes), the preset it names (a dict), the limits and
a byte count.
"""

from __future__ import annotations

import json
import math
import random
import threading
import time
from contextlib import contextmanager
from types import SimpleNamespace
from typing import Any, Awaitable, Callable, Iterator, Optional

import orjson
from fastapi import Request
from fastapi.responses import JSONResponse, Response
from starlette.concurrency import run_in_threadpool
from starlette.exceptions import HTTPException
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from ..engine import Limits, Model, System
from ..engine.contacts import CONTACT_MODELS, component_labels
from .dependencies import Presets, system_of
from .settings import ApiSettings
from .workers import ClientGone, DeadlineExceeded, PoolClosed, WorkerDied, WorkerError, WorkerPool

#: A request with more output values than this (a simulation's samples x values per sample) is heavy
#: whatever its system: serialising 50 000 numbers takes about 10 ms.
IN_PROCESS_VALUES = 50_000
#: A worker that grew past this resident size over a task is replaced by a fresh one after it (a fresh
#: worker is about 70 MiB, one that has computed a t = 700 system about 150 MiB).
WORKER_MAX_RSS = 192 << 20
#: ... and after this many tasks in any case.
WORKER_MAX_TASKS = 1000

Compute = Callable[[Any, System, int], bytes]

_COMPONENTS = {m: len(component_labels([m])) for m in CONTACT_MODELS}
_DEFAULT_CONTACT = "hard_finger"


class Refused(Exception):
    """A request the server will not (or could not) compute: its status, message and Retry-After."""

    def __init__(self, status: int, detail: str, retry_after: Optional[int] = None):
        self.status = status
        self.detail = detail
        self.retry_after = retry_after
        super().__init__(detail)


async def _refused(_: Request, exc: Refused) -> Response:
    if exc.status == 499:  # the client is gone: nobody reads this (nginx's "client closed request")
        return Response(status_code=499)
    headers = {"Retry-After": str(exc.retry_after)} if exc.retry_after is not None else None
    return JSONResponse(status_code=exc.status, content={"detail": exc.detail}, headers=headers)


#: ``FastAPI(exception_handlers=...)`` additions.
BOUND_HANDLERS = {Refused: _refused}


def _get(obj: Any, key: str) -> Any:
    return obj.get(key) if isinstance(obj, dict) else getattr(obj, key, None)


def _columns(matrix: Any) -> int:
    if isinstance(matrix, list) and matrix and isinstance(matrix[0], list):
        return len(matrix[0])
    return 0


def model_size(model: Any) -> tuple[int, int]:
    """``(t, q)`` of a model (a :class:`Model` or its dict), read from its lists without building it
    (an upper bound for planar models; ``(0, 0)`` for what is not a model)."""
    matrices = _get(model, "matrices")
    if matrices is not None:
        return matrices_size(matrices)
    contacts = _get(model, "contacts")
    joints = _get(model, "joints")
    t = sum(_COMPONENTS.get(_get(c, "model") or _DEFAULT_CONTACT, 6) for c in contacts) \
        if isinstance(contacts, list) else 0
    return t, len(joints) if isinstance(joints, list) else 0


def matrices_size(matrices: Any) -> tuple[int, int]:
    """``(t, q)`` of raw matrices: the columns of G and of J."""
    return _columns(_get(matrices, "G")), _columns(_get(matrices, "J"))


def simulation_values(samples: Any, t: int, q: int) -> int:
    """Numbers in a step response: ``samples`` x (time, Δq (q), Δu (at most 6), t)."""
    return (samples if isinstance(samples, int) else 500) * (1 + q + 6 + t)


#: The routes that compute, and the output values of their bodies (beyond the system's matrices).
ENGINE_PATHS: dict[str, Callable[[Any, int, int], int]] = {
    "/api/decompose": lambda body, t, q: 0,
    "/api/command": lambda body, t, q: 0,
    "/api/optimize": lambda body, t, q: 0,
    "/api/dynamics": lambda body, t, q: 0,
    "/api/simulate": lambda body, t, q: simulation_values(_get(body, "samples"), t, q),
    "/api/validate": lambda body, t, q: 0,
    "/api/robots/pose": lambda body, t, q: 0,
}


#: Routes whose every request is heavy work (computed in a worker, admitted, under the deadline): an
#: HTML export draws and records a whole scene (about a second for a preset).  Added by the composition
#: root (``POST /api/export/html`` draws with the explorer's scene), shed by :class:`HeavyGate` too; and
#: an uploaded robot read (its zip unpacked, its meshes read with trimesh: ``POST /api/robots/inspect``).
ALWAYS_HEAVY_PATHS = frozenset({"/api/export/html", "/api/robots/inspect"})


class Bounds:
    """An application's bounds on engine work: its settings, its worker pool, and the heavy requests
    admitted (``app.state.bounds``)."""

    def __init__(self, settings: ApiSettings, presets: Presets):
        self.settings = settings
        self.presets = presets
        self.pool = WorkerPool(settings.worker_processes, max_tasks=WORKER_MAX_TASKS, max_rss_bytes=WORKER_MAX_RSS)
        self._preset_sizes = {p.id: (p.dims.t, p.dims.q) for p in presets.summaries}
        self._lock = threading.Lock()
        self.in_flight = 0
        #: Heavy requests refused (429) since start-up, and stopped at their deadline (504).
        self.refused = 0
        self.timed_out = 0
        self._typical = 1.0  # seconds a heavy request takes, smoothed (for Retry-After)

    def system_size(self, body: Any) -> tuple[int, int]:
        """``(t, q)`` of the system a :class:`~grasp_explorer.api.schemas.SystemSpec` body (or its JSON)
        names."""
        preset = _get(body, "preset")
        if isinstance(preset, str):
            return self._preset_sizes.get(preset, (0, 0))
        if _get(body, "model") is not None:
            return model_size(_get(body, "model"))
        if _get(body, "matrices") is not None:
            return matrices_size(_get(body, "matrices"))
        return 0, 0

    def heavy_json(self, path: str, body: Any) -> bool:
        """Whether the JSON ``body`` of a POST to ``path`` (one of :data:`ENGINE_PATHS` or
        :data:`ALWAYS_HEAVY_PATHS`) is heavy work."""
        if path in ALWAYS_HEAVY_PATHS:
            return True
        if not isinstance(body, dict):
            return False
        if path == "/api/validate":
            return not self.in_process(model_size(body.get("model", body))[0])
        t, q = self.system_size(body)
        return not self.in_process(t, ENGINE_PATHS[path](body, t, q))

    @property
    def saturated(self) -> bool:
        """Every heavy slot is taken."""
        return self.in_flight >= self.settings.max_heavy

    def in_process(self, t: int, values: int = 0) -> bool:
        """Whether work on a system of ``t`` components with ``values`` output values stays in the server."""
        return t <= self.settings.in_process_components and values <= IN_PROCESS_VALUES

    def retry_after(self) -> int:
        """Seconds after which a refused request may expect a free slot: the typical duration of a heavy
        request (at most the deadline), spread up to twice that so that clients refused together do
        not all come back at once."""
        most = max(1, math.ceil(self.settings.deadline_seconds))
        low = max(1, min(math.ceil(self._typical), most))
        return random.randint(low, min(most, 2 * low))

    def refusal(self) -> Refused:
        """The 429 of a heavy request beyond ``max_heavy``."""
        with self._lock:
            self.refused += 1
        after = self.retry_after()
        return Refused(429, f"the server is computing {self.settings.max_heavy} large requests already "
                            f"(its limit, max_heavy); try again in {after} s, or ask for less", after)

    @contextmanager
    def admitted(self) -> Iterator[None]:
        """Hold one of the ``max_heavy`` slots, or raise a 429 :class:`Refused`."""
        with self._lock:
            full = self.in_flight >= self.settings.max_heavy
            if not full:
                self.in_flight += 1
        if full:
            raise self.refusal()
        started = time.monotonic()
        try:
            yield
        finally:
            took = time.monotonic() - started
            with self._lock:
                self.in_flight -= 1
                self._typical = 0.8 * self._typical + 0.2 * took

    async def run(self, request: Request, fn: Callable[..., Any], *args: Any, ask: str) -> Any:
        """``fn(*args)`` in a worker as an admitted heavy request of ``request`` (see the module docstring);
        ``ask`` says how to ask for less, for the 504.  A client that disconnects stops it."""
        return await self.run_task(fn, *args, ask=ask, cancelled=request.is_disconnected)

    async def run_task(self, fn: Callable[..., Any], *args: Any, ask: str,
                       cancelled: Optional[Callable[[], Awaitable[bool]]] = None) -> Any:
        """``fn(*args)`` in a worker, admitted into a heavy slot (429 :class:`Refused` when none is free)
        and stopped at the deadline (504), or as soon as ``cancelled()`` says so (499): a REST request
        (:meth:`run`) or an explorer tab's work (:class:`grasp_explorer.main.BoundedCompute`)."""
        deadline_s = self.settings.deadline_seconds
        with self.admitted():
            try:  # (the first heavy request starts the pool: its start-up is not counted)
                return await self.pool.run(fn, *args, timeout=deadline_s, cancelled=cancelled)
            except DeadlineExceeded as exc:
                self.timed_out += 1
                if not exc.started:
                    raise Refused(503, f"no worker became free within the deadline of {deadline_s:g} s; "
                                       "try again later", self.retry_after()) from None
                raise Refused(504, f"the computation took longer than {deadline_s:g} s (this server's "
                                   f"deadline) and was stopped; ask for less: {ask}") from None
            except ClientGone:
                raise Refused(499, "the client disconnected") from None
            except WorkerDied:
                raise Refused(503, "the worker computing this request stopped (out of memory?); ask for less: "
                                   f"{ask}", self.retry_after()) from None
            except PoolClosed:
                raise Refused(503, "the server is shutting down", self.retry_after()) from None
            except WorkerError as exc:  # a bug, as in-process it would be: a 500 that says so
                raise RuntimeError(f"engine error in a worker: {exc}") from None


def bounds_of(request: Request) -> Bounds:
    return request.app.state.bounds


class _OnePreset(SimpleNamespace):
    """The :class:`Presets` that :func:`system_of` needs in a worker: the one preset a request names."""


def compute_here(compute: Compute, body: Any, presets: Any, limits: Limits, max_bytes: int) -> bytes:
    """A request's response in this process: its system, then ``compute``."""
    return compute(body, system_of(body, presets, limits), max_bytes)


def compute_in_worker(compute: Compute, request_model: type, raw: bytes, preset: Optional[dict],
                      limits: Limits, max_bytes: int) -> bytes:
    """A request's response in a worker: the body validated again from its bytes (as FastAPI did), its
    system (``preset``: the raw preset it names), then ``compute``."""
    body = request_model.model_validate(json.loads(raw))
    models = {} if preset is None else {body.preset: Model.model_validate(preset)}
    return compute_here(compute, body, _OnePreset(models=models), limits, max_bytes)


async def engine_response(request: Request, body: Any, compute: Compute, *, path: str, ask: str) -> Response:
    """The JSON response of ``compute`` for the ``body`` of the route at ``path`` (a key of
    :data:`ENGINE_PATHS`): in this process for a small system, in a worker (admitted, under the
    deadline) otherwise."""
    bounds = bounds_of(request)
    settings = bounds.settings
    t, q = bounds.system_size(body)
    if bounds.in_process(t, ENGINE_PATHS[path](body, t, q)):
        data = await run_in_threadpool(compute_here, compute, body, bounds.presets, settings.limits,
                                       settings.max_response_bytes)
    else:
        preset = bounds.presets.raw.get(body.preset) if body.preset is not None else None
        data = await bounds.run(request, compute_in_worker, compute, type(body), await request.body(), preset,
                                settings.limits, settings.max_response_bytes, ask=ask)
    return Response(data, media_type="application/json")


async def run_bounded(request: Request, t: int, fn: Callable[..., Any], *args: Any, ask: str) -> Any:
    """``fn(*args)`` (a top-level function of plain arguments) here if ``t`` is small, else in a worker."""
    bounds = bounds_of(request)
    if bounds.in_process(t):
        return await run_in_threadpool(fn, *args)
    return await bounds.run(request, fn, *args, ask=ask)


class HeavyGate:
    """ASGI middleware: while every heavy slot is taken, a heavy request is refused (429) as soon as its
    body has arrived, before FastAPI parses and validates it.

    Load shedding has to be cheap: a 200-contact model is 100 kB of JSON, and parsing and validating
    it costs the event loop about 3 ms, so 45 clients refused together would stall it for over 100 ms.
    Here the body is parsed with orjson and only sized (:meth:`Bounds.heavy_json`), under 1 ms; what
    is not refused goes on unchanged (the body replayed).  When a slot is free nothing is read here.
    Placed inside :class:`~grasp_explorer.api.limits.BodySizeLimit`, which bounds what is read.
    """

    def __init__(self, app: ASGIApp, bounds: Bounds) -> None:
        self.app = app
        self.bounds = bounds

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http" or scope["method"] != "POST" or not self.bounds.saturated:
            await self.app(scope, receive, send)
            return
        path, root = scope.get("path", ""), scope.get("root_path", "")
        if root and path.startswith(root):  # mounted under a prefix
            path = path[len(root):]
        if path not in ENGINE_PATHS and path not in ALWAYS_HEAVY_PATHS:
            await self.app(scope, receive, send)
            return
        parts = []
        try:
            while True:
                message = await receive()
                if message["type"] != "http.request":
                    return  # the client went away
                parts.append(message.get("body", b""))
                if not message.get("more_body", False):
                    break
        except HTTPException as exc:  # the body size limit
            await JSONResponse({"detail": exc.detail}, status_code=exc.status_code)(scope, receive, send)
            return
        body = b"".join(parts)
        try:
            heavy = self.bounds.saturated and (path in ALWAYS_HEAVY_PATHS
                                               or self.bounds.heavy_json(path, orjson.loads(body)))
        except (orjson.JSONDecodeError, RecursionError):
            heavy = False  # FastAPI says what is wrong with it
        if heavy:
            response = await _refused(None, self.bounds.refusal())  # type: ignore[arg-type]
            await response(scope, receive, send)
            return
        replayed = False

        async def replay() -> Message:
            nonlocal replayed
            if not replayed:
                replayed = True
                return {"type": "http.request", "body": body, "more_body": False}
            return await receive()

        await self.app(scope, replay, send)
