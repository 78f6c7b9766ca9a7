"""A server a class can share: session limits, refused uploads, errors inside callbacks, a tab closed
mid-animation. Real browsers (Playwright + Debian's Chromium) on a server with small limits."""

from __future__ import annotations

import json

import numpy as np

from grasp_explorer.frontend.app import ExplorerSettings
from grasp_explorer.frontend.text import md_text
from grasp_explorer.presets import preset_path
from support import wait_ms, wait_s
from support import dims_text, open_tab, opened_tab, row_input, shot, wait_for

MAX_SESSIONS = 3
MAX_UPLOAD = 64 * 1024


#: The module's server (conftest's ``app_server``): few sessions, small uploads.
APP_SERVER = dict(explorer_settings=ExplorerSettings(max_sessions=MAX_SESSIONS, max_upload_bytes=MAX_UPLOAD))



def sessions(srv) -> dict:
    import httpx

    return httpx.get(f"{srv.url}/api/sessions", timeout=10).json()


def open_session(browser, app, srv):
    """A new browser tab on ``srv`` and its server-side Tab."""
    return opened_tab(app, lambda: open_tab(browser, srv.url))


def test_a_full_server_turns_a_tab_away_and_takes_it_after_one_closes(browser, app_server):
    app, srv = app_server
    exp = app.state.explorer
    assert wait_for(lambda: exp.sessions == 0, 10)
    pages = [open_tab(browser, srv.url) for _ in range(MAX_SESSIONS)]
    info = sessions(srv)
    assert (info["open"], info["max"], info["refused"]) == (MAX_SESSIONS, MAX_SESSIONS, exp.refused)
    refused = exp.refused
    extra = browser.new_page(viewport={"width": 1400, "height": 900})
    extra.goto(srv.url)
    extra.get_by_text("This server is full").first.wait_for(timeout=wait_ms(30_000))
    shot(extra, "20_server_full")
    assert exp.refused == refused + 1 and len(exp.tabs) == MAX_SESSIONS
    # The sessions that are in keep working.
    box = row_input(pages[0], "y1 (")
    box.fill("0.25")
    box.press("Enter")
    assert wait_for(lambda: any(t.session.y.size and t.session.y[0] == 0.25 for t in exp.tabs.values()), 10)
    # One closes: a reload of the turned-away tab now gets a session.
    pages.pop().close()
    assert wait_for(lambda: exp.sessions == MAX_SESSIONS - 1, 10)
    extra.reload()
    extra.get_by_text("dims: t=").first.wait_for(timeout=wait_ms(30_000))
    assert wait_for(lambda: exp.sessions == MAX_SESSIONS, 10)
    for p in pages + [extra]:
        p.close()
    assert wait_for(lambda: exp.sessions == 0, 10)


def test_a_huge_upload_is_refused_and_changes_nothing(browser, app_server, tmp_path):
    app, srv = app_server
    page, tab = open_session(browser, app, srv)
    model_before = json.dumps(tab.session.model, sort_keys=True)
    page.get_by_role("tab", name="Build").click()
    page.get_by_text("Files", exact=True).first.click()
    # A valid model padded past the limit with a long lesson.
    model = json.loads(preset_path("kerr_roth_7_5").read_text())
    model["lesson"] = "x" * (2 * MAX_UPLOAD)
    big = tmp_path / "big.json"
    big.write_text(json.dumps(model))
    page.locator("input[type=file]").first.set_input_files(str(big))
    page.get_by_text("refused").first.wait_for(timeout=wait_ms(15_000))
    page.get_by_text(f"more than the {MAX_UPLOAD} bytes").first.wait_for(timeout=wait_ms(5_000))
    shot(page, "21_upload_too_big")
    assert json.dumps(tab.session.model, sort_keys=True) == model_before
    # A model under the limit still uploads.
    model["lesson"] = "small enough"
    model["name"] = "uploaded after a refusal"
    ok = tmp_path / "ok.json"
    ok.write_text(json.dumps(model))
    page.locator("input[type=file]").first.set_input_files(str(ok))
    page.get_by_text("uploaded after a refusal").first.wait_for(timeout=wait_ms(15_000))
    page.close()


def test_an_engine_error_inside_a_callback_is_shown_and_the_tab_recovers(browser, app_server):
    app, srv = app_server
    page, tab = open_session(browser, app, srv)
    other_page, other = open_session(browser, app, srv)
    real = type(tab.session).response

    def broken(self):
        if self is tab.session:
            raise RuntimeError("simulated engine failure")
        return real(self)
    type(tab.session).response = broken
    try:
        box = row_input(page, "y1 (")
        box.fill("0.3")
        box.press("Enter")
        page.get_by_text("internal error (RuntimeError): simulated engine failure").first.wait_for(timeout=wait_ms(10_000))
        shot(page, "22_callback_error")
        # The other session is untouched and keeps working meanwhile.
        obox = row_input(other_page, "y1 (")
        obox.fill("-0.2")
        obox.press("Enter")
        assert wait_for(lambda: other.session.y[0] == -0.2, 10), (other.session.y, other.error_md.content, tab.session.y)
    finally:
        type(tab.session).response = real
    # The failing tab recovers with the next edit.
    box.fill("0.4")
    box.press("Enter")
    assert wait_for(lambda: not tab.error_md.visible and tab.session.y[0] == 0.4, 10)
    page.close()
    other_page.close()


def test_bad_numbers_from_a_client_are_refused_with_a_message(browser, app_server):
    """Viser casts what a client sends but checks no range: NaN, infinity and out-of-range values
    reaching a callback are refused by the explorer, naming the field."""
    app, srv = app_server
    page, tab = open_session(browser, app, srv)
    y = tab.session.y.copy()
    for bad in (float("nan"), float("inf"), 1e300, "abc"):
        tab.guarded(lambda: tab.explore.set_slider("y", 0, bad))()
        assert tab.error_md.visible and "y1" in tab.error_md.content
        np.testing.assert_array_equal(tab.session.y, y)
    page.get_by_text("y1: not a number").first.wait_for(timeout=wait_ms(10_000))
    tab.dynamics.horizon.value = -5.0
    tab.guarded(tab.dynamics.play_transient)()
    assert md_text("Horizon (s)") in tab.error_md.content and tab.dynamics.run is None  # (escaped Markdown)
    page.get_by_text("Horizon (s): must be a finite number between 0.001 and 10000").first.wait_for(timeout=wait_ms(10_000))
    page.close()


def test_closing_a_tab_mid_animation_frees_it_and_disturbs_no_one(browser, app_server):
    from grasp_explorer.frontend.animation import FRAME_SLOTS

    app, srv = app_server
    exp = app.state.explorer
    page, tab = open_session(browser, app, srv)
    stay_page, stay = open_session(browser, app, srv)
    box = row_input(page, "y1 (")
    box.fill("0.5")
    box.press("Enter")
    assert wait_for(lambda: tab.session.y[0] == 0.5, 10)
    page.get_by_role("tab", name="Dynamics").click()
    page.get_by_role("button", name="Play transient").click()
    assert wait_for(lambda: tab.animator.busy, 10)
    page.close()  # mid-animation
    assert wait_for(lambda: tab.client.client_id not in exp.tabs, 10)
    assert wait_for(lambda: not tab.animator.busy, 10), "the animation must stop with its tab"
    # Every frame slot is free again, and the other session still answers.
    acquired = [FRAME_SLOTS.acquire(timeout=wait_s(1)) for _ in range(2)]
    assert all(acquired)
    for ok in acquired:
        FRAME_SLOTS.release()
    sbox = row_input(stay_page, "y1 (")
    sbox.fill("0.125")
    sbox.press("Enter")
    assert wait_for(lambda: stay.session.y[0] == 0.125, 10)
    stay_page.get_by_text(dims_text("bicchi_7_4_limb_and_chest")).first.wait_for(timeout=wait_ms(5_000))
    stay_page.close()
    assert wait_for(lambda: exp.sessions == 0, 10)
