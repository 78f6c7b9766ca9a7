"""What a deployment of the REST API may configure (:class:`ApiSettings`), and its version."""

from __future__ import annotations

from dataclasses import dataclass, field
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

from ..engine import Limits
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
    #: Models over these limits get 422.
    limits: Limits = field(default_factory=lambda: Limits(max_contacts=200, max_joints=200))
    #: Where the presets are read from (once, at start-up).
    models_dir: Path = field(default_factory=models_dir)
    #: Origins allowed to call the API from another site's pages (CORS). Empty: CORS is off, so
    #: browsers only let pages served by this server itself use it.
    cors_origins: tuple[str, ...] = ()
