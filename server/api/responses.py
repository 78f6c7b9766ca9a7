"""How an analysis route answers: the engine's document as JSON within a size limit, and its documented
responses."""

from __future__ import annotations

from typing import Any, Sequence

import numpy as np
import orjson
from fastapi.responses import Response

from ..engine import ModelError, PhysicsError
from .errors import ERROR_RESPONSES

#: The fewest bytes a number takes in a document (``0.0,``): a size estimated with it is a lower bound.
MIN_BYTES_PER_NUMBER = 4
#: What a number typically takes (``-0.012345678901234567,``), for saying how much less to ask for.
TYPICAL_BYTES_PER_NUMBER = 20
#: The ``type`` of the 422 problem that refuses a response over the limit.
TOO_LARGE = "value_error.response_too_large"


def _mb(n: float) -> str:
    return f"{n / 1e6:.1f} MB" if n >= 1e5 else f"{n / 1e3:.0f} kB"


def _limit(n: int) -> str:
    return f"{n >> 20} MiB ({_mb(n)})" if n % (1 << 20) == 0 else _mb(n)


def too_large(loc: Sequence[Any], what: str, size: int, limit: int, ask: str, estimated: bool = False) -> ModelError:
    """The 422 problem (at the body field ``loc``) refusing a response of ``size`` bytes over ``limit``."""
    size_text = f"at least {_mb(size)}" if estimated else _mb(size)
    return ModelError.single(loc, f"{what} would be {size_text} of JSON, over this server's limit of {_limit(limit)} "
                                  f"per response (max_response_bytes); ask for less: {ask}", TOO_LARGE)


def check_numbers(numbers: int, limit: int, loc: Sequence[Any], what: str, ask: str) -> None:
    """Before computing: refuse a document of ``numbers`` numbers that cannot fit in ``limit`` bytes."""
    if numbers * MIN_BYTES_PER_NUMBER > limit:
        raise too_large(loc, what, numbers * MIN_BYTES_PER_NUMBER, limit, ask, estimated=True)


def document_json(doc: dict, *arrays: np.ndarray, max_bytes: int, loc: Sequence[Any] = (), what: str = "the response",
                  ask: Any = "a smaller system") -> bytes:
    """An engine document as JSON (orjson), at most ``max_bytes`` long (else the 422 of :func:`too_large`;
    ``ask`` may be a function of the measured size); refuses a non-finite number (``arrays`` are checked),
    which is not JSON.

    The documents are the engine's ``to_dict()`` output, described in the OpenAPI
    schema by the models of :mod:`grasp_explorer.api.schemas` (see :func:`responses`).
    """
    if arrays and not np.isfinite(sum(float(a.sum()) for a in arrays)):
        raise PhysicsError("model", "the result is not finite: the system is too ill-conditioned")
    data = orjson.dumps(doc)
    if len(data) > max_bytes:
        raise too_large(loc, what, len(data), max_bytes, ask(len(data)) if callable(ask) else ask)
    return data


def document_response(doc: dict, *arrays: np.ndarray, max_bytes: int = 1 << 62) -> Response:
    """:func:`document_json` as a response."""
    return Response(document_json(doc, *arrays, max_bytes=max_bytes), media_type="application/json")


#: What the routes that compute answer besides their document and the errors of :mod:`.errors`.
_MESSAGE = {"application/json": {"schema": {"type": "object", "properties": {"detail": {"type": "string"}},
                                            "required": ["detail"]}}}
BOUNDED_RESPONSES: dict[int | str, dict[str, Any]] = {
    429: {"description": "Too many large requests at once (max_heavy): try again after Retry-After seconds",
          "content": _MESSAGE, "headers": {"Retry-After": {"schema": {"type": "integer"},
                                                           "description": "seconds to wait"}}},
    503: {"description": "No worker could compute the request (none free within the deadline, or it stopped)",
          "content": _MESSAGE},
    504: {"description": "The computation took longer than the server's deadline and was stopped; the message "
                         "says what to ask for less of", "content": _MESSAGE},
}


def responses(model: type) -> dict[int | str, dict[str, Any]]:
    """The ``responses`` of an operation answering with a ``model`` document (and the errors)."""
    return {200: {"model": model, "description": "Successful Response"}, **ERROR_RESPONSES, **BOUNDED_RESPONSES}
