"""What a deployment of the REST API may configure (:class:`ApiSettings`), and its version."""

from __future__ import annotations

from dataclasses import dataclass, field
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

from ..engine import Limits
from ..engine.robot_package import MAX_UPLOAD_BYTES
from ..presets import models_dir

try:
    __version__ = version("grasp-explorer")
except PackageNotFoundError:  # pragma: no cover - running from a source tree without install
    __version__ = "0"


@dataclass(frozen=True)
class ApiSettings:
    """What a deployment may configure."""

    #: Bodies over this many bytes get 413.
    max_body_bytes: int = 1 << 20
    #: ... but a robot's URDF or zip sent to ``POST /api/robots/inspect`` may have this many
    #: (:data:`grasp_explorer.engine.robot_package.MAX_UPLOAD_BYTES`: what a robot upload may have anywhere).
    max_robot_upload_bytes: int = MAX_UPLOAD_BYTES
    #: Models over these limits get 422.
    limits: Limits = field(default_factory=lambda: Limits(max_contacts=200, max_joints=200))
    #: Where the presets are read from (once, at start-up).
    models_dir: Path = field(default_factory=models_dir)
    #: Origins allowed to call the API from another site's pages (CORS). Empty: CORS is off, so
    #: browsers only let pages served by this server itself use it.
    cors_origins: tuple[str, ...] = ()
    #: Engine work on a large system is stopped after this many seconds: a 504 that says what to ask
    #: for less of (its worker process is killed and replaced).
    deadline_seconds: float = 10.0
    #: Worker processes that compute the large requests (started with the first one).
    worker_processes: int = 2
    #: Large requests computed (or waiting for a worker) at once; beyond that a 429 with Retry-After.
    #: The default is the number of workers: an admitted request never waits for one.
    max_heavy: int = 2
    #: Responses over this many bytes are refused with a 422 that names the limit (before computing
    #: when the size is known from the request).
    max_response_bytes: int = 8 << 20
    #: Systems with at most this many contact-force components (t; every preset has t <= 36) are
    #: computed in the server process (at most ~35 ms of engine work), never refused or queued behind
    #: large ones; larger ones in the workers, admitted and under the deadline (0: all in workers).
    in_process_components: int = 40

    def __post_init__(self) -> None:
        if not self.deadline_seconds > 0:
            raise ValueError("deadline_seconds must be positive")
        for name in ("worker_processes", "max_heavy", "max_response_bytes", "max_robot_upload_bytes"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be at least 1")
        if self.in_process_components < 0:
            raise ValueError("in_process_components must not be negative")
