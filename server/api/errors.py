"""How errors become responses, in one place: one handler per error type, and their documentation.

* :class:`~grasp_explorer.engine.ModelError` (invalid input, raised anywhere while a
  route runs: resolving the system, or the engine checking the arguments): 422 with
  ``{"detail": [{"loc", "msg", "type"}, …]}``, each ``loc`` under ``"body"``;
* FastAPI's own request validation: the same shape;
* a body FastAPI cannot parse beyond a JSON syntax error (arrays or objects nested deeper than
  the JSON decoder's recursion limit, bytes that are not UTF-8): the same shape, at ``["body"]``
  (FastAPI would answer 400); any other :class:`~starlette.exceptions.HTTPException` as FastAPI does;
* :class:`~grasp_explorer.engine.PhysicsError` (a well-formed but physically
  impossible system): 422 with ``{"detail": "<message>"}``;
* 413 (body too large) comes from :class:`~grasp_explorer.api.limits.BodySizeLimit`.

:data:`ERROR_RESPONSES` documents them in the OpenAPI schema.
"""

from __future__ import annotations

from typing import Any, Callable

from fastapi import Request
from fastapi.exception_handlers import http_exception_handler
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from starlette.exceptions import HTTPException

from ..engine import ModelError, PhysicsError
from ..engine.errors import nested_json_text

#: The request body: where a :class:`ModelError`'s field paths start.
BODY = ("body",)

ERROR_RESPONSES: dict[int | str, dict[str, Any]] = {
    413: {"description": "Request body too large", "content": {"application/json": {"schema": {
        "type": "object", "properties": {"detail": {"type": "string"}}, "required": ["detail"]}}}},
    422: {"description": "Invalid input (a list of problems, each naming its field) or a physically "
                         "impossible system (a plain message)",
          "content": {"application/json": {"schema": {
              "type": "object", "required": ["detail"], "properties": {"detail": {"anyOf": [
                  {"type": "string"},
                  {"type": "array", "items": {"type": "object", "required": ["loc", "msg", "type"], "properties": {
                      "loc": {"type": "array", "items": {"anyOf": [{"type": "string"}, {"type": "integer"}]}},
                      "msg": {"type": "string"}, "type": {"type": "string"}}}}]}}}}}},
}


async def _invalid_request(_: Request, exc: RequestValidationError) -> JSONResponse:
    detail = [{"loc": list(e.get("loc", ())), "msg": str(e.get("msg", "")), "type": str(e.get("type", ""))}
              for e in exc.errors()]
    return JSONResponse(status_code=422, content={"detail": detail})


#: FastAPI's 400 for a body its JSON decoder raised on with anything but a syntax error.
_UNPARSED = "There was an error parsing the body"


def body_parse_problem(cause: BaseException) -> dict[str, Any]:
    """The 422 problem for a body the JSON decoder could not parse (``cause``: what it raised)."""
    if isinstance(cause, RecursionError):
        msg = nested_json_text("the body")  # the explorer's uploads say the same
    elif isinstance(cause, UnicodeError):
        msg = "the body is not UTF-8 text (JSON must be UTF-8)"
    else:
        msg = f"the body could not be parsed as JSON ({type(cause).__name__})"
    return {"loc": list(BODY), "msg": msg, "type": "json_invalid"}


async def _http_error(request: Request, exc: HTTPException) -> Any:
    cause = exc.__cause__
    if exc.status_code == 400 and exc.detail == _UNPARSED and cause is not None:
        return JSONResponse(status_code=422, content={"detail": [body_parse_problem(cause)]})
    return await http_exception_handler(request, exc)


async def _invalid_model(_: Request, exc: ModelError) -> JSONResponse:
    return JSONResponse(status_code=422, content={"detail": exc.problems(BODY)})


async def _impossible(_: Request, exc: PhysicsError) -> JSONResponse:
    return JSONResponse(status_code=422, content={"detail": str(exc)})


#: ``FastAPI(exception_handlers=...)``.
EXCEPTION_HANDLERS: dict[type[Exception], Callable[..., Any]] = {
    RequestValidationError: _invalid_request,
    HTTPException: _http_error,
    ModelError: _invalid_model,
    PhysicsError: _impossible,
}
