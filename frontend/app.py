"""The Viser explorer: every browser tab gets its own session, scene and panel.

:class:`Explorer` owns the Viser server (on an internal loopback port; the web
process relays it, see :mod:`grasp_explorer.frontend.web`).  Each connecting tab gets a
:class:`~grasp_explorer.frontend.tab.Tab` (its session, the 3-D scene drawn in
``client.scene`` and the panel in ``client.gui``), up to ``max_sessions`` of them; the
next ones get a "server full" page.  Closing the tab drops all of it.

Viser's server listens on a TCP port every local user can reach, and on its own it accepts
anyone's websocket, with frames of up to 50 MiB.  :class:`ViserDoor` is the check it gets
instead (installed on Viser's websocket server as its ``process_request`` hook, see
:func:`_guarded_serve`): a connection must carry the relay's per-process secret (the header
:data:`RELAY_HEADER`, sent by :mod:`grasp_explorer.frontend.web`), or, only when
``--viser-port`` serves Viser's page directly, pass the same ``gate`` as the main port (its Host,
Origin and token rules); frames are limited to ``max_frame_bytes``, the relay's limit; and
websockets are counted (:class:`ConnectionBudget`) from the moment they open, whether or not
they ever become sessions.
"""

from __future__ import annotations

import asyncio
import hmac
import http
import re
import secrets
import socket
import threading
from dataclasses import dataclass
from typing import Any, Callable, Iterable, Optional

import viser

from grasp_explorer.addresses import client_address

from .model_store import ModelStore
from .panels.teach import THEME, Classroom
from .state import MAX_QUERY_CHARS
from .presenter import PresenterRegistry
from .compute import Compute, LocalCompute
from .export import export_html
from .tab import Tab
from .text import md_text
from .uploads import MAX_UPLOAD_BYTES as MAX_ROBOT_UPLOAD_BYTES, UploadGuard
from .viser_page import viser_page_policy

#: The header by which the relay proves it is the relay (its value: :attr:`Explorer.relay_secret`).
RELAY_HEADER = "X-Grasp-Explorer-Relay"
#: The header in which the relay passes on the browser's Origin (the page's scheme, host and port).
ORIGIN_HEADER = "X-Grasp-Explorer-Origin"
#: An origin as a browser sends it (what the Teach tab's links start with).
_ORIGIN = re.compile(r"https?://[A-Za-z0-9.\-\[\]:]{1,255}")

#: ``gate(path, query, headers, method=..., websocket=..., secure=...)``: None to let a request to
#: Viser's own port through, or ``(status, headers, body)`` to answer instead
#: (:meth:`grasp_explorer.guard.Access.check` is one).
Gate = Callable[..., Optional[tuple[int, list[tuple[str, str]], bytes]]]


@dataclass(frozen=True)
class ExplorerSettings:
    """What a deployment may configure about the explorer (``grasp-explorer serve`` flags)."""

    #: Where Viser itself listens. The default, a free port on loopback, is only reached through the
    #: main HTTP port's websocket relay (:mod:`grasp_explorer.frontend.web`); a fixed ``port`` on ``host`` also
    #: serves Viser's own page and websocket directly.
    host: str = "127.0.0.1"
    port: Optional[int] = None
    #: Open tabs beyond this get a "server full" page instead of a session.
    max_sessions: int = 64
    #: Model uploads larger than this are refused before their bytes are buffered.
    max_upload_bytes: int = 1 << 20
    #: ... and a robot's file (a .urdf, or a .zip of one with its meshes) larger than this.
    max_robot_upload_bytes: int = MAX_ROBOT_UPLOAD_BYTES
    #: The largest websocket frame Viser's server takes from a client (the relay's limit, 4 MiB).
    max_frame_bytes: int = 4 << 20
    #: What a tab must give to present (Teach tab; None: presenting is open).
    presenter_token: Optional[str] = None

    @property
    def max_connections(self) -> int:
        """Websockets served at once (through the relay or on Viser's own port), counted from the
        moment they open: ``max_sessions`` sessions plus a few tabs shown the "server full" page.
        Past that a websocket is refused (HTTP 503) before it reaches Viser."""
        return self.max_sessions + max(2, self.max_sessions // 8)


def free_port() -> int:
    """A free TCP port on loopback (for Viser's internal server)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class ConnectionBudget:
    """Websockets open at once: at most ``limit`` in all and, with ``per_address``, at most that many from
    one client address; each has ``first_message_timeout`` seconds (None: for ever) to send its first
    message, or it is closed and its place freed (the relay and :class:`ViserDoor` enforce it).  What
    Viser's client sends first is its camera report, once its page has drawn its canvas; a tab that
    never sends one never becomes a session, and a websocket that never speaks holds a place for
    nothing.  ``grasp-explorer serve`` sets both (:meth:`grasp_explorer.main.ServeOptions.limit_websockets`);
    by default there is neither.  Thread-safe: the relay runs on uvicorn's loop, Viser's own port on
    Viser's."""

    def __init__(self, limit: int, per_address: Optional[int] = None,
                 first_message_timeout: Optional[float] = None) -> None:
        self.limit = limit
        #: At most this many from one client address (None: no cap of its own).
        self.per_address = per_address
        #: Seconds a websocket may stay open without sending a message (None: for ever).
        self.first_message_timeout = first_message_timeout
        self.open = 0
        #: Websockets refused because ``limit`` were open, or ``per_address`` from their address.
        self.refused = 0
        #: Websockets closed because they sent nothing within ``first_message_timeout``.
        self.closed_idle = 0
        self._by_address: dict[str, int] = {}
        self._lock = threading.Lock()

    def admit(self, address: Optional[str] = None) -> Optional[str]:
        """Take a place for a websocket from ``address`` (the client's IP address; None: unknown, counted
        in all only): None, or why not (the text of the 503)."""
        key = (client_address(address) or None)
        with self._lock:
            if self.open >= self.limit:
                self.refused += 1
                return FULL_MESSAGE
            if key is not None and self.per_address is not None and self._by_address.get(key, 0) >= self.per_address:
                self.refused += 1
                return ADDRESS_FULL_MESSAGE
            self.open += 1
            if key is not None:
                self._by_address[key] = self._by_address.get(key, 0) + 1
            return None

    def acquire(self, address: Optional[str] = None) -> bool:
        """:meth:`admit`, as True (a place taken) or False."""
        return self.admit(address) is None

    def release(self, address: Optional[str] = None, idle: bool = False) -> None:
        """Give back the place :meth:`admit` took for ``address`` (once per place; ``idle``: the websocket
        is being closed for sending nothing)."""
        key = (client_address(address) or None)
        with self._lock:
            self.open = max(0, self.open - 1)
            self.closed_idle += bool(idle)
            if key is not None:
                left = self._by_address.get(key, 0) - 1
                if left > 0:
                    self._by_address[key] = left
                else:
                    self._by_address.pop(key, None)

    def from_address(self, address: str) -> int:
        """Websockets open from ``address``."""
        key = (client_address(address) or None)
        with self._lock:
            return self._by_address.get(key, 0) if key is not None else 0


def idle_close_reason(seconds: float) -> str:
    """The close reason of a websocket closed for sending nothing (close code 1008)."""
    return f"no message within {seconds:g} s"


FULL_MESSAGE = "This server is full: too many explorer tabs are open. Try again in a minute.\n"
#: The 503 of a websocket past the per-address cap.
ADDRESS_FULL_MESSAGE = ("Too many explorer tabs are open from your address. Close one, or try again in a "
                        "minute.\n")
#: The close code of a websocket closed for sending nothing (policy violation).
IDLE_CLOSE_CODE = 1008


class ViserDoor:
    """The ``process_request`` hook of Viser's websocket server (see the module docstring)."""

    def __init__(self, secret: str, *, direct: bool, gate: Optional[Gate], budget: ConnectionBudget,
                 max_frame_bytes: int, page_policy: Optional[str] = None) -> None:
        """``page_policy``: the Content-Security-Policy of the HTML pages Viser's port serves (its own
        page, when ``direct``; None: no header)."""
        self.secret = secret.encode()
        self.page_policy = page_policy
        self.direct = direct
        self.gate = gate
        self.budget = budget
        self.max_frame_bytes = max_frame_bytes
        self.installed = False

    def wrap(self, viser_handler: Optional[Callable[..., Any]]) -> Callable[..., Any]:
        from websockets.datastructures import Headers
        from websockets.http11 import Response

        def reply(status: int, headers: Iterable[tuple[str, str]], body: bytes) -> Response:
            h = Headers()
            for k, v in headers:
                h[k] = v
            h.setdefault("Content-Type", "text/plain; charset=utf-8")
            h.setdefault("Content-Length", str(len(body)))
            h.setdefault("Connection", "close")
            return Response(status, http.HTTPStatus(status).phrase, h, body)

        def process_request(connection, request):
            websocket = request.headers.get("Upgrade", "").lower() == "websocket"
            proof = request.headers.get(RELAY_HEADER)
            if proof is not None and hmac.compare_digest(proof.encode("utf-8", "replace"), self.secret):
                return viser_handler(connection, request) if viser_handler is not None else None
            if not self.direct:
                return reply(403, (), b"Viser's internal server is reached only through the explorer's own port.\n")
            if self.gate is not None:
                path, _, query = request.path.partition("?")
                denied = self.gate(path, query, list(request.headers.raw_items()), method="GET", websocket=websocket)
                if denied is not None:
                    return reply(*denied)
            if websocket:
                address = _remote_host(connection)
                refused = self.budget.admit(address)
                if refused is not None:
                    return reply(503, (("Retry-After", "30"),), refused.encode())
                spoke = _watch_first_message(connection) if self.budget.first_message_timeout is not None else None
                asyncio.get_running_loop().create_task(self._release_when_closed(connection, address, spoke))
            response = viser_handler(connection, request) if viser_handler is not None else None
            if (response is not None and self.page_policy is not None
                    and response.headers.get("Content-Type", "").startswith("text/html")):
                response.headers["Content-Security-Policy"] = self.page_policy
            return response

        return process_request

    async def _release_when_closed(self, connection, address: Optional[str] = None,
                                   spoke: Optional[asyncio.Event] = None) -> None:
        """Hold the websocket's place until it closes; one that has sent no message within the budget's
        ``first_message_timeout`` is closed (1008), its place freed at once."""
        released = False
        try:
            timeout = self.budget.first_message_timeout
            if spoke is not None and timeout is not None:
                closed = asyncio.ensure_future(connection.wait_closed())
                said = asyncio.ensure_future(spoke.wait())
                try:
                    done, _ = await asyncio.wait((closed, said), timeout=timeout,
                                                 return_when=asyncio.FIRST_COMPLETED)
                finally:
                    closed.cancel()
                    said.cancel()
                if not done:  # silent all this time: free its place, then close it
                    released = True
                    self.budget.release(address, idle=True)
                    await connection.close(IDLE_CLOSE_CODE, idle_close_reason(timeout))
            await connection.wait_closed()
        finally:
            if not released:
                self.budget.release(address)


def _remote_host(connection) -> Optional[str]:
    """The client's IP address of a websockets connection (None if unknown)."""
    try:
        peer = connection.remote_address
    except (AttributeError, OSError):
        return None
    return str(peer[0]) if isinstance(peer, tuple) and peer else None


def _watch_first_message(connection) -> Optional[asyncio.Event]:
    """An event set when the websockets connection receives its first data frame (its first message, or
    the first part of it); None if the connection cannot be watched (websockets changed), when it is
    not closed for silence.  The watch sits on the connection's ``process_event`` (what its
    ``data_received`` calls for every frame) until the first frame, then leaves."""
    from websockets.frames import DATA_OPCODES

    process_event = getattr(connection, "process_event", None)
    if not callable(process_event):
        return None
    spoke = asyncio.Event()

    def watched(event) -> None:
        if getattr(event, "opcode", None) in DATA_OPCODES:
            spoke.set()
            connection.__dict__.pop("process_event", None)  # done watching: the class's own again
        process_event(event)

    connection.process_event = watched
    return spoke


# Viser 1.1 starts its websocket server (``websockets.asyncio.server.serve(..., process_request=...,
# max_size=50 MiB)``) inside ``ViserServer.__init__``, in its own thread, with no way to pass either.
# While an Explorer builds its ViserServer, viser's module sees the ``websockets`` package through
# _WebsocketsForViser, whose ``asyncio.server.serve`` adds the pending door's hook and frame limit;
# every other name is the real package's.  The lock makes the door the one of the server being built.
_DOOR_LOCK = threading.Lock()
_pending_door: Optional[ViserDoor] = None


class _Overlay:
    """A module seen through: the names in ``overrides``, else the module's own."""

    def __init__(self, base: Any, **overrides: Any) -> None:
        self._base = base
        self.__dict__.update(overrides)

    def __getattr__(self, name: str) -> Any:
        return getattr(self._base, name)


def _guarded_serve(real_serve: Callable[..., Any]) -> Callable[..., Any]:
    def serve(handler, *args, **kwargs):
        door = _pending_door
        if door is not None:  # (else a ViserServer not built by an Explorer: as viser made it)
            door.installed = True
            kwargs["process_request"] = door.wrap(kwargs.get("process_request"))
            kwargs["max_size"] = door.max_frame_bytes
        return real_serve(handler, *args, **kwargs)
    return serve


def _install_viser_overlay() -> None:
    import websockets
    import websockets.asyncio.server
    from viser.infra import _infra

    current = getattr(_infra, "websockets", None)
    if isinstance(current, _Overlay):
        return
    if current is not websockets:
        raise RuntimeError("viser's websocket server is not what the explorer expects (viser 1.1): cannot guard it")
    server = _Overlay(websockets.asyncio.server, serve=_guarded_serve(websockets.asyncio.server.serve))
    _infra.websockets = _Overlay(websockets, asyncio=_Overlay(websockets.asyncio, server=server))


def guarded_viser_server(door: ViserDoor, **kwargs: Any) -> viser.ViserServer:
    """``viser.ViserServer(**kwargs)`` whose websocket server has ``door`` as its ``process_request``
    hook and its frame limit (RuntimeError, and no server left running, if viser does not let us)."""
    global _pending_door
    with _DOOR_LOCK:
        _install_viser_overlay()
        _pending_door = door
        try:
            server = viser.ViserServer(**kwargs)
        finally:
            _pending_door = None
    if not door.installed:
        server.stop()
        raise RuntimeError("viser started its websocket server without the explorer's guard (viser changed?)")
    return server


class Explorer:
    """The Viser server and its tabs (at most ``settings.max_sessions`` at a time)."""

    def __init__(self, settings: ExplorerSettings = ExplorerSettings(), gate: Optional[Gate] = None,
                 compute: Optional[Compute] = None) -> None:
        """``gate``: the check of requests to Viser's own port when ``settings.port`` serves it directly
        (None: let them through); without ``settings.port`` only the relay gets in.  ``compute``: where
        the tabs' heavy work runs (the composition root gives the API's bounds; None: in this process,
        unbounded)."""
        self.settings = settings
        #: What the relay shows Viser's server (a header) to be let in; new for every Explorer.
        self.relay_secret = secrets.token_urlsafe(32)
        #: Websockets open (the relay's and, with ``settings.port``, Viser's own port's).
        self.connections = ConnectionBudget(settings.max_connections)
        door = ViserDoor(self.relay_secret, direct=settings.port is not None, gate=gate, budget=self.connections,
                         max_frame_bytes=settings.max_frame_bytes,
                         page_policy=viser_page_policy() if settings.port is not None else None)
        self.server = guarded_viser_server(door, host=settings.host, port=settings.port or free_port(), verbose=False)
        self.server.gui.configure_theme(**THEME)
        self.tabs: dict[int, Tab] = {}
        self.refused = 0  # tabs turned away because the server was full
        self._pending: set[int] = set()  # connected, Tab still being built
        self._gone: set[int] = set()  # disconnected while their Tab was being built
        self._lock = threading.Lock()
        self.uploads = UploadGuard(settings.max_upload_bytes, self._upload_refused, settings.max_robot_upload_bytes)
        #: The presenters and the models stored for links, shared by the tabs (Teach tab).
        self.classroom = Classroom(PresenterRegistry(token=settings.presenter_token),
                                   ModelStore(max_model_bytes=settings.max_upload_bytes),
                                   compute if compute is not None else LocalCompute(export_html))
        self.uploads.install(self.server._websock_server, self.server.gui)
        self.server.on_client_connect(self._connect)
        self.server.on_client_disconnect(self._disconnect)

    @property
    def port(self) -> int:
        return self.server.get_port()

    @property
    def sessions(self) -> int:
        """Open sessions (tabs with a Tab, and tabs whose Tab is being built)."""
        with self._lock:
            return len(self.tabs) + len(self._pending)

    def _connect(self, client: viser.ClientHandle) -> None:
        cid = client.client_id
        with self._lock:
            full = len(self.tabs) + len(self._pending) >= self.settings.max_sessions
            if full:
                self.refused += 1
            else:
                self._pending.add(cid)
        if full:
            client.gui.add_markdown(
                f"## Grasp Explorer\n**This server is full**: {self.settings.max_sessions} sessions are open, "
                "the most it serves at once. Close another tab, or try again in a minute (reload this page).")
            return
        self.uploads.install(client._websock_connection, client.gui, client_id=cid)
        tab = None
        try:
            query, origin = self._page_of(cid)
            tab = Tab(client, query=query, classroom=self.classroom, origin=origin)
        except Exception as exc:  # noqa: BLE001 - this tab shows the error; the server keeps serving
            client.gui.add_markdown(f"**The explorer could not start this session** "
                                    f"({md_text(f'{type(exc).__name__}: {exc}')}). Reload the page.")
        with self._lock:
            self._pending.discard(cid)
            if tab is not None and cid not in self._gone:
                self.tabs[cid] = tab
                tab = None
            self._gone.discard(cid)
        if tab is not None:  # the tab closed while it was being built
            tab.close()

    def _page_of(self, cid: int) -> tuple[str, str]:
        """The query of the page URL a tab was opened with (the relay passes it on, see
        :mod:`grasp_explorer.frontend.web`) and the page's origin, from its websocket's request."""
        connection = getattr(self.server._websock_server, "_live_connections", {}).get(cid)
        request = getattr(connection, "request", None)
        if request is None:
            return "", ""
        query = request.path.partition("?")[2][:MAX_QUERY_CHARS + 1]
        origin = request.headers.get(ORIGIN_HEADER) or request.headers.get("Origin") or ""
        return query, (origin if _ORIGIN.fullmatch(origin) else "")

    def _disconnect(self, client: viser.ClientHandle) -> None:
        cid = client.client_id
        with self._lock:
            tab = self.tabs.pop(cid, None)
            if tab is None and cid in self._pending:
                self._gone.add(cid)
        if tab is not None:
            tab.close()

    def _upload_refused(self, client_id: Optional[int], message: str) -> None:
        with self._lock:
            tab = self.tabs.get(client_id) if client_id is not None else None
        if tab is not None:
            tab.show_error(message, edit=False)

    def stop(self) -> None:
        self.server.stop()
        self.classroom.close()
