"""The service and its preset models: ``GET /api/health``, ``/api/models``, ``/api/models/{model_id}``."""

from typing import Annotated

from fastapi import APIRouter, Depends, HTTPException
from fastapi.responses import JSONResponse

from ..dependencies import Presets, app_presets
from ..schemas import Health, PresetSummary
from ..settings import __version__

router = APIRouter(prefix="/api")

GivenPresets = Annotated[Presets, Depends(app_presets)]


@router.get("/health", response_model=Health, tags=["service"])
def health(presets: GivenPresets) -> dict:
    """Liveness: the service answers and has its presets."""
    return {"status": "ok", "version": __version__, "presets": len(presets.raw)}


@router.get("/models", response_model=list[PresetSummary], tags=["models"])
def list_models(presets: GivenPresets) -> list[PresetSummary]:
    """The preset models: id, name, source, a one-line summary and the dimensions."""
    return presets.summaries


@router.get("/models/{model_id}", tags=["models"],
            responses={200: {"description": "The model file (version 1 format)",
                             "content": {"application/json": {"schema": {"type": "object"}}}},
                       404: {"description": "No such preset", "content": {"application/json": {"schema": {
                           "type": "object", "properties": {"detail": {"type": "string"}}}}}}})
def get_model(model_id: str, presets: GivenPresets) -> JSONResponse:
    """One preset's model file. Only the ids listed by ``GET /api/models`` exist."""
    if model_id not in presets.raw:
        raise HTTPException(status_code=404, detail=f"no preset {model_id!r}")
    return JSONResponse(presets.raw[model_id])
