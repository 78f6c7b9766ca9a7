"""The REST API's routes, one :class:`fastapi.APIRouter` per group (all under ``/api``).

* :mod:`.models`: ``GET /api/health``, ``GET /api/models``, ``GET /api/models/{id}``;
* :mod:`.analysis`: ``POST /api/decompose``, ``/api/command``, ``/api/optimize``;
* :mod:`.dynamics`: ``POST /api/dynamics``, ``/api/simulate``;
* :mod:`.validate`: ``POST /api/validate``.

Routes are plain ``def``: engine calls are synchronous numpy work, so FastAPI runs
them in its thread pool and the event loop keeps serving others.
"""

from . import analysis, dynamics, models, validate

ROUTERS = (models.router, analysis.router, dynamics.router, validate.router)

__all__ = ["ROUTERS"]
