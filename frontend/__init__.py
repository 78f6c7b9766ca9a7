"""The Viser explorer (the 3-D scene and its panel); it calls :mod:`server.engine` in-process."""
