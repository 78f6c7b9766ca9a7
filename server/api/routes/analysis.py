"""The quasi-static analyses: ``POST /api/decompose``, ``/api/command`` and ``/api/optimize``."""

import numpy as np
from fastapi import APIRouter
from fastapi.responses import Response

from ...engine import ModelError, command, project_active_force, respond
from ...engine.optimize import optimize
from ..dependencies import Given
from ..openapi import preset_examples
from ..responses import document_response, responses
from ..schemas import CommandRequest, DecomposeRequest, DecompositionOut, OptimizeOut, OptimizeRequest, ResponseOut

router = APIRouter(prefix="/api", tags=["analysis"], default_response_class=Response)


@router.post("/decompose", responses=responses(DecompositionOut), openapi_extra=preset_examples())
def post_decompose(given: Given[DecomposeRequest]) -> Response:
    """The Decomposition JSON of a system (keys as in the README)."""
    dec = given.decompose()
    return document_response(dec.to_dict(extras=given.body.extras))  # decompose() checked it is finite


@router.post("/command", responses=responses(ResponseOut), openapi_extra=preset_examples(y=None))
def post_command(given: Given[CommandRequest]) -> Response:
    """What a command does: from ``y`` (or an ``active_force``, projected onto R(E)) to Δq, Δu and t
    (eq. 26, 31); or, with ``dq``, the forward map (eq. 22-23)."""
    body, system = given.body, given.system
    dec = given.decompose()
    chosen = [name for name in ("y", "active_force", "dq") if getattr(body, name) is not None]
    if len(chosen) > 1:
        raise ModelError.single((), f"give one of 'y', 'active_force' or 'dq', not {' and '.join(chosen)}")
    if body.dq is not None:
        if body.z is not None:
            raise ModelError.single(("z",), "'z' goes with 'y' or 'active_force', not with 'dq'")
        resp = respond(system, body.dq, wrench=body.wrench, decomposition=dec)
    elif body.active_force is not None:
        projection = project_active_force(dec, body.active_force)
        resp = command(system, dec, projection.y, z=body.z, wrench=body.wrench)
        resp.active_force_residual = projection.residual
        if projection.warning is not None:
            resp.warnings.append(projection.warning)
    else:
        y = body.y if body.y is not None else np.zeros(dec.dims["e"])
        resp = command(system, dec, y, z=body.z, wrench=body.wrench)
    return document_response(resp.to_dict(), resp.t, resp.dq, resp.du, resp.tau)


@router.post("/optimize", responses=responses(OptimizeOut), openapi_extra=preset_examples(objective="torque"))
def post_optimize(given: Given[OptimizeRequest]) -> Response:
    """The active internal force y that keeps every contact compressive and inside its friction cone at
    least cost (§6): objective, cone (pyramid with ``facets`` or exact), bounds, solver; with
    ``compare`` also the optimum over all of ker G and whether the joints can realise it."""
    body, system = given.body, given.system
    dec = given.decompose()
    kwargs = dict(objective=body.objective, cone=body.cone, facets=body.facets, f_min=body.f_min,
                  f_max=body.f_max, z=body.z, wrench=body.wrench, solver=body.solver,
                  W=None if body.W is None else np.asarray(body.W, dtype=float))
    result = optimize(system, dec, space=body.space, **kwargs)
    if body.compare:
        result.over_A = optimize(system, dec, space="A", **kwargs)
    return document_response(result.to_dict(), result.t, result.y)
