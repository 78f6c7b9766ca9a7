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


# ---------------------------------------------------------------------------- controls' style
# (The slider block: kept apart from presentation mode's style, frontend/panels/teach.py.)
#: The style of every tab's controls: sliders large enough to hit and read (Viser draws a 7 px thumb
#: on a 3.7 px track with 8.9 px grey end labels).  Sizes are in rem (presentation mode's larger text
#: scales them too) with a floor in px; ``!important`` because Viser sets these sizes inline.
CONTROLS_STYLE_ID = "grasp-explorer-controls"
CONTROLS_CSS = """
.mantine-Slider-root { padding-top: 0.55rem !important; padding-bottom: 1.25rem !important; }
.mantine-Slider-track { height: max(6px, 0.4rem) !important; }
.mantine-Slider-track::before { border-radius: 999px !important; }
.mantine-Slider-bar { border-radius: 999px !important; }
.mantine-Slider-thumb { width: max(18px, 1.2rem) !important; height: max(18px, 1.2rem) !important;
  border-radius: 50% !important; border: 2px solid var(--mantine-color-body) !important;
  box-shadow: 0 0 0 1px var(--mantine-color-dimmed) !important; cursor: grab !important; }
.mantine-Slider-markLabel { font-size: max(12px, 0.82rem) !important; color: var(--mantine-color-text) !important;
  margin-top: 0.3rem !important; }
.mantine-Slider-root ~ .mantine-NumberInput-root { width: 4.2rem !important; }
"""

_CONTROLS_JS = """
(function(id, css){
  var old = document.getElementById(id);
  if (old) old.remove();
  var style = document.createElement("style");
  style.id = id;
  style.textContent = css;
  document.head.appendChild(style);
})(%s, %s);
"""


def style_controls(client: Any) -> bool:
    """Give ``client``'s page :data:`CONTROLS_CSS` (a ``<style>`` element, as the page's CSP allows:
    server/csp.py); False for a client that cannot run scripts (tests' fakes)."""
    import json

    return run_js(client, _CONTROLS_JS % (json.dumps(CONTROLS_STYLE_ID), json.dumps(CONTROLS_CSS)))
