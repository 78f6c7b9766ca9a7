"""The REST API's routes, one :class:`fastapi.APIRouter` per group (all under ``/api``).

* :mod:`.models`: ``GET /api/health``, ``GET /api/models``, ``GET /api/models/{id}``;
* :mod:`.analysis`: ``POST /api/decompose``, ``/api/command``, ``/api/optimize``;
* :mod:`.dynamics`: ``POST /api/dynamics``, ``/api/simulate``;
* :mod:`.validate`: ``POST /api/validate``;
* :mod:`.robots`: ``GET /api/robots``, ``POST /api/robots/pose``, ``/api/robots/inspect``;
* :mod:`.export`: ``POST /api/export/html``, not in :data:`ROUTERS`: the composition root
  (:mod:`grasp_explorer.main`) includes it with the explorer's exporter.

The analysis routes are ``async``: a small system is computed in Starlette's thread pool,
a large one in a worker process under a deadline (:mod:`grasp_explorer.api.admission`), and
``GET /api/health`` runs on the event loop, so it never waits behind engine work.
"""

from . import analysis, dynamics, models, robots, validate

ROUTERS = (models.router, analysis.router, dynamics.router, validate.router, robots.router)

__all__ = ["ROUTERS"]
