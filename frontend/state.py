"""Links to a state: the page URL's query names a model and the sliders, and a tab's state gives a query.

``/?preset=bicchi_7_2_two_joint_hand&y=0.5,0`` opens §7.2 with y = (0.5, 0).  The parameters:

``preset``
    a preset id (a file name in ``models/`` without ``.json``);
``model``
    instead of ``preset``: the SHA-256 hash of an edited or uploaded model kept by the server's
    :class:`~grasp_explorer.frontend.model_store.ModelStore` (in memory: lost on restart);
``y``, ``z``
    the active internal forces and the preloads, comma-separated, in the basis named by ``basis``;
``w``
    the external wrench: 6 numbers (fx, fy, fz, mx, my, mz), or 3 (fx, fy, mz) for a planar model;
``basis``
    the basis of ``y`` and ``z``: ``engine`` (the default: the columns of E and P as the engine
    returns them, the Explore tab's sliders in their default basis) or ``paper`` (the columns the
    model's ``paper_basis`` prints; the tab then shows its sliders in that basis).  A link taken
    from a tab uses the basis its panel shows (:func:`link_basis`).

Pure Python over :class:`~grasp_explorer.frontend.session.Session` (no viser): :func:`parse_query`
and :func:`format_query` turn a query into a :class:`LinkState` and back, :func:`capture` takes a
session's state, :func:`apply` puts one into a session.  Every query is bounded
(:data:`MAX_QUERY_CHARS`, :data:`MAX_FIELDS`, :data:`MAX_VALUES` per vector, finite numbers within
±:data:`MAX_MAGNITUDE`); a bad parameter is a problem that names it, never an exception, and the
tab opens on what is left (the default preset when the model itself is bad).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Optional, Sequence
from urllib.parse import parse_qsl, quote

import numpy as np

from grasp_explorer.presets import preset_ids, read_preset

from .inputs import MAX_MAGNITUDE
from .model_store import HASH_PATTERN, ModelStore, ModelStoreError
from .rounding import vector_text
from .session import Session

#: The longest query read (characters after ``?``); a longer one is ignored as a whole.
MAX_QUERY_CHARS = 4096
#: At most this many ``name=value`` pairs in a query.
MAX_FIELDS = 32
#: At most this many numbers in ``y``, ``z`` or ``w``.
MAX_VALUES = 64
#: The parameters this module reads.
PARAMETERS = ("preset", "model", "y", "z", "w", "basis")
#: Parameters of Viser's own page (and the access token, which the server takes before the page):
#: not ours, passed over in silence.
FOREIGN = frozenset({"websocket", "darkMode", "playbackPath", "initialCameraPosition", "initialCameraLookAt",
                     "initialCameraUp", "logCamera", "showStats", "token", "synchronizedVideoOverlay",
                     "synchronizedVideoTimeDisplay", "hideViserLogo", "fixedDpr"})


@dataclass(frozen=True)
class LinkState:
    """What a link says (None: not given)."""

    preset: Optional[str] = None
    model: Optional[str] = None  # a ModelStore hash
    y: Optional[tuple[float, ...]] = None
    z: Optional[tuple[float, ...]] = None
    w: Optional[tuple[float, ...]] = None
    basis: str = "engine"

    @property
    def empty(self) -> bool:
        return self == LinkState()


@dataclass(frozen=True)
class Basis:
    """A basis in which a link gives y and z: ``to_engine(session, kind, values)`` turns a link's
    numbers (``kind`` "y" or "z") into the session's (the engine's E and P) coordinates,
    ``from_engine`` the other way; each raises ValueError (with a message for the panel) when it cannot."""

    description: str
    to_engine: Callable[[Session, str, np.ndarray], np.ndarray]
    from_engine: Callable[[Session, str, np.ndarray], np.ndarray]


def _same(session: Session, kind: str, values: np.ndarray) -> np.ndarray:
    return np.asarray(values, float)


def _from_paper(session: Session, kind: str, values: np.ndarray) -> np.ndarray:
    return session.to_engine(kind, "paper", values)  # InputError (a ValueError) without a usable paper basis


def _to_paper(session: Session, kind: str, values: np.ndarray) -> np.ndarray:
    return session.from_engine(kind, "paper", values)


#: The bases a link's ``basis=`` may name.
BASES: dict[str, Basis] = {
    "engine": Basis("the columns of E and P as the engine gives them (the sliders' default basis)", _same, _same),
    "paper": Basis("the columns the paper prints (the model's paper_basis: E y = E_paper y_paper)",
                   _from_paper, _to_paper),
}


def link_basis(session: Session, shown: Optional[str] = None) -> str:
    """The basis a link of ``session`` gives y and z in: the one its Explore tab shows (``shown``: the
    tab's view state's ``coordinates``; default the session's ``shown_basis``) when that can express every
    nonzero y and z of it (a paper may print E but no P), else the engine's."""
    basis = session.shown_basis if shown is None else shown
    if basis == "engine" or session.decomposition is None or not session.paper_basis_usable_for("y"):
        return "engine"  # (the sliders show the engine's basis when the printed E is not usable)
    for kind, vec in (("y", session.y), ("z", session.z)):
        if np.any(vec) and not session.paper_basis_usable_for(kind):
            return "engine"
    return basis


def parse_basis(value: str) -> str:
    """The ``basis`` parameter checked against :data:`BASES` (ValueError naming the known ones)."""
    if value not in BASES:
        raise ValueError(f"basis: unknown basis {value[:32]!r} (known: {', '.join(sorted(BASES))})")
    return value


def parse_numbers(name: str, text: str) -> tuple[float, ...]:
    """Comma-separated numbers: finite, within ±MAX_MAGNITUDE, at most MAX_VALUES (ValueError naming ``name``)."""
    parts = text.split(",")
    if len(parts) > MAX_VALUES:
        raise ValueError(f"{name}: at most {MAX_VALUES} numbers, the link gives {len(parts)}")
    out = []
    for k, part in enumerate(parts):
        try:
            x = float(part.strip())
        except ValueError:
            raise ValueError(f"{name}: entry {k + 1} is not a number ({part[:24]!r})") from None
        if not math.isfinite(x) or abs(x) > MAX_MAGNITUDE:
            raise ValueError(f"{name}: entry {k + 1} must be finite and within ±{MAX_MAGNITUDE:g} ({part[:24]!r})")
        out.append(0.0 if x == 0 else x)
    return tuple(out)


def parse_query(query: str, presets: Optional[Sequence[str]] = None) -> tuple[LinkState, list[str]]:
    """The :class:`LinkState` of a URL query (with or without its ``?``) and the problems found, one
    line each naming its parameter; a bad parameter is left out of the state.  ``presets``: the
    known preset ids (default: the installed presets)."""
    query = query[1:] if query.startswith("?") else query
    if not query:
        return LinkState(), []
    if len(query) > MAX_QUERY_CHARS:
        return LinkState(), [f"the link's query is longer than {MAX_QUERY_CHARS} characters: ignored"]
    try:
        pairs = parse_qsl(query, keep_blank_values=True, max_num_fields=MAX_FIELDS)
    except ValueError:
        return LinkState(), [f"the link has more than {MAX_FIELDS} parameters: ignored"]
    known = preset_ids() if presets is None else list(presets)
    problems: list[str] = []
    seen: dict[str, str] = {}
    for name, value in pairs:
        if name in FOREIGN:
            continue
        if name not in PARAMETERS:
            problems.append(f"{name[:32]!r}: unknown parameter (known: {', '.join(PARAMETERS)})")
            continue
        if name in seen:
            problems.append(f"{name}: given more than once (the first is used)")
            continue
        seen[name] = value
    fields: dict = {}
    names_model = "preset" in seen or "model" in seen
    if "preset" in seen and "model" in seen:
        problems.append("preset, model: give one of them, not both (both ignored)")
        seen.pop("preset"), seen.pop("model")
    if "preset" in seen:
        if seen["preset"] in known:
            fields["preset"] = seen["preset"]
        else:
            problems.append(f"preset: no preset named {seen['preset'][:64]!r}")
    if "model" in seen:
        if HASH_PATTERN.fullmatch(seen["model"]):
            fields["model"] = seen["model"]
        else:
            problems.append("model: not a model hash (64 hexadecimal digits)")
    for name in ("y", "z", "w"):
        if name in seen:
            try:
                fields[name] = parse_numbers(name, seen[name])
            except ValueError as exc:
                problems.append(str(exc))
    if "basis" in seen:
        try:
            fields["basis"] = parse_basis(seen["basis"])
        except ValueError as exc:
            problems.append(str(exc))
    if names_model and "preset" not in fields and "model" not in fields:
        given = [n for n in ("y", "z", "w") if fields.pop(n, None) is not None]
        if given:
            problems.append(f"{', '.join(given)}: not applied (they belong to the model the link names)")
    return LinkState(**fields), problems


def format_query(state: LinkState) -> str:
    """The query (without ``?``) that :func:`parse_query` reads back as ``state``, its numbers rounded
    by :func:`~grasp_explorer.frontend.rounding.shown_values` (12 significant digits of each vector's
    largest, −0 as 0: no ``1.9999999999999998``); formatting what it reads back gives the same query."""
    parts = []
    if state.preset is not None:
        parts.append(f"preset={quote(state.preset, safe='')}")
    if state.model is not None:
        parts.append(f"model={state.model}")
    for name in ("y", "z", "w"):
        values = getattr(state, name)
        if values is not None:
            parts.append(f"{name}=" + vector_text(values))
    if state.basis != "engine":
        parts.append(f"basis={quote(state.basis, safe='')}")
    return "&".join(parts)


def is_preset_model(session: Session) -> bool:
    """The session shows its preset unedited (so a link can name the preset)."""
    if session.preset is None or session.preset not in preset_ids():
        return False
    return read_preset(session.preset) == session.model


def capture(session: Session, store: ModelStore, basis: Optional[str] = None) -> LinkState:
    """The link state of ``session``: its preset (or, for a model that is no preset, its hash in
    ``store``, which stores it), its nonzero y and z in ``basis`` (default :func:`link_basis`: the
    basis its panel shows), its wrench if set.
    ModelStoreError: the model is too large to be stored; ValueError: ``basis`` cannot express it."""
    basis = link_basis(session) if basis is None else parse_basis(basis)
    if is_preset_model(session):
        preset, model = session.preset, None
    else:
        preset, model = None, store.put(session.model)
    vectors = {}
    for kind, vec in (("y", session.y), ("z", session.z)):
        vec = np.asarray(vec, float)
        vectors[kind] = (tuple(float(v) for v in BASES[basis].from_engine(session, kind, vec))
                         if vec.size and np.any(vec) else None)
    w = None if session.wrench is None else tuple(float(v) for v in session.wrench)
    return LinkState(preset=preset, model=model, y=vectors["y"], z=vectors["z"], w=w, basis=basis)


def apply(session: Session, state: LinkState, store: ModelStore) -> list[str]:
    """Put ``state`` into ``session``: load its preset or stored model (with nothing to undo), then
    set y, z and w.  Returns the problems (one line each, naming the parameter); what cannot be
    applied is left as the session had it (a model that cannot be loaded: the session's own, and
    then the link's y, z and w, which belong to that model, are not applied)."""
    problems: list[str] = []
    loaded = True
    if state.model is not None:
        model = store.get(state.model)
        if model is None:
            problems.append(f"model: no model {state.model[:12]}… is stored on this server (edited models are "
                            "kept in memory, the least recently used dropped past the store's limits, and all "
                            "lost when the server restarts)")
            loaded = False
        elif not session.load_model_dict(model):
            problems.append(f"model: the stored model does not load ({session.error})")
            loaded = False
    elif state.preset is not None:
        try:
            session.load_preset(state.preset)
        except KeyError:
            problems.append(f"preset: no preset named {state.preset[:64]!r}")
            loaded = False
    if state.model is not None or state.preset is not None:
        session.history.clear()  # a tab opened on a link has nothing to undo
    if not loaded:
        given = [n for n in ("y", "z", "w") if getattr(state, n) is not None]
        if given:
            problems.append(f"{', '.join(given)}: not applied (they belong to the model the link names)")
        return problems
    dims = session.dims
    for kind, size in (("y", dims["e"]), ("z", dims["p"])):
        values = getattr(state, kind)
        if values is None:
            continue
        if len(values) != size:
            what = "active internal forces (e)" if kind == "y" else "preloads (p)"
            problems.append(f"{kind}: this model has {size} {what}; the link gives {len(values)} numbers — ignored")
            continue
        try:
            vec = np.asarray(BASES[state.basis].to_engine(session, kind, np.asarray(values, float)), float)
        except ValueError as exc:
            problems.append(f"{kind}: {exc}")
            continue
        if kind == "y":
            session.y = vec.copy()
        else:
            session.z = vec.copy()
    if state.basis != "engine" and session.paper_basis_usable_for("y"):
        session.shown_basis = state.basis  # the panel shows the sliders in the link's basis
    if state.w is not None:
        d = 3 if session.planar else 6
        if len(state.w) != d:
            problems.append("w: " + ("a planar model's wrench is 3 numbers (fx, fy, mz)" if session.planar
                                     else "the wrench is 6 numbers (fx, fy, fz, mx, my, mz)")
                            + f"; the link gives {len(state.w)} — ignored")
        else:
            session.wrench = np.asarray(state.w, float).copy()
    return problems


def link_problems_text(problems: list[str]) -> str:
    """The panel's message about a link's problems."""
    return "The link could not be followed entirely: " + "; ".join(problems) + "."


__all__ = ["LinkState", "Basis", "BASES", "link_basis", "ModelStoreError", "parse_query", "format_query", "capture", "apply",
           "parse_numbers", "parse_basis", "is_preset_model", "link_problems_text"]
