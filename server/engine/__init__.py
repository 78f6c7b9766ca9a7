"""Grasp Explorer's numerical engine: pure numpy/scipy, usable on its own.

>>> from server.engine import load_model, decompose, command
>>> system = load_model("models/bicchi_7_1_simple_gripper.json")
>>> dec = decompose(system)
>>> dec.dims
{'t': 12, 'q': 1, 'h': 6, 'e': 1, 'p': 5}
"""

from .decomposition import (
    Decomposition,
    active_internal_forces,
    active_internal_forces_direct,
    active_internal_forces_nullspace,
    coupling_split,
    decompose,
    grasp_matrix_right_inverse,
    internal_forces,
    preload_forces,
    preload_forces_nullspace,
)
from .errors import ModelError, PhysicsError
from .linalg import DEFAULT_RTOL, canonical_basis, principal_angles
from .model import Model
from .response import Response, command, respond
from .system import Limits, System, grasp_matrix, jacobian, load_model, stiffness_matrix

__all__ = [
    "DEFAULT_RTOL", "Decomposition", "Limits", "Model", "ModelError", "PhysicsError", "Response", "System",
    "active_internal_forces", "active_internal_forces_direct", "active_internal_forces_nullspace",
    "coupling_split", "canonical_basis", "command", "decompose",
    "grasp_matrix", "grasp_matrix_right_inverse", "internal_forces", "jacobian", "load_model",
    "preload_forces", "preload_forces_nullspace", "principal_angles", "respond", "stiffness_matrix",
]
