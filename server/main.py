"""The composition root: the one process that serves the REST API and the explorer.

The API (:mod:`server.api`) and the explorer (:mod:`frontend`) never import each
other; this module creates both and puts them behind one HTTP port: the
explorer page and its websocket at ``/``, the API under ``/api``.
"""

from __future__ import annotations

from fastapi import FastAPI
from fastapi.responses import RedirectResponse

from .api import ApiSettings, create_app


def build_app(settings: ApiSettings = ApiSettings(), explorer: bool = True) -> FastAPI:
    """The ASGI application ``grasp-explorer serve`` runs (``explorer=False``: the API alone)."""
    app = create_app(settings)
    if explorer:
        from frontend.explorer import Explorer
        from frontend.web import mount_explorer

        exp = Explorer()
        mount_explorer(app, exp.port)
        app.state.explorer = exp
        app.router.on_shutdown.append(exp.stop)
    else:
        @app.get("/", include_in_schema=False)
        def index() -> RedirectResponse:
            return RedirectResponse("/docs")
    return app


def serve(host: str = "127.0.0.1", port: int = 8000, settings: ApiSettings = ApiSettings()) -> None:
    """Run the server until interrupted (uvicorn, one process)."""
    import uvicorn

    app = build_app(settings)
    default = next((p for p in app.state.presets.summaries if p.default), None)
    shown = "all interfaces (0.0.0.0)" if host == "0.0.0.0" else host
    local = "127.0.0.1" if host == "0.0.0.0" else host
    print(f"Grasp Explorer: open http://{local}:{port}/  (listening on {shown}; API under /api, docs at /docs)",
          flush=True)
    if default is not None:
        d = default.dims
        print(f"default model: {default.id} — {default.name} (t={d.t} q={d.q} h={d.h} e={d.e} p={d.p})", flush=True)
    uvicorn.run(app, host=host, port=port, log_level="info")
