"""``POST /api/validate``: every problem of a model, reported (a 200), not raised."""

from typing import Annotated, Any

from fastapi import APIRouter, Body, Depends

from ...engine import Limits, ModelError, PhysicsError, decompose
from ..dependencies import app_limits, load_under
from ..errors import ERROR_RESPONSES
from ..openapi import preset_examples
from ..schemas import ValidationOut

router = APIRouter(prefix="/api", tags=["models"])


@router.post("/validate", response_model=ValidationOut, responses={413: ERROR_RESPONSES[413]},
             openapi_extra=preset_examples())
def post_validate(body: Annotated[dict[str, Any], Body()],
                  limits: Annotated[Limits, Depends(app_limits)]) -> dict:
    """Check a model (``{"model": …}``, ``{"matrices": …, "load": …}`` or a bare model) and list every
    problem found with its field path; ``valid`` is true when it can be decomposed."""
    if "model" in body:
        candidate, prefix = body["model"], ("model",)
        extra = sorted(set(body) - {"model"})
    else:
        candidate, prefix, extra = body, (), []
    errors = [{"loc": [k], "msg": "unexpected field next to 'model'", "type": "extra_forbidden"} for k in extra]
    try:  # the problems are the answer here, so they are caught and listed
        dec = decompose(load_under(candidate, limits, prefix))
    except ModelError as err:
        return {"valid": False, "errors": errors + err.problems(), "warnings": []}
    except PhysicsError as err:
        return {"valid": False, "errors": errors + [err.problem(prefix)], "warnings": []}
    return {"valid": not errors, "errors": errors, "warnings": dec.warnings, "dims": dec.dims}
