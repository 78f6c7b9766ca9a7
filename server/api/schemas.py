"""Request and response bodies of the REST API (they appear in the OpenAPI schema at ``/docs``).

The requests are written here.  The analysis responses are the engine's result
documents (``to_dict()``), and their models are derived from the engine's result
classes (:func:`grasp_explorer.engine.documents.document_model`), so each key is
described once, where the engine defines it; the models only describe the documents
(for clients and for schema-based testing), the routes send the documents themselves.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal, Optional

from pydantic import AfterValidator, BaseModel, ConfigDict, Field

from ..engine.decomposition import Decomposition, Dims as _Dims, LayoutEntry as _LayoutEntry, Properties as _Properties
from ..engine.documents import document_model
from ..engine.dynamics import DynamicsAnalysis, Transient
from ..engine.model import MAX_MAGNITUDE, Load, Matrices, Model, rectangular
from ..engine.optimize import Constraint, ContactMargin, OptimizationResult, Quality
from ..engine.response import Response

# Every number of a body is finite and bounded, every vector a flat list of them and every matrix
# a list of rows of one length (Matrix in the engine's model), so no ragged, NaN or infinite input
# reaches numpy; the engine checks the dimensions against the system (a 422 naming the field).
Number = Annotated[float, Field(ge=-MAX_MAGNITUDE, le=MAX_MAGNITUDE, allow_inf_nan=False)]
Vector = Annotated[list[Number], Field(max_length=2000)]
PresetId = Annotated[str, Field(pattern=r"^[A-Za-z0-9_]{1,64}$")]


class _Body(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)


def exactly_one_of(**fields: str) -> dict[str, Any]:
    """A body's ``json_schema_extra`` saying that it gives exactly one of ``fields`` (each name with its
    JSON type): a ``oneOf`` with one branch per field, requiring it and not null (a field given as
    null counts as not given, as the routes read it).  The route checks it (a 422 naming the fields)."""
    return {"oneOf": [{"required": [name], "properties": {name: {"type": kind}}} for name, kind in fields.items()]}


class SystemSpec(_Body):
    """Which system: exactly one of ``model`` (a model file), ``matrices`` (with an
    optional ``load``) or ``preset`` (an id from ``GET /api/models``); the OpenAPI schema of every
    request deriving from it says so (a ``oneOf``)."""

    model_config = ConfigDict(json_schema_extra=exactly_one_of(model="object", matrices="object", preset="string"))

    model: Optional[Model] = Field(default=None, description="A model in the version 1 format.")
    matrices: Optional[Matrices] = Field(default=None, description="Raw G, J and K (or Cs, Cq).")
    load: Optional[Load] = Field(default=None, description="The load, with 'matrices'.")
    preset: Optional[PresetId] = Field(default=None, description="The id of a preset model.")
    rtol: Optional[Annotated[float, Field(ge=1e-15, le=1e-3)]] = Field(
        default=None, description="Relative tolerance of rank decisions (default 1e-9).")


class DecomposeRequest(SystemSpec):
    extras: bool = Field(default=False, description="Add ranks, null spaces and basis anchors ('extras').")


#: The basis of ``y`` and ``z`` in a request.
Basis = Literal["engine", "paper"]
BASIS_DESCRIPTION = ("The basis of y and z: 'engine' (the decomposition's E and P) or 'paper' (the columns of "
                     "the model's paper_basis, as the paper prints them: E y = E_paper y_paper); 'paper' is a 422 "
                     "naming 'basis' when the model has no paper basis that spans E (for z: P).")


class CommandRequest(SystemSpec):
    """Exactly one of ``y``, ``active_force`` or ``dq``."""

    y: Optional[Vector] = Field(default=None, description="Active internal force coordinates in E (e entries).")
    active_force: Optional[Vector] = Field(
        default=None, description="A desired internal force (t entries): projected onto R(E), the residual reported.")
    dq: Optional[Vector] = Field(default=None, description="A joint set-point change (q entries): the forward map.")
    z: Optional[Vector] = Field(default=None, description="Preload coordinates in P (p entries).")
    wrench: Optional[Vector] = Field(default=None, description="External wrench (default: the model's load).")
    basis: Basis = Field(default="engine", description=BASIS_DESCRIPTION)


class OptimizeRequest(SystemSpec):
    """The §6 optimisation of the active internal force (see the README)."""

    objective: Literal["torque", "min_squeeze", "max_margin"] = "torque"
    cone: Literal["pyramid", "exact"] = Field(default="pyramid", description="linearised pyramid or exact cone")
    facets: Annotated[int, Field(ge=3, le=64)] = 8
    f_min: Annotated[float, Field(ge=0, le=MAX_MAGNITUDE, allow_inf_nan=False)] = 0.0
    f_max: Optional[Annotated[float, Field(gt=0, le=MAX_MAGNITUDE, allow_inf_nan=False)]] = None
    z: Optional[Vector] = None
    wrench: Optional[Vector] = None
    W: Optional[Annotated[list[Vector], Field(max_length=200), AfterValidator(rectangular)]] = Field(
        default=None, description="Weight of V = tau^T W tau (q x q, positive definite; default identity).")
    solver: Optional[Literal["daqp", "quadprog", "clarabel"]] = None
    space: Literal["E", "A"] = Field(default="E", description="optimise over E (active) or all of ker G (A)")
    compare: bool = Field(default=False, description="Also optimise over ker G and report it as 'over_A'.")


class DynamicsRequest(SystemSpec):
    """The linearised dynamics (Prattichizzo & Bicchi 1996) of a system; parameters from the model's
    ``dynamics`` field."""


class SimulateRequest(SystemSpec):
    """A step response of the closed loop from rest: a set-point step ``dq`` (or the ``dq`` that realises
    the active force ``y``) and/or a wrench step."""

    dq: Optional[Vector] = None
    y: Optional[Vector] = None
    basis: Basis = Field(default="engine", description=BASIS_DESCRIPTION)
    wrench_step: Optional[Vector] = None
    horizon: Annotated[float, Field(gt=0, le=1e4, allow_inf_nan=False)] = 5.0
    samples: Annotated[int, Field(ge=2, le=5000)] = 500


# -- Responses derived from the engine's result classes (nested models first, to name them). --

LayoutEntry = document_model(_LayoutEntry)
Dims = document_model(_Dims)
Properties = document_model(_Properties)
DecompositionOut = document_model(Decomposition, "DecompositionOut", "The Decomposition JSON (matrices as lists "
                                  "of rows, bases with basis vectors as columns).")
ResponseOut = document_model(Response, "ResponseOut", "The Response JSON: what a command does.")
ConstraintOut = document_model(Constraint, "ConstraintOut")
ContactMarginOut = document_model(ContactMargin, "ContactMarginOut")
QualityOut = document_model(Quality, "QualityOut")
OptimizeOut = document_model(OptimizationResult, "OptimizeOut")
DynamicsOut = document_model(DynamicsAnalysis, "DynamicsOut")
SimulateOut = document_model(Transient, "SimulateOut")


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


# -- The robots (README "Robots"): GET /api/robots, POST /api/robots/pose and /api/robots/inspect. --

class RobotPoseRequest(_Body):
    """A model with a ``robot`` section (README "Robots")."""

    model: Model = Field(description="A model in the version 1 format, with a 'robot' section.")


class RobotMimicOut(BaseModel):
    joint: str
    multiplier: float
    offset: float


class RobotJointOut(BaseModel):
    name: str
    type: str
    parent: str
    child: str
    axis: list[float]
    #: [lower, upper] (either may be null) for a moving joint with limits; null without.
    limits: Optional[list[Optional[float]]] = None
    mimic: Optional[RobotMimicOut] = None


class RobotLinkOut(BaseModel):
    name: str
    parent_joint: Optional[str]
    visual: bool


class RobotSummaryOut(BaseModel):
    """A URDF's tree: its root, links, joints (with limits) and the joints a model actuates by default."""

    name: str
    root: str
    links: list[RobotLinkOut]
    joints: list[RobotJointOut]
    actuated: list[str]


class ShippedRobotOut(RobotSummaryOut):
    """A robot in ``models/robots``: ``urdf`` is the path a model's ``robot.urdf`` names."""

    urdf: str
    license: Optional[str]


class RobotMeshOut(BaseModel):
    filename: str
    triangles: int


class InspectedRobotOut(RobotSummaryOut):
    """An uploaded robot: its tree, the URDF's path in the zip and the meshes read."""

    urdf_name: str
    meshes: list[RobotMeshOut]
    triangles: int


class RobotSectionOut(BaseModel):
    """A model's ``robot`` section for the uploaded robot (every actuated joint at 0 clipped to its limits)."""

    urdf_xml: str
    configuration: dict[str, float]
    stiffness: dict[str, Any]


class RobotInspectOut(BaseModel):
    summary: InspectedRobotOut
    robot: RobotSectionOut
    warnings: list[str]


class LinkFrameOut(BaseModel):
    position: list[float]
    wxyz: list[float]
    body: str


class PosedContactOut(BaseModel):
    name: str
    link: str
    body: str
    position: list[float]
    normal: list[float]


class RobotPoseOut(BaseModel):
    """The posed robot: each URDF link's world frame, each contact in the world, ``joints`` the actuated
    URDF joints in the order of J's columns (a floating base's six first)."""

    robot: str
    units: dict[str, str]
    links: dict[str, LinkFrameOut]
    contacts: list[PosedContactOut]
    joints: list[str]
    held: list[str]
    warnings: list[str]
