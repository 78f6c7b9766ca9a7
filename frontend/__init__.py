"""The Viser explorer (the 3-D scene and its panel); it calls :mod:`grasp_explorer.engine` in-process."""
