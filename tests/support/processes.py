"""``grasp-explorer serve`` in a subprocess (:class:`ServerProcess`), as a user starts it (uvicorn's
settings and the guarded h11 protocol only exist there), and the clients that talk to it: :func:`get`
and :func:`ws_open`, which never use a proxy whatever this machine's environment says."""

from __future__ import annotations

import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path
from typing import Optional

import httpx
from websockets.sync.client import connect as ws_connect

from .servers import free_port
from .viser_wire import SUBPROTOCOL
from .waits import wait_s

ROOT = Path(__file__).resolve().parents[2]
EXE = shutil.which("grasp-explorer", path=str(Path(sys.executable).parent))
NO_PROXY_ENV = ("http_proxy", "https_proxy", "all_proxy", "ws_proxy", "wss_proxy", "socks_proxy", "no_proxy")


class ServerProcess:
    """``grasp-explorer serve --port <free> FLAGS...`` in a subprocess (its own session, so that a
    stuck one can be killed with its children), stopped with SIGINT as a user's Ctrl-C."""

    def __init__(self, *flags: str, host: str = "127.0.0.1", env: Optional[dict] = None, log: Path,
                 viser_port: Optional[int] = None) -> None:
        self.host = host
        self.port = free_port("0.0.0.0" if host == "0.0.0.0" else host)
        self.viser_port = viser_port
        self.url = f"http://127.0.0.1:{self.port}" if host in ("0.0.0.0", "127.0.0.1") else f"http://{host}:{self.port}"
        argv = [EXE] if EXE else [sys.executable, "-m", "grasp_explorer.cli"]
        argv += ["serve", "--host", host, "--port", str(self.port), *flags]
        if viser_port is not None:
            argv += ["--viser-port", str(viser_port)]
        base = {k: v for k, v in os.environ.items() if k.lower() not in NO_PROXY_ENV and k != "GRASP_EXPLORER_TOKEN"}
        self.env = {**base, **(env or {})}
        self.log_path = log
        self.argv = argv
        self.proc: Optional[subprocess.Popen] = None

    def __enter__(self) -> "ServerProcess":
        with open(self.log_path, "wb") as out:
            self.proc = subprocess.Popen(self.argv, cwd=ROOT, env=self.env, stdout=out, stderr=subprocess.STDOUT,
                                         start_new_session=True)
        t0 = time.monotonic()
        while True:
            assert self.proc.poll() is None, f"the server exited ({self.proc.returncode}):\n{self.log()}"
            assert time.monotonic() - t0 < wait_s(90), f"the server did not answer in {wait_s(90):g} s:\n{self.log()}"
            try:
                if self.health() == 200 and "Uvicorn running" in self.log():
                    return self
            except httpx.HTTPError:
                pass
            time.sleep(0.2)

    def __exit__(self, *exc) -> None:
        self.stop()

    def stop(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(timeout=20)
            except subprocess.TimeoutExpired:
                os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait(timeout=10)

    def log(self) -> str:
        return self.log_path.read_text(encoding="utf-8", errors="replace")

    @property
    def token(self) -> str:
        found = re.search(r"\?token=([A-Za-z0-9_.~-]+)", self.log())
        assert found, self.log()
        return found.group(1)

    def health(self, timeout: float = 5) -> int:
        return get(self.url + "/api/health", timeout=timeout).status_code

    def ws_url(self, path: str = "/") -> str:
        return self.url.replace("http://", "ws://") + path


def get(url: str, **kw) -> httpx.Response:
    kw.setdefault("timeout", 10)
    with httpx.Client(trust_env=False) as c:
        return c.get(url, **kw)


def ws_open(url: str, *, host: Optional[str] = None, origin: Optional[str] = None,
            headers: Optional[dict] = None, via: Optional[tuple[str, int]] = None):
    """A websocket to ``url`` speaking viser's subprotocol (with ``host``: that Host header, over a
    socket to ``via`` or the URL's own address; with ``origin``: that Origin header)."""
    sock = None
    if host is not None:
        m = re.match(r"ws://([^/]+)(/.*)?$", url)
        target = via or (m.group(1).rsplit(":", 1)[0], int(m.group(1).rsplit(":", 1)[1]))
        sock = socket.create_connection(target, timeout=10)
        url = f"ws://{host}{m.group(2) or '/'}"
    return ws_connect(url, subprotocols=[SUBPROTOCOL], origin=origin, additional_headers=headers, sock=sock,
                      open_timeout=10, close_timeout=2, proxy=None, max_size=50 << 20, compression=None)


def no_asgi_errors(server: ServerProcess) -> None:
    log = server.log()
    assert "Exception in ASGI application" not in log and "Traceback" not in log, log[-6000:]




def run_cli(*args: str) -> subprocess.CompletedProcess:
    """``grasp-explorer ARGS`` (the installed script, else ``python -m grasp_explorer.cli``), its output captured."""
    cmd = [EXE, *args] if EXE else [sys.executable, "-m", "grasp_explorer.cli", *args]
    return subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, timeout=120)
