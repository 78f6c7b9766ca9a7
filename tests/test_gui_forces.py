"""Forces that read, in a real browser at 1920×1080: the panel's legend and table in the scene's colour
scheme, the View panel's fixed arrow scale making a slider's change show as a change of length, and a
fresh Build grasp with its axis triad, kept camera and cone hint.

Screenshots (tests/artifacts/): 70_forces_<preset>.png, 70_forces_fixed_scale_<y1>.png,
70_forces_build_fresh_grasp.png.
"""

from __future__ import annotations

import numpy as np
import pytest

from support import open_on_preset, open_tab, row_input, shot, tab_of, wait_for, wait_ms
from grasp_explorer.frontend.scene import FORCE_COLORS, STYLE
from test_gui_build import face_point, settled

SIZE = (1920, 1080)
PRESETS = ("bicchi_7_2_two_joint_hand", "bicchi_7_4_limb_and_chest", "two_arm_hug")


def rgb_css(rgb) -> str:
    return "rgb(%d, %d, %d)" % tuple(rgb)


@pytest.mark.slow
def test_legend_and_table_in_the_scheme(browser, app_server):
    app, srv = app_server
    for pid in PRESETS:
        page, tab = open_on_preset(browser, app, srv, pid)
        # The swatches the page shows, by their computed colour: every colour of the scheme is in the
        # legend, and each table row's swatch is its contact's state, the colour of its cone in the scene.
        def swatches():
            return page.evaluate("""() => [...document.querySelectorAll('span')]
                .filter(s => s.textContent === '■').map(s => getComputedStyle(s).color)""")
        assert wait_for(lambda: {rgb_css(c) for c in FORCE_COLORS.values()} <= set(swatches()), 10), (pid, swatches())
        rows = tab.session.force_frame().rows
        for r in rows:
            cell = page.get_by_role("row").filter(has=page.get_by_role("cell", name=r.name, exact=True)).first
            colour = cell.locator("span").first.evaluate("s => getComputedStyle(s).color")
            assert colour == rgb_css(FORCE_COLORS[r.state]), (pid, r.name)
            if r.name in tab.scene.cone_handles:
                assert tuple(tab.scene.cone_handles[r.name].color) == FORCE_COLORS[r.state]
        shot(page, f"70_forces_{pid}")
        page.close()


def t_lengths(tab) -> np.ndarray:
    pts = np.asarray(tab.scene.forces.arrow_nodes["t"].points, float)
    return np.linalg.norm(pts[:, 1] - pts[:, 0], axis=1) - STYLE.arrow_stub


def test_fixed_arrow_scale_in_the_view_panel(browser, app_server):
    app, srv = app_server
    page, tab = open_on_preset(browser, app, srv, "bicchi_7_2_two_joint_hand")
    page.get_by_role("button", name="Fix the current scale").click()
    assert wait_for(lambda: tab.view_state.arrows.scale is not None, 10)
    assert wait_for(lambda: page.get_by_label("Fixed arrow scale").is_checked(), 10)
    scale = tab.view_state.arrows.scale
    longest = {}
    for y1 in ("-0.3", "-1.46"):
        field = row_input(page, "y1")
        field.fill(y1)
        field.press("Enter")
        assert wait_for(lambda: abs(tab.session.y[0] - float(y1)) < 1e-12, 10)
        assert wait_for(lambda: tab.scene.arrow_scale == scale, 10)
        F = tab.scene.mech.F @ tab.session.response().t
        fl = np.linalg.norm(F, axis=1)
        lengths = t_lengths(tab)
        assert np.allclose(lengths / fl[fl > 1e-9 * fl.max()], 1.0 / scale, rtol=1e-5)
        longest[y1] = lengths.max()
        shot(page, f"70_forces_fixed_scale_{y1}")
    assert longest["-1.46"] > 1.2 * longest["-0.3"]  # the change shows
    page.close()


def test_fresh_build_grasp(browser, app_server):
    app, srv = app_server
    page = open_tab(browser, srv.url, SIZE)
    tab = tab_of(app)
    page.get_by_role("tab", name="Build").click()
    page.get_by_role("button", name="Create new model").click()
    page.get_by_text("(not decomposed yet)").first.wait_for(timeout=wait_ms(15_000))
    assert wait_for(lambda: settled(tab, tab.scene.fitted), 20)
    page.get_by_label("Add finger on click").click()
    assert wait_for(lambda: tab.build.mode["finger"].value)
    bb = page.locator("canvas").first.bounding_box()
    k0 = tab.scene.k
    for point in ([-50.0, -10.0, 5.0], [50.0, -10.0, 5.0]):
        before = len(tab.session.model.get("contacts", []))
        page.mouse.click(*face_point(tab, bb, point))
        assert wait_for(lambda: len(tab.session.model.get("contacts", [])) == before + 1, 10)
        position = np.array(tab.client.camera.position, float)
        assert tab.scene.k == k0  # the scale kept ...
    page.get_by_text("No contact is inside its friction cone yet").first.wait_for(timeout=wait_ms(10_000))
    # ... and the camera: where the client put it stays (no refit after a finger).
    assert np.allclose(tab.client.camera.position, position, atol=1e-6)
    assert {"/world/axes/x", "/world/axes/y", "/world/axes/z", "/world/axes/lines"} <= set(tab.scene.nodes)
    shot(page, "70_forces_build_fresh_grasp")
    page.close()
