"""One description of each result document: the result classes' own typed members.

A result class (:class:`~grasp_explorer.engine.decomposition.Decomposition`,
:class:`~grasp_explorer.engine.response.Response`, ...) describes its JSON document
by its members and their annotations; from that one description

* :func:`to_document` writes the document (a dict of lists, numbers, strings), and
* :func:`document_model` derives its pydantic model (the REST API's response
  schema, :mod:`grasp_explorer.api.schemas`),

so that each key is named, and typed, once.

**Which members, in which order.**  A dataclass's document is its fields in order
(not those made with :func:`internal` or named ``_...``; a :func:`flattened` field
contributes its own members), then its public properties.  A class may list its
members instead, in a ``DOCUMENT`` class attribute: names of fields, properties or
cached properties (each typed where it is defined; ``"name?"``: present only when not None), and ``(name, members)`` pairs
for an optional section of the same object (see :func:`to_document`).  A TypedDict's
document is its keys; a ``NotRequired`` key may be absent.

**Types.**  ``Vector`` and ``Matrix`` (numpy arrays written as a list, and as a list
of rows) are the array annotations; a bare ``np.ndarray`` is described as a matrix,
and a complex array is written as ``[re, im]`` rows (eigenvalues).  Fields made with
:func:`optional` are present only when set (or when a condition on the object
holds); a plain ``Optional[...]`` member is always present, possibly ``null``.
"""

from __future__ import annotations

import dataclasses
import functools
import typing
from dataclasses import dataclass
from typing import Annotated, Any, Callable, Optional, Union

import numpy as np


@dataclass(frozen=True)
class _Array:
    ndim: int


#: A 1-D array, written as a list of numbers.
Vector = Annotated[np.ndarray, _Array(1)]
#: A 2-D array, written as a list of rows.
Matrix = Annotated[np.ndarray, _Array(2)]

_KEY = "grasp_explorer.document"


def internal(**kwargs: Any) -> Any:
    """A dataclass field that is not part of the document (``dataclasses.field`` arguments)."""
    return dataclasses.field(metadata={_KEY: {"internal": True}}, **kwargs)


def flattened(exclude: tuple[str, ...] = (), **kwargs: Any) -> Any:
    """A dataclass field whose value's members appear in the document in its place (but ``exclude``)."""
    return dataclasses.field(metadata={_KEY: {"flatten": tuple(exclude)}}, **kwargs)


def optional(when: Optional[Callable[[Any], bool]] = None, description: Optional[str] = None,
             **kwargs: Any) -> Any:
    """A dataclass field (default ``None``) present in the document only when it is set, or, with
    ``when``, only when ``when(obj)`` holds."""
    kwargs.setdefault("default", None)
    return dataclasses.field(metadata={_KEY: {"optional": True, "when": when, "description": description}},
                             **kwargs)


@dataclass(frozen=True)
class Member:
    """One key of a document: its name, its type, how to read it and when it is present."""

    name: str
    type: Any
    get: Callable[[Any], Any]
    #: ``present(obj, value)``; None: always present.
    present: Optional[Callable[[Any, Any], bool]] = None
    description: Optional[str] = None
    #: For a section: its members (it is present only when asked for).
    section: Optional[tuple["Member", ...]] = None


def _attr(name: str) -> Callable[[Any], Any]:
    return lambda obj: getattr(obj, name)


def _is_typeddict(cls: Any) -> bool:
    return isinstance(cls, type) and issubclass(cls, dict) and hasattr(cls, "__required_keys__")


@functools.cache
def has_document(cls: Any) -> bool:
    """Whether values of ``cls`` are written by :func:`to_document` (a dataclass or a ``DOCUMENT`` class)."""
    return isinstance(cls, type) and (dataclasses.is_dataclass(cls) or hasattr(cls, "DOCUMENT"))


def _member_type(cls: type, name: str, hints: dict[str, Any]) -> Any:
    if name in hints:
        return hints[name]
    attr = getattr(cls, name)
    func = attr.fget if isinstance(attr, property) else getattr(attr, "func", attr)
    return typing.get_type_hints(func, include_extras=True)["return"]


@functools.cache
def members(cls: type) -> tuple[Member, ...]:
    """The members of ``cls``'s document, in order."""
    if _is_typeddict(cls):
        hints = typing.get_type_hints(cls, include_extras=True)
        out = []
        for name, tp in hints.items():
            # From the resolved hints: under ``from __future__ import annotations`` the class's own
            # ``__required_keys__`` cannot see ``NotRequired``.
            required = typing.get_origin(tp) is not typing.NotRequired
            if typing.get_origin(tp) in (typing.NotRequired, typing.Required):
                tp = typing.get_args(tp)[0]
            present = None if required else (lambda obj, _v, k=name: k in obj)
            out.append(Member(name, tp, lambda obj, k=name: obj.get(k), present))
        return tuple(out)
    hints = typing.get_type_hints(cls, include_extras=True)
    if hasattr(cls, "DOCUMENT"):
        def listed(names) -> tuple[Member, ...]:
            out = []
            for entry in names:
                if isinstance(entry, tuple):
                    name, inner = entry
                    out.append(Member(name, None, lambda obj: obj, section=listed(inner)))
                elif entry.endswith("?"):  # present only when not None
                    out.append(Member(entry[:-1], _member_type(cls, entry[:-1], hints), _attr(entry[:-1]),
                                      lambda _obj, value: value is not None))
                else:
                    out.append(Member(entry, _member_type(cls, entry, hints), _attr(entry)))
            return tuple(out)
        return listed(cls.DOCUMENT)
    out = []
    for f in dataclasses.fields(cls):
        meta = f.metadata.get(_KEY, {})
        if meta.get("internal") or f.name.startswith("_"):
            continue
        if "flatten" in meta:
            out += [dataclasses.replace(m, get=lambda obj, g=m.get, outer=_attr(f.name): g(outer(obj)))
                    for m in members(hints[f.name]) if m.name not in meta["flatten"]]
            continue
        present, when = None, meta.get("when")
        if meta.get("optional"):
            present = (lambda _obj, value: value is not None) if when is None else (lambda obj, _v, w=when: w(obj))
        out.append(Member(f.name, hints[f.name], _attr(f.name), present, meta.get("description")))
    for name, attr in vars(cls).items():
        if isinstance(attr, property) and not name.startswith("_"):
            out.append(Member(name, _member_type(cls, name, hints), _attr(name)))
    return tuple(out)


def to_document(obj: Any, sections: tuple[str, ...] = ()) -> dict[str, Any]:
    """The JSON document of a result object (arrays as lists, nested results as dicts).

    ``sections`` names the optional sections of a ``DOCUMENT`` class to include.

    Example::

        >>> from grasp_explorer import load_model, decompose
        >>> dec = decompose(load_model("models/bicchi_7_1_simple_gripper.json"))
        >>> doc = to_document(dec, ("extras",))
        >>> list(doc)[:4], doc["dims"], doc["extras"]["E_anchors"]
        (['dims', 'layout', 'G', 'J'], {'t': 12, 'q': 1, 'h': 6, 'e': 1, 'p': 5}, ['c1.fy'])
    """
    out: dict[str, Any] = {}
    for m in members(type(obj)):
        if m.section is not None:
            if m.name in sections:
                out[m.name] = {s.name: _value(s.get(obj)) for s in m.section}
            continue
        value = m.get(obj)
        if m.present is None or m.present(obj, value):
            out[m.name] = _value(value)
    return out


_PLAIN = (str, int, float, type(None))


def _value(value: Any) -> Any:
    if isinstance(value, _PLAIN):  # (bool is an int)
        return value
    if isinstance(value, np.ndarray):
        if value.dtype.kind == "c":
            return np.stack([value.real, value.imag], axis=-1).tolist()
        return value.tolist()
    if has_document(type(value)):
        return to_document(value)
    if isinstance(value, dict):
        return {k: _value(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_value(v) for v in value]
    return value


# -- pydantic models -------------------------------------------------------------------------------

_MODELS: dict[type, Any] = {}


def document_model(cls: type, name: Optional[str] = None, description: Optional[str] = None) -> Any:
    """The pydantic model of ``cls``'s document (cached: one model per class), named ``name``
    (default: the class name), described by ``description`` (default: the class docstring).

    Name a nested class's model by deriving it first.
    """
    import pydantic

    if cls in _MODELS:
        model = _MODELS[cls]
        if name is not None and model.__name__ != name:
            raise ValueError(f"the document model of {cls.__name__} is already named {model.__name__}")
        return model
    name = name or cls.__name__
    if description is None:
        doc = cls.__doc__ or ""
        explicit = doc and not doc.startswith(cls.__name__ + "(")  # not dataclass's generated signature
        description = " ".join(doc.split("\n\n")[0].split()) if explicit else None
    _MODELS[cls] = name  # in progress: a reference to itself is written by name
    fields = {}
    for m in members(cls):
        if m.section is not None:
            section = pydantic.create_model(m.name.capitalize(), **{
                s.name: (_annotation(s.type), ...) for s in m.section})
            fields[m.name] = (Optional[section], None)
            continue
        if m.present is None:
            fields[m.name] = (_annotation(m.type), pydantic.Field(description=m.description))
        else:
            fields[m.name] = (Optional[_annotation(m.type)], pydantic.Field(None, description=m.description))
    model = pydantic.create_model(name, __doc__=description, **fields)
    _MODELS[cls] = model
    if not model.__pydantic_complete__:  # it refers to itself (a nested result of the same class)
        model.model_rebuild(_types_namespace={name: model})
    return model


def _annotation(tp: Any) -> Any:
    """The pydantic annotation of a document member's type."""
    if tp is np.ndarray:
        return list[list[float]]
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if origin is Annotated:
        marker = next((a for a in args[1:] if isinstance(a, _Array)), None)
        if marker is not None:
            return list[float] if marker.ndim == 1 else list[list[float]]
        return _annotation(args[0])
    if origin is Union:
        return Union[tuple(_annotation(a) for a in args)]
    if origin in (list, tuple):
        return list[_annotation(args[0])] if args else list
    if origin is dict:
        return dict[args[0], _annotation(args[1])] if args else dict[str, Any]
    if tp is dict:
        return dict[str, Any]
    if _is_typeddict(tp) or has_document(tp):
        model = _MODELS.get(tp) or document_model(tp)
        return model if not isinstance(model, str) else typing.ForwardRef(model)
    return tp
