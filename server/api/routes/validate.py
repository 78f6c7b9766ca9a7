"""``POST /api/validate``: every problem of a model, reported (a 200), not raised."""

from typing import Annotated, Any

from fastapi import APIRouter, Body, Request

from ...engine import Limits, ModelError, PhysicsError, decompose
from ..admission import bounds_of, model_size, run_bounded
from ..dependencies import load_under
from ..errors import ERROR_RESPONSES
from ..openapi import preset_examples
from ..responses import BOUNDED_RESPONSES
from ..schemas import ValidationOut
from .analysis import ASK_SMALLER

router = APIRouter(prefix="/api", tags=["models"])


def validation(candidate: Any, prefix: tuple, extra: list[str], limits: Limits) -> dict:
    """The validation document of a model (a top-level function of plain data: it may run in a worker)."""
    errors = [{"loc": [k], "msg": "unexpected field next to 'model'", "type": "extra_forbidden"} for k in extra]
    try:  # the problems are the answer here, so they are caught and listed
        dec = decompose(load_under(candidate, limits, prefix))
    except ModelError as err:
        return {"valid": False, "errors": errors + err.problems(), "warnings": []}
    except PhysicsError as err:
        return {"valid": False, "errors": errors + [err.problem(prefix)], "warnings": []}
    return {"valid": not errors, "errors": errors, "warnings": dec.warnings, "dims": dec.dims}


@router.post("/validate", response_model=ValidationOut, responses={413: ERROR_RESPONSES[413], **BOUNDED_RESPONSES},
             openapi_extra=preset_examples())
async def post_validate(body: Annotated[dict[str, Any], Body()], request: Request) -> dict:
    """Check a model (``{"model": …}``, ``{"matrices": …, "load": …}`` or a bare model) and list every
    problem found with its field path; ``valid`` is true when it can be decomposed."""
    if "model" in body:
        candidate, prefix = body["model"], ("model",)
        extra = sorted(set(body) - {"model"})
    else:
        candidate, prefix, extra = body, (), []
    t, _ = model_size(candidate)
    return await run_bounded(request, t, validation, candidate, prefix, extra, bounds_of(request).settings.limits,
                             ask=ASK_SMALLER)
