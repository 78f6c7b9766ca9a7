"""Grasp Explorer: force decomposition and linearised dynamics of whole-limb manipulation.

The package is one import name over the project's folders: the engine
(:mod:`grasp_explorer.engine`, pure numpy/scipy), the REST API
(:mod:`grasp_explorer.api`), the Viser explorer (:mod:`grasp_explorer.frontend`), the
presets (:mod:`grasp_explorer.models`) and, above the API and the explorer, the
composition root (:mod:`grasp_explorer.main`) that the ``grasp-explorer`` command runs.

The papers' objects are importable from here::

    >>> from grasp_explorer import load_model, decompose, command
    >>> dec = decompose(load_model("models/bicchi_7_1_simple_gripper.json"))
    >>> dec.dims
    {'t': 12, 'q': 1, 'h': 6, 'e': 1, 'p': 5}

The names are loaded on first use (PEP 562), so ``import grasp_explorer`` imports
no numpy and changes nothing in the process: in particular it leaves the BLAS
thread settings to you (see "BLAS threads" in the README).
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

#: The engine's public names (the same list as ``grasp_explorer.engine.__all__``, which a test checks).
__all__ = [
    "ActiveForceProjection", "CanonicalBasis", "Decomposition", "DynamicModel", "DynamicsAnalysis", "Limits",
    "Model", "ModelError", "OptimizationResult", "PhysicsError", "Reproducible", "Response", "RightInverse",
    "RigidBodyMotions", "Stability", "System", "Transient", "active_internal_forces", "command", "compliance_matrix", "decompose", "dynamic_model",
    "dynamics_analysis", "grasp_matrix", "grasp_matrix_right_inverse", "internal_forces", "jacobian", "load_model",
    "optimize", "preload_forces", "project_active_force", "reproducible", "respond", "rigid_body_motions",
    "stability", "step_response", "stiffness_matrix",
]


def __getattr__(name: str) -> Any:
    if name not in __all__:
        raise AttributeError(f"module 'grasp_explorer' has no attribute {name!r}")
    value = getattr(importlib.import_module("grasp_explorer.engine"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))


if TYPE_CHECKING:  # pragma: no cover - for type checkers and IDEs
    from .engine.decomposition import (Decomposition, RightInverse, active_internal_forces, decompose,
                                       grasp_matrix_right_inverse, internal_forces, preload_forces)
    from .engine.dynamics import (DynamicModel, DynamicsAnalysis, Reproducible, RigidBodyMotions, Stability,
                                  Transient, dynamic_model, dynamics_analysis, reproducible, rigid_body_motions,
                                  stability, step_response)
    from .engine.errors import ModelError, PhysicsError
    from .engine.linalg import CanonicalBasis
    from .engine.model import Model
    from .engine.optimize import OptimizationResult, optimize
    from .engine.response import ActiveForceProjection, Response, command, project_active_force, respond
    from .engine.system import (Limits, System, compliance_matrix, grasp_matrix, jacobian, load_model,
                                stiffness_matrix)
