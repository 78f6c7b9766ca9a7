"""The composition root: the one process that serves the REST API (and, later, the explorer).

The API and the frontend never import each other; this module puts them side by side.
"""

from __future__ import annotations

from fastapi import FastAPI

from .api import ApiSettings, create_app


def build_app(settings: ApiSettings = ApiSettings()) -> FastAPI:
    """The ASGI application ``grasp-explorer serve`` runs."""
    return create_app(settings)


def serve(host: str = "127.0.0.1", port: int = 8000, settings: ApiSettings = ApiSettings()) -> None:
    """Run the server until interrupted (uvicorn, one process)."""
    import uvicorn

    app = build_app(settings)
    default = next((p for p in app.state.presets.summaries if p.default), None)
    shown = "0.0.0.0 (all interfaces)" if host == "0.0.0.0" else host
    print(f"Grasp Explorer on http://{host if host != '0.0.0.0' else '127.0.0.1'}:{port}/  "
          f"(listening on {shown}; API under /api, docs at /docs)", flush=True)
    if default is not None:
        d = default.dims
        print(f"default model: {default.id} — {default.name} (t={d.t} q={d.q} h={d.h} e={d.e} p={d.p}); "
              f"GET /api/models/{default.id}", flush=True)
    uvicorn.run(app, host=host, port=port, log_level="info")
