"""The coordinates of y and z in a basis: the engine's (the decomposition's orthonormal E and P) or the
paper's printed one (the model's ``paper_basis``, :mod:`grasp_explorer.engine.paper_basis`).

The active internal force is ``E y`` and the preload ``P z`` (Bicchi 1993 eq. 26, 31); a model that
prints the paper's basis gives ``E_paper y_paper = E y`` for the same force.  These functions check and
convert coordinates for one decomposition; they change nothing (the session keeps y and z).
Pure Python over the engine, no viser.
"""

from __future__ import annotations

from typing import Optional

import numpy as np

from grasp_explorer.engine import Decomposition
from grasp_explorer.engine.paper_basis import from_paper, paper_basis_usable, to_paper

from .inputs import InputError

#: The basis of each kind of coordinates ("y": the active internal forces E, "z": the preloads P).
KINDS = {"y": "E", "z": "P"}
#: The bases coordinates are given in.
BASES = ("engine", "paper")
#: Why a model without a decomposition has no coordinates, when its draft does not say.
NO_CONTACTS = "it has no contacts"


def paper_basis_usable_for(decomposition: Optional[Decomposition], kind: str = "y") -> bool:
    """Whether the model prints a basis for ``kind`` ("y": E, "z": P) that spans the engine's."""
    return paper_basis_usable(decomposition, KINDS[kind])


def check_basis(decomposition: Optional[Decomposition], kind: str, basis: str, missing: str = NO_CONTACTS) -> None:
    """InputError (a ValueError) unless coordinates of ``kind`` can be given in ``basis`` for this
    decomposition (``missing``: what a model not decomposed yet lacks)."""
    if kind not in KINDS:
        raise InputError(f"kind: must be 'y' or 'z', not {kind!r}")
    if basis not in BASES:
        raise InputError(f"basis: must be 'engine' or 'paper', not {basis!r}")
    if decomposition is None:
        raise InputError(f"{kind}: the model is not decomposed yet — {missing}")
    if basis == "paper" and not paper_basis_usable_for(decomposition, kind):
        which = KINDS[kind]
        pb = decomposition.paper_basis
        printed = None if pb is None else getattr(pb, which)
        why = ("the model prints no basis for " + which if printed is None else printed.problem)
        raise InputError(f"basis: {kind} cannot be given in the paper's basis: {why}")


def checked(decomposition: Optional[Decomposition], kind: str, basis: str, values,
            missing: str = NO_CONTACTS) -> np.ndarray:
    """``values`` as a vector of ``kind``'s size (e for y, p for z), finite and at most 1e12 in size."""
    check_basis(decomposition, kind, basis, missing)
    n = decomposition.dims["e" if kind == "y" else "p"]
    try:
        v = np.asarray(values, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise InputError(f"{kind}: not a list of numbers ({str(values)[:80]})") from None
    if v.size != n or not np.all(np.isfinite(v)) or np.any(np.abs(v) > 1e12):
        raise InputError(f"{kind}: needs {n} finite numbers (|value| ≤ 1e12), got {v.size}: {str(values)[:80]}")
    return v


def to_engine(decomposition: Optional[Decomposition], kind: str, basis: str, values,
              missing: str = NO_CONTACTS) -> np.ndarray:
    """The engine's coordinates (``kind`` "y": in E, "z": in P) of ``values`` given in ``basis``."""
    v = checked(decomposition, kind, basis, values, missing)
    return v if basis == "engine" else from_paper(decomposition, KINDS[kind], v)


def from_engine(decomposition: Optional[Decomposition], kind: str, basis: str, values,
                missing: str = NO_CONTACTS) -> np.ndarray:
    """``values`` (the engine's coordinates of ``kind``) in ``basis``; the inverse of :func:`to_engine`."""
    v = checked(decomposition, kind, basis, values, missing)
    return v if basis == "engine" else to_paper(decomposition, KINDS[kind], v)
