"""The linearised dynamics (Prattichizzo & Bicchi 1996): ``POST /api/dynamics`` and ``/api/simulate``."""

from fastapi import APIRouter
from fastapi.responses import Response

from ...engine import ModelError, command
from ...engine.dynamics import dynamic_model, dynamics_analysis, step_response
from ..dependencies import Given
from ..openapi import preset_examples
from ..responses import document_response, responses
from ..schemas import DynamicsOut, DynamicsRequest, SimulateOut, SimulateRequest

router = APIRouter(prefix="/api", tags=["dynamics"], default_response_class=Response)


@router.post("/dynamics", responses=responses(DynamicsOut), openapi_extra=preset_examples())
def post_dynamics(given: Given[DynamicsRequest]) -> Response:
    """The linearised dynamics: eigenvalues of the open and closed loops, Lemma 1, the rigid-body
    motions Γ, Γ_r, Γ_qc, Γ_uc (eq. 4), F_hr (eq. 2), U_r (eq. 3) and Theorem 1's output matrix C."""
    analysis = dynamics_analysis(given.system)
    return document_response(analysis.to_dict(), analysis.reproducible.C, analysis.reproducible.F_hr)


@router.post("/simulate", responses=responses(SimulateOut), openapi_extra=preset_examples())
def post_simulate(given: Given[SimulateRequest]) -> Response:
    """Step response of the closed loop (exact discretisation), with limits on the horizon (1e4) and
    the number of samples (5000); the final values equal the quasi-static results."""
    body, system = given.body, given.system
    if body.y is not None and body.dq is not None:
        raise ModelError.single((), "give 'y' or 'dq', not both")
    dq = body.dq if body.y is None else command(system, given.decompose(), body.y).dq
    tr = step_response(dynamic_model(system), dq, body.wrench_step, body.horizon, body.samples)
    return document_response(tr.to_dict(), tr.t, tr.dq)
