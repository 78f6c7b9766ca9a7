"""Errors raised by the engine: every one names the field it is about."""

from __future__ import annotations

from typing import Any, Iterable, Sequence

Loc = tuple[Any, ...]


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
        return cls([{"loc": tuple(loc), "msg": msg, "type": type_}])


class PhysicsError(ValueError):
    """The input is well formed but describes a physically impossible system
    (for instance a singular stiffness matrix).  ``field`` names what causes it."""

    def __init__(self, field: str, msg: str):
        self.field = field
        self.msg = msg
        super().__init__(f"{field}: {msg}")
