"""The Viser explorer: every browser tab gets its own session, scene and panel.

:class:`Explorer` owns the Viser server (on an internal loopback port; the web
process relays it, see :mod:`grasp_explorer.frontend.web`).  Each connecting tab gets a
:class:`~grasp_explorer.frontend.tab.Tab` (its session, the 3-D scene drawn in
``client.scene`` and the panel in ``client.gui``), up to ``max_sessions`` of them; the
next ones get a "server full" page.  Closing the tab drops all of it.
"""

from __future__ import annotations

import socket
import threading
from dataclasses import dataclass
from typing import Optional

import viser

from .tab import Tab
from .uploads import UploadGuard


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


def free_port() -> int:
    """A free TCP port on loopback (for Viser's internal server)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Explorer:
    """The Viser server and its tabs (at most ``settings.max_sessions`` at a time)."""

    def __init__(self, settings: ExplorerSettings = ExplorerSettings()) -> None:
        self.settings = settings
        self.server = viser.ViserServer(host=settings.host, port=settings.port or free_port(), verbose=False)
        self.server.gui.configure_theme(control_width="large", show_logo=False)
        self.tabs: dict[int, Tab] = {}
        self.refused = 0  # tabs turned away because the server was full
        self._pending: set[int] = set()  # connected, Tab still being built
        self._gone: set[int] = set()  # disconnected while their Tab was being built
        self._lock = threading.Lock()
        self.uploads = UploadGuard(settings.max_upload_bytes, self._upload_refused)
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
            tab = Tab(client)
        except Exception as exc:  # noqa: BLE001 - this tab shows the error; the server keeps serving
            client.gui.add_markdown(f"**The explorer could not start this session** ({type(exc).__name__}: {exc}). "
                                    "Reload the page.")
        with self._lock:
            self._pending.discard(cid)
            if tab is not None and cid not in self._gone:
                self.tabs[cid] = tab
                tab = None
            self._gone.discard(cid)
        if tab is not None:  # the tab closed while it was being built
            tab.close()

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
