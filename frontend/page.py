"""Messages to one browser tab that viser's client API does not offer: raw viser messages (such as
the camera's "Reset View" pose, :func:`grasp_explorer.frontend.scene.nodes.set_initial_camera`) and scripts run
in the page (:func:`run_js`: the clipboard, presentation mode, the Build tab's hover preview)."""

from __future__ import annotations

from typing import Any, Callable, Optional

from viser import _messages


def queue_of(client: Any) -> Optional[Callable[[Any], None]]:
    """The function that queues a viser message to ``client`` alone (None for a client without a
    connection, e.g. tests' fakes)."""
    return getattr(getattr(client, "_websock_connection", None), "queue_message", None)


def run_js(client: Any, source: str) -> bool:
    """Run ``source`` in the client's page (False: a client that cannot, e.g. tests' fakes)."""
    queue = queue_of(client)
    if queue is None:
        return False
    queue(_messages.RunJavascriptMessage(source=source))
    return True
