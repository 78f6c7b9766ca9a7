"""The preset models shipped in ``models/``: :mod:`grasp_explorer.engine.presets`, under the name the
API, the CLI and the explorer import them by (the engine reads them too: ``load_model`` takes a preset id)."""

from .engine.presets import DEFAULT_MODEL, MODELS_PACKAGE, models_dir, preset_ids, preset_path, read_preset

__all__ = ["DEFAULT_MODEL", "MODELS_PACKAGE", "models_dir", "preset_ids", "preset_path", "read_preset"]
