"""Links to a state in a real browser: a URL with a preset and y opens that state, Copy link
round-trips (through the clipboard, for a preset and for an edited model stored under its hash),
a bad query shows a message naming the parameter and the tab still works, and presentation mode
(screenshots 60_link_*.png, 62_presentation_mode*.png in tests/artifacts/)."""

from __future__ import annotations

import numpy as np
import pytest

from grasp_explorer.presets import DEFAULT_MODEL
from support import wait_ms
from support import dims_text, open_tab, opened_tab, row_input, shot, wait_for

HAND = "bicchi_7_2_two_joint_hand"
SIZE = {"width": 1920, "height": 1080}


@pytest.fixture
def context(browser):
    ctx = browser.new_context(viewport=SIZE, permissions=["clipboard-read", "clipboard-write"])
    yield ctx
    ctx.close()


def open_linked(context, app, url: str, dims: str):
    """A tab opened on ``url`` (showing ``dims``), and its server-side Tab: ``(page, tab)``."""
    return opened_tab(app, lambda: open_tab(context, url, shows=dims))


def opens_the_default(context, app, url: str, message: str) -> None:
    """A link the tab cannot use: it opens the default preset, working, and says ``message``."""
    page, tab = open_linked(context, app, url, dims_text(DEFAULT_MODEL))
    page.get_by_text(message).first.wait_for(timeout=wait_ms(10_000))
    assert tab.session.preset == DEFAULT_MODEL
    page.close()


def copy_link(page) -> str:
    page.get_by_role("tab", name="Teach").click()
    page.evaluate("navigator.clipboard.writeText('')")
    page.get_by_role("button", name="Copy link").click()
    assert wait_for(lambda: page.evaluate("navigator.clipboard.readText()").startswith("http"), 10)
    return page.evaluate("navigator.clipboard.readText()")


def test_a_url_with_preset_and_y_opens_that_state_and_copy_link_round_trips(app_server, context):
    app, srv = app_server
    page, tab = open_linked(context, app, f"{srv.url}/?preset={HAND}&y=0.5,0", dims_text(HAND))
    assert tab.session.preset == HAND
    np.testing.assert_array_equal(tab.session.y, [0.5, 0.0])
    assert wait_for(lambda: row_input(page, "y1 (").input_value() == "0.5", 10), row_input(page, "y1 (").input_value()
    assert page.get_by_label("Preset", exact=True).first.input_value() == HAND
    shot(page, "60_link_opened")
    # Change the state, copy the link, open it in a new tab: the same state.
    box = row_input(page, "y2 (")
    box.fill("-0.25")
    box.press("Enter")
    assert wait_for(lambda: tab.session.y[1] == -0.25, 10)
    url = copy_link(page)
    assert url.startswith(srv.url + "/?") and f"preset={HAND}" in url and "y=0.5,-0.25" in url
    assert page.get_by_text(url).count() >= 1  # shown to copy by hand, too
    assert page.evaluate("location.href") == url  # the address bar shows it
    shot(page, "60_link_copied")
    again, other = open_linked(context, app, url, dims_text(HAND))
    assert other is not tab
    np.testing.assert_array_equal(other.session.y, tab.session.y)
    t = tab.session.response().t  # the same model and y in another tab: t equal to its rounding
    np.testing.assert_allclose(other.session.response().t, t, rtol=1e-9, atol=1e-9 * float(np.abs(t).max()))
    again.close()
    page.close()


def test_an_edited_model_s_link_round_trips_through_its_hash(app_server, context):
    app, srv = app_server
    page, tab = open_linked(context, app, f"{srv.url}/?preset={HAND}", dims_text(HAND))
    contact = tab.session.contact_names()[0]
    tab.do(lambda: tab.session.update_contact(contact, friction=0.9))  # an edit, as the Build tab makes it
    tab.set_y(np.array([0.125, 0.0]))
    url = copy_link(page)
    store = app.state.explorer.classroom.models
    assert "model=" in url and "preset=" not in url and len(store) >= 1
    page.get_by_text("kept by this server in memory").first.wait_for(timeout=wait_ms(5_000))
    again, other = open_linked(context, app, url, dims_text(HAND))
    assert other.session.model == tab.session.model
    np.testing.assert_array_equal(other.session.y, [0.125, 0.0])
    shot(again, "60_link_edited_model")
    again.close()
    # A hash the server does not hold: a message naming the parameter, the default model, a working tab.
    opens_the_default(context, app, f"{srv.url}/?model={'0' * 64}&y=1",
                      "model: no model 000000000000… is stored on this server")
    page.close()


def test_a_bad_query_shows_a_message_and_the_tab_works(app_server, context):
    app, srv = app_server
    page, tab = open_linked(context, app, f"{srv.url}/?preset={HAND}&y=1,2,3&w=1,nan&colour=red", dims_text(HAND))
    page.get_by_text("y: this model has 2 active internal forces (e); the link gives 3 numbers").first.wait_for(
        timeout=wait_ms(10_000))
    page.get_by_text("w: entry 2 must be finite").first.wait_for(timeout=wait_ms(5_000))
    page.get_by_text("'colour': unknown parameter").first.wait_for(timeout=wait_ms(5_000))
    assert tab.session.preset == HAND and not np.any(tab.session.y)
    shot(page, "60_link_bad_query")
    box = row_input(page, "y1 (")  # the tab works
    box.fill("0.3")
    box.press("Enter")
    assert wait_for(lambda: tab.session.y[0] == 0.3, 10)
    # A preset that does not exist: the default preset, and the message names it.
    opens_the_default(context, app, f"{srv.url}/?preset=no_such_grasp&y=1", "preset: no preset named 'no_such_grasp'")
    page.close()


def test_presentation_mode_and_back(app_server, context):
    app, srv = app_server
    page = open_tab(context, f"{srv.url}/?preset={HAND}&y=0.5,0", shows=dims_text(HAND))
    page.get_by_role("tab", name="Teach").click()
    size_before = page.evaluate("getComputedStyle(document.documentElement).fontSize")
    assert page.get_by_role("tab", name="Build").is_visible() and page.get_by_role("tab", name="Sweep").is_visible()
    page.get_by_text("Presentation mode", exact=True).first.click()  # the checkbox's label
    assert wait_for(lambda: not page.get_by_role("tab", name="Build").is_visible(), 10)
    assert not page.get_by_role("tab", name="Sweep").is_visible()
    assert page.evaluate("getComputedStyle(document.documentElement).fontSize") != size_before
    assert wait_for(lambda: page.evaluate("document.documentElement.getAttribute('data-mantine-color-scheme')")
                    == "dark", 10)
    page.get_by_role("tab", name="Explore").click()
    shot(page, "62_presentation_mode")
    page.get_by_role("tab", name="Teach").click()
    page.get_by_text("Presentation mode", exact=True).first.click()
    assert wait_for(lambda: page.get_by_role("tab", name="Build").is_visible(), 10)
    assert page.evaluate("getComputedStyle(document.documentElement).fontSize") == size_before
    assert page.evaluate("document.documentElement.getAttribute('data-mantine-color-scheme')") == "light"
    shot(page, "62_presentation_mode_off")
    page.close()


@pytest.mark.parametrize("odd", ["note=a b é<>\"{}|^`", "x=%zz", "y=" + "9" * 5000])
def test_no_query_stops_a_tab_from_opening(app_server, odd):
    """Whatever a client puts in the page's query (characters a URI may not hold, a broken escape, a
    query over the limit), the relay still reaches Viser and the tab opens, with a message naming the
    parameter (scripted websocket clients, which send what a browser would not)."""
    from support.viser_wire import WireClient

    _, srv = app_server
    with WireClient.connect(f"{srv.url}/?preset={HAND}&{odd}&end=") as c:
        assert c.markdown("dims: t=") is not None
        warning = c.markdown("could not be followed")
        assert warning is not None and ("unknown parameter" in warning or "characters" in warning), warning
        if len(odd) < 100:  # the rest of a link within the limit is followed
            assert c.markdown("dims: t=12 q=2") is not None
