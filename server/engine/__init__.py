"""Grasp Explorer's numerical engine: pure numpy/scipy (and pydantic for the model format).

No web framework is imported here, and importing it changes nothing in the
process.  Each concept of the papers is a function named after it, returning the
object it is named after:

>>> from grasp_explorer.engine import load_model, decompose, command
>>> system = load_model("models/bicchi_7_1_simple_gripper.json")
>>> dec = decompose(system)
>>> dec.dims
{'t': 12, 'q': 1, 'h': 6, 'e': 1, 'p': 5}

Modules: :mod:`.model` (the file format), :mod:`.contacts` (contact models and
their layout), :mod:`.system` (G, J, C, K), :mod:`.decomposition` (eq. 18-31),
:mod:`.response` (eq. 22-26), :mod:`.optimize` (§6), :mod:`.dynamics` (1996),
:mod:`.linalg` (scale-aware rank decisions), :mod:`.batch` and :mod:`.sweep`
(many systems at once), :mod:`.urdf` and :mod:`.robot` (URDF robots posed into a model's joints),
:mod:`.robot_package` (a robot's uploaded files), :mod:`.errors`.  The same public names are importable
from :mod:`grasp_explorer` itself.
"""

from .decomposition import (Decomposition, RightInverse, active_internal_forces, decompose,
                            grasp_matrix_right_inverse, internal_forces, preload_forces)
from .dynamics import (DynamicModel, DynamicsAnalysis, Reproducible, RigidBodyMotions, Stability, Transient,
                       dynamic_model, dynamics_analysis, reproducible, rigid_body_motions, stability, step_response)
from .errors import ModelError, PhysicsError
from .linalg import CanonicalBasis
from .model import Model
from .optimize import OptimizationResult, optimize
from .response import ActiveForceProjection, Response, command, project_active_force, respond
from .system import Limits, System, compliance_matrix, grasp_matrix, jacobian, load_model, stiffness_matrix

__all__ = [
    # the model and the system (Bicchi §2-3)
    "Model", "Limits", "System", "load_model", "grasp_matrix", "jacobian", "compliance_matrix", "stiffness_matrix",
    # the decomposition (eq. 18-31)
    "Decomposition", "decompose", "RightInverse", "grasp_matrix_right_inverse", "CanonicalBasis",
    "internal_forces", "active_internal_forces", "preload_forces",
    # commands and their response (eq. 22-26, 31)
    "Response", "command", "respond", "ActiveForceProjection", "project_active_force",
    # the optimal active internal force (§6)
    "OptimizationResult", "optimize",
    # linearised dynamics (Prattichizzo & Bicchi 1996)
    "DynamicModel", "dynamic_model", "Stability", "stability", "RigidBodyMotions", "rigid_body_motions",
    "Reproducible", "reproducible", "Transient", "step_response", "DynamicsAnalysis", "dynamics_analysis",
    # errors
    "ModelError", "PhysicsError",
]
