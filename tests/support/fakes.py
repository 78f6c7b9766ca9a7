"""Stand-ins for what the explorer is given by Viser, for tests without a browser, and what a tab's
scene draws (:func:`drawn`, :func:`same_drawing`)."""

from __future__ import annotations

from contextlib import contextmanager

import numpy as np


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


def drawn(tab) -> dict:
    """What ``tab``'s scene draws: each contact's position and the points of each arrow family shown."""
    with tab.lock:
        out = {n: np.array(h.position, float) for n, h in tab.scene.contact_handles.items()}
        for family, h in tab.scene.forces.arrow_nodes.items():
            if h is not None and h.visible:
                out[family] = np.array(h.points, float)
    return out


def same_drawing(a: dict, b: dict, scale: float) -> bool:
    """The same nodes at the same places, to a millionth of the scene's size (float32 points)."""
    return a.keys() == b.keys() and all(np.allclose(a[k], b[k], rtol=0.0, atol=1e-6 * scale) for k in a)
