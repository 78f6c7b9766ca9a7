"""Refuse request bodies over a size limit (413) before they reach the application."""

from __future__ import annotations

import json
from typing import Mapping, Optional

from starlette.exceptions import HTTPException
from starlette.types import ASGIApp, Message, Receive, Scope, Send


class BodySizeLimit:
    """ASGI middleware: a body over ``max_bytes`` gets ``413 Request Entity Too Large``.

    A body is counted as it arrives (declared ``Content-Length`` or chunked) and
    never buffered beyond ``max_bytes``.  Past the limit the rest of the body is
    read and discarded, up to ``drain_bytes``, so that a client still sending
    gets a clean 413 instead of a reset connection; beyond that the 413 is sent
    and the connection closed.  ``larger`` gives some paths a limit of their own (an upload of a
    robot's zip, ``POST /api/robots/inspect``).
    """

    def __init__(self, app: ASGIApp, max_bytes: int, drain_bytes: int = 16 << 20,
                 larger: Optional[Mapping[str, int]] = None) -> None:
        self.app = app
        self.max_bytes = max_bytes
        self.larger = dict(larger or {})
        self.drain_bytes = max(drain_bytes, max_bytes, *self.larger.values())

    def limit(self, scope: Scope) -> int:
        """The body limit of the request ``scope`` (by its path, under the application's root path)."""
        if not self.larger:
            return self.max_bytes
        path, root = scope.get("path", ""), scope.get("root_path", "")
        if root and path.startswith(root):
            path = path[len(root):]
        return self.larger.get(path, self.max_bytes)

    def _detail(self, limit: Optional[int] = None) -> str:
        return f"request body larger than {self.max_bytes if limit is None else limit} bytes"

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        limit = self.limit(scope)
        for name, value in scope.get("headers", ()):
            if name == b"content-length":
                try:
                    declared = int(value)
                except ValueError:
                    declared = -1
                if declared > limit:
                    if declared <= self.drain_bytes:
                        await self._drain(receive)
                    await self._refuse(send, limit)
                    return
        received = 0

        async def limited_receive() -> Message:
            nonlocal received
            message = await receive()
            if message["type"] == "http.request":
                received += len(message.get("body", b""))
                if received > limit:
                    if message.get("more_body", False):
                        await self._drain(receive, received)
                    # FastAPI re-raises HTTPExceptions met while reading the body.
                    raise HTTPException(status_code=413, detail=self._detail(limit))
            return message

        await self.app(scope, limited_receive, send)

    async def _drain(self, receive: Receive, received: int = 0) -> None:
        """Read and discard the rest of the body (at most ``drain_bytes`` in all)."""
        while received <= self.drain_bytes:
            message = await receive()
            if message["type"] != "http.request":
                return
            received += len(message.get("body", b""))
            if not message.get("more_body", False):
                return

    async def _refuse(self, send: Send, limit: Optional[int] = None) -> None:
        body = json.dumps({"detail": self._detail(limit)}).encode()
        await send({"type": "http.response.start", "status": 413,
                    "headers": [(b"content-type", b"application/json"), (b"content-length", str(len(body)).encode()),
                                (b"connection", b"close")]})
        await send({"type": "http.response.body", "body": body})
