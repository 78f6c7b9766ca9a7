"""Servers for the tests: :class:`LiveServer` (an application under uvicorn in a thread of this process,
on a loopback port) and :func:`free_port`.  The suite's one live-server fixture, ``app_server`` in
conftest.py, serves one :class:`LiveServer` per test module."""

from __future__ import annotations

import socket
import threading
import time
from typing import Any

from .waits import wait_s


def free_port(host: str = "127.0.0.1") -> int:
    """A TCP port free on ``host`` now (the socket is closed again: another program may take it)."""
    with socket.socket() as s:
        s.bind((host, 0))
        return s.getsockname()[1]


class LiveServer:
    """``app`` served by uvicorn on a loopback port (``port``: 0, a free one), in a thread; ``lifespan``
    "on" runs the application's start-up and shutdown; ``config``: further ``uvicorn.Config`` arguments.
    A context manager: started (``server.started``, within ``wait_s(20)``) on entry, stopped on exit."""

    def __init__(self, app: Any, *, lifespan: str = "off", port: int = 0, **config: Any) -> None:
        import uvicorn

        self.app = app
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self.sock.bind(("127.0.0.1", port))
        self.port = self.sock.getsockname()[1]
        self.url = f"http://127.0.0.1:{self.port}"
        self.server = uvicorn.Server(uvicorn.Config(app, log_level="warning", lifespan=lifespan, **config))
        self.thread = threading.Thread(target=self.server.run, kwargs={"sockets": [self.sock]}, daemon=True)

    def __enter__(self) -> "LiveServer":
        self.thread.start()
        deadline = time.monotonic() + wait_s(20)
        while not self.server.started:
            if time.monotonic() > deadline or not self.thread.is_alive():
                raise RuntimeError("the test server did not start")
            time.sleep(0.02)
        return self

    def __exit__(self, *exc: Any) -> None:
        self.server.should_exit = True
        self.thread.join(timeout=wait_s(10))
        self.sock.close()
