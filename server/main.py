"""The composition root: the one process that serves the REST API and the explorer.

The API (:mod:`grasp_explorer.api`) and the explorer (:mod:`grasp_explorer.frontend`)
both import the engine and never each other; this module, above both, creates
them from the command's flags (:class:`ServeOptions`) and puts them behind one
HTTP port: the
explorer page and its websocket at ``/``, the API under ``/api`` (plus
``GET /api/sessions``, the explorer's session count, added here because only
this module knows both).  In front of both are the guards of :mod:`grasp_explorer.guard`
(Host, Origin, the token); :func:`serve` runs uvicorn with the guarded protocol (idle, header and
body timeouts, connection slots in all and per address, the head size) and uvicorn's keep-alive timeout.
"""

from __future__ import annotations

import os
import secrets
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any, Optional

from fastapi import FastAPI
from fastapi.responses import RedirectResponse
from pydantic import BaseModel

from .api import ApiSettings, create_app
from .api.routes import export as export_route
from .api.routes.export import EXPORT_ASK, ExportHtmlRequest
from .engine import Limits
from .guard import (BODY_TIMEOUT, HEADER_TIMEOUT, IDLE_TIMEOUT, KEEP_ALIVE_TIMEOUT, MIN_CONNECTIONS_PER_ADDRESS,
                    MIN_WEBSOCKETS_PER_ADDRESS, PER_ADDRESS_SHARE, WS_IDLE_TIMEOUT, Access, AccessGuard,
                    binds_beyond_loopback, guarded_h11, hosts_and_names, is_wildcard, machine_names, per_address_cap)

if TYPE_CHECKING:  # the explorer (and viser) are imported only when the explorer is served
    from .frontend.app import ExplorerSettings

#: Largest websocket frame a browser may send through the relay (uploads arrive in parts smaller
#: than this; a model file is limited by the explorer's max_upload_bytes).
MAX_WS_FRAME = 4 << 20
#: Largest request head (request line and headers) the server reads; larger: 431 (see ``guarded_h11``).
MAX_HEADER_BYTES = 16 << 10
#: HTTP connections served at once besides the explorer's websockets (``--max-connections`` default).
HTTP_CONNECTIONS = 128


class Sessions(BaseModel):
    """The explorer's sessions: one per open browser tab."""

    open: int
    max: int
    refused: int
    #: Animation frames drawn and skipped (over the frame budget) since the server started.
    frames_drawn: int
    frames_skipped: int
    #: CPU seconds the drawn frames took (their drawing threads'), since the server started.
    frame_seconds: float
    #: Websockets open (through the relay, or on Viser's own port), sessions or not, the most served
    #: at once, and how many were refused (HTTP 503) because that many were open.
    websockets: int
    websockets_max: int
    websockets_refused: int


def build_app(settings: ApiSettings = ApiSettings(), explorer: bool = True,
              explorer_settings: Optional["ExplorerSettings"] = None, access: Optional[Access] = None) -> FastAPI:
    """The ASGI application ``grasp-explorer serve`` runs (``explorer=False``: the API alone).

    ``access``: who may use it (:class:`~grasp_explorer.guard.Access`; default: loopback Host
    names, same-origin websockets, no token).  It guards the API, the explorer's page and relay,
    and Viser's own port when ``explorer_settings.port`` serves it.
    """
    access = access if access is not None else Access()
    app = create_app(settings)
    app.state.access = access
    add_export_route(app, explorer)
    if explorer:
        from .frontend.animation import FRAME_BUDGET
        from .frontend.app import Explorer, ExplorerSettings
        from .frontend.web import mount_explorer

        exp = Explorer(explorer_settings or ExplorerSettings(max_frame_bytes=MAX_WS_FRAME), gate=access.check,
                       compute=BoundedCompute(app.state.bounds))
        mount_explorer(app, exp)
        app.state.explorer = exp
        app.router.on_shutdown.append(exp.stop)

        @app.get("/api/sessions", response_model=Sessions, tags=["service"])
        def sessions() -> Sessions:
            """How many explorer sessions (browser tabs) are open, the most served at once, and how many
            tabs were turned away because the server was full; the same for the websockets behind them."""
            ws = exp.connections
            return Sessions(open=exp.sessions, max=exp.settings.max_sessions, refused=exp.refused,
                            frames_drawn=FRAME_BUDGET.drawn, frames_skipped=FRAME_BUDGET.skipped,
                            frame_seconds=FRAME_BUDGET.seconds,
                            websockets=ws.open, websockets_max=ws.limit, websockets_refused=ws.refused)
    else:
        @app.get("/", include_in_schema=False)
        def index() -> RedirectResponse:
            return RedirectResponse("/docs")
    app.add_middleware(AccessGuard, access=access)  # the outermost layer: before CORS, limits and routes
    return app


def export_viser_server():
    """The Viser server that exports are drawn on (:class:`~grasp_explorer.frontend.export.HtmlExporter`):
    on a free loopback port, guarded as the explorer's own server is, by a door whose secret nobody is
    told, so that no websocket ever gets in (nothing is served from it; frames limited to 64 KiB)."""
    from .frontend.app import ConnectionBudget, ViserDoor, free_port, guarded_viser_server

    door = ViserDoor(secrets.token_urlsafe(32), direct=False, gate=None, budget=ConnectionBudget(0),
                     max_frame_bytes=1 << 16)
    return guarded_viser_server(door, host="127.0.0.1", port=free_port(), verbose=False)


def use_exporter():
    """The process's exporter, given its server factory (the composition happens here)."""
    from .frontend.export import EXPORTER

    if EXPORTER.factory is None:
        EXPORTER.factory = export_viser_server
    return EXPORTER


class ExplorerHtmlExport:
    """The explorer's exporter (:mod:`grasp_explorer.frontend.export`) as ``POST /api/export/html``
    takes it (:class:`grasp_explorer.api.routes.export.HtmlExport`)."""

    @property
    def worker(self):
        return export_in_worker  # top-level: it is sent to a worker process

    @property
    def figure_worker(self):
        return figure_in_worker

    @staticmethod
    def request(body: ExportHtmlRequest, model: dict[str, Any]) -> Any:
        from .frontend.export import ExportRequest, TransientSpec, arrows_of, check_export_size, labels_of

        opts = body.options
        req = ExportRequest(
            model=model, preset=body.preset, y=body.y, z=body.z, wrench=body.wrench, basis=body.basis,
            arrows=arrows_of(opts.arrows), labels=None if opts.labels is None else labels_of(opts.labels),
            view=opts.view, magnification=getattr(opts, "magnification", None),
            transient=TransientSpec(horizon=opts.horizon, samples=opts.samples) if getattr(opts, "transient", False)
            else None, dark=opts.dark)
        check_export_size(req.model)  # before any work is admitted
        return req


def add_export_route(app: FastAPI, explorer: bool = True) -> None:
    """``POST /api/export/html`` (:mod:`grasp_explorer.api.routes.export`) with the explorer's exporter
    given to it here, because it draws with the explorer's scene.  With the ``explorer`` its Share tab
    exports too: the exporter gets its server factory now."""
    if explorer:
        use_exporter()
    else:  # imported now (it imports viser), not by the first export on the event loop
        from .frontend import export  # noqa: F401
    app.state.html_export = ExplorerHtmlExport()
    app.include_router(export_route.router)


def export_in_worker(req: Any, limits: Limits, max_bytes: int) -> tuple[Any, str]:
    """An export in a worker process (``POST /api/export/html`` and the Share tab): the session of
    ``req`` (ModelError naming the field), its file drawn on the worker's own private Viser server,
    and the file's name: ``(ExportResult, name)``.  The worker keeps that server for its next exports."""
    from .frontend.export import export_html, file_name, session_for

    use_exporter()
    session = session_for(req, limits)
    return export_html(req, session, max_bytes=max_bytes), file_name(session)


def figure_in_worker(req: Any, limits: Limits, how: tuple) -> tuple[bytes, str]:
    """A figure in a worker process (``POST /api/export/figure``): ``how`` = (format, width, height, text);
    ``(the file's bytes, its name)``, drawn on the worker's own private Viser server."""
    from .frontend.export import file_name, session_for
    from .frontend.figure_file import figure_file

    use_exporter()
    fmt, width, height, text = how
    session = session_for(req, limits)
    return figure_file(req, fmt, (width, height), text, session=session), f"{file_name(session)}_{width}x{height}"


class BoundedCompute:
    """The explorer's :class:`~grasp_explorer.frontend.compute.Compute` over the API's bounds: a tab's
    heavy work takes one of the same heavy slots as a REST request, runs in the same worker pool and
    stops at the same deadline (:meth:`grasp_explorer.api.admission.Bounds.run_task`).  Called from a
    tab's callback thread: it waits there (on an event loop of its own), never on the server's."""

    def __init__(self, bounds: Any) -> None:
        self.bounds = bounds

    @property
    def deadline_seconds(self) -> float:
        return self.bounds.settings.deadline_seconds

    def in_process(self, t: int) -> bool:
        return self.bounds.in_process(t)

    def run(self, fn: Any, *args: Any, ask: str, cancelled: Any) -> Any:
        import asyncio
        from concurrent.futures import ThreadPoolExecutor

        from .api.admission import Refused
        from .frontend.compute import ComputeCancelled, ComputeRefused

        async def gone() -> bool:
            return bool(cancelled())

        def wait() -> Any:  # on an event loop of this call's own
            return asyncio.run(self.bounds.run_task(fn, *args, ask=ask, cancelled=gone))

        try:
            try:
                asyncio.get_running_loop()
            except RuntimeError:  # no loop runs in this thread (a Viser callback's): wait here
                return wait()
            with ThreadPoolExecutor(max_workers=1, thread_name_prefix="bounded-wait") as waiter:
                return waiter.submit(wait).result()  # a loop runs here: wait in a thread of its own
        except Refused as exc:
            if exc.status == 499:
                raise ComputeCancelled("cancelled: the computation was stopped") from None
            raise ComputeRefused(exc.detail) from None

    def export(self, request: Any, cancelled: Any) -> Any:
        settings = self.bounds.settings
        result, _name = self.run(export_in_worker, request, settings.limits, settings.max_response_bytes,
                                 ask=EXPORT_ASK, cancelled=cancelled)
        return result


@dataclass(frozen=True)
class ServeOptions:
    """What ``grasp-explorer serve`` takes from its flags (see ``grasp-explorer serve --help``)."""

    host: str = "127.0.0.1"
    port: int = 8000
    max_body_bytes: int = 1 << 20
    max_contacts: int = 200
    max_joints: int = 200
    cors_origins: tuple[str, ...] = ()
    #: Also serve Viser's own page and websocket on this port of ``host`` (None: a private loopback port).
    viser_port: Optional[int] = None
    max_sessions: int = 64
    max_upload_bytes: int = 1 << 20
    #: Host names served besides loopback and the listening address's own (``*``: any).
    allow_hosts: tuple[str, ...] = ()
    #: Origins whose pages may open the explorer's websocket besides the server's own (``*``: any).
    allow_origins: tuple[str, ...] = ()
    #: The access token (None: none on loopback; a random one, see :meth:`with_token`, beyond it).
    token: Optional[str] = None
    #: What a tab must give to present (Teach tab; None: open on loopback, a random one beyond it).
    presenter_token: Optional[str] = None
    #: Seconds a connection may take to send a request's headers, and its body.
    header_timeout: float = HEADER_TIMEOUT
    body_timeout: float = BODY_TIMEOUT
    #: Seconds a new connection may take to send its first request head (``header_timeout`` if shorter),
    #: and an explorer websocket its first message; then they are closed and their slots freed.
    idle_timeout: float = IDLE_TIMEOUT
    ws_idle_timeout: float = WS_IDLE_TIMEOUT
    #: Seconds an idle kept-alive connection stays open.
    keep_alive_timeout: float = KEEP_ALIVE_TIMEOUT
    max_header_bytes: int = MAX_HEADER_BYTES
    #: Connections (HTTP and websocket) served at once; past it requests get 503 but ``GET /api/health``
    #: (None: the explorer's websocket limit plus :data:`HTTP_CONNECTIONS`).
    max_connections: Optional[int] = None
    #: The share of the connections, and of the explorer's websockets, one client address may hold (see
    #: :meth:`address_share`; 1: no cap of its own; None: :data:`~grasp_explorer.guard.PER_ADDRESS_SHARE`
    #: beyond loopback, none on loopback).
    per_address_share: Optional[float] = None
    #: The API's compute limits (None: :class:`~grasp_explorer.api.ApiSettings`' defaults).
    deadline_seconds: Optional[float] = None
    max_heavy: Optional[int] = None
    worker_processes: Optional[int] = None
    max_response_bytes: Optional[int] = None

    @property
    def needs_token(self) -> bool:
        """A token is needed beyond loopback, and wherever one is given."""
        return self.token is not None or binds_beyond_loopback(self.host)

    def with_token(self) -> "ServeOptions":
        """These options, with a random token if one is needed and none was given (and a random
        presenter token beyond loopback if none was given)."""
        options = self
        if options.token is None and options.needs_token:
            options = replace(options, token=secrets.token_urlsafe(24))
        if options.presenter_token is None and binds_beyond_loopback(options.host):
            options = replace(options, presenter_token=secrets.token_urlsafe(12))
        return options

    def access(self) -> Access:
        if self.token is None and self.needs_token:
            raise ValueError(f"--host {self.host} reaches beyond loopback: it needs a token (with_token())")
        return Access(allow_hosts=hosts_and_names(self.host, self.allow_hosts), allow_origins=self.allow_origins,
                      token=self.token, cookie_name=f"grasp_explorer_token_{self.port}")

    def api_settings(self) -> ApiSettings:
        extra = {name: getattr(self, name) for name in ("deadline_seconds", "max_heavy", "worker_processes",
                                                         "max_response_bytes") if getattr(self, name) is not None}
        return ApiSettings(max_body_bytes=self.max_body_bytes, cors_origins=self.cors_origins,
                           limits=Limits(max_contacts=self.max_contacts, max_joints=self.max_joints), **extra)

    def explorer_settings(self) -> "ExplorerSettings":
        from .frontend.app import ExplorerSettings

        return ExplorerSettings(host=self.host if self.viser_port is not None else "127.0.0.1",
                                port=self.viser_port, max_sessions=self.max_sessions,
                                max_upload_bytes=self.max_upload_bytes, max_frame_bytes=MAX_WS_FRAME,
                                presenter_token=self.presenter_token)

    def connection_limit(self) -> int:
        if self.max_connections is not None:
            return self.max_connections
        return self.explorer_settings().max_connections + HTTP_CONNECTIONS

    def address_share(self) -> float:
        """The share of the slots one client address may hold: ``per_address_share`` if given; else a
        quarter (:data:`~grasp_explorer.guard.PER_ADDRESS_SHARE`) when the server is reachable beyond
        loopback, where a class is many addresses, and all of them (no per-address cap) on loopback,
        where every client is this machine (and any local program may pick any of 127/8's addresses)."""
        if self.per_address_share is not None:
            return self.per_address_share
        return PER_ADDRESS_SHARE if binds_beyond_loopback(self.host) else 1.0

    def connections_per_address(self) -> int:
        """Connections one client address may hold: :meth:`address_share` of :meth:`connection_limit`, at
        least :data:`~grasp_explorer.guard.MIN_CONNECTIONS_PER_ADDRESS` (beyond loopback by default: 50 of 200)."""
        return per_address_cap(self.connection_limit(), self.address_share(), MIN_CONNECTIONS_PER_ADDRESS)

    def websockets_per_address(self) -> int:
        """Explorer websockets one client address may hold: :meth:`address_share` of the explorer's websocket
        limit, at least :data:`~grasp_explorer.guard.MIN_WEBSOCKETS_PER_ADDRESS` (beyond loopback by default:
        18 of 72)."""
        return per_address_cap(self.explorer_settings().max_connections, self.address_share(),
                               MIN_WEBSOCKETS_PER_ADDRESS)

    def limit_websockets(self, budget) -> None:
        """Give the explorer's websocket budget (:class:`~grasp_explorer.frontend.app.ConnectionBudget`)
        these options' per-address cap and first-message timeout."""
        budget.per_address = self.websockets_per_address()
        budget.first_message_timeout = self.ws_idle_timeout

    def uvicorn_config(self) -> dict:
        """uvicorn's settings for these options (its keyword arguments, the app aside).  The connection
        limit is the guarded protocol's (uvicorn's ``limit_concurrency`` would answer the health check 503)."""
        return dict(host=self.host, port=self.port, log_level="info", ws_max_size=MAX_WS_FRAME,
                    http=guarded_h11(self.header_timeout, self.body_timeout, idle_timeout=self.idle_timeout,
                                     max_connections=self.connection_limit(),
                                     per_address=self.connections_per_address()),
                    timeout_keep_alive=self.keep_alive_timeout, h11_max_incomplete_event_size=self.max_header_bytes)


def _url_host(host: str) -> str:
    return f"[{host}]" if ":" in host and not host.startswith("[") else host


def serve(options: ServeOptions = ServeOptions()) -> None:
    """Run the server until interrupted (uvicorn, one process)."""
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # effective only if numpy is not loaded yet
    import uvicorn

    options = options.with_token()
    host, port = options.host, options.port
    access = options.access()
    app = build_app(options.api_settings(), explorer_settings=options.explorer_settings(), access=access)
    default = next((p for p in app.state.presets.summaries if p.default), None)
    wildcard = is_wildcard(host)
    shown = f"all interfaces ({host or '0.0.0.0'})" if wildcard else host
    local = "127.0.0.1" if wildcard else _url_host(host)
    query = f"?token={options.token}" if options.token else ""
    print(f"Grasp Explorer: open http://{local}:{port}/{query}  (listening on {shown}; API under /api, docs at /docs)",
          flush=True)
    if wildcard:
        others = sorted(n for n in machine_names() if not n.startswith("127.") and n != "::1")
        address = next((n for n in others if n[0].isdigit() and "." in n), others[0] if others else None)
        if address is not None:
            print(f"  from other machines: http://{_url_host(address)}:{port}/{query}", flush=True)
        print(f"  reachable from the network, with the token; served under the names {', '.join(others) or '(none)'}"
              " and loopback (others: --allow-host NAME)", flush=True)
    if options.token:
        print(f"  access token: {options.token}  (the API takes it as 'Authorization: Bearer <token>'; "
              "/api/health needs none)", flush=True)
    if options.presenter_token:
        print(f"  presenter token: {options.presenter_token}  (to present in the Teach tab; give it to no student)",
              flush=True)
    exp = app.state.explorer
    options.limit_websockets(exp.connections)
    if exp.settings.port is not None:
        print(f"  Viser's own server: http://{local}:{exp.port}/{query} (the same explorer, directly)", flush=True)
    if default is not None:
        d = default.dims
        print(f"default model: {default.id} — {default.name} (t={d.t} q={d.q} h={d.h} e={d.e} p={d.p})", flush=True)
    uvicorn.run(app, **options.uvicorn_config())
