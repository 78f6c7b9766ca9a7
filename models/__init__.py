"""The preset models, as package data.

This folder holds the preset JSON files (and any mesh files they name). It is a
package only so that an installed Grasp Explorer carries them:
``pyproject.toml`` installs it as ``grasp_explorer.models``, and
``grasp_explorer.presets.models_dir`` finds it there when no repository is at hand.
"""
