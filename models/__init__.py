"""The preset models, as package data of ``grasp_explorer.models``.

This folder holds the preset JSON files (and any mesh files they name). It is a
package only so that every install of Grasp Explorer (source tree, editable or
wheel) carries them: ``pyproject.toml`` maps ``grasp_explorer.models`` onto it, and
:func:`grasp_explorer.presets.models_dir` finds it there.
"""
