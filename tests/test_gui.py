"""The explorer in a real headless browser (Playwright driving Debian's Chromium).

Each step saves a screenshot in tests/artifacts/ (look at them: labels, legend
and colours must be readable to a student).
"""

from __future__ import annotations

import re
import time

import numpy as np
import pytest

from support import (choose, dims_text, open_on_preset, open_tab, row_input, row_of, screen_point, shot, tab_of,
                     table_cell, wait_for)
from grasp_explorer.engine import decompose, load_model
from grasp_explorer.presets import DEFAULT_MODEL, preset_ids, preset_path
import support


def test_a_page_slow_to_connect_is_reloaded_once_then_fails_saying_so(browser, app_server):
    """support.wait_connected: a first load that never connects (served blank here) is reported and
    reloaded once; a page that does not connect after the reload either fails, saying it was retried."""
    app, srv = app_server
    page = browser.new_page()
    loads = []

    def blank_first(route):
        loads.append(route.request.url)
        if len(loads) == 1:
            route.fulfill(status=200, content_type="text/html", body="<p>slow</p>")
        else:
            route.continue_()

    page.route(srv.url + "/", blank_first)
    page.goto(srv.url + "/")
    with pytest.warns(support.SlowPageWarning, match=r"not connected after .* s; reloading once"):
        support.wait_connected(page, timeout=5)
    assert len(loads) == 2
    page.unroute(srv.url + "/")
    page.route(srv.url + "/", lambda route: route.fulfill(status=200, content_type="text/html", body="<p>never</p>"))
    page.reload()
    with pytest.warns(support.SlowPageWarning), pytest.raises(AssertionError, match="nor within .* of one reload"):
        support.wait_connected(page, timeout=0.5)
    page.close()


def test_every_preset_shows_its_dims(browser, app_server):
    app, srv = app_server
    page = open_tab(browser, srv.url)
    page.get_by_text(dims_text(DEFAULT_MODEL)).first.wait_for(timeout=support.wait_ms(15_000))
    shot(page, "01_default_model")
    for pid in preset_ids():
        choose(page, "Preset", pid)
        page.get_by_text(dims_text(pid)).first.wait_for(timeout=support.wait_ms(15_000))
        shot(page, f"02_preset_{pid}")
    page.close()


def test_slider_changes_the_contact_table_as_the_engine_predicts(browser, app_server):
    app, srv = app_server
    page = open_tab(browser, srv.url)
    pid = "bicchi_7_1_simple_gripper"
    choose(page, "Preset", pid)
    page.get_by_text(dims_text(pid)).first.wait_for(timeout=support.wait_ms(15_000))
    system = load_model(preset_path(pid))
    dec = decompose(system)
    from grasp_explorer.engine import command
    from grasp_explorer.frontend.session import Session

    s = Session.from_preset(pid)
    before = s.contact_rows()[0].normal_force
    cell = table_cell(page, "c1", 2)
    assert wait_for(lambda: cell.inner_text().strip() == f"{before:.4g}", 10), cell.inner_text()
    box = row_input(page, "y1 (")
    box.fill("0.05")
    box.press("Enter")
    s.y = np.array([0.05])
    after = s.contact_rows()[0].normal_force
    assert after > 0 > before  # the squeeze makes c1 compressive
    assert wait_for(lambda: cell.inner_text().strip() == f"{after:.4g}", 10), cell.inner_text()
    t = command(system, dec, [0.05]).t  # the same command on the same y: equal to its rounding
    np.testing.assert_allclose(s.response().t, t, rtol=1e-9, atol=1e-9 * float(np.abs(t).max()))
    shot(page, "03_slider_y1")
    page.close()


def test_play_animation(browser, app_server):
    app, srv = app_server
    page = open_tab(browser, srv.url)
    tab = tab_of(app)
    box = row_input(page, "y1 (")
    box.fill("0.5")
    box.press("Enter")
    assert wait_for(lambda: tab.session.y[0] == 0.5, 10)
    dq = tab.session.response().dq
    assert np.abs(dq).max() > 0
    rest = tuple(tab.scene.contact_handles["c3"].position)
    page.get_by_role("tab", name="Animate").click()
    from grasp_explorer.frontend.panels.animate import fmt_vector

    resp = tab.session.response()
    scale = max(np.abs(v).max() for v in (resp.dq, resp.du, resp.dq_actual))
    shown = fmt_vector(dq, scale)
    assert "e-16" not in shown and "e-17" not in shown  # rounding noise is shown as 0
    page.get_by_text("Δq (set-point) = (" + shown + ")").first.wait_for(timeout=support.wait_ms(5_000))
    page.get_by_role("button", name="Play Δq/Δu").click()
    assert wait_for(lambda: tab.animator.busy, 10)
    # c3 sits on the last link of the arm: it moves while the animation plays ...
    assert wait_for(lambda: np.linalg.norm(np.subtract(tab.scene.contact_handles["c3"].position, rest)) > 1e-3, 5)
    shot(page, "04_animation_midway", moving=True)
    assert wait_for(lambda: not tab.animator.busy, 15)
    # ... and comes back to rest at the end.
    np.testing.assert_allclose(tab.scene.contact_handles["c3"].position, rest, atol=1e-6)
    page.close()


def test_add_contact_by_clicking_the_object(browser, app_server):
    app, srv = app_server
    page = open_tab(browser, srv.url)
    tab = tab_of(app)
    before = dict(tab.session.dims)
    page.get_by_role("tab", name="Build").click()
    page.get_by_label("Add contact on click").check()
    assert wait_for(lambda: tab.build.click_add.value)
    # The client takes the fitted view once it has reported its camera (under load that can come
    # after the page shows the model); the object then covers the middle of the canvas.
    assert wait_for(lambda: np.linalg.norm(np.subtract(tab.client.camera.position, tab.scene.fitted.position)) < 1e-2,
                    20), (tab.client.camera.position, [(t.client.client_id, t.closed, t.session.preset)
                                                       for t in app.state.explorer.tabs.values()])
    canvas = page.locator("canvas").first
    bb = canvas.bounding_box()
    x, y = screen_point(tab, bb, tab.scene.object_center)  # the fitted view leaves room for the panel
    page.mouse.click(x, y)
    assert wait_for(lambda: tab.session.dims["t"] > before["t"], 10), "no contact was added"
    d = tab.session.dims
    page.get_by_text(f"dims: t={d['t']} q={d['q']} h={d['h']} e={d['e']} p={d['p']}").first.wait_for(timeout=support.wait_ms(10_000))
    shot(page, "05_contact_added")
    # Undo restores the previous system.
    page.get_by_role("button", name="Undo last edit").click()
    page.get_by_text(dims_text(DEFAULT_MODEL)).first.wait_for(timeout=support.wait_ms(10_000))
    page.close()


def test_invalid_edit_shows_the_engine_message_and_keeps_the_picture(browser, app_server):
    app, srv = app_server
    page = open_tab(browser, srv.url)
    tab = tab_of(app)
    before = tab.session.model
    page.get_by_role("tab", name="Build").click()
    page.get_by_text("Links", exact=True).first.click()
    box = row_of(page, "New fixed link").locator("input").first
    box.fill("chest")
    box.press("Enter")
    page.get_by_role("button", name="Add fixed link").click()
    page.get_by_text("Invalid edit").first.wait_for(timeout=support.wait_ms(10_000))
    page.get_by_text(re.compile(r"duplicate name 'chest'")).first.wait_for(timeout=support.wait_ms(5_000))
    assert tab.session.model is before
    page.get_by_text(dims_text(DEFAULT_MODEL)).first.wait_for(timeout=support.wait_ms(5_000))
    shot(page, "06_invalid_edit")
    page.close()


def test_two_tabs_keep_independent_state(browser, app_server):
    app, srv = app_server
    one = open_tab(browser, srv.url)
    two = open_tab(browser, srv.url)
    choose(one, "Preset", "bicchi_7_1_simple_gripper")
    one.get_by_text(dims_text("bicchi_7_1_simple_gripper")).first.wait_for(timeout=support.wait_ms(15_000))
    two.get_by_text(dims_text(DEFAULT_MODEL)).first.wait_for(timeout=support.wait_ms(5_000))
    assert two.get_by_text(dims_text("bicchi_7_1_simple_gripper")).count() == 0
    shot(one, "07_tab_one")
    shot(two, "07_tab_two")
    n = len(app.state.explorer.tabs)
    one.close()
    assert wait_for(lambda: len(app.state.explorer.tabs) == n - 1, 10), "closing a tab must free its state"
    two.close()


def test_upload_and_download_model_json(browser, app_server, tmp_path):
    import json

    app, srv = app_server
    page = open_tab(browser, srv.url)
    tab = tab_of(app)
    page.get_by_role("tab", name="Build").click()
    page.get_by_text("Files", exact=True).first.click()
    model = json.loads(preset_path("kerr_roth_7_5").read_text())
    model["name"] = "my uploaded grasp"
    path = tmp_path / "mine.json"
    path.write_text(json.dumps(model))
    page.locator("input[type=file]").first.set_input_files(str(path))
    page.get_by_text("my uploaded grasp").first.wait_for(timeout=support.wait_ms(15_000))
    page.get_by_text(dims_text("kerr_roth_7_5")).first.wait_for(timeout=support.wait_ms(5_000))
    with page.expect_download(timeout=support.wait_ms(15_000)) as dl:
        page.get_by_role("button", name="Download model JSON").click()
    assert json.loads(open(dl.value.path()).read()) == tab.session.model == model
    # A broken upload is refused with a message; the uploaded model stays.
    bad = tmp_path / "bad.json"
    bad.write_text('{"contacts": [')
    page.locator("input[type=file]").first.set_input_files(str(bad))
    page.get_by_text("not a JSON file").first.wait_for(timeout=support.wait_ms(10_000))
    assert tab.session.model == model
    shot(page, "08_upload_refused")
    page.close()


def test_select_and_move_a_contact(browser, app_server):
    app, srv = app_server
    page = open_tab(browser, srv.url)
    tab = tab_of(app)
    page.get_by_role("tab", name="Build").click()
    choose(page, "Selected contact", "c2")
    assert wait_for(lambda: tab.scene.gizmo is not None and tab.build.contacts.selected == "c2")
    shot(page, "09_contact_selected_gizmo")
    # Change the contact's model from the panel: t changes (soft finger 4 -> hard finger 3 components).
    choose(page, "Contact model", "hard_finger")
    assert wait_for(lambda: tab.session.dims["t"] == 11, 10)
    page.get_by_text("dims: t=11").first.wait_for(timeout=support.wait_ms(10_000))
    # Move it along x with the position field.
    x = row_of(page, "Contact position").locator("input").first
    x.fill("5")
    x.press("Enter")
    assert wait_for(lambda: tab.session.model["contacts"][1]["position"][0] == 5.0, 10)
    page.get_by_role("button", name="Delete contact").click()
    assert wait_for(lambda: len(tab.session.model["contacts"]) == 2, 10)
    page.get_by_text("dims: t=8").first.wait_for(timeout=support.wait_ms(10_000))
    page.close()


def test_optimize_sets_the_sliders_and_compares_with_ker_G(browser, app_server):
    from grasp_explorer.engine.optimize import optimize

    app, srv = app_server
    pid = "kerr_roth_7_5"
    page, tab = open_on_preset(browser, app, srv, pid)
    page.get_by_role("tab", name="Optimise").click()
    choose(page, "Objective", "max_margin")
    page.get_by_label("Compare with the optimum over ker G (A)").check()
    assert wait_for(lambda: tab.optimize.compare.value and tab.optimize.objective.value == "max_margin")
    page.get_by_role("button", name="Optimise y").click()
    page.get_by_text("Feasible").first.wait_for(timeout=support.wait_ms(15_000))
    system = load_model(preset_path(pid))
    ref = optimize(system, decompose(system), objective="max_margin")
    assert wait_for(lambda: np.allclose(tab.session.y, ref.y, atol=1e-6), 10)
    # Every contact is now inside its cone (the table's last column) and the slider shows the optimum.
    page.get_by_role("tab", name="Explore").click()
    for contact in ("c1", "c2"):
        assert wait_for(lambda: table_cell(page, contact, 6).inner_text().strip().endswith("✓"), 10)
    assert abs(float(row_input(page, "y1 (").input_value()) - ref.y[0]) < 1e-3 * max(1.0, abs(ref.y[0]))
    assert tab.view_state.compare_t is not None
    shot(page, "10_optimised")
    page.close()


def test_dynamics_tab_plays_a_transient_and_plots_it(browser, app_server):
    """The 1996 case 4: the classification, a redundant-motion animation, then a transient with its plots."""
    from grasp_explorer.frontend.session import Session

    app, srv = app_server
    pid = "prattichizzo_1996_case_4"
    page, tab = open_on_preset(browser, app, srv, pid)
    box = row_input(page, "y1 (")
    box.fill("-0.1")
    box.press("Enter")
    assert wait_for(lambda: tab.session.y[0] == -0.1, 10)
    page.get_by_role("tab", name="Dynamics").click()
    page.get_by_text("#Γ_uc + #E + #Γ_r = 2 + 1 + 1 = 4").first.wait_for(timeout=support.wait_ms(10_000))
    page.get_by_text("closed loop asymptotically stable").first.wait_for(timeout=support.wait_ms(5_000))
    # The redundant motion folds finger 1 while its fingertip stays on the disk (to first order: the
    # joints turn by up to 0.35 rad, the tip drifts by the second-order term only).
    tip = np.array(tab.scene.contact_handles["c1"].position)
    drift = []
    page.get_by_role("button", name="Animate Γ_r1 (redundant)").click()
    assert wait_for(lambda: tab.animator.busy, 10)
    while tab.animator.busy:
        drift.append(np.linalg.norm(np.array(tab.scene.contact_handles["c1"].position) - tip))
        time.sleep(0.02)
    assert max(drift) < 0.05 * 2.0  # the scene is about 2 display units across
    shot(page, "11_dynamics_redundant_motion")

    page.get_by_role("button", name="Play transient").click()
    assert wait_for(lambda: tab.dynamics.run is not None and tab.animator.busy, 10)
    # The contact on the disk moves during the transient (the object is displaced) ...
    assert wait_for(lambda: np.linalg.norm(np.subtract(tab.scene.contact_handles["c2"].position,
                                                       tab.scene.k * np.array([1.0, 0.0, 0.0]))) > 1e-3, 10)
    assert wait_for(lambda: not tab.animator.busy, 30)
    # ... the plots are drawn in the panel (uPlot canvases with one legend entry per series) ...
    page.locator(".uplot").first.wait_for(timeout=support.wait_ms(10_000))
    assert page.locator(".uplot").count() == 4  # forces, object translation, object rotation, joints
    page.get_by_text("c1 f_n").first.wait_for(timeout=support.wait_ms(5_000))
    page.get_by_text("Contact normal forces").first.wait_for(timeout=support.wait_ms(5_000))
    page.get_by_text("steady state = quasi-static t").first.wait_for(timeout=support.wait_ms(5_000))
    support.scroll_to(page.locator(".uplot").first)
    shot(page, "12_dynamics_transient")
    # ... and the final picture is the quasi-static answer: the table shows command(y).
    ref = Session.from_preset(pid)
    ref.y = np.array([-0.1])
    final = ref.contact_rows()[0].normal_force
    assert tab.dynamics.run.transient.time[-1] == pytest.approx(float(tab.dynamics.horizon.value))
    assert abs(tab.dynamics.run.normal_forces[-1, 0] - final) < 1e-3 * max(abs(final), 1.0)
    # The time slider scrubs the transient: at t = 0 the table shows the start (no squeeze yet).
    start = Session.from_preset(pid).contact_rows()[0].normal_force
    t_box = row_input(page, "Time (s)")
    t_box.fill("0")
    t_box.press("Enter")
    page.get_by_role("tab", name="Explore").click()
    assert wait_for(lambda: table_cell(page, "c1", 2).inner_text().strip() == f"{start:.4g}", 10), \
        table_cell(page, "c1", 2).inner_text()
    page.close()
