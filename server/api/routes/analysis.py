"""The quasi-static analyses: ``POST /api/decompose``, ``/api/command`` and ``/api/optimize``.

Each route hands its body to :func:`~grasp_explorer.api.admission.engine_response` with the
top-level function that computes its document (``*_json``: run in the server for a small
system, in a worker process under the deadline otherwise).
"""

import math

import numpy as np
from fastapi import APIRouter, Request
from fastapi.responses import Response

from ...engine import ModelError, System, command, project_active_force, respond
from ...engine.optimize import optimize
from ...engine.paper_basis import engine_coordinates
from ..admission import engine_response
from ..dependencies import decomposition
from ..openapi import preset_examples
from ..responses import check_numbers, document_json, responses
from ..schemas import CommandRequest, DecomposeRequest, DecompositionOut, OptimizeOut, OptimizeRequest, ResponseOut

router = APIRouter(prefix="/api", tags=["analysis"], default_response_class=Response)

#: How to ask for less work, in a 504's message.
ASK_SMALLER = "a smaller system (fewer contacts or joints)"
ASK_LESS_OPTIMIZATION = ("fewer facets (the default pyramid has 8), space 'E' instead of 'A', no 'compare', "
                         "or a smaller system")


def system_field(body) -> tuple:
    """The body field that names the system (where a problem of the whole system is reported)."""
    return next(((name,) for name in ("model", "matrices", "preset") if getattr(body, name, None) is not None), ())


def decompose_json(body: DecomposeRequest, system: System, max_bytes: int) -> bytes:
    """The Decomposition JSON, refused when over ``max_bytes`` (its matrices grow as t²)."""
    _, t, q = system.dims
    loc = system_field(body)
    what = f"the Decomposition of this system (t = {t} contact-force components, q = {q} joints)"

    def ask(size: int) -> str:
        fits = int(t * math.sqrt(max_bytes / size)) if size else t
        return (f"its matrices grow as t², so a system of at most about t = {fits} components, or POST "
                "/api/command, whose answer holds vectors only")

    # K is t x t and A, E, P together at least t x 2(t - d), whatever the ranks turn out to be.
    check_numbers(t * (3 * t + q + 1), max_bytes, loc, what, ask(t * (3 * t + q + 1) * 16))
    dec = decomposition(body, system)
    return document_json(dec.to_dict(extras=body.extras), max_bytes=max_bytes, loc=loc, what=what, ask=ask)


def command_json(body: CommandRequest, system: System, max_bytes: int) -> bytes:
    """The Response JSON of a command (``y``, ``active_force`` or ``dq``)."""
    dec = decomposition(body, system)
    chosen = [name for name in ("y", "active_force", "dq") if getattr(body, name) is not None]
    if len(chosen) > 1:
        raise ModelError.single((), f"give one of 'y', 'active_force' or 'dq', not {' and '.join(chosen)}")
    if body.dq is not None and body.z is not None:
        raise ModelError.single(("z",), "'z' goes with 'y' or 'active_force', not with 'dq'")
    # In the paper's basis: a 422 naming 'basis' without a usable paper basis.
    y, z = engine_coordinates(dec, body.basis, body.y, body.z)
    if body.dq is not None:
        resp = respond(system, body.dq, wrench=body.wrench, decomposition=dec)
    elif body.active_force is not None:
        projection = project_active_force(dec, body.active_force)
        resp = command(system, dec, projection.y, z=z, wrench=body.wrench)
        resp.active_force_residual = projection.residual
        if projection.warning is not None:
            resp.warnings.append(projection.warning)
    else:
        y = y if y is not None else np.zeros(dec.dims["e"])
        resp = command(system, dec, y, z=z, wrench=body.wrench)
    return document_json(resp.to_dict(), resp.t, resp.dq, resp.du, resp.tau, max_bytes=max_bytes,
                         loc=system_field(body), ask=ASK_SMALLER)


def optimize_json(body: OptimizeRequest, system: System, max_bytes: int) -> bytes:
    """The OptimizationResult JSON (with ``over_A`` when ``compare``)."""
    dec = decomposition(body, system)
    kwargs = dict(objective=body.objective, cone=body.cone, facets=body.facets, f_min=body.f_min,
                  f_max=body.f_max, z=body.z, wrench=body.wrench, solver=body.solver,
                  W=None if body.W is None else np.asarray(body.W, dtype=float))
    result = optimize(system, dec, space=body.space, **kwargs)
    if body.compare:
        result.over_A = optimize(system, dec, space="A", **kwargs)
    return document_json(result.to_dict(), result.t, result.y, max_bytes=max_bytes, loc=system_field(body),
                         ask=ASK_SMALLER)


@router.post("/decompose", responses=responses(DecompositionOut), openapi_extra=preset_examples())
async def post_decompose(body: DecomposeRequest, request: Request) -> Response:
    """The Decomposition JSON of a system (keys as in the README)."""
    return await engine_response(request, body, decompose_json, path="/api/decompose", ask=ASK_SMALLER)


@router.post("/command", responses=responses(ResponseOut), openapi_extra=preset_examples(y=None))
async def post_command(body: CommandRequest, request: Request) -> Response:
    """What a command does: from ``y`` (or an ``active_force``, projected onto R(E)) to Δq, Δu and t
    (eq. 26, 31); or, with ``dq``, the forward map (eq. 22-23)."""
    return await engine_response(request, body, command_json, path="/api/command", ask=ASK_SMALLER)


@router.post("/optimize", responses=responses(OptimizeOut), openapi_extra=preset_examples(objective="torque"))
async def post_optimize(body: OptimizeRequest, request: Request) -> Response:
    """The active internal force y that keeps every contact compressive and inside its friction cone at
    least cost (§6): objective, cone (pyramid with ``facets`` or exact), bounds, solver; with
    ``compare`` also the optimum over all of ker G and whether the joints can realise it."""
    return await engine_response(request, body, optimize_json, path="/api/optimize", ask=ASK_LESS_OPTIMIZATION)
