"""The bases a paper prints for ``E`` (and ``P``), and coordinates in them.

A model may carry ``paper_basis``: the columns of ``E`` (Bicchi eq. 25) and optionally of ``P``
(eq. 27) as a paper prints them, ``t`` entries each in the model's order of ``t``.  The engine's
own bases are orthonormal and anchored (:func:`grasp_explorer.engine.linalg.canonical_basis`), so
the coordinates ``y`` the paper gives (§7.2: ``y = (-0.3, 0)``) are not the engine's.  Both bases
describe the same active force ``E y = E_paper y_paper`` when their columns span the same space,
and then the change of coordinates is exact: ``y = R y_paper`` with ``E R = E_paper``.

* :func:`printed_columns_problem` checks printed columns on their own (the model's validation:
  at least one column, no zero column, full column rank decided on unit columns);
* :func:`check_printed_basis` checks them against the decomposition: the right number of entries
  and of columns, and the same span, by principal angles.  A printed basis that no longer spans
  the engine's (an edit changed the stiffness, the contacts or the joints) is *unusable*: the
  decomposition carries a warning and no coordinates are converted;
* :func:`from_paper` and :func:`to_paper` convert coordinates (``y`` for ``E``, ``z`` for ``P``);
* :func:`coordinate_units` gives the unit of each coordinate, in either basis.

**Units.**  ``t`` mixes forces and torques, so the entries of a basis vector carry units.  A
column of the engine's basis is anchored to one component of ``t`` (a positive entry there, see
``basis_labels``): its coordinate has that component's unit (a force component: the model's force
unit; a torque about a normal: force·length), and the other entries are ratios to it.  A printed
column is a list of plain numbers: where it has a nonzero force entry its coordinate is a force
(its force entries are pure numbers, its torque entries then lengths in the model's length unit,
like the ``±4a`` of §7's preloads); a column acting on torques only has a coordinate in
force·length.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Optional, Sequence

import numpy as np

from .documents import Matrix, optional
from .errors import ModelError
from .linalg import DEFAULT_RTOL, EPS, matrix_norm, numerical_rank, principal_angles

#: A :class:`~grasp_explorer.engine.decomposition.Decomposition` (not imported: it imports this module).
Decomposition = Any

#: Default relative precision of printed entries (``paper_basis.precision``): exact fractions and
#: integers, as the §7 presets print them, span to rounding.
DEFAULT_PRECISION = 1e-8
#: What each coordinate is called, by basis.
COORDINATE = {"E": "y", "P": "z"}
#: The largest tolerance (rad) on the principal angles: a principal angle is at most pi/2, so a printed
#: basis too ill-conditioned for its precision would count as spanning whatever it spans.  (A basis
#: printed to two decimals, precision 5e-2, condition ~3, needs 0.14 rad.)
MAX_TOLERANCE = 0.2


@dataclass
class PrintedBasis:
    """One printed basis (E of Bicchi eq. 25 or P of eq. 27) checked against the engine's."""

    #: The columns as printed (``t x k``, basis vectors as columns).
    columns: Matrix
    #: Whether they span exactly the engine's basis (only then are coordinates converted).
    usable: bool
    #: The largest principal angle (rad) between the two spans; None when the dimensions differ.
    angle: Optional[float]
    #: The angle below which the spans count as equal (the precision times the columns' condition).
    tolerance: float
    #: ``R`` (``k x k``) with ``E R = E_paper``: engine coordinates ``= R @`` paper coordinates (when usable).
    from_paper: Optional[Matrix]
    #: ``R^-1``: paper coordinates ``= R^-1 @`` engine coordinates (when usable).
    to_paper: Optional[Matrix]
    #: The unit of each paper coordinate (see the module docstring).
    units: list[str]
    #: Why it is unusable (None when usable).
    problem: Optional[str]


@dataclass
class PaperBasis:
    """The model's ``paper_basis`` checked against its decomposition (Bicchi eq. 25, 27)."""

    E: PrintedBasis
    #: The printed P (null when the model gives none).
    P: Optional[PrintedBasis] = None
    source: Optional[str] = optional(description="Where the paper prints these bases.")


def printed_columns_problem(columns: Sequence[Sequence[float]], rtol: float = DEFAULT_RTOL) -> Optional[str]:
    """What is wrong with printed basis columns on their own (None: nothing), no equation.

    Each column is a list of ``t`` numbers; there must be at least one, none zero, no more columns
    than entries, and the columns must be independent: the rank is decided on the columns scaled
    to unit length (so a column's units or size do not matter), against ``rtol`` times their norm.

    >>> printed_columns_problem([[0, 2, 0, 0, -1, 0]])
    >>> printed_columns_problem([[1, 0, -1], [2, 0, -2]])
    'the columns are not independent (rank 1 of 2 columns)'
    """
    m = np.asarray(columns, dtype=float)
    if m.ndim != 2 or m.shape[0] == 0 or m.shape[1] == 0:
        return "needs at least one column of at least one entry"
    m = m.T  # entries x columns
    n, k = m.shape
    norms = np.linalg.norm(m, axis=0)
    if np.any(norms == 0.0):
        return f"column {int(np.argmin(norms))} is zero"
    if k > n:
        return f"{k} columns of {n} entries cannot be independent"
    scaled = m / norms  # unit columns: no column is "small" beside another
    rank = numerical_rank(scaled, matrix_norm(scaled), rtol)
    if rank < k:
        return f"the columns are not independent (rank {rank} of {k} columns)"
    return None


def coordinate_units(dec: Decomposition, which: str, paper: bool = False) -> list[str]:
    """The unit of each coordinate of ``E`` (``y``) or ``P`` (``z``), in the engine's basis or (``paper``)
    the printed one (see the module docstring; Bicchi eq. 31).  ``""`` where the layout does not say
    (a model given by raw matrices).

    >>> from grasp_explorer import load_model, decompose
    >>> dec = decompose(load_model("models/bicchi_7_4_limb_and_chest.json"))
    >>> coordinate_units(dec, "E"), coordinate_units(dec, "P")
    (['N', 'N', 'N'], ['N·mm', 'N·mm', 'N·mm'])
    >>> coordinate_units(dec, "E", paper=True)
    ['N', 'N', 'N']
    """
    units = dec.system.units
    by_kind = {"force": units["force"], "torque": f"{units['force']}·{units['length']}"}
    layout = dec.layout
    if not paper:
        pivots = dec.E_pivots if which == "E" else dec.P_pivots
        return [by_kind.get(layout[i]["kind"], "") for i in pivots]
    printed = _printed(dec, which)
    if printed is None:
        return []
    cols = np.asarray(printed.columns, dtype=float)
    out = []
    for col in cols.T:
        kinds = {layout[i]["kind"] for i in np.flatnonzero(col)} if col.size == len(layout) else set()
        out.append(by_kind["force"] if "force" in kinds else by_kind["torque"] if kinds == {"torque"} else "")
    return out


def check_printed_basis(basis: np.ndarray, columns: Sequence[Sequence[float]], which: str,
                        precision: float = DEFAULT_PRECISION) -> PrintedBasis:
    """Check printed ``columns`` (lists of ``t`` numbers) against the engine's ``basis`` (``t x k``) of
    ``which`` (``"E"``, Bicchi eq. 25, or ``"P"``, eq. 27): usable when the entries and columns are as
    many as the basis has and the largest principal angle between the spans is below
    ``precision`` times the condition number of the unit-scaled columns (at least 1e3 rounding units);
    unusable when that tolerance reaches :data:`MAX_TOLERANCE`.

    >>> E = np.array([[1.0], [0.0], [-1.0], [0.0]]) / 2 ** 0.5
    >>> ok = check_printed_basis(E, [[2, 0, -2, 0]], "E")
    >>> ok.usable, ok.from_paper.round(6).tolist()
    (True, [[2.828427]])
    >>> bad = check_printed_basis(E, [[1, 0, 1, 0]], "E")
    >>> bad.usable
    False
    >>> print(bad.problem)
    paper_basis.E does not span the engine's E: largest principal angle 1.57 rad > tolerance 1e-08 rad
    """
    m = np.asarray(columns, dtype=float).T
    t, k = basis.shape
    n_entries, n_cols = m.shape
    units = [""] * n_cols
    name = f"paper_basis.{which}"

    def unusable(problem: str, angle: Optional[float] = None, tol: float = 0.0) -> PrintedBasis:
        return PrintedBasis(columns=m, usable=False, angle=angle, tolerance=tol, from_paper=None, to_paper=None,
                            units=units, problem=problem)

    if n_entries != t:
        return unusable(f"{name} has {n_entries} entries per column, but the system has t = {t} "
                        "contact-force components")
    if n_cols != k:
        return unusable(f"{name} has {n_cols} columns, but dim {which} = {k}")
    problem = printed_columns_problem(m.T)  # the model's own check (zero columns, rank on unit columns)
    if problem is not None:
        return unusable(f"{name}: {problem}")
    unit = m / np.linalg.norm(m, axis=0)  # unit columns: the condition and the angles do not depend on their sizes
    s = np.linalg.svd(unit, compute_uv=False)
    tol = max(float(precision), 1e3 * EPS) * float(s[0] / s[-1])  # s[-1] > 0: the columns are independent
    angle = float(np.max(principal_angles(unit, basis)))
    if not tol < MAX_TOLERANCE:
        return unusable(f"{name} is too ill-conditioned for its precision (tolerance {tol:.3g} rad "
                        f">= {MAX_TOLERANCE:g} rad)", angle, tol)
    if not angle <= tol:
        return unusable(f"{name} does not span the engine's {which}: largest principal angle {angle:.3g} rad "
                        f"> tolerance {tol:.3g} rad", angle, tol)
    R = np.linalg.lstsq(basis, m, rcond=None)[0]  # exact: the spans are equal
    return PrintedBasis(columns=m, usable=True, angle=angle, tolerance=tol, from_paper=R, to_paper=np.linalg.inv(R),
                        units=units, problem=None)


def paper_basis_of(dec: Decomposition, spec: Any) -> PaperBasis:
    """The model's ``paper_basis`` (``spec``: its :class:`~grasp_explorer.engine.model.PaperBasisSpec`)
    checked against ``dec`` (Bicchi eq. 25 and 27); an unusable part adds a warning to ``dec``.

    >>> from grasp_explorer import load_model, decompose
    >>> dec = decompose(load_model("models/bicchi_7_2_two_joint_hand.json"))
    >>> dec.paper_basis.E.usable, dec.paper_basis.P is None
    (True, True)
    """
    pb = PaperBasis(E=check_printed_basis(dec.E, spec.E, "E", spec.precision), source=spec.source)
    if spec.P is not None:
        pb.P = check_printed_basis(dec.P, spec.P, "P", spec.precision)
    dec.paper_basis = pb
    for which in ("E", "P"):
        printed = getattr(pb, which)
        if printed is None:
            continue
        printed.units = coordinate_units(dec, which, paper=True)
        if not printed.usable:
            dec.warnings.append(f"unusable: {printed.problem} (an edit changed the system?); "
                                f"{COORDINATE[which]} is given in the engine's basis only")
    return pb


def _printed(dec: Decomposition, which: str) -> Optional[PrintedBasis]:
    if which not in COORDINATE:
        raise ValueError(f"which must be 'E' or 'P', not {which!r}")
    pb = getattr(dec, "paper_basis", None)
    return None if pb is None else getattr(pb, which)


def paper_basis_usable(dec: Decomposition, which: str = "E") -> bool:
    """Whether the model prints ``which`` (``"E"``: Bicchi eq. 25, ``"P"``: eq. 27) and the printed
    columns span the engine's.

    >>> from grasp_explorer import load_model, decompose
    >>> dec = decompose(load_model("models/bicchi_7_2_two_joint_hand.json"))
    >>> paper_basis_usable(dec, "E"), paper_basis_usable(dec, "P")
    (True, False)
    """
    printed = _printed(dec, which)
    return printed is not None and printed.usable


def check_paper_basis(dec: Decomposition, which: str = "E", field: str = "basis") -> PrintedBasis:
    """The model's printed ``which`` (``"E"``: Bicchi eq. 25, ``"P"``: eq. 27) if it is usable; otherwise a
    :class:`ModelError` naming ``field`` (the REST API's 422 at ``basis``).

    >>> from grasp_explorer import load_model, decompose
    >>> dec = decompose(load_model("models/two_arm_hug.json"))
    >>> check_paper_basis(dec, "E")
    Traceback (most recent call last):
    ...
    grasp_explorer.engine.errors.ModelError: basis: the model gives no paper basis for E (paper_basis.E)
    """
    printed = _printed(dec, which)
    if printed is None:
        raise ModelError.single((field,), f"the model gives no paper basis for {which} (paper_basis.{which})")
    if not printed.usable:
        raise ModelError.single((field,), f"the paper basis of {which} is unusable: {printed.problem}")
    return printed


def _vector(value: Any, n: int, name: str) -> np.ndarray:
    """``value`` as a vector of ``n`` finite numbers, or a :class:`ModelError` naming ``name``."""
    try:
        v = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ModelError.single((name,), f"must be a list of {n} numbers") from None
    if v.ndim == 0 and n == 1:
        v = v.reshape(1)
    if v.ndim != 1 or v.size != n:
        raise ModelError.single((name,), f"must have {n} entries, got {v.size if v.ndim == 1 else v.shape}")
    if not np.all(np.isfinite(v)):
        raise ModelError.single((name,), "must contain finite numbers only (no NaN or infinity)")
    return v


def from_paper(dec: Decomposition, which: str, coordinates: Sequence[float], field: str = "basis") -> np.ndarray:
    """Engine coordinates of the force given in the paper's basis: ``y`` with ``E y = E_paper y_paper``
    (``which`` ``"E"``, Bicchi eq. 31) or ``z`` with ``P z = P_paper z_paper`` (``"P"``).  Raises
    :class:`ModelError` naming ``field`` when there is no usable printed basis.

    §7.2's command ``y = (-0.3, 0)`` in the paper's basis::

        >>> from grasp_explorer import load_model, decompose, command
        >>> s = load_model("models/bicchi_7_2_two_joint_hand.json")
        >>> dec = decompose(s)
        >>> r = command(s, dec, from_paper(dec, "E", [-0.3, 0]))
        >>> [round(float(x), 2) for x in r.dq], [round(float(x), 2) for x in r.t[[1, 4, 5]]]
        ([1.95, -1.95], [0.22, -0.61, -1.65])
    """
    printed = check_paper_basis(dec, which, field)
    k = np.asarray(printed.from_paper).shape[0]
    return np.asarray(printed.from_paper) @ _vector(coordinates, k, COORDINATE[which])


def to_paper(dec: Decomposition, which: str, coordinates: Sequence[float], field: str = "basis") -> np.ndarray:
    """Paper coordinates of a force given in the engine's basis (the inverse of :func:`from_paper`;
    Bicchi eq. 31).

    >>> from grasp_explorer import load_model, decompose
    >>> dec = decompose(load_model("models/bicchi_7_2_two_joint_hand.json"))
    >>> [round(float(x), 12) + 0.0 for x in to_paper(dec, "E", from_paper(dec, "E", [-0.3, 0]))]
    [-0.3, 0.0]
    """
    printed = check_paper_basis(dec, which, field)
    k = np.asarray(printed.to_paper).shape[0]
    return np.asarray(printed.to_paper) @ _vector(coordinates, k, COORDINATE[which])


def engine_coordinates(dec: Decomposition, basis: str, y: Optional[Sequence[float]] = None,
                       z: Optional[Sequence[float]] = None, field: str = "basis"
                       ) -> tuple[Optional[np.ndarray], Optional[np.ndarray]]:
    """``(y, z)`` in the engine's bases, given in ``basis``: ``"engine"`` (returned as given) or ``"paper"``
    (the model's printed E and P, Bicchi eq. 25 and 27; converted by :func:`from_paper`).  With
    ``"paper"`` the printed E must be usable even without ``y`` (a :class:`ModelError` naming ``field``).

    >>> from grasp_explorer import load_model, decompose
    >>> dec = decompose(load_model("models/bicchi_7_2_two_joint_hand.json"))
    >>> y, z = engine_coordinates(dec, "paper", [-0.3, 0])
    >>> [round(float(x), 12) + 0.0 for x in to_paper(dec, "E", y)], z
    ([-0.3, 0.0], None)
    """
    if basis != "paper":
        return y, z
    check_paper_basis(dec, "E", field)
    return (None if y is None else from_paper(dec, "E", y, field),
            None if z is None else from_paper(dec, "P", z, field))
