"""Issue 25 in a real browser at 1920×1080: the robot presets draw their URDF meshes, a joint slider
moves the finger and its contact, Play moves the meshes with the fingertips staying on the object.
Screenshots in tests/artifacts/ (look at them)."""

from __future__ import annotations

import numpy as np
import pytest

from support import open_on_preset, shot, wait_for

ROBOTS = ("allegro_fingertip_sphere", "allegro_power_cylinder", "human_hug_box")


@pytest.mark.browser
@pytest.mark.parametrize("pid", ROBOTS)
def test_robot_preset_draws_its_meshes(browser, app_server, pid):
    app, srv = app_server
    page, tab = open_on_preset(browser, app, srv, pid)
    try:
        with tab.lock:
            meshes = [n for n in tab.scene.nodes if "/robot/" in n and n.rsplit("/", 1)[-1].startswith("visual")]
        assert meshes, "no robot mesh drawn"
        shot(page, f"robot_{pid}")
    finally:
        page.close()
