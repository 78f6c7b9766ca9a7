"""One browser tab's state: its model, its decomposition, its sliders, its undo history.

Pure Python on top of :mod:`grasp_explorer.engine` (no viser here).  The rooms around it:

* :mod:`.edits` — every edit of the model document (contacts, joints, links, names), a function from
  a document to a new one; :class:`Session` applies it as one undoable step (:meth:`Session.revise`),
  its methods for them are in :mod:`.session_items`;
* :mod:`.coordinates` — y and z in the engine's or the paper's basis;
* :mod:`.dynamics_summary` — the closed loop's summary and step responses (Prattichizzo & Bicchi 1996).

An edit that makes the model invalid leaves the last valid state in place and reports the engine's
message; :meth:`Session.undo` steps back through valid states.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field
from typing import Any, Callable, Optional

import numpy as np

from grasp_explorer.engine import Decomposition, ModelError, PhysicsError, Response, command, decompose, load_model
from grasp_explorer.engine.contacts import PLANAR_ROWS
from grasp_explorer.engine.errors import error_text
from grasp_explorer.engine.optimize import contact_operators, friction_margins
from grasp_explorer.presets import DEFAULT_MODEL, preset_ids, read_preset

from . import coordinates, edits
from .compute import ComputeRefused
from .dynamics_summary import DynamicsSummary, Motion, TransientRun, dynamics_summary, transient_run
from .edits import (DEFAULT_COMPLIANCE, DEFAULT_FRICTION, EDITED, VECTOR_FIELDS, DraftSystem, EditRefused,
                    NoSuchItem, draft_system, file_stem, is_draft)
from .inputs import InputError
from .session_items import SessionItems
from .session_robot import SessionRobot
from .view_state import ContactRow, ForceFrame

__all__ = ["Session", "UNDO_DEPTH", "DEFAULT_COMPLIANCE", "DEFAULT_FRICTION", "VECTOR_FIELDS", "ContactRow",
           "DynamicsSummary", "Motion", "TransientRun"]

#: How many valid states ``undo`` can step back through.
UNDO_DEPTH = 50


@dataclass
class Session(SessionItems, SessionRobot):
    """The state of one tab (see the module docstring); its model's items and their edits are the methods
    of :class:`~.session_items.SessionItems`."""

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
    #: The robot uploaded last (a URDF or a zip: its meshes in memory), kept while the tab lives; its meshes
    #: draw the model whose ``robot.urdf_xml`` is its text (:func:`~grasp_explorer.frontend.uploads.uploaded_meshes`).
    robot_package: Optional[Any] = field(default=None, repr=False, compare=False)
    _drawn: Optional[tuple] = field(default=None, repr=False, compare=False)  # (document, system, drawn model)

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

    def _analyse(self, model: dict) -> tuple[Optional[Decomposition], Optional[DraftSystem]]:
        """``(decomposition, None)`` for a model that decomposes (by :attr:`analyser`), ``(None, draft)``
        for a draft (an object and no contacts yet: drawn, not decomposed); raises the engine's errors
        (and the analyser's :class:`~grasp_explorer.frontend.compute.ComputeRefused`) otherwise."""
        if is_draft(model) and (model.get("object") or {}).get("shape") is not None:
            return None, draft_system(model)
        if self.analyser is not None:
            return self.analyser(model), None
        return decompose(load_model(model)), None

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

    def revise(self, revision: Callable[..., dict], /, *args: Any, **kwargs: Any) -> bool:
        """Make ``revision(model, *args, **kwargs)`` (an edit of :mod:`.edits`: a document in, a new one out)
        the model, as one undoable edit.  Its :class:`~.edits.EditRefused` becomes ``error``, and so does
        a KeyError, IndexError, ValueError or TypeError ("edit refused: ..."); an unknown item's
        :class:`~.edits.NoSuchItem` (a KeyError) is raised.  A revision that returns its input is no edit."""
        try:
            candidate = revision(self.model, *args, **kwargs)
        except NoSuchItem:
            raise
        except EditRefused as exc:
            self.error = str(exc)
            return False
        except (KeyError, IndexError, ValueError, TypeError) as exc:
            self.error = f"edit refused: {exc}"
            return False
        if candidate is self.model:
            return True
        return self._apply(edits.mark_edited(candidate, self.loaded_as))

    def edit(self, change: Callable[[dict], Any]) -> bool:
        """Apply ``change(model_copy)`` (a function that edits a dict in place) as one undoable edit."""
        def changed(model: dict) -> dict:
            candidate = copy.deepcopy(model)
            change(candidate)
            return candidate
        try:
            return self.revise(changed)
        except NoSuchItem as exc:  # an in-place change's KeyError is refused like any other
            self.error = f"edit refused: {exc}"
            return False

    # ----------------------------------------------------------------- derived
    @property
    def system(self):
        """The decomposed system (a draft's :class:`DraftSystem`: its geometry, no matrices)."""
        return self.decomposition.system if self.decomposition is not None else self.draft

    @property
    def dims(self) -> dict[str, int]:
        if self.decomposition is None:  # a draft: no contact-force components yet
            return {"t": 0, "q": len(self.drawn_model.get("joints", [])), "h": 0, "e": 0, "p": 0}
        return self.decomposition.dims

    def _decomposed(self) -> Decomposition:
        """The decomposition; InputError for a draft (it says what is missing)."""
        if self.decomposition is None:
            raise InputError(f"not decomposed yet — {self.draft.missing}")
        return self.decomposition

    @property
    def planar(self) -> bool:
        """A planar model (d = 3): wrenches are (fx, fy, mz), object motions (Δx, Δy, Δθ_z)."""
        return bool(self.model.get("planar"))

    @property
    def current_wrench(self) -> np.ndarray:
        """The external wrench w: the one set (``wrench``), else the model's load."""
        return self.system.wrench if self.wrench is None else self.wrench

    # ------------------------------------------ y and z in a basis (.coordinates)
    def paper_basis_usable_for(self, kind: str = "y") -> bool:
        """Whether the model prints a basis for ``kind`` ("y": E, "z": P) that spans the engine's."""
        return coordinates.paper_basis_usable_for(self.decomposition, kind)

    @property
    def paper_basis_usable(self) -> bool:
        """Whether y can be read and set in the paper's basis (the model's ``paper_basis.E`` spans E)."""
        return self.paper_basis_usable_for("y")

    def to_engine(self, kind: str, basis: str, values) -> np.ndarray:
        """The engine's coordinates (``kind`` "y": in E, "z": in P) of ``values`` given in ``basis``
        ("engine" or "paper"); the session is not changed.  InputError (a ValueError) when they cannot be."""
        missing = getattr(self.draft, "missing", coordinates.NO_CONTACTS)
        return coordinates.to_engine(self.decomposition, kind, basis, values, missing)

    def from_engine(self, kind: str, basis: str, values) -> np.ndarray:
        """``values`` (the engine's coordinates of ``kind``) in ``basis``; the inverse of :meth:`to_engine`."""
        missing = getattr(self.draft, "missing", coordinates.NO_CONTACTS)
        return coordinates.from_engine(self.decomposition, kind, basis, values, missing)

    def y_in(self, basis: str = "engine") -> np.ndarray:
        """The active internal force's coordinates in ``basis``: "engine" (``y``, the decomposition's E)
        or "paper" (``y_paper`` with ``E y = E_paper y_paper``; InputError without a usable paper basis)."""
        return self.from_engine("y", basis, self.y).copy()

    def set_y_in(self, basis: str, values) -> None:
        """Set the active internal force from its coordinates in ``basis`` ("engine" or "paper")."""
        self.y = np.array(self.to_engine("y", basis, values), dtype=float)  # a new array (sliders write into it)

    def z_in(self, basis: str = "engine") -> np.ndarray:
        """The preload's coordinates in ``basis`` ("engine": ``z``; "paper": in the printed P)."""
        return self.from_engine("z", basis, self.z).copy()

    def set_z_in(self, basis: str, values) -> None:
        """Set the preload from its coordinates in ``basis`` ("engine" or "paper")."""
        self.z = np.array(self.to_engine("z", basis, values), dtype=float)

    # ------------------------------------------------------------------ forces
    def response(self) -> Response:
        """Contact forces and displacements for the current sliders (eq. 26, 31)."""
        return command(self.system, self._decomposed(), self.y, self.z, self.wrench)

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
        return np.array([v[0], v[1], 0.0, 0.0, 0.0, v[2]]) if v.size == 3 else v

    def load_share(self) -> np.ndarray:
        """The particular solution t_p = −G_K^R w (Bicchi eq. 31's first term) for the current wrench."""
        return -self._decomposed().GKR @ self.current_wrench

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

    # ---------------------------------------------------- dynamics (.dynamics_summary)
    def dynamics(self) -> DynamicsSummary:
        """The linearised dynamics of the current system (cached until the system changes); the engine's
        ModelError / PhysicsError as :func:`~.dynamics_summary.dynamics_summary` raises them."""
        dec = self._decomposed()
        if self._dynamics is None or self._dynamics[0] is not dec:
            self._dynamics = (dec, dynamics_summary(self.system))
        return self._dynamics[1]

    def transient(self, horizon: Optional[float] = None, samples: int = 300, set_points: bool = True,
                  wrench_step=None) -> TransientRun:
        """The closed loop's step response from the current equilibrium
        (:func:`~.dynamics_summary.transient_run`)."""
        return transient_run(self._decomposed(), self.dynamics(), self.y, self.z, self.current_wrench, horizon, samples,
                             set_points, wrench_step)

    # ------------------------------------------------------------ Build tab (frontend/panels/build.py)
    @property
    def edited(self) -> bool:
        return str(self.model.get("name", "")).endswith(EDITED)

    def new_model(self, model: dict) -> bool:
        """Start from a blank model (:func:`~grasp_explorer.frontend.edits.blank_model`): a draft until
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
