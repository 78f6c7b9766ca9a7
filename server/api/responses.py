"""How an analysis route answers: the engine's document as JSON, and its documented responses."""

from __future__ import annotations

from typing import Any

import numpy as np
import orjson
from fastapi.responses import Response

from ..engine import PhysicsError
from .errors import ERROR_RESPONSES


def document_response(doc: dict, *arrays: np.ndarray) -> Response:
    """A JSON response (orjson) of an engine document; refuses to send a non-finite number
    (``arrays`` are checked), which is not JSON.

    The documents are the engine's ``to_dict()`` output, described in the OpenAPI
    schema by the models of :mod:`grasp_explorer.api.schemas` (see :func:`responses`).
    """
    if arrays and not np.isfinite(sum(float(a.sum()) for a in arrays)):
        raise PhysicsError("model", "the result is not finite: the system is too ill-conditioned")
    return Response(orjson.dumps(doc), media_type="application/json")


def responses(model: type) -> dict[int | str, dict[str, Any]]:
    """The ``responses`` of an operation answering with a ``model`` document (and the errors)."""
    return {200: {"model": model, "description": "Successful Response"}, **ERROR_RESPONSES}
