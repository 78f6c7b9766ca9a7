"""The REST API (FastAPI) over :mod:`grasp_explorer.engine`."""

from .app import ApiSettings, create_app

__all__ = ["ApiSettings", "create_app"]
