"""The REST API (FastAPI) over :mod:`grasp_explorer.engine`: :func:`create_app` and its :class:`ApiSettings`."""

from .app import create_app
from .settings import ApiSettings

__all__ = ["ApiSettings", "create_app"]
