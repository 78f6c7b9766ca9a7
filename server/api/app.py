"""The engine over HTTP: a FastAPI application under ``/api`` (:func:`create_app`).

Layering: :mod:`grasp_explorer.api` imports the engine (:mod:`grasp_explorer.engine`)
and nothing of the frontend; the process that serves both composes them
(:mod:`grasp_explorer.main`).  The pieces:

* :mod:`.routes`: the routes, one ``APIRouter`` per group (the export route's exporter is given by
  the composition root);
* :mod:`.dependencies`: the presets and the System a request names;
* :mod:`.errors`: one exception handler per error type, and their documentation;
* :mod:`.schemas`: the request bodies, and the response models derived from the
  engine's result classes; :mod:`.responses`: how a route sends a document;
* :mod:`.openapi`: the presets as request examples; :mod:`.limits`: the body size limit;
* :mod:`.admission`: where a request's engine work runs (in this process for a small system, in
  :mod:`.workers`' processes under a deadline otherwise) and how many large ones run at once;
* :mod:`.settings`: :class:`ApiSettings`.

The worker processes start with the first large request and stop when the application shuts
down (its lifespan), or at the latest when the process exits; an application that never
gets a large request starts none.
"""

from __future__ import annotations

import weakref

from fastapi import FastAPI

from .admission import BOUND_HANDLERS, Bounds, HeavyGate
from .dependencies import Presets
from .errors import EXCEPTION_HANDLERS
from .limits import BodySizeLimit
from .openapi import add_preset_examples
from .routes import ROUTERS
from .routes.robots import ROBOT_UPLOAD_PATH
from .settings import ApiSettings, __version__

__all__ = ["ApiSettings", "create_app"]


def create_app(settings: ApiSettings = ApiSettings()) -> FastAPI:
    """The REST API as an ASGI application (mount it, or serve it with uvicorn)."""
    presets = Presets(settings.models_dir, settings.limits)
    app = FastAPI(
        title="Grasp Explorer API",
        docs_url=None, redoc_url=None,  # served offline below (add_offline_docs)
        version=__version__,
        description=(
            "Force decomposition in whole-limb manipulation (Bicchi 1993; Prattichizzo & Bicchi 1996): "
            "t = -G_K^R w + E y + P z. Models in the version 1 format (see the README). Errors: 422 "
            "with a list of problems naming their fields, or a plain message for physically impossible "
            f"systems; 413 for bodies over {settings.max_body_bytes} bytes; 422 for responses that would be "
            f"over {settings.max_response_bytes} bytes. Large systems are computed in worker processes: "
            f"at most {settings.max_heavy} at once (429 with Retry-After beyond), each stopped after "
            f"{settings.deadline_seconds:g} s (504)."
        ),
        exception_handlers={**EXCEPTION_HANDLERS, **BOUND_HANDLERS},
    )
    bounds = Bounds(settings, presets)
    app.add_middleware(HeavyGate, bounds=bounds)  # inside the body size limit, which bounds what it reads
    app.add_middleware(BodySizeLimit, max_bytes=settings.max_body_bytes,
                       larger={ROBOT_UPLOAD_PATH: max(settings.max_body_bytes, settings.max_robot_upload_bytes)})
    if settings.cors_origins:
        from fastapi.middleware.cors import CORSMiddleware

        app.add_middleware(CORSMiddleware, allow_origins=list(settings.cors_origins), allow_methods=["GET", "POST"],
                           allow_headers=["content-type", "authorization"])  # a bearer token beyond loopback
    app.state.settings = settings
    app.state.presets = presets
    app.state.bounds = bounds
    app.router.on_shutdown.append(bounds.pool.close)
    weakref.finalize(app, bounds.pool.close)  # an application dropped without a shutdown (lifespan off)
    for router in ROUTERS:
        app.include_router(router)
    add_preset_examples(app, presets)
    add_offline_docs(app)
    return app


#: Where /docs and /redoc load Swagger UI's and ReDoc's scripts and styles from.
DOCS_STATIC = "/static-offline-docs"


def add_offline_docs(app: FastAPI) -> None:
    """``/docs`` (Swagger UI) and ``/redoc`` with their files served from the installed
    ``fastapi-offline`` package (under :data:`DOCS_STATIC`), not from a CDN: they work without
    internet.  Each page carries a Content-Security-Policy (:func:`grasp_explorer.csp.docs_policy`:
    this server's scripts, Swagger UI's inline start-up script by its hash).  The routes capture
    strings only, not ``app`` (an application dropped without a shutdown is collected, and its workers
    with it)."""
    from pathlib import Path

    import fastapi_offline
    from fastapi.openapi.docs import get_redoc_html, get_swagger_ui_html
    from fastapi.staticfiles import StaticFiles
    from starlette.responses import HTMLResponse

    from .. import csp

    static = Path(fastapi_offline.__file__).resolve().parent / "static"
    app.mount(DOCS_STATIC, StaticFiles(directory=static), name="static-offline-docs")
    title, openapi_url = app.title, app.openapi_url or "/openapi.json"

    pages = {  # the same HTML for every request: built once, with its policy
        "swagger": get_swagger_ui_html(openapi_url=openapi_url, title=f"{title} - Swagger UI",
                                       swagger_js_url=f"{DOCS_STATIC}/swagger-ui-bundle.js",
                                       swagger_css_url=f"{DOCS_STATIC}/swagger-ui.css",
                                       swagger_favicon_url=f"{DOCS_STATIC}/favicon.png").body.decode("utf-8"),
        "redoc": get_redoc_html(openapi_url=openapi_url, title=f"{title} - ReDoc",
                                redoc_js_url=f"{DOCS_STATIC}/redoc.standalone.js",
                                redoc_favicon_url=f"{DOCS_STATIC}/favicon.png",
                                with_google_fonts=False).body.decode("utf-8"),
    }
    headers = {name: {csp.HEADER: csp.docs_policy(csp.script_hashes(body))} for name, body in pages.items()}

    async def swagger_ui() -> HTMLResponse:
        return HTMLResponse(pages["swagger"], headers=headers["swagger"])

    async def redoc() -> HTMLResponse:
        return HTMLResponse(pages["redoc"], headers=headers["redoc"])

    app.add_api_route("/docs", swagger_ui, methods=["GET"], include_in_schema=False)
    app.add_api_route("/redoc", redoc, methods=["GET"], include_in_schema=False)
