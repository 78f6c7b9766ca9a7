"""The public model format (JSON, version 1), validated with pydantic.

A model file describes a manipulation system either by its geometry (links,
joints, contacts, an object) or by raw matrices (``G``, ``J`` and ``K`` or
``Cs``/``Cq``).  This module checks the *shape* of a model (types, lengths,
finite numbers, positivity); :mod:`grasp_explorer.engine.system` checks its meaning
(link names, the joint tree, the stiffness) and builds the matrices.

Conventions (see README "Model files"):

* normals point *into* the object; contact forces are those exerted *on* the
  object by the links, so a compressive force has a positive normal component;
* moments and object displacements are about the base-frame origin;
* ``C_q = diag(1/stiffness)``; ``C_s`` is diagonal from the per-contact
  ``compliance`` unless ``structural_compliance`` (a full ``t x t`` matrix in
  the ordering of ``t``) is given.
"""

from __future__ import annotations

from typing import Annotated, Literal, Optional, Union

from pydantic import AfterValidator, BaseModel, ConfigDict, Discriminator, Field, StringConstraints, Tag, model_validator
from pydantic_core import PydanticCustomError

from .contacts import ContactModelName

#: Bounds on every number of a model: beyond them products of coordinates,
#: stiffnesses and compliances could overflow double precision.
MAX_MAGNITUDE = 1e12
MIN_POSITIVE = 1e-12

Finite = Annotated[float, Field(ge=-MAX_MAGNITUDE, le=MAX_MAGNITUDE, allow_inf_nan=False)]
Positive = Annotated[float, Field(ge=MIN_POSITIVE, le=MAX_MAGNITUDE, allow_inf_nan=False)]
NonNegative = Annotated[float, Field(ge=0, le=MAX_MAGNITUDE, allow_inf_nan=False)]
Vec3 = Annotated[list[Finite], Field(min_length=3, max_length=3)]
Name = Annotated[str, StringConstraints(min_length=1, max_length=64, strip_whitespace=True)]
Row = Annotated[list[Finite], Field(max_length=2000)]


def rectangular(rows: list) -> list:
    """A matrix's rows must all have the same length (a ragged list of rows is no matrix)."""
    for i, row in enumerate(rows):
        if len(row) != len(rows[0]):
            raise PydanticCustomError(
                "matrix_shape", "rows of different lengths ({first} and {other}: rows 0 and {row})",
                {"first": len(rows[0]), "other": len(row), "row": i})
    return rows


#: A matrix as a list of rows of equal length (finite numbers; the engine checks the dimensions).
Matrix = Annotated[list[Row], Field(max_length=2000), AfterValidator(rectangular)]


def _matrix_or_diagonal(value) -> str:
    return "matrix" if isinstance(value, list) and value and isinstance(value[0], list) else "diagonal"


#: A square matrix (a list of rows) or its diagonal (a list of numbers), told apart by the first entry.
MatrixOrDiagonal = Annotated[Union[Annotated[Matrix, Tag("matrix")], Annotated[Row, Tag("diagonal")]],
                             Discriminator(_matrix_or_diagonal)]



class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)


class Units(_Strict):
    length: Name = "mm"
    force: Name = "N"


class Link(_Strict):
    name: Name
    #: ``None``: inferred (fixed unless some joint has the link as its child).
    fixed: Optional[bool] = None


class JointMimic(_Strict):
    """A joint coupled to another (URDF ``<mimic>``): it moves by ``multiplier`` times the other's motion
    and has no servo of its own, so it is no column of J (its motion is added to the other's column)."""

    joint: Name
    multiplier: Finite = 1.0


class Joint(_Strict):
    name: Name
    type: Literal["revolute", "prismatic"] = "revolute"
    axis: Vec3
    #: A point on the joint axis (irrelevant for a prismatic joint).
    origin: Vec3 = Field(default_factory=lambda: [0.0, 0.0, 0.0])
    parent: Name = "ground"
    child: Name
    #: Steady-state gain k_p of the joint's position servo (C_q = 1/k_p); required unless ``mimic``.
    stiffness: Optional[Positive] = None
    mimic: Optional[JointMimic] = None

    @model_validator(mode="after")
    def _servo(self) -> "Joint":
        if self.mimic is None and self.stiffness is None:
            raise PydanticCustomError("missing", "stiffness: required (the servo gain k_p; or give 'mimic')")
        if self.mimic is not None and self.stiffness is not None:
            raise PydanticCustomError("mimic_stiffness", "stiffness: a mimic joint has no servo of its own "
                                      "(its motion is set by '{joint}')", {"joint": self.mimic.joint})
        return self


class Compliance(_Strict):
    #: Compliance of each linear contact spring (length / force).
    force: Positive
    #: Compliance of each rotational contact spring (rad / (force * length));
    #: needed by soft-finger and complete-constraint contacts.
    torque: Optional[Positive] = None


class Contact(_Strict):
    name: Name
    link: Name
    position: Vec3
    #: Unit normal pointing into the object (normalised if not unit; zero is an error).
    normal: Vec3
    model: ContactModelName = "hard_finger"
    compliance: Optional[Compliance] = None
    friction: Optional[NonNegative] = None
    torsional_friction: Optional[NonNegative] = None


class Box(_Strict):
    type: Literal["box"]
    size: Annotated[list[Positive], Field(min_length=3, max_length=3)]


class Sphere(_Strict):
    type: Literal["sphere"]
    radius: Positive


class Cylinder(_Strict):
    type: Literal["cylinder"]
    radius: Positive
    height: Positive
    axis: Vec3 = Field(default_factory=lambda: [0.0, 0.0, 1.0])


class ConvexHull(_Strict):
    type: Literal["convex_hull"]
    #: Points in the base frame (``object.center`` is not added to them).
    points: Annotated[list[Vec3], Field(min_length=4, max_length=5000)]


class MeshFile(_Strict):
    type: Literal["mesh"]
    #: A file name in ``models/`` (no directories): .stl, .obj, .ply or .glb.
    file: Annotated[str, StringConstraints(pattern=r"^[A-Za-z0-9_][A-Za-z0-9_.-]{0,63}\.(stl|obj|ply|glb)$")]
    scale: Positive = 1.0


Shape = Annotated[Union[Box, Sphere, Cylinder, ConvexHull, MeshFile], Field(discriminator="type")]


class ObjectSpec(_Strict):
    shape: Optional[Shape] = None
    #: Where box, sphere, cylinder and mesh shapes are centred (base frame).
    center: Vec3 = Field(default_factory=lambda: [0.0, 0.0, 0.0])
    mass: Optional[Positive] = None
    inertia: Optional[Annotated[list[Vec3], Field(min_length=3, max_length=3)]] = None


class View(_Strict):
    """A camera for the explorer, in the model's length units: where it is, the point it looks at and
    which way is up on the screen (the explorer fits the distance to the model, keeping the direction)."""

    position: Vec3
    target: Vec3
    up: Vec3 = Field(default_factory=lambda: [0.0, 0.0, 1.0])

    @model_validator(mode="after")
    def _proper(self) -> "View":
        d = [p - t for p, t in zip(self.position, self.target)]
        dn = sum(v * v for v in d) ** 0.5
        un = sum(v * v for v in self.up) ** 0.5
        if dn <= MIN_POSITIVE:
            raise ValueError("view: position and target coincide")
        if un <= MIN_POSITIVE:
            raise ValueError("view: up is zero")
        cross = [d[1] * self.up[2] - d[2] * self.up[1], d[2] * self.up[0] - d[0] * self.up[2],
                 d[0] * self.up[1] - d[1] * self.up[0]]
        if sum(v * v for v in cross) ** 0.5 <= 1e-9 * dn * un:
            raise ValueError("view: up is along the viewing direction")
        return self


class DynamicsSpec(_Strict):
    """Parameters of the linearised dynamics (Prattichizzo & Bicchi 1996, §2); all optional.

    Defaults: joint inertia M_h = identity; object mass and inertia from ``object``
    (else 1 and identity); contact stiffness K = C_s^-1 (the structural part of the
    quasi-static K); contact damping B = ``damping_ratio`` x K (0.1); servo gains
    R_q = diag(joint stiffness) (so that the steady state is the quasi-static model)
    and R_qd = ``servo_damping`` (default 2 sqrt(R_q M_h), critical for a free joint).
    """

    joint_inertia: Optional[MatrixOrDiagonal] = None
    object_mass: Optional[Positive] = None
    object_inertia: Optional[Annotated[list[Vec3], Field(min_length=3, max_length=3)]] = None
    damping_ratio: Annotated[float, Field(ge=0, le=MAX_MAGNITUDE, allow_inf_nan=False)] = 0.1
    contact_damping: Optional[Matrix] = None
    servo_stiffness: Optional[Row] = None
    servo_damping: Optional[Row] = None


class Load(_Strict):
    #: External wrench on the object (force, then moment about the base origin).
    wrench: Annotated[list[Finite], Field(min_length=1, max_length=6)]


class LayoutEntry(_Strict):
    contact: Name
    component: Name


class Matrices(_Strict):
    """Raw matrices for researchers who bring their own kinematics."""

    G: Matrix
    J: Optional[Matrix] = None
    K: Optional[Matrix] = None
    Cs: Optional[Matrix] = None
    #: Either a q x q matrix or its diagonal as a list.
    Cq: Optional[MatrixOrDiagonal] = None
    layout: Optional[list[LayoutEntry]] = None


def _independent_columns(columns: list) -> list:
    """Printed basis columns must be a basis: see :func:`~grasp_explorer.engine.paper_basis.printed_columns_problem`."""
    from .paper_basis import printed_columns_problem

    problem = printed_columns_problem(columns)
    if problem is not None:
        raise PydanticCustomError("paper_basis", problem)
    return columns


#: Basis vectors as printed: a list of columns, each with t entries in the model's order of t.
PrintedColumns = Annotated[list[Row], Field(min_length=1, max_length=2000), AfterValidator(rectangular),
                           AfterValidator(_independent_columns)]


class PaperBasisSpec(_Strict):
    """The bases a paper prints for E (and P): columns of t entries each, in the model's order of t.

    The engine checks that they span its own E (and P) and then converts coordinates between the two
    (see :mod:`grasp_explorer.engine.paper_basis`); a printed basis that no longer spans (after an edit)
    is reported as unusable.
    """

    E: PrintedColumns
    P: Optional[PrintedColumns] = None
    #: Relative precision of the printed entries (the span check's tolerance, times their condition).
    precision: Annotated[float, Field(ge=1e-15, le=0.1, allow_inf_nan=False)] = 1e-8
    source: Optional[str] = Field(default=None, max_length=2000)


#: A URDF path relative to ``models/`` (the shipped robots): folders and a ``.urdf`` file name, no ``..``.
def _inside_models(path: str) -> str:
    if any(part in ("", ".", "..") for part in path.split("/")):
        raise PydanticCustomError("urdf_path", "a path inside models/ ('robots/<folder>/.../x.urdf'): no '.', '..' or "
                                  "empty parts")
    return path


UrdfPath = Annotated[str, StringConstraints(pattern=r"^[A-Za-z0-9_][A-Za-z0-9_./-]{0,254}\.urdf$"),
                     AfterValidator(_inside_models)]


class BaseStiffness(_Strict):
    translation: Positive
    rotation: Positive


class RobotBase(_Strict):
    """Where the URDF's root link is in the model's frame (``position`` in the model's length unit,
    ``wxyz`` a quaternion, normalised), and whether it is held (``floating: false``) or free (six
    virtual joints ``base_x, base_y, base_z, base_rx, base_ry, base_rz`` with the given stiffness)."""

    position: Vec3 = Field(default_factory=lambda: [0.0, 0.0, 0.0])
    wxyz: Annotated[list[Finite], Field(min_length=4, max_length=4)] = Field(default_factory=lambda: [1.0, 0.0, 0.0, 0.0])
    floating: bool = False
    #: A floating base's servo stiffness: force per length along x, y, z and moment per radian about them.
    stiffness: Optional[BaseStiffness] = None

    @model_validator(mode="after")
    def _proper(self) -> "RobotBase":
        if sum(v * v for v in self.wxyz) ** 0.5 <= MIN_POSITIVE:
            raise ValueError("robot.base.wxyz: a zero quaternion is no rotation")
        if self.floating and self.stiffness is None:
            raise ValueError("robot.base.stiffness: required for a floating base (translation and rotation)")
        return self


class RobotStiffness(_Strict):
    """Servo stiffness of the actuated joints (C_q = diag(1/k)): ``default`` for every one, ``joints``
    overriding it by URDF joint name.  Revolute: moment per radian; prismatic: force per length."""

    default: Positive
    joints: dict[Name, Positive] = Field(default_factory=dict, max_length=1000)


class Robot(_Strict):
    """A URDF robot as the model's links and joints (README "Robots").

    ``urdf`` names a file relative to ``models/`` (``robots/<folder>/.../x.urdf``); ``urdf_xml`` holds an
    uploaded URDF's text instead (its meshes are not part of the model).  ``configuration`` gives joint
    values (rad, or metres for prismatic joints, as in the URDF) by URDF joint name (0 if absent).
    The actuated joints are ``actuated`` (default: every revolute, continuous or prismatic joint that is
    not a mimic joint), minus ``fixed``; every other moving joint is held rigid, merging its child link
    into its parent.  Contacts name URDF links; their ``position`` and ``normal`` are stored in the
    world (the model's frame) at this configuration."""

    urdf: Optional[UrdfPath] = None
    urdf_xml: Optional[str] = Field(default=None, max_length=2_000_000)
    base: RobotBase = Field(default_factory=RobotBase)
    configuration: dict[Name, Finite] = Field(default_factory=dict, max_length=1000)
    actuated: Optional[list[Name]] = Field(default=None, max_length=1000)
    fixed: list[Name] = Field(default_factory=list, max_length=1000)
    stiffness: RobotStiffness

    @model_validator(mode="after")
    def _one_source(self) -> "Robot":
        if (self.urdf is None) == (self.urdf_xml is None):
            raise ValueError("robot: give exactly one of 'urdf' (a file in models/) and 'urdf_xml' (its text)")
        both = sorted(set(self.actuated or []) & set(self.fixed))
        if both:
            raise ValueError(f"robot: joint '{both[0]}' is both actuated and fixed")
        return self


class Model(_Strict):
    version: Literal[1] = 1
    name: Name = "untitled"
    #: Motion in the x-y plane only: object freedoms (x, y, rotation about z), d = 3;
    #: contact forces in the plane (fx, fy, or fn), torques about z (complete constraint).
    planar: bool = False
    source: Optional[str] = Field(default=None, max_length=2000)
    lesson: Optional[str] = Field(default=None, max_length=20000)
    units: Units = Field(default_factory=Units)
    links: list[Link] = Field(default_factory=list, max_length=1000)
    joints: list[Joint] = Field(default_factory=list, max_length=1000)
    contacts: Optional[list[Contact]] = Field(default=None, max_length=1000)
    structural_compliance: Optional[Matrix] = None
    object: Optional[ObjectSpec] = None
    load: Optional[Load] = None
    dynamics: Optional[DynamicsSpec] = None
    matrices: Optional[Matrices] = None
    #: The explorer's camera for this model (optional; default: fitted, face-on to the system's plane).
    view: Optional[View] = None
    #: E (and P) as the paper prints them, for coordinates y (and z) in the paper's basis (optional).
    paper_basis: Optional[PaperBasisSpec] = None
    #: A URDF robot whose posed tree gives the links and joints (optional; see :class:`Robot`).
    robot: Optional[Robot] = None

    @model_validator(mode="after")
    def _robot_alone(self) -> "Model":
        if self.robot is not None:
            for key in ("links", "joints"):
                if getattr(self, key):
                    raise PydanticCustomError("robot_joints", "a model with a robot takes its links and joints from "
                                              "the URDF: remove '{key}'", {"key": key})
            if self.matrices is not None:
                raise PydanticCustomError("robot_matrices", "a model with a robot cannot also give 'matrices'")
            if self.planar:
                raise PydanticCustomError("robot_planar", "a model with a robot is not planar")
        return self
