"""The presets as request examples in the OpenAPI schema.

The routes are defined once, at import, and the presets are read when an
application is created; so an operation only declares the extra fields of its
examples (:func:`preset_examples`, in its ``openapi_extra``) and
:func:`add_preset_examples` writes one example per preset, ``{"model": <preset>,
**extra}``, into the application's schema.
"""

from __future__ import annotations

from typing import Any

from fastapi import FastAPI

from .dependencies import Presets

_KEY = "x-preset-examples"
_ONLY = "x-preset-examples-only"


def preset_examples(**extra: Any) -> dict[str, Any]:
    """An operation's ``openapi_extra``: an example per preset, with ``extra`` fields next to ``model``."""
    return {_KEY: extra}


def robot_preset_examples() -> dict[str, Any]:
    """An operation's ``openapi_extra``: an example per preset with a ``robot`` section (``{"model": …}``)."""
    return {_KEY: {}, _ONLY: "robot"}


def add_preset_examples(app: FastAPI, presets: Presets) -> None:
    """Make ``app.openapi()`` put the presets as examples into the operations that ask for them."""
    generate = app.openapi

    def openapi() -> dict[str, Any]:
        if app.openapi_schema is None:
            schema = generate()
            for operations in schema["paths"].values():
                for operation in operations.values():
                    extra = operation.pop(_KEY, None)
                    only = operation.pop(_ONLY, None)
                    if extra is not None:
                        operation["requestBody"]["content"]["application/json"]["examples"] = {
                            pid: {"summary": presets.models[pid].name, "value": {"model": presets.raw[pid], **extra}}
                            for pid in presets.raw if only is None or only in presets.raw[pid]}
        return app.openapi_schema

    app.openapi = openapi  # type: ignore[method-assign]
