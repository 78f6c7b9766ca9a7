"""The linearised dynamics (Prattichizzo & Bicchi 1996): ``POST /api/dynamics`` and ``/api/simulate``."""

from fastapi import APIRouter, Request
from fastapi.responses import Response

from ...engine import ModelError, System, command
from ...engine.dynamics import dynamic_model, dynamics_analysis, step_response
from ...engine.paper_basis import engine_coordinates
from ..admission import engine_response
from ..dependencies import decomposition
from ..openapi import preset_examples
from ..responses import TYPICAL_BYTES_PER_NUMBER, check_numbers, document_json, responses
from ..schemas import DynamicsOut, DynamicsRequest, SimulateOut, SimulateRequest
from .analysis import ASK_SMALLER, system_field

router = APIRouter(prefix="/api", tags=["dynamics"], default_response_class=Response)


def dynamics_json(body: DynamicsRequest, system: System, max_bytes: int) -> bytes:
    """The DynamicsAnalysis JSON."""
    analysis = dynamics_analysis(system)
    return document_json(analysis.to_dict(), analysis.reproducible.C, analysis.reproducible.F_hr,
                         max_bytes=max_bytes, loc=system_field(body), what="the dynamics analysis of this system",
                         ask=ASK_SMALLER)


def simulate_json(body: SimulateRequest, system: System, max_bytes: int) -> bytes:
    """The Transient JSON: ``samples`` x (1 + q + d + t) numbers, refused when over ``max_bytes`` (before
    computing when it cannot fit)."""
    if body.y is not None and body.dq is not None:
        raise ModelError.single((), "give 'y' or 'dq', not both")
    d, t, q = system.dims
    per_sample = 1 + q + d + t
    what = f"a step response of {body.samples} samples x {per_sample} numbers"

    def ask(size: int) -> str:
        fits = max(2, int(body.samples * max_bytes / size))
        return f"fewer samples (at most about {fits} fit for this system), or a smaller system"

    check_numbers(body.samples * per_sample, max_bytes, ("samples",), what,
                  ask(body.samples * per_sample * TYPICAL_BYTES_PER_NUMBER))
    dec = decomposition(body, system) if body.y is not None or body.basis == "paper" else None
    y, _ = engine_coordinates(dec, body.basis, body.y)  # a 422 naming 'basis' without a usable paper basis
    dq = body.dq if y is None else command(system, dec, y).dq
    tr = step_response(dynamic_model(system), dq, body.wrench_step, body.horizon, body.samples)
    return document_json(tr.to_dict(), tr.t, tr.dq, max_bytes=max_bytes, loc=("samples",), what=what, ask=ask)


@router.post("/dynamics", responses=responses(DynamicsOut), openapi_extra=preset_examples())
async def post_dynamics(body: DynamicsRequest, request: Request) -> Response:
    """The linearised dynamics: eigenvalues of the open and closed loops, Lemma 1, the rigid-body
    motions Γ, Γ_r, Γ_qc, Γ_uc (eq. 4), F_hr (eq. 2), U_r (eq. 3) and Theorem 1's output matrix C."""
    return await engine_response(request, body, dynamics_json, path="/api/dynamics", ask=ASK_SMALLER)


@router.post("/simulate", responses=responses(SimulateOut), openapi_extra=preset_examples())
async def post_simulate(body: SimulateRequest, request: Request) -> Response:
    """Step response of the closed loop (exact discretisation), with limits on the horizon (1e4) and
    the number of samples (5000) and on the response's size (samples x numbers per sample); the final
    values equal the quasi-static results."""
    return await engine_response(request, body, simulate_json, path="/api/simulate",
                                 ask="fewer samples, or a smaller system")
