"""The preset models shipped in ``models/`` (ids are file names without ``.json``).

Only names listed from that folder are ever opened: an id that is not one of
them is refused, so no user-supplied path reaches the filesystem through here.
"""

from __future__ import annotations

import os
from pathlib import Path

#: The model shown when none is named.
DEFAULT_MODEL = "bicchi_7_4_limb_and_chest"


def models_dir() -> Path:
    """``$GRASP_EXPLORER_MODELS`` or the repository's ``models/`` folder."""
    env = os.environ.get("GRASP_EXPLORER_MODELS")
    return Path(env) if env else Path(__file__).resolve().parents[1] / "models"


def preset_ids() -> list[str]:
    """Sorted ids of the presets."""
    folder = models_dir()
    return sorted(p.stem for p in folder.glob("*.json")) if folder.is_dir() else []


def preset_path(model_id: str) -> Path:
    """Path of preset ``model_id``; ``KeyError`` if there is no such preset."""
    ids = preset_ids()
    if model_id not in ids:
        raise KeyError(model_id)
    return models_dir() / f"{model_id}.json"
