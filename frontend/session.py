"""One browser tab's state: its model, its decomposition, its sliders, its undo history.

Pure Python on top of :mod:`grasp_explorer.engine` (no viser here), so every edit a user
can make in the explorer is a method that can be tested on its own.  An edit
that makes the model invalid leaves the last valid state in place and reports
the engine's message; :meth:`Session.undo` steps back through valid states.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field
from typing import Any, Callable, Optional

import numpy as np

from grasp_explorer.engine import Decomposition, ModelError, PhysicsError, Response, command, decompose, load_model
from grasp_explorer.engine.dynamics import (DynamicModel, Reproducible, RigidBodyMotions, Stability, Transient,
                                            dynamic_model, reproducible, rigid_body_motions, settling_horizon, stability,
                                            step_response)
from grasp_explorer.engine.optimize import contact_operators, friction_margins
from grasp_explorer.engine.errors import error_text
from grasp_explorer.engine.contacts import CONTACT_MODELS, PLANAR_ROWS
from grasp_explorer.engine.linalg import first_minimum
from grasp_explorer.engine.paper_basis import from_paper, paper_basis_usable, to_paper
from grasp_explorer.presets import DEFAULT_MODEL, preset_ids, read_preset

from .build_tools import (EDITED, DraftSystem, draft_system, edited_lesson, edited_name, file_stem, finger_joints,
                          free_origin, is_draft)
from .compute import ComputeRefused
from .inputs import InputError
from .view_state import ContactRow, ForceFrame

#: How many valid states ``undo`` can step back through.
UNDO_DEPTH = 50
#: Compliance given to contacts added in the explorer (the paper's §7 values).
DEFAULT_COMPLIANCE = {"force": 0.05, "torque": 0.01}
DEFAULT_FRICTION = 0.5
#: The fields of a contact or joint that are 3-vectors.
VECTOR_FIELDS = {"contacts": ("position", "normal"), "joints": ("origin", "axis")}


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
    #: The basis the Explore tab shows y and z in: "engine" or "paper" (see ``y_in``).
    shown_basis: str = "engine"
    #: A model without contacts yet (Build tab): drawn, not decomposed (``decomposition`` is None).
    draft: Optional[DraftSystem] = None
    #: How the model came: "preset", "upload", "new" (the Build tab's New model) or "loaded" (other).
    loaded_as: str = "preset"
    #: What decomposes a model dict (None: the engine, here). A tab gives one that sends a large
    #: model to a worker under the server's bounds (:meth:`grasp_explorer.frontend.tab.Tab.analyse`);
    #: it may raise :class:`~grasp_explorer.frontend.compute.ComputeRefused` besides the engine's errors.
    analyser: Optional[Callable[[dict], Decomposition]] = field(default=None, repr=False, compare=False)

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

    def load_model_dict(self, model: dict, preset: Optional[str] = None, origin: Optional[str] = None) -> bool:
        """Replace the model (an upload or a preset); ``False`` (and ``error``) if it is invalid.
        ``origin``: how it came (see ``loaded_as``; default "preset" with a preset, else "loaded")."""
        ok = self._apply(copy.deepcopy(model), remember=bool(self.model))
        if ok:
            self.preset = preset
            self.loaded_as = origin or ("preset" if preset else "loaded")
            self.y = np.zeros(self.y.size)
            self.z = np.zeros(self.z.size)
            self.wrench = None
        return ok

    def _apply(self, model: dict, remember: bool = True) -> bool:
        """Make ``model`` current if it decomposes; otherwise keep everything and set ``error``."""
        try:
            dec, draft = self._analyse(model)
        except (ModelError, PhysicsError) as exc:
            self.error = error_text(exc)
            return False
        except ComputeRefused as exc:  # past the deadline, no slot free, cancelled: nothing changed
            self.error = str(exc)
            return False
        if dec is not None and dec.system.geometry is None:
            self.error = ("the explorer draws models with geometry (contacts, joints); this one gives raw "
                          "matrices — analyse it with the REST API or the CLI")
            return False
        if remember and self.model:
            self.history.append({"model": self.model, "y": self.y.copy(), "z": self.z.copy(),
                                 "wrench": None if self.wrench is None else self.wrench.copy(),
                                 "preset": self.preset, "loaded_as": self.loaded_as})
            del self.history[:-UNDO_DEPTH]
        self.model, self.decomposition, self.draft, self.error = model, dec, draft, None
        e, p = (dec.dims["e"], dec.dims["p"]) if dec is not None else (0, 0)
        # New arrays (never views of the saved ones: sliders write into them in place).
        self.y = np.concatenate([self.y[:e], np.zeros(max(e - self.y.size, 0))])
        self.z = np.concatenate([self.z[:p], np.zeros(max(p - self.z.size, 0))])
        return True

    def undo(self) -> bool:
        """Back to the previous valid state (``False`` when there is none)."""
        if not self.history:
            return False
        prev = self.history.pop()
        try:
            self.decomposition, self.draft = self._analyse(prev["model"])
        except (ModelError, PhysicsError, ComputeRefused) as exc:  # (a large model: refused, cancelled)
            self.history.append(prev)
            self.error = error_text(exc) if not isinstance(exc, ComputeRefused) else str(exc)
            return False
        self.model = prev["model"]
        self.y, self.z, self.preset, self.error = prev["y"].copy(), prev["z"].copy(), prev["preset"], None
        self.loaded_as = prev.get("loaded_as", "preset" if self.preset else "loaded")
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
        self._mark_edited(candidate)
        return self._apply(candidate)

    # ----------------------------------------------------------------- derived
    @property
    def system(self):
        """The decomposed system (a draft's :class:`DraftSystem`: its geometry, no matrices)."""
        return self.decomposition.system if self.decomposition is not None else self.draft

    @property
    def dims(self) -> dict[str, int]:
        if self.decomposition is None:  # a draft: no contact-force components yet
            return {"t": 0, "q": len(self.model.get("joints", [])), "h": 0, "e": 0, "p": 0}
        return self.decomposition.dims

    # ------------------------------------------------------- the paper's basis
    #: The coordinates of each basis ("y": E, "z": P).
    _BASES = {"y": "E", "z": "P"}

    def paper_basis_usable_for(self, kind: str = "y") -> bool:
        """Whether the model prints a basis for ``kind`` ("y": E, "z": P) that spans the engine's."""
        return paper_basis_usable(self.decomposition, self._BASES[kind])

    @property
    def paper_basis_usable(self) -> bool:
        """Whether y can be read and set in the paper's basis (the model's ``paper_basis.E`` spans E)."""
        return self.paper_basis_usable_for("y")

    def _check_basis(self, kind: str, basis: str) -> None:
        if kind not in self._BASES:
            raise InputError(f"kind: must be 'y' or 'z', not {kind!r}")
        if basis not in ("engine", "paper"):
            raise InputError(f"basis: must be 'engine' or 'paper', not {basis!r}")
        if self.decomposition is None:
            missing = getattr(self.draft, "missing", "it has no contacts")
            raise InputError(f"{kind}: the model is not decomposed yet — {missing}")
        if basis == "paper" and not self.paper_basis_usable_for(kind):
            which = self._BASES[kind]
            pb = self.decomposition.paper_basis
            printed = None if pb is None else getattr(pb, which)
            why = ("the model prints no basis for " + which if printed is None else printed.problem)
            raise InputError(f"basis: {kind} cannot be given in the paper's basis: {why}")

    def _checked(self, kind: str, basis: str, values) -> np.ndarray:
        self._check_basis(kind, basis)
        n = self.dims["e" if kind == "y" else "p"]
        try:
            v = np.asarray(values, dtype=float).reshape(-1)
        except (TypeError, ValueError):
            raise InputError(f"{kind}: not a list of numbers ({str(values)[:80]})") from None
        if v.size != n or not np.all(np.isfinite(v)) or np.any(np.abs(v) > 1e12):
            raise InputError(f"{kind}: needs {n} finite numbers (|value| ≤ 1e12), got {v.size}: {str(values)[:80]}")
        return v

    def to_engine(self, kind: str, basis: str, values) -> np.ndarray:
        """The engine's coordinates (``kind`` "y": in E, "z": in P) of ``values`` given in ``basis``
        ("engine" or "paper"); the session is not changed.  InputError (a ValueError) when they cannot be."""
        v = self._checked(kind, basis, values)
        return v if basis == "engine" else from_paper(self.decomposition, self._BASES[kind], v)

    def from_engine(self, kind: str, basis: str, values) -> np.ndarray:
        """``values`` (the engine's coordinates of ``kind``) in ``basis``; the inverse of :meth:`to_engine`."""
        v = self._checked(kind, basis, values)
        return v if basis == "engine" else to_paper(self.decomposition, self._BASES[kind], v)

    def _coordinates_in(self, kind: str, basis: str) -> np.ndarray:
        return self.from_engine(kind, basis, self.y if kind == "y" else self.z).copy()

    def _set_in(self, kind: str, basis: str, values) -> None:
        v = np.array(self.to_engine(kind, basis, values), dtype=float)  # a new array (sliders write into it)
        if kind == "y":
            self.y = v
        else:
            self.z = v

    def y_in(self, basis: str = "engine") -> np.ndarray:
        """The active internal force's coordinates in ``basis``: "engine" (``y``, the decomposition's E)
        or "paper" (``y_paper`` with ``E y = E_paper y_paper``; InputError without a usable paper basis)."""
        return self._coordinates_in("y", basis)

    def set_y_in(self, basis: str, values) -> None:
        """Set the active internal force from its coordinates in ``basis`` ("engine" or "paper")."""
        self._set_in("y", basis, values)

    def z_in(self, basis: str = "engine") -> np.ndarray:
        """The preload's coordinates in ``basis`` ("engine": ``z``; "paper": in the printed P)."""
        return self._coordinates_in("z", basis)

    def set_z_in(self, basis: str, values) -> None:
        """Set the preload from its coordinates in ``basis`` ("engine" or "paper")."""
        self._set_in("z", basis, values)

    def response(self) -> Response:
        """Contact forces and displacements for the current sliders (eq. 26, 31)."""
        if self.decomposition is None:
            raise InputError(f"not decomposed yet — {self.draft.missing}")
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
        if self.decomposition is None:
            raise InputError(f"not decomposed yet — {self.draft.missing}")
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

    def load_share(self) -> np.ndarray:
        """The particular solution t_p = −G_K^R w (Bicchi eq. 31's first term) for the current wrench."""
        if self.decomposition is None:
            raise InputError(f"not decomposed yet — {self.draft.missing}")
        w = self.system.wrench if self.wrench is None else self.wrench
        return -self.decomposition.GKR @ w

    def force_frame(self, t: Optional[np.ndarray] = None, compare_t: Optional[np.ndarray] = None) -> ForceFrame:
        """The forces of one picture (:class:`~grasp_explorer.frontend.view_state.ForceFrame`): ``t``
        (default: the sliders' t, eq. 31), the load share t_p, the contact rows of ``t`` and ``compare_t``;
        each computed once, for the scene and the table to share."""
        t = self.response().t if t is None else np.asarray(t, float)
        return ForceFrame(t=t, t_p=self.load_share(), rows=self.contact_rows(t),
                          compare_t=None if compare_t is None else np.asarray(compare_t, float))

    def contact_rows(self, t: Optional[np.ndarray] = None) -> list[ContactRow]:
        """Per contact: normal and tangential force, torque, friction margin (of ``t``, default current)."""
        t = self.response().t if t is None else t
        return [ContactRow(m["contact"], m["model"], m["normal_force"], m["tangential_force"], m["torsion"],
                           m["margin"], m["inside"])
                for m in friction_margins(contact_operators(self.system), t)]

    # ------------------------------------------------------------------ edits
    def add_contact(self, position, normal, link: str, model: str = "hard_finger",
                    name: Optional[str] = None, friction: float = DEFAULT_FRICTION,
                    torsional_friction: Optional[float] = None, compliance: Optional[dict] = None) -> bool:
        placed = self._contact_placement(position, normal, model)
        if placed is None:
            return False
        position, normal = placed
        name = name or self._free_name("c", self.contact_names())

        def change(m):
            m.setdefault("contacts", []).append(self._contact_entry(name, link, position, normal, model, friction,
                                                                    torsional_friction, compliance))
        return self.edit(change)

    def _contact_placement(self, position, normal, model: str):
        """``(position, normal)`` of a new contact of ``model`` (a planar model's: in z = 0 with an in-plane
        normal), or None (and ``error``) when the contact model is unknown or the normal has no in-plane part."""
        if model not in CONTACT_MODELS:
            self.error = f"unknown contact model {model!r}"
            return None
        if self.planar:  # a planar contact lies in z = 0 with an in-plane normal
            position, normal = self.in_plane(position, normal)
            if normal is None:
                self.error = ("a planar model's contacts need an in-plane normal: touch the object's rim, "
                              "not its top or bottom face")
                return None
        return position, normal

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
        name = name or self._free_name("j", self.joint_names())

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

    # ------------------------------------------------------------ Build tab (frontend/panels/build.py)
    def _analyse(self, model: dict) -> tuple[Optional[Decomposition], Optional[DraftSystem]]:
        """``(decomposition, None)`` for a model that decomposes (by :attr:`analyser`), ``(None, draft)``
        for a draft (an object and no contacts yet: drawn, not decomposed); raises the engine's errors
        (and the analyser's :class:`~grasp_explorer.frontend.compute.ComputeRefused`) otherwise."""
        if is_draft(model) and (model.get("object") or {}).get("shape") is not None:
            return None, draft_system(model)
        if self.analyser is not None:
            return self.analyser(model), None
        return decompose(load_model(model)), None

    def _mark_edited(self, model: dict) -> None:
        """A preset or an uploaded model, once edited, is "<name> (edited)" and its lesson says so."""
        if self.loaded_as == "new" or str(model.get("name", "")).endswith(EDITED):
            return
        name = model.get("name") or "untitled"
        model["name"] = edited_name(name)
        model["lesson"] = edited_lesson(name, model.get("lesson"))

    @property
    def edited(self) -> bool:
        return str(self.model.get("name", "")).endswith(EDITED)

    def new_model(self, model: dict) -> bool:
        """Start from a blank model (:func:`~grasp_explorer.frontend.build_tools.blank_model`): a draft until
        it has a contact; undoable like any load."""
        return self.load_model_dict(model, origin="new")

    def file_name(self) -> str:
        """The model's download name: the preset's id, ``<preset>_edited`` once edited, else from its name."""
        if self.preset and self.loaded_as == "preset":
            return f"{self.preset}_edited.json" if self.edited else f"{self.preset}.json"
        return f"{file_stem(self.model.get('name') or 'model')}.json"

    def source_label(self) -> Optional[str]:
        """What the preset box shows for a model that is not a preset: ``(uploaded: name)``, ``(new: name)``
        or ``(loaded: name)`` (None for a preset)."""
        if self.loaded_as == "preset" and self.preset:
            return None
        what = {"upload": "uploaded", "new": "new"}.get(self.loaded_as, "loaded")
        return f"({what}: {self.model.get('name') or 'untitled'})"

    @staticmethod
    def _contact_entry(name, link, position, normal, model, friction, torsional_friction, compliance) -> dict:
        entry = {"name": name, "link": link, "position": [float(x) for x in position],
                 "normal": [float(x) for x in normal], "model": model,
                 "compliance": dict(compliance or DEFAULT_COMPLIANCE), "friction": float(friction)}
        if torsional_friction is not None:
            entry["torsional_friction"] = float(torsional_friction)
        return entry

    @staticmethod
    def _free_name(prefix: str, taken) -> str:
        taken = set(taken)
        return next(f"{prefix}{k}" for k in range(1, 100_000) if f"{prefix}{k}" not in taken)

    def fixed_link_names(self) -> list[str]:
        return list(self.system.geometry.fixed_links)

    def base_link(self) -> str:
        """The link new fingers are mounted on: the first listed fixed link (a new model's palm), else ground."""
        return next((n for n in self.fixed_link_names() if n != "ground"), "ground")

    def link_points(self, link: str) -> np.ndarray:
        """The points of ``link`` (model units): its joint's origin, its contacts, its child joints' origins."""
        pts = [j.get("origin", [0, 0, 0]) for j in self.model.get("joints", []) if j["child"] == link]
        pts += [c["position"] for c in self.model.get("contacts", []) if c["link"] == link]
        pts += [j.get("origin", [0, 0, 0]) for j in self.model.get("joints", []) if j["parent"] == link]
        return np.asarray(pts, float).reshape(-1, 3)

    def nearest_link(self, point) -> str:
        """The moving link with a joint nearest ``point`` (where a contact added there goes), else the base link."""
        best, dist = None, np.inf
        for j in self.model.get("joints", []):
            d = float(np.linalg.norm(np.subtract(j.get("origin", [0, 0, 0]), point)))
            # A joint's own origin belongs to its child link, and so does every child joint it carries.
            if d < dist:
                best, dist = j["child"], d
        return best or self.base_link()

    def add_finger(self, point, normal, joints: int, segment: float, base: Optional[str] = None,
                   contact: Optional[dict] = None, stiffness: float = 100.0) -> bool:
        """One edit: a contact at ``point`` (inward ``normal``) on the tip of a new finger of ``joints`` revolute
        joints mounted on ``base`` (default :meth:`base_link`), placed by
        :func:`~grasp_explorer.frontend.build_tools.finger_joints` (``segment`` apart, outside the object).
        ``contact``: the new contact's model, friction, torsional_friction, compliance."""
        joints = int(joints)
        if not 1 <= joints <= 6:
            self.error = "Joints per finger: 1 to 6"
            return False
        if not (np.isfinite(segment) and segment > 0):
            self.error = "finger segment: a positive length"
            return False
        opts = dict(contact or {})
        cmodel = opts.get("model", "hard_finger")
        placed = self._contact_placement(point, normal, cmodel)
        if placed is None:
            return False
        point, normal = placed
        base = base or self.base_link()
        links = set(self.link_names())
        k = next(k for k in range(1, 100_000) if f"f{k}_1" not in links)
        origins, axis = finger_joints(point, normal, joints, segment, self.planar)
        jnames = self.joint_names()
        cname = self._free_name("c", self.contact_names())

        def change(m):
            if base != "ground" and base not in [l["name"] for l in m.get("links", [])]:
                m.setdefault("links", []).append({"name": base, "fixed": True})
            parent = base
            for i, o in enumerate(origins):
                name = self._free_name("j", jnames)
                jnames.append(name)
                child = f"f{k}_{i + 1}"
                m.setdefault("joints", []).append({"name": name, "type": "revolute", "axis": axis, "origin": o,
                                                   "parent": parent, "child": child, "stiffness": float(stiffness)})
                parent = child
            m.setdefault("contacts", []).append(self._contact_entry(
                cname, parent, point, normal, cmodel, opts.get("friction", DEFAULT_FRICTION),
                opts.get("torsional_friction"), opts.get("compliance")))
        return self.edit(change)

    def chained_joint_origin(self, parent: str, segment: float, away_from) -> list[float]:
        """Where a new joint on ``parent`` goes: at the parent link's end (its point farthest from its own
        joint; for a fixed link, its farthest point from ``away_from``), moved ``segment`` away from
        ``away_from`` (the object's centre) while it would stack on an existing joint."""
        pts = self.link_points(parent)
        taken = [j.get("origin", [0, 0, 0]) for j in self.model.get("joints", [])]
        own = [j.get("origin", [0, 0, 0]) for j in self.model.get("joints", []) if j["child"] == parent]
        ref = np.asarray(own[0], float) if own else np.asarray(away_from, float)
        if len(pts):
            far = np.linalg.norm(pts - ref, axis=1)
            end = pts[first_minimum(-far, 1e-9 * float(far.max()))]  # the first of equally far points
        else:  # a link with nothing on it yet: beside the object
            end = np.asarray(away_from, float) + np.array([0.0, -2.0 * segment, 0.0])
        direction = end - np.asarray(away_from, float)
        if np.linalg.norm(direction) < 1e-12 * max(segment, 1e-300):
            direction = np.array([0.0, -1.0, 0.0])
        if self.planar:
            direction[2] = 0.0
        return free_origin(end, taken, segment, direction)

    def add_chained_joint(self, parent: str, origin, axis, type_: str = "revolute", stiffness: float = 100.0,
                          name: Optional[str] = None, child: Optional[str] = None) -> bool:
        """A joint from ``parent`` to a new link (``child``, default ``link<k>``): see :meth:`add_joint`."""
        if parent not in self.link_names():
            self.error = f"Joint parent: no link named {parent!r}"
            return False
        if type_ not in ("revolute", "prismatic"):
            self.error = f"Joint type: revolute or prismatic, not {type_!r}"
            return False
        child = child or self._free_name("link", self.link_names())
        return self.add_joint(parent, child, origin, axis, type_=type_, stiffness=stiffness, name=name)

    def rename_link(self, old: str, new: str) -> bool:
        """Rename a link everywhere (the joint whose child it is, its contacts, the joints it carries, ``links``)."""
        new = (new or "").strip()
        if not new:
            self.error = "Joint child: a link needs a name"
            return False
        if new == old:
            return True
        if new in self.link_names():
            self.error = f"Joint child: a link named {new!r} exists already"
            return False

        def change(m):
            for j in m.get("joints", []):
                for key in ("parent", "child"):
                    if j[key] == old:
                        j[key] = new
            for c in m.get("contacts", []):
                if c["link"] == old:
                    c["link"] = new
            for link in m.get("links", []):
                if link["name"] == old:
                    link["name"] = new
        return self.edit(change)
