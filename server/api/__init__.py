"""The REST API (FastAPI) over :mod:`server.engine`."""

from .app import ApiSettings, create_app

__all__ = ["ApiSettings", "create_app"]
