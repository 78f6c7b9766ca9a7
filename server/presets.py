"""The preset models shipped in ``models/`` (ids are file names without ``.json``).

An installed package carries them as the package data of ``grasp_explorer_models``
(``pyproject.toml`` maps that package to the ``models/`` folder); see :func:`models_dir`.

Only names listed from that folder are ever opened: an id that is not one of
them is refused, so no user-supplied path reaches the filesystem through here.
"""

from __future__ import annotations

import os
from importlib import resources
from pathlib import Path

#: The model shown when none is named.
DEFAULT_MODEL = "bicchi_7_4_limb_and_chest"

#: The package the presets are installed as (``models/`` mapped in ``pyproject.toml``).
MODELS_PACKAGE = "grasp_explorer_models"


def models_dir() -> Path:
    """Where the presets are: the first of

    1. ``$GRASP_EXPLORER_MODELS``;
    2. the repository's ``models/`` folder, in a source tree or an editable install
       (recognised by the ``pyproject.toml`` beside it, so a stray ``models``
       folder in site-packages is never taken for it);
    3. the package data of an installed (non-editable) package, ``grasp_explorer_models``.
    """
    env = os.environ.get("GRASP_EXPLORER_MODELS")
    if env:
        return Path(env)
    root = Path(__file__).resolve().parents[1]
    repo = root / "models"
    if repo.is_dir() and (root / "pyproject.toml").is_file():
        return repo
    try:
        installed = resources.files(MODELS_PACKAGE)
    except ModuleNotFoundError:
        return repo
    # pip installs packages unpacked, so this is a real folder (a zipped install would list no presets).
    return Path(str(installed))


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
