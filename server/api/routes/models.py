"""The service and its preset models: ``GET /api/health``, ``/api/models``, ``/api/models/{model_id}``.

All ``async`` and free of thread-pool dependencies: they answer from the event loop, whatever the
engine is doing."""

from fastapi import APIRouter, HTTPException, Request
from fastapi.responses import JSONResponse

from ..dependencies import app_presets
from ..schemas import Health, PresetSummary
from ..settings import __version__

router = APIRouter(prefix="/api")


@router.get("/health", response_model=Health, tags=["service"])
async def health(request: Request) -> dict:
    """Liveness: the service answers and has its presets.  On the event loop, with no dependency run in
    the thread pool: it never waits behind engine work."""
    return {"status": "ok", "version": __version__, "presets": len(app_presets(request).raw)}


@router.get("/models", response_model=list[PresetSummary], tags=["models"])
async def list_models(request: Request) -> list[PresetSummary]:
    """The preset models: id, name, source, a one-line summary and the dimensions."""
    return app_presets(request).summaries


#: A 404 echoes at most this many characters of an unknown id (an id may be as long as a URL).
ID_ECHO = 64


@router.get("/models/{model_id}", tags=["models"],
            responses={200: {"description": "The model file (version 1 format)",
                             "content": {"application/json": {"schema": {"type": "object"}}}},
                       404: {"description": "No such preset", "content": {"application/json": {"schema": {
                           "type": "object", "properties": {"detail": {"type": "string"}}}}}}})
async def get_model(model_id: str, request: Request) -> JSONResponse:
    """One preset's model file. Only the ids listed by ``GET /api/models`` exist."""
    presets = app_presets(request)
    if model_id not in presets.raw:
        shown = model_id if len(model_id) <= ID_ECHO else model_id[:ID_ECHO] + "…"
        raise HTTPException(status_code=404, detail=f"no preset {shown!r} (GET /api/models lists them)")
    return JSONResponse(presets.raw[model_id])
