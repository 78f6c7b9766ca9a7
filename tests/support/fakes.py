"""Stand-ins for what the explorer is given by Viser, for tests without a browser."""

from __future__ import annotations

from contextlib import contextmanager


class FakeClient:
    """What a Tab uses of a ``viser.ClientHandle``, on a server's own scene and gui."""

    def __init__(self, server) -> None:
        self._server = server
        self.scene, self.gui = server.scene, server.gui
        self.camera = type("FakeCamera", (), {})()
        self.client_id = 1

    def atomic(self):
        return self._server.atomic()

    def send_file_download(self, *args, **kwargs) -> None:
        pass


@contextmanager
def offline_tab():
    """A Tab on a Viser server of its own that no browser connects to (a :class:`FakeClient`)."""
    import viser

    from grasp_explorer.frontend.app import free_port
    from grasp_explorer.frontend.tab import Tab

    server = viser.ViserServer(host="127.0.0.1", port=free_port(), verbose=False)
    tab = Tab(FakeClient(server))
    try:
        yield tab
    finally:
        tab.close()
        server.stop()
