"""Errors raised by the engine: every one names the field it is about.

This module is the one home of error formatting: a field path as text
(:func:`format_loc`), a :class:`ModelError` as a list of problems (the shape of
FastAPI's 422 ``detail``: :meth:`ModelError.problems`), under a prefix
(:meth:`ModelError.prefixed`), from pydantic's errors
(:meth:`ModelError.from_pydantic`), any engine error as one line for a
person (:func:`error_text`: the CLI, the explorer's panel, a sweep's error column), and the
message for JSON nested too deeply to be read (:func:`nested_json_text`: the REST API's 422 and
the explorer's uploads say the same), with the depth check that readers of parsed JSON use
(:func:`json_depth`, :data:`MAX_JSON_DEPTH`).
"""

from __future__ import annotations

from typing import Any, Iterable, Optional, Sequence

#: How deeply JSON from a client may nest (arrays and objects inside each other) where the explorer
#: reads it: an uploaded model or sweep table, a model stored for a link.  A preset nests at most 5
#: levels (the model, its object, the object's shape, its points, a point), a sweep table's sweep 2 more; the
#: bound keeps whatever handles the parsed value (copying, comparing, writing it as JSON again, all
#: recursive) far from Python's recursion limit, which the JSON decoder alone stops at.
MAX_JSON_DEPTH = 64
#: What every message about JSON nested too deeply starts with (REST API and explorer alike).
NESTED_JSON = "JSON nested too deeply"


def format_loc(loc: Sequence[Any]) -> str:
    """``("contacts", 2, "normal")`` -> ``"contacts[2].normal"``."""
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            out += ("." if out else "") + str(part)
    return out or "(model)"


class ModelError(ValueError):
    """A model (or a call's arguments) is invalid.

    ``errors`` is a list of ``{"loc": tuple, "msg": str, "type": str}``, in the
    shape FastAPI uses for its 422 ``detail`` entries, one per problem found.
    """

    def __init__(self, errors: Iterable[dict[str, Any]]):
        self.errors = [
            {"loc": tuple(e.get("loc", ())), "msg": str(e["msg"]), "type": e.get("type", "value_error")}
            for e in errors
        ]
        if not self.errors:
            self.errors = [{"loc": (), "msg": "invalid model", "type": "value_error"}]
        super().__init__("; ".join(f"{format_loc(e['loc'])}: {e['msg']}" for e in self.errors))

    @classmethod
    def single(cls, loc: Sequence[Any], msg: str, type_: str = "value_error") -> "ModelError":
        """One problem at ``loc``."""
        return cls([{"loc": tuple(loc), "msg": msg, "type": type_}])

    @classmethod
    def from_pydantic(cls, exc: Any, prefix: Sequence[Any] = ()) -> "ModelError":
        """The problems of a ``pydantic.ValidationError`` (its ``errors()``), under ``prefix``."""
        return cls({"loc": tuple(prefix) + tuple(e["loc"]), "msg": e["msg"], "type": e["type"]}
                   for e in exc.errors())

    def prefixed(self, prefix: Sequence[Any]) -> "ModelError":
        """The same problems with ``prefix`` before each field path."""
        return ModelError({**e, "loc": tuple(prefix) + e["loc"]} for e in self.errors)

    def problems(self, prefix: Sequence[Any] = ()) -> list[dict[str, Any]]:
        """The problems as JSON-ready dicts ``{"loc": list, "msg", "type"}``, under ``prefix``."""
        return [{"loc": [*prefix, *e["loc"]], "msg": e["msg"], "type": e["type"]} for e in self.errors]

    def lines(self) -> list[str]:
        """Each problem as ``field: message`` (``model`` where no field is named)."""
        return [f"{format_loc(e['loc']) if e['loc'] else 'model'}: {e['msg']}" for e in self.errors]


class PhysicsError(ValueError):
    """The input is well formed but describes a physically impossible system
    (for instance a singular stiffness matrix).  ``field`` names what causes it."""

    def __init__(self, field: str, msg: str):
        self.field = field
        self.msg = msg
        super().__init__(f"{field}: {msg}")

    def problem(self, prefix: Sequence[Any] = ()) -> dict[str, Any]:
        """The error as a problem dict, its field path split at the dots (type ``physics``)."""
        return {"loc": [*prefix, *self.field.split(".")], "msg": self.msg, "type": "physics"}


def error_text(exc: BaseException) -> str:
    """An engine error as one line for a person: each problem with its field."""
    if isinstance(exc, ModelError):
        return "; ".join(exc.lines())
    return str(exc)


def nested_json_text(what: str, beyond: str = "the JSON decoder's recursion limit",
                     usual: str = "a request body") -> str:
    """The message for JSON whose arrays and objects nest too deeply to be read: ``what`` names the
    JSON ("the body", "the file"), ``beyond`` the limit it passes, ``usual`` what such JSON usually is."""
    return (f"{NESTED_JSON}: {what}'s arrays and objects nest beyond {beyond} "
            f"({usual} nests a few levels: a matrix is a list of lists)")


def json_depth(value: Any, limit: Optional[int] = None) -> int:
    """How deeply ``value`` (parsed JSON: dicts, lists, scalars) nests: 0 for a scalar, 1 for ``[]`` or
    ``[1]``, 2 for ``[[1]]``.  Counted without recursion, so any depth can be measured; with ``limit``
    the count stops at the first container deeper than ``limit`` (and returns ``limit + 1``)."""
    deepest = 0
    stack = [(value, 1)]
    while stack:
        item, depth = stack.pop()
        if isinstance(item, dict):
            children = item.values()
        elif isinstance(item, (list, tuple)):
            children = item
        else:
            continue
        if depth > deepest:
            deepest = depth
            if limit is not None and deepest > limit:
                return limit + 1
        stack.extend((child, depth + 1) for child in children if isinstance(child, (dict, list, tuple)))
    return deepest
