"""The preset models shipped in ``models/`` (ids are file names without ``.json``).

They are the package data of ``grasp_explorer.models`` (``pyproject.toml`` maps
that package onto the ``models/`` folder), so a source tree, an editable install
and an installed wheel find them the same way; see :func:`models_dir`.  This
module is the one place that reads a preset: :func:`read_preset`.

Only names listed from that folder are ever opened: an id that is not one of
them is refused, so no user-supplied path reaches the filesystem through here.
"""

from __future__ import annotations

import json
import functools
import os
from importlib import resources
from pathlib import Path
from typing import Optional

#: The model shown when none is named.
DEFAULT_MODEL = "bicchi_7_4_limb_and_chest"

#: The package the presets are installed as (``models/`` mapped in ``pyproject.toml``).
MODELS_PACKAGE = "grasp_explorer.models"


def models_dir() -> Path:
    """Where the presets are: ``$GRASP_EXPLORER_MODELS`` if set, else the folder of the
    package ``grasp_explorer.models`` (the repository's ``models/`` in a source tree or an
    editable install, the installed copy otherwise)."""
    env = os.environ.get("GRASP_EXPLORER_MODELS")
    if env:
        return Path(env)
    # pip installs packages unpacked, so this is a real folder (a zipped install would list no presets).
    return _package_models()


@functools.lru_cache(maxsize=1)
def _package_models() -> Path:
    """The package's folder, looked up once (``importlib.resources`` costs tens of µs a call)."""
    return Path(str(resources.files(MODELS_PACKAGE)))


def preset_ids(folder: Optional[Path] = None) -> list[str]:
    """Sorted ids of the presets in ``folder`` (default :func:`models_dir`)."""
    folder = models_dir() if folder is None else folder
    return sorted(p.stem for p in folder.glob("*.json")) if folder.is_dir() else []


def preset_path(model_id: str, folder: Optional[Path] = None) -> Path:
    """Path of preset ``model_id``; ``KeyError`` if there is no such preset."""
    folder = models_dir() if folder is None else folder
    if model_id not in preset_ids(folder):
        raise KeyError(model_id)
    return folder / f"{model_id}.json"


def read_preset(model_id: str, folder: Optional[Path] = None) -> dict:
    """The model file of preset ``model_id`` as a dict (not yet validated: see
    :func:`grasp_explorer.engine.load_model`); ``KeyError`` if there is no such preset."""
    return json.loads(preset_path(model_id, folder).read_text(encoding="utf-8"))
