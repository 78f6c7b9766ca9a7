"""Stand-ins for what the explorer is given by Viser, for tests without a browser."""

from __future__ import annotations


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
