"""The composition root: the one process that serves the REST API and the explorer.

The API (:mod:`grasp_explorer.api`) and the explorer (:mod:`grasp_explorer.frontend`)
both import the engine and never each other; this module, above both, creates
them from the command's flags (:class:`ServeOptions`) and puts them behind one
HTTP port: the
explorer page and its websocket at ``/``, the API under ``/api`` (plus
``GET /api/sessions``, the explorer's session count, added here because only
this module knows both).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import TYPE_CHECKING, Optional

from fastapi import FastAPI
from fastapi.responses import RedirectResponse
from pydantic import BaseModel

from .api import ApiSettings, create_app
from .engine import Limits

if TYPE_CHECKING:  # the explorer (and viser) are imported only when the explorer is served
    from .frontend.app import ExplorerSettings

#: Largest websocket frame a browser may send through the relay (uploads arrive in parts smaller
#: than this; a model file is limited by the explorer's max_upload_bytes).
MAX_WS_FRAME = 4 << 20


class Sessions(BaseModel):
    """The explorer's sessions: one per open browser tab."""

    open: int
    max: int
    refused: int
    #: Animation frames drawn and skipped (over the frame budget) since the server started.
    frames_drawn: int
    frames_skipped: int


def build_app(settings: ApiSettings = ApiSettings(), explorer: bool = True,
              explorer_settings: Optional["ExplorerSettings"] = None) -> FastAPI:
    """The ASGI application ``grasp-explorer serve`` runs (``explorer=False``: the API alone)."""
    app = create_app(settings)
    if explorer:
        from .frontend.animation import FRAME_BUDGET
        from .frontend.app import Explorer, ExplorerSettings
        from .frontend.web import mount_explorer

        exp = Explorer(explorer_settings or ExplorerSettings())
        mount_explorer(app, exp.port)
        app.state.explorer = exp
        app.router.on_shutdown.append(exp.stop)

        @app.get("/api/sessions", response_model=Sessions, tags=["service"])
        def sessions() -> Sessions:
            """How many explorer sessions (browser tabs) are open, the most served at once, and how many
            tabs were turned away because the server was full."""
            return Sessions(open=exp.sessions, max=exp.settings.max_sessions, refused=exp.refused,
                            frames_drawn=FRAME_BUDGET.drawn, frames_skipped=FRAME_BUDGET.skipped)
    else:
        @app.get("/", include_in_schema=False)
        def index() -> RedirectResponse:
            return RedirectResponse("/docs")
    return app


@dataclass(frozen=True)
class ServeOptions:
    """What ``grasp-explorer serve`` takes from its flags (see ``grasp-explorer serve --help``)."""

    host: str = "127.0.0.1"
    port: int = 8000
    max_body_bytes: int = 1 << 20
    max_contacts: int = 200
    max_joints: int = 200
    cors_origins: tuple[str, ...] = ()
    #: Also serve Viser's own page and websocket on this port of ``host`` (None: a private loopback port).
    viser_port: Optional[int] = None
    max_sessions: int = 64
    max_upload_bytes: int = 1 << 20

    def api_settings(self) -> ApiSettings:
        return ApiSettings(max_body_bytes=self.max_body_bytes, cors_origins=self.cors_origins,
                           limits=Limits(max_contacts=self.max_contacts, max_joints=self.max_joints))

    def explorer_settings(self) -> "ExplorerSettings":
        from .frontend.app import ExplorerSettings

        return ExplorerSettings(host=self.host if self.viser_port is not None else "127.0.0.1",
                                port=self.viser_port, max_sessions=self.max_sessions,
                                max_upload_bytes=self.max_upload_bytes)


def serve(options: ServeOptions = ServeOptions()) -> None:
    """Run the server until interrupted (uvicorn, one process)."""
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # effective only if numpy is not loaded yet
    import uvicorn

    host, port = options.host, options.port
    app = build_app(options.api_settings(), explorer_settings=options.explorer_settings())
    default = next((p for p in app.state.presets.summaries if p.default), None)
    shown = "all interfaces (0.0.0.0)" if host == "0.0.0.0" else host
    local = "127.0.0.1" if host == "0.0.0.0" else host
    print(f"Grasp Explorer: open http://{local}:{port}/  (listening on {shown}; API under /api, docs at /docs)",
          flush=True)
    if host == "0.0.0.0":
        print("  reachable from the network: anyone who can reach this machine can open the explorer", flush=True)
    exp = app.state.explorer
    if exp.settings.port is not None:
        print(f"  Viser's own server: http://{local}:{exp.port}/ (the same explorer, directly)", flush=True)
    if default is not None:
        d = default.dims
        print(f"default model: {default.id} — {default.name} (t={d.t} q={d.q} h={d.h} e={d.e} p={d.p})", flush=True)
    uvicorn.run(app, host=host, port=port, log_level="info", ws_max_size=MAX_WS_FRAME)
