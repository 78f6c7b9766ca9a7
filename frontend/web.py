"""Serve the Viser client through the main HTTP port.

The Viser server listens on an internal loopback port; this module gives a
FastAPI application the explorer page at ``/`` (the prebuilt client from the
viser wheel) and a websocket at ``/`` that relays every frame to the internal
server, so a user opens one address and the REST API stays under ``/api``.

The relay counts its websockets against the explorer's limit from the moment they
open (:attr:`Explorer.connections <grasp_explorer.frontend.app.Explorer.connections>`;
past it, in all or for the client's address: HTTP 503), closes one whose browser has sent
nothing within the budget's ``first_message_timeout`` (close code 1008), shows Viser's
server the explorer's secret (the header
:data:`~grasp_explorer.frontend.app.RELAY_HEADER`: nothing else gets in there), and
never goes through a proxy: its connection is to this machine's loopback, whatever
``http_proxy``/``all_proxy`` say (``websockets`` honours them by default).

Links to a state (``/?preset=…&y=…``, :mod:`grasp_explorer.frontend.state`): Viser's client opens
its websocket at the page's address *without* the query (and from a web worker).  The page served
here has a small script (:data:`PAGE_SCRIPT`, before Viser's own) that adds the page's query to the
address Viser's client gives its websocket worker; the relay passes the query (at most
:data:`~grasp_explorer.frontend.state.MAX_QUERY_CHARS` characters) and the browser's ``Origin`` on
to Viser's server, where :class:`~grasp_explorer.frontend.app.Explorer` reads them from the
connection's request and gives them to the new tab.

The page carries a Content-Security-Policy (:func:`~grasp_explorer.frontend.viser_page.page_policy`):
only this server's scripts run, the page's inline ones (:data:`PAGE_SCRIPT`, Viser's loader and the
client it unpacks) allowed by their hashes.
"""

from __future__ import annotations

import asyncio
import inspect
from pathlib import Path
from typing import TYPE_CHECKING, Callable, Optional
from urllib.parse import quote

import websockets
import websockets.asyncio.client
from fastapi import FastAPI, WebSocket, WebSocketDisconnect
from fastapi.responses import FileResponse, HTMLResponse, PlainTextResponse
from starlette.websockets import WebSocketState

from grasp_explorer import csp

from .app import IDLE_CLOSE_CODE, ORIGIN_HEADER, RELAY_HEADER, idle_close_reason
from .state import MAX_QUERY_CHARS
from .viser_page import CLIENT_BUILD, page_policy

if TYPE_CHECKING:
    from .app import ConnectionBudget, Explorer

MAX_FRAME = 50 * 1024 * 1024

_connect = websockets.asyncio.client.connect
#: No proxy for the relay's loopback connection (websockets >= 15 uses the environment's proxy by
#: default; older versions never used one and have no ``proxy`` argument).
NO_PROXY = {"proxy": None} if "proxy" in inspect.signature(_connect.__init__).parameters else {}
#: What the relay may not be stopped by: a browser that has already gone (uvicorn raises
#: ClientDisconnected, an OSError; Starlette turns it into WebSocketDisconnect, or RuntimeError once
#: it has seen the socket closed; anyio-based servers raise ClosedResourceError, also an OSError here
#: or a subclass of Exception).
GONE = (WebSocketDisconnect, RuntimeError, OSError, websockets.ConnectionClosed)
try:  # pragma: no cover - anyio is Starlette's dependency
    from anyio import BrokenResourceError, ClosedResourceError

    GONE = GONE + (ClosedResourceError, BrokenResourceError)
except ImportError:  # pragma: no cover
    pass


#: Run before Viser's client: the page's query (captured at load, before Viser rewrites the address)
#: goes on the websocket address the client posts to its websocket worker ("set_server").
PAGE_SCRIPT = """<script>
(function () {
  var search = window.location.search;
  window.__graspExplorerSearch = search;
  if (!search || search.length < 2 || typeof Worker === "undefined") return;
  var post = Worker.prototype.postMessage;
  Worker.prototype.postMessage = function (data) {
    if (data && data.type === "set_server" && typeof data.server === "string" && data.server.indexOf("?") < 0) {
      var server = data.server.replace(/\\/+$/, "") + "/" + search;
      arguments[0] = Object.assign({}, data, {server: server});
    }
    return post.apply(this, arguments);
  };
})();
</script>
"""


def explorer_html(index_html: str) -> str:
    """Viser's page with :data:`PAGE_SCRIPT` before its first script (RuntimeError if it has none)."""
    at = index_html.find("<script")
    if at < 0:
        raise RuntimeError("viser's index.html has no script: the explorer cannot add its own (viser changed?)")
    return index_html[:at] + PAGE_SCRIPT + index_html[at:]


def mount_explorer(app: FastAPI, explorer: "Explorer") -> None:
    """Add ``GET /`` (the explorer page), its static files and the ``/`` websocket relay to ``app``."""
    index_html = explorer_html((CLIENT_BUILD / "index.html").read_text(encoding="utf-8"))
    headers = {csp.HEADER: page_policy(index_html), "X-Content-Type-Options": "nosniff"}
    assets = {p.relative_to(CLIENT_BUILD).as_posix(): p for p in CLIENT_BUILD.rglob("*")
              if p.is_file() and p.name != "index.html"}
    relay = Relay(f"ws://127.0.0.1:{explorer.port}", {RELAY_HEADER: explorer.relay_secret}, explorer.connections)

    @app.get("/", include_in_schema=False, response_class=HTMLResponse)
    def explorer_page() -> HTMLResponse:
        return HTMLResponse(index_html, headers=headers)

    for rel, path in assets.items():  # a fixed list: no request path reaches the filesystem
        app.add_api_route(f"/{rel}", _file_route(path), include_in_schema=False, methods=["GET"])

    @app.websocket("/")
    async def relay_socket(ws: WebSocket) -> None:
        await relay.serve(ws)


class Relay:
    """The ``/`` websocket: each browser's connection relayed to Viser's server at ``upstream_url``,
    showing it ``proof`` (the explorer's secret), counted against ``budget`` (the explorer's
    connections) from the moment it opens."""

    def __init__(self, upstream_url: str, proof: dict[str, str], budget: "ConnectionBudget") -> None:
        self.upstream_url, self.proof, self.budget = upstream_url, proof, budget

    async def serve(self, ws: WebSocket) -> None:
        """One browser's websocket: refused without Viser's subprotocol (1002) or past the budget (503),
        else relayed until either side closes; its place in the budget is freed once."""
        protocols = [p.strip() for p in ws.headers.get("sec-websocket-protocol", "").split(",") if p.strip()]
        chosen = next((p for p in protocols if p.startswith("viser-v")), None)
        if chosen is None:
            await _quietly(ws.close(code=1002))
            return
        address = ws.client.host if ws.client is not None else None
        refused = self.budget.admit(address)
        if refused is not None:
            await _refuse(ws, 503, refused, {"Retry-After": "30"})
            return
        released = False

        def release(idle: bool = False) -> None:
            nonlocal released
            if not released:
                released = True
                self.budget.release(address, idle=idle)

        try:
            await self._relay(ws, chosen, release)
        finally:
            release()

    async def _open(self, ws: WebSocket, chosen: str):
        """The connection to Viser's server for ``ws`` (its query and ``Origin`` passed on), ``ws``
        accepted; None (``ws`` closed, 1011, or gone) if either fails."""
        # (A longer query is refused by the tab, with a message; anything a URI may not hold is quoted,
        # so that no query stops the relay's own connection.)
        query = quote(ws.url.query[:MAX_QUERY_CHARS + 1], safe="=&%+,.-_~:;!*'()/?@$")
        url = f"{self.upstream_url}/?{query}" if query else self.upstream_url
        headers = dict(self.proof)
        origin = ws.headers.get("origin", "")
        if origin and len(origin) <= 300:
            headers[ORIGIN_HEADER] = origin
        try:
            upstream = await _connect(url, subprotocols=[chosen], max_size=MAX_FRAME, compression=None,
                                      open_timeout=10, additional_headers=headers, **NO_PROXY)
        except (OSError, asyncio.TimeoutError, websockets.WebSocketException):
            await _quietly(ws.close(code=1011))
            return None
        try:
            await ws.accept(subprotocol=upstream.subprotocol or chosen)
        except GONE:  # the browser left while the relay connected
            await upstream.close()
            return None
        return upstream

    async def _relay(self, ws: WebSocket, chosen: str, release: Callable[[bool], None]) -> None:
        """Relay ``ws`` to Viser's server.  A browser that has sent nothing within the budget's
        ``first_message_timeout`` is closed (1008), its place freed first (``release(True)``)."""
        upstream = await self._open(ws, chosen)
        if upstream is None:
            return
        timeout = self.budget.first_message_timeout
        to_viser = asyncio.create_task(_browser_to_viser(ws, upstream, timeout))
        tasks = [to_viser, asyncio.create_task(_viser_to_browser(ws, upstream))]
        idle = False
        try:
            await asyncio.wait(tasks, return_when=asyncio.FIRST_COMPLETED)
        finally:
            idle = to_viser.done() and not to_viser.cancelled() and to_viser.exception() is None and to_viser.result()
            if idle:  # its place is free from now on, however long closing it takes
                release(True)
            for task in tasks:
                task.cancel()
            await asyncio.gather(*tasks, return_exceptions=True)  # a gone browser or Viser: nothing to report
            await _quietly(upstream.close())
            await _close_browser(ws, upstream, idle, timeout)


async def _browser_to_viser(ws: WebSocket, upstream, timeout: Optional[float]) -> bool:
    """Pass the browser's messages on to Viser's server until the browser leaves; True (idle) if its first
    message (Viser's client: its camera report) did not come within ``timeout`` seconds."""
    if timeout is not None:
        try:
            msg = await asyncio.wait_for(ws.receive(), timeout)
        except asyncio.TimeoutError:
            return True
    else:
        msg = await ws.receive()
    while True:
        if msg["type"] == "websocket.disconnect":
            return False
        data = msg.get("bytes")
        await upstream.send(data if data is not None else msg.get("text", ""))
        msg = await ws.receive()


async def _viser_to_browser(ws: WebSocket, upstream) -> None:
    """Pass Viser's messages on to the browser until Viser's server closes."""
    async for data in upstream:
        if isinstance(data, bytes):
            await ws.send_bytes(data)
        else:
            await ws.send_text(data)


async def _close_browser(ws: WebSocket, upstream, idle: bool, timeout: Optional[float]) -> None:
    """Close the browser's websocket if it is still open: an ``idle`` one with IDLE_CLOSE_CODE, another
    with Viser's close code (when a server may send it)."""
    if ws.client_state == WebSocketState.CONNECTED and ws.application_state == WebSocketState.CONNECTED:
        if idle:
            await _quietly(ws.close(code=IDLE_CLOSE_CODE, reason=idle_close_reason(timeout)))
        else:
            code = upstream.close_code
            await _quietly(ws.close(code=code if code in _SENDABLE else 1000))


#: Close codes a server may send on (1005, 1006 and 1015 only describe a close, they are not sent).
_SENDABLE = frozenset(range(1000, 1004)) | frozenset(range(1007, 1015)) | frozenset(range(3000, 5000))


async def _quietly(awaitable) -> None:
    """Await a send or close to a browser (or Viser) that may already have gone."""
    try:
        await awaitable
    except GONE:
        pass


async def _refuse(ws: WebSocket, status: int, message: str, headers: dict[str, str]) -> None:
    """Refuse a websocket before its handshake: an HTTP status where the server can send one."""
    if "websocket.http.response" in ws.scope.get("extensions", {}):
        await _quietly(ws.send_denial_response(PlainTextResponse(message, status_code=status, headers=headers)))
    else:  # pragma: no cover - a server without the denial-response extension: a refused handshake
        await _quietly(ws.close(code=1013))


def _file_route(path: Path):
    def serve_file() -> FileResponse:
        return FileResponse(path)
    return serve_file
