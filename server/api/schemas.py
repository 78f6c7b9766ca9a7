"""Request and response bodies of the REST API (they appear in the OpenAPI schema at ``/docs``).

Responses mirror the engine's ``to_dict()`` documents exactly; the models here
only describe them for clients and for schema-based testing.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal, Optional

from pydantic import BaseModel, ConfigDict, Field

from ..engine.model import MAX_MAGNITUDE, Load, Matrices, Model

Number = Annotated[float, Field(ge=-MAX_MAGNITUDE, le=MAX_MAGNITUDE, allow_inf_nan=False)]
Vector = Annotated[list[Number], Field(max_length=2000)]
PresetId = Annotated[str, Field(pattern=r"^[A-Za-z0-9_]{1,64}$")]


class _Body(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)


class SystemSpec(_Body):
    """Which system: exactly one of ``model`` (a model file), ``matrices`` (with an
    optional ``load``) or ``preset`` (an id from ``GET /api/models``)."""

    model: Optional[Model] = Field(default=None, description="A model in the version 1 format.")
    matrices: Optional[Matrices] = Field(default=None, description="Raw G, J and K (or Cs, Cq).")
    load: Optional[Load] = Field(default=None, description="The load, with 'matrices'.")
    preset: Optional[PresetId] = Field(default=None, description="The id of a preset model.")
    rtol: Optional[Annotated[float, Field(ge=1e-15, le=1e-3)]] = Field(
        default=None, description="Relative tolerance of rank decisions (default 1e-9).")


class DecomposeRequest(SystemSpec):
    extras: bool = Field(default=False, description="Add ranks, null spaces and basis anchors ('extras').")


class CommandRequest(SystemSpec):
    """Exactly one of ``y``, ``active_force`` or ``dq``."""

    y: Optional[Vector] = Field(default=None, description="Active internal force coordinates in E (e entries).")
    active_force: Optional[Vector] = Field(
        default=None, description="A desired internal force (t entries): projected onto R(E), the residual reported.")
    dq: Optional[Vector] = Field(default=None, description="A joint set-point change (q entries): the forward map.")
    z: Optional[Vector] = Field(default=None, description="Preload coordinates in P (p entries).")
    wrench: Optional[Vector] = Field(default=None, description="External wrench (default: the model's load).")


class LayoutEntry(BaseModel):
    contact: str
    component: str
    kind: str


class Dims(BaseModel):
    t: int
    q: int
    h: int
    e: int
    p: int


class Properties(BaseModel):
    defective: bool
    indeterminate: bool
    redundant: bool
    graspable: bool
    hyperstatic: bool


class Extras(BaseModel):
    d: int
    rank_G: int
    rank_J: int
    rtol: float
    ker_GT: list[list[float]]
    ker_JT: list[list[float]]
    ker_J: list[list[float]]
    residual: list[float]
    E_anchors: list[str]
    P_anchors: list[str]


class DecompositionOut(BaseModel):
    """The Decomposition JSON (matrices as lists of rows, bases with basis vectors as columns)."""

    dims: Dims
    layout: list[LayoutEntry]
    G: list[list[float]]
    J: list[list[float]]
    K: list[list[float]]
    GKR: list[list[float]]
    A: list[list[float]]
    E: list[list[float]]
    P: list[list[float]]
    t_p: list[float]
    properties: Properties
    warnings: list[str]
    extras: Optional[Extras] = None


class ResponseOut(BaseModel):
    """The Response JSON: what a command does."""

    t: list[float]
    dq: list[float]
    du: list[float]
    tau: list[float]
    dq_actual: Optional[list[float]]
    dt: list[float]
    y: list[float]
    z: list[float]
    wrench: list[float]
    layout: list[LayoutEntry]
    warnings: list[str]
    active_force_residual: Optional[list[float]] = Field(
        default=None, description="With 'active_force': its part outside R(E), which no joint command produces.")


class ProblemOut(BaseModel):
    loc: list[Any]
    msg: str
    type: str


class ValidationOut(BaseModel):
    valid: bool
    errors: list[ProblemOut]
    warnings: list[str]
    dims: Optional[Dims] = None


class PresetSummary(BaseModel):
    id: str
    name: str
    source: Optional[str]
    summary: str
    dims: Dims
    default: bool


class Health(BaseModel):
    status: str
    version: str
    presets: int


class OptimizeRequest(SystemSpec):
    """The §6 optimisation of the active internal force (see the README)."""

    objective: Literal["torque", "min_squeeze", "max_margin"] = "torque"
    cone: Literal["pyramid", "exact"] = Field(default="pyramid", description="linearised pyramid or exact cone")
    facets: Annotated[int, Field(ge=3, le=64)] = 8
    f_min: Annotated[float, Field(ge=0, le=MAX_MAGNITUDE, allow_inf_nan=False)] = 0.0
    f_max: Optional[Annotated[float, Field(gt=0, le=MAX_MAGNITUDE, allow_inf_nan=False)]] = None
    z: Optional[Vector] = None
    wrench: Optional[Vector] = None
    W: Optional[Annotated[list[Vector], Field(max_length=200)]] = Field(
        default=None, description="Weight of V = tau^T W tau (q x q, positive definite; default identity).")
    solver: Optional[Literal["daqp", "quadprog", "clarabel"]] = None
    space: Literal["E", "A"] = Field(default="E", description="optimise over E (active) or all of ker G (A)")
    compare: bool = Field(default=False, description="Also optimise over ker G and report it as 'over_A'.")


class ConstraintOut(BaseModel):
    contact: str
    constraint: str
    slack: Optional[float] = None
    violation: Optional[float] = None


class ContactMarginOut(BaseModel):
    contact: str
    model: str
    normal_force: float
    tangential_force: float
    torsion: float
    margin: float
    inside: bool


class QualityOut(BaseModel):
    sigma_min_G: float
    isotropy_G: float
    ferrari_canny_epsilon: float
    ferrari_canny_note: str
    friction_margin: Optional[float] = None


class OptimizeOut(BaseModel):
    y: list[float]
    t: list[float]
    tau: list[float]
    dq: list[float]
    du: list[float]
    feasible: bool
    cost: float
    objective: str
    cone: str
    facets: int
    space: str
    solver: str
    solve_time: float
    active: list[ConstraintOut]
    violated: list[ConstraintOut]
    contacts: list[ContactMarginOut]
    quality: QualityOut
    warnings: list[str]
    x: Optional[list[float]] = None
    realisable: Optional[bool] = None
    outside_E: Optional[list[float]] = None
    over_A: Optional["OptimizeOut"] = None


class DynamicsRequest(SystemSpec):
    """The linearised dynamics (Prattichizzo & Bicchi 1996) of a system; parameters from the model's
    ``dynamics`` field."""


class SimulateRequest(SystemSpec):
    """A step response of the closed loop from rest: a set-point step ``dq`` (or the ``dq`` that realises
    the active force ``y``) and/or a wrench step."""

    dq: Optional[Vector] = None
    y: Optional[Vector] = None
    wrench_step: Optional[Vector] = None
    horizon: Annotated[float, Field(gt=0, le=1e4, allow_inf_nan=False)] = 5.0
    samples: Annotated[int, Field(ge=2, le=5000)] = 500


class DynamicsOut(BaseModel):
    eigenvalues_open: list[list[float]]
    eigenvalues_closed: list[list[float]]
    open_loop_marginal: bool
    closed_loop_asymptotically_stable: bool
    lemma_1: dict[str, bool]
    Gamma: list[list[float]]
    Gamma_r: list[list[float]]
    Gamma_qc: list[list[float]]
    Gamma_uc: list[list[float]]
    F_hr: list[list[float]]
    U_r: list[list[float]]
    C: list[list[float]]
    checks: dict[str, Any]


class SimulateOut(BaseModel):
    time: list[float]
    dq: list[list[float]]
    du: list[list[float]]
    t: list[list[float]]
    final: dict[str, list[float]]
    dq_ref: list[float]
