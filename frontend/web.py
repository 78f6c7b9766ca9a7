"""Serve the Viser client through the main HTTP port.

The Viser server listens on an internal loopback port; this module gives a
FastAPI application the explorer page at ``/`` (the prebuilt client from the
viser wheel) and a websocket at ``/`` that relays every frame to the internal
server, so a user opens one address and the REST API stays under ``/api``.
"""

from __future__ import annotations

import asyncio
from pathlib import Path

import viser
import websockets
from fastapi import FastAPI, WebSocket, WebSocketDisconnect
from fastapi.responses import FileResponse, HTMLResponse
from starlette.websockets import WebSocketState

CLIENT_BUILD = Path(viser.__file__).resolve().parent / "client" / "build"
MAX_FRAME = 50 * 1024 * 1024


def mount_explorer(app: FastAPI, viser_port: int) -> None:
    """Add ``GET /`` (the explorer page), its static files and the ``/`` websocket relay to ``app``."""
    index_html = (CLIENT_BUILD / "index.html").read_text(encoding="utf-8")
    assets = {p.relative_to(CLIENT_BUILD).as_posix(): p for p in CLIENT_BUILD.rglob("*")
              if p.is_file() and p.name != "index.html"}
    upstream_url = f"ws://127.0.0.1:{viser_port}"

    @app.get("/", include_in_schema=False, response_class=HTMLResponse)
    def explorer_page() -> HTMLResponse:
        return HTMLResponse(index_html)

    for rel, path in assets.items():  # a fixed list: no request path reaches the filesystem
        app.add_api_route(f"/{rel}", _file_route(path), include_in_schema=False, methods=["GET"])

    @app.websocket("/")
    async def relay(ws: WebSocket) -> None:
        protocols = [p.strip() for p in ws.headers.get("sec-websocket-protocol", "").split(",") if p.strip()]
        chosen = next((p for p in protocols if p.startswith("viser-v")), None)
        if chosen is None:
            await ws.close(code=1002)
            return
        try:
            upstream = await websockets.connect(upstream_url, subprotocols=[chosen], max_size=MAX_FRAME,
                                                compression=None, open_timeout=10)
        except (OSError, websockets.WebSocketException):
            await ws.close(code=1011)
            return
        await ws.accept(subprotocol=upstream.subprotocol or chosen)

        async def browser_to_viser() -> None:
            while True:
                msg = await ws.receive()
                if msg["type"] == "websocket.disconnect":
                    return
                data = msg.get("bytes")
                await upstream.send(data if data is not None else msg.get("text", ""))

        async def viser_to_browser() -> None:
            async for data in upstream:
                if isinstance(data, bytes):
                    await ws.send_bytes(data)
                else:
                    await ws.send_text(data)

        tasks = [asyncio.create_task(browser_to_viser()), asyncio.create_task(viser_to_browser())]
        try:
            await asyncio.wait(tasks, return_when=asyncio.FIRST_COMPLETED)
        except (WebSocketDisconnect, websockets.ConnectionClosed):
            pass
        finally:
            for task in tasks:
                task.cancel()
            await asyncio.gather(*tasks, return_exceptions=True)
            await upstream.close()
            if ws.client_state == WebSocketState.CONNECTED:
                await ws.close()


def _file_route(path: Path):
    def serve_file() -> FileResponse:
        return FileResponse(path)
    return serve_file
