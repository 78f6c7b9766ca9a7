"""One browser tab's state: its model, its decomposition, its sliders, its undo history.

Pure Python on top of :mod:`grasp_explorer.engine` (no viser here), so every edit a user
can make in the explorer is a method that can be tested on its own.  An edit
that makes the model invalid leaves the last valid state in place and reports
the engine's message; :meth:`Session.undo` steps back through valid states.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field
from typing import Any, Optional

import numpy as np

from grasp_explorer.engine import Decomposition, ModelError, PhysicsError, Response, command, decompose, load_model
from grasp_explorer.engine.dynamics import (DynamicModel, Reproducible, RigidBodyMotions, Stability, Transient,
                                            dynamic_model, reproducible, rigid_body_motions, settling_horizon, stability,
                                            step_response)
from grasp_explorer.engine.optimize import contact_operators, friction_margins
from grasp_explorer.engine.errors import error_text
from grasp_explorer.engine.contacts import CONTACT_MODELS, PLANAR_ROWS
from grasp_explorer.presets import DEFAULT_MODEL, preset_ids, read_preset

#: How many valid states ``undo`` can step back through.
UNDO_DEPTH = 50
#: Compliance given to contacts added in the explorer (the paper's §7 values).
DEFAULT_COMPLIANCE = {"force": 0.05, "torque": 0.01}
DEFAULT_FRICTION = 0.5
#: The fields of a contact or joint that are 3-vectors.
VECTOR_FIELDS = {"contacts": ("position", "normal"), "joints": ("origin", "axis")}


@dataclass
class ContactRow:
    """One line of the contact-force table."""

    name: str
    model: str
    normal_force: float
    tangential_force: float
    torque: float
    #: Angle (rad) from the force to the friction-cone surface: > 0 inside, < 0 outside;
    #: for a frictionless contact, the normal force itself.
    margin: float
    inside: bool


@dataclass
class Motion:
    """One basis vector of Γ = ker[J, -G^T] (eq. 4), to animate."""

    label: str
    kind: str  # "redundant" (a column of Γ_r) or "coordinated" (a column of [Γ_qc; Γ_uc])
    dq: np.ndarray
    du: np.ndarray


@dataclass
class DynamicsSummary:
    """The 1996 analysis of the current system (see :mod:`grasp_explorer.engine.dynamics`)."""

    model: DynamicModel
    stability: Stability
    motions: RigidBodyMotions
    reproducible: Reproducible
    horizon: float  # a horizon over which the slowest closed-loop mode settles

    def basis_motions(self) -> list[Motion]:
        rb, d = self.motions, self.motions.Gamma_uc.shape[0]
        out = [Motion(f"Γ_r{k + 1}", "redundant", rb.Gamma_r[:, k], np.zeros(d)) for k in range(rb.Gamma_r.shape[1])]
        out += [Motion(f"Γ_c{k + 1}", "coordinated", rb.Gamma_qc[:, k], rb.Gamma_uc[:, k])
                for k in range(rb.Gamma_uc.shape[1])]
        return out


@dataclass
class TransientRun:
    """A step response of the closed loop and the quasi-static answer it must settle on."""

    transient: Transient
    dq_ref: np.ndarray  # the set-point step (the Δq of eq. 26 for the current y)
    wrench_step: np.ndarray
    normal_forces: np.ndarray  # (samples, contacts)
    quasi_static_t: np.ndarray  # command(y, z, w + Δw).t


@dataclass
class Session:
    """The state of one tab (see the module docstring)."""

    model: dict = field(default_factory=dict)
    preset: Optional[str] = None
    decomposition: Optional[Decomposition] = None
    y: np.ndarray = field(default_factory=lambda: np.zeros(0))
    z: np.ndarray = field(default_factory=lambda: np.zeros(0))
    wrench: Optional[np.ndarray] = None
    error: Optional[str] = None
    history: list[dict] = field(default_factory=list)
    _dynamics: Optional[tuple] = field(default=None, repr=False)

    # ----------------------------------------------------------------- loading
    @classmethod
    def from_preset(cls, preset_id: str = DEFAULT_MODEL) -> "Session":
        s = cls()
        s.load_preset(preset_id)
        return s

    def load_preset(self, preset_id: str) -> None:
        if preset_id not in preset_ids():
            raise KeyError(preset_id)
        self.load_model_dict(read_preset(preset_id), preset=preset_id)

    def load_model_dict(self, model: dict, preset: Optional[str] = None) -> bool:
        """Replace the model (an upload or a preset); ``False`` (and ``error``) if it is invalid."""
        ok = self._apply(copy.deepcopy(model), remember=self.decomposition is not None)
        if ok:
            self.preset = preset
            self.y = np.zeros(self.dims["e"])
            self.z = np.zeros(self.dims["p"])
            self.wrench = None
        return ok

    def _apply(self, model: dict, remember: bool = True) -> bool:
        """Make ``model`` current if it decomposes; otherwise keep everything and set ``error``."""
        try:
            dec = decompose(load_model(model))
        except (ModelError, PhysicsError) as exc:
            self.error = error_text(exc)
            return False
        if dec.system.geometry is None:
            self.error = ("the explorer draws models with geometry (contacts, joints); this one gives raw "
                          "matrices — analyse it with the REST API or the CLI")
            return False
        if remember and self.model:
            self.history.append({"model": self.model, "y": self.y.copy(), "z": self.z.copy(),
                                 "wrench": None if self.wrench is None else self.wrench.copy(),
                                 "preset": self.preset})
            del self.history[:-UNDO_DEPTH]
        self.model, self.decomposition, self.error = model, dec, None
        e, p = dec.dims["e"], dec.dims["p"]
        # New arrays (never views of the saved ones: sliders write into them in place).
        self.y = np.concatenate([self.y[:e], np.zeros(max(e - self.y.size, 0))])
        self.z = np.concatenate([self.z[:p], np.zeros(max(p - self.z.size, 0))])
        return True

    def undo(self) -> bool:
        """Back to the previous valid state (``False`` when there is none)."""
        if not self.history:
            return False
        prev = self.history.pop()
        self.model = prev["model"]
        self.decomposition = decompose(load_model(self.model))
        self.y, self.z, self.preset, self.error = prev["y"].copy(), prev["z"].copy(), prev["preset"], None
        self.wrench = prev.get("wrench")
        return True

    def edit(self, change) -> bool:
        """Apply ``change(model_copy)`` (a function that edits a dict in place) as one undoable edit."""
        candidate = copy.deepcopy(self.model)
        try:
            change(candidate)
        except (KeyError, IndexError, ValueError, TypeError) as exc:
            self.error = f"edit refused: {exc}"
            return False
        return self._apply(candidate)

    # ----------------------------------------------------------------- derived
    @property
    def system(self):
        return self.decomposition.system

    @property
    def dims(self) -> dict[str, int]:
        return self.decomposition.dims

    def response(self) -> Response:
        """Contact forces and displacements for the current sliders (eq. 26, 31)."""
        return command(self.system, self.decomposition, self.y, self.z, self.wrench)

    @property
    def planar(self) -> bool:
        """A planar model (d = 3): wrenches are (fx, fy, mz), object motions (Δx, Δy, Δθ_z)."""
        return bool(self.model.get("planar"))

    def set_wrench(self, force, moment) -> None:
        """Set the external wrench from 3-D force and moment (a planar model keeps fx, fy, mz)."""
        self.wrench = self.wrench_coordinates(force, moment)

    def wrench_coordinates(self, force, moment) -> np.ndarray:
        """The model's wrench coordinates of a 3-D force and moment (planar: fx, fy, mz)."""
        w = np.concatenate([np.asarray(force, float), np.asarray(moment, float)])
        return w[PLANAR_ROWS] if self.planar else w

    @staticmethod
    def spatial(v) -> np.ndarray:
        """An object motion Δu or wrench w as 6 numbers (linear part, angular part): a planar one,
        (x, y, about z), gets its zeros back."""
        v = np.asarray(v, float)
        if v.size == 3:
            return np.array([v[0], v[1], 0.0, 0.0, 0.0, v[2]])
        return v

    # -------------------------------------------------------------- dynamics
    def dynamics(self) -> DynamicsSummary:
        """The linearised dynamics of the current system (cached until the system changes).

        Raises the engine's ModelError / PhysicsError (for instance a non-positive-definite
        inertia in the model's ``dynamics`` field); the explorer shows the message.
        """
        if self._dynamics is not None and self._dynamics[0] is self.decomposition:
            return self._dynamics[1]
        dm = dynamic_model(self.system)
        st = stability(dm)
        summary = DynamicsSummary(model=dm, stability=st, motions=rigid_body_motions(self.system),
                                  reproducible=reproducible(dm),
                                  horizon=settling_horizon(st.eigenvalues_closed))
        self._dynamics = (self.decomposition, summary)
        return summary

    def transient(self, horizon: Optional[float] = None, samples: int = 300, set_points: bool = True,
                  wrench_step=None) -> TransientRun:
        """The closed loop's response, from the current equilibrium, to a step of the joint set-points
        by the Δq that realises the current y (eq. 26; ``set_points``) and/or of the wrench by ``wrench_step``.

        The start is the current picture at y = 0 (load share plus preload P z); the final values
        equal the quasi-static ``command(y, z, w + Δw)``.
        """
        summary = self.dynamics()
        d = self.system.G.shape[0]
        dw = np.zeros(d) if wrench_step is None else np.asarray(wrench_step, float)
        w = self.system.wrench if self.wrench is None else self.wrench
        dq_ref = self.response().dq if set_points else np.zeros(self.dims["q"])
        start = command(self.system, self.decomposition, np.zeros(self.dims["e"]), self.z, w).t
        tr = step_response(summary.model, dq_ref, dw, summary.horizon if horizon is None else float(horizon),
                           int(samples), initial_forces=start)
        ops = contact_operators(self.system)
        normals = np.stack([ops.normals[i] @ ops.force[i] for i in range(len(ops.names))])  # (contacts, t)
        y = self.y if set_points else np.zeros(self.dims["e"])
        final = command(self.system, self.decomposition, y, self.z, w + dw).t
        return TransientRun(transient=tr, dq_ref=dq_ref, wrench_step=dw, normal_forces=tr.t @ normals.T,
                            quasi_static_t=final)

    def link_names(self) -> list[str]:
        names = ["ground"] + [l["name"] for l in self.model.get("links", [])]
        names += [j["child"] for j in self.model.get("joints", [])]
        return list(dict.fromkeys(names))

    def contact_names(self) -> list[str]:
        return [c["name"] for c in self.model.get("contacts", [])]

    def joint_names(self) -> list[str]:
        return [j["name"] for j in self.model.get("joints", [])]

    def contact_rows(self, t: Optional[np.ndarray] = None) -> list[ContactRow]:
        """Per contact: normal and tangential force, torque, friction margin (of ``t``, default current)."""
        t = self.response().t if t is None else t
        return [ContactRow(m["contact"], m["model"], m["normal_force"], m["tangential_force"], m["torsion"],
                           m["margin"], m["inside"])
                for m in friction_margins(contact_operators(self.system), t)]

    # ------------------------------------------------------------------ edits
    def add_contact(self, position, normal, link: str, model: str = "hard_finger",
                    name: Optional[str] = None) -> bool:
        if model not in CONTACT_MODELS:
            self.error = f"unknown contact model {model!r}"
            return False
        existing = set(self.contact_names())
        name = name or next(f"c{k}" for k in range(1, 10_000) if f"c{k}" not in existing)
        if self.planar:  # a planar contact lies in z = 0 with an in-plane normal
            position, normal = self.in_plane(position, normal)
            if normal is None:
                self.error = ("a planar model's contacts need an in-plane normal: touch the object's rim, "
                              "not its top or bottom face")
                return False

        def change(m):
            m.setdefault("contacts", []).append({
                "name": name, "link": link, "position": [float(x) for x in position],
                "normal": [float(x) for x in normal], "model": model,
                "compliance": dict(DEFAULT_COMPLIANCE), "friction": DEFAULT_FRICTION,
            })
        return self.edit(change)

    @staticmethod
    def in_plane(position, normal=None):
        """``position`` with z = 0 and ``normal`` projected on the x-y plane (None if it has no in-plane part)."""
        p = np.array(position, dtype=float)
        p[2] = 0.0
        if normal is None:
            return p, None
        n = np.array(normal, dtype=float)
        n[2] = 0.0
        size = float(np.linalg.norm(n))
        if size <= 1e-6 * max(float(np.linalg.norm(normal)), 1e-300):
            return p, None
        return p, n / size

    def _index(self, kind: str, name: str) -> int:
        for i, item in enumerate(self.model.get(kind, [])):
            if item["name"] == name:
                return i
        raise KeyError(f"no {kind[:-1]} named {name!r}")

    def item(self, kind: str, name: Optional[str]) -> Optional[dict]:
        """The contact or joint (``kind`` "contacts" or "joints") of that name in the model, or None."""
        return next((c for c in self.model.get(kind, []) if c["name"] == name), None)

    def update_item(self, kind: str, name: str, /, **fields: Any) -> bool:
        """Change fields of the contact or joint (``kind`` "contacts" or "joints") ``name``, as one edit;
        its vectors (a contact's position and normal, a joint's origin and axis) become lists of floats."""
        i = self._index(kind, name)

        def change(m):
            for k, v in fields.items():
                m[kind][i][k] = [float(x) for x in v] if k in VECTOR_FIELDS[kind] else v
        return self.edit(change)

    def update_contact(self, contact: str, /, **fields: Any) -> bool:
        """Change fields of contact ``contact`` (``position``, ``normal``, ``model``, ``link``, ``name``, …)."""
        return self.update_item("contacts", contact, **fields)

    def delete_contact(self, name: str) -> bool:
        i = self._index("contacts", name)
        return self.edit(lambda m: m["contacts"].pop(i))

    def add_joint(self, parent: str, child: str, origin, axis, type_: str = "revolute",
                  stiffness: float = 100.0, name: Optional[str] = None) -> bool:
        existing = set(self.joint_names())
        name = name or next(f"j{k}" for k in range(1, 10_000) if f"j{k}" not in existing)

        def change(m):
            m.setdefault("joints", []).append({
                "name": name, "type": type_, "axis": [float(x) for x in axis],
                "origin": [float(x) for x in origin], "parent": parent, "child": child,
                "stiffness": float(stiffness)})
        return self.edit(change)

    def update_joint(self, joint: str, /, **fields: Any) -> bool:
        """Change fields of joint ``joint`` (``origin``, ``axis``, ``parent``, ``name``, …)."""
        return self.update_item("joints", joint, **fields)

    def delete_joint(self, name: str) -> bool:
        """Remove a joint, merging its child link into its parent link (contacts and joints move up)."""
        i = self._index("joints", name)

        def change(m):
            joint = m["joints"].pop(i)
            for c in m.get("contacts", []):
                if c["link"] == joint["child"]:
                    c["link"] = joint["parent"]
            for j in m["joints"]:
                if j["parent"] == joint["child"]:
                    j["parent"] = joint["parent"]
        return self.edit(change)

    def add_link(self, name: str) -> bool:
        return self.edit(lambda m: m.setdefault("links", []).append({"name": name, "fixed": True}))

    def delete_link(self, name: str) -> bool:
        i = self._index("links", name)
        return self.edit(lambda m: m["links"].pop(i))
