"""A tab's heavy work runs under the same bounds as the REST API (issue 22).

A model larger than the server's in-process size (``in_process_components``, 40 contact-force
components; every preset is smaller) is decomposed in a worker process, admitted into one of the
heavy slots the REST API uses and stopped at its deadline: past 0.3 s a modal says "Computing …"
with a *Cancel* button meanwhile, *Cancel* and closing the tab stop the worker, and a refusal leaves the
tab on its last valid state with a message.  Each tab is a scripted client (``tests/support/viser_wire.py``)
that speaks Viser's wire protocol through the real relay; the model arrives as an upload does
(:meth:`Tab.load_new_model` with ``origin="upload"``) or by a ``?model=`` link.
"""

from __future__ import annotations

import threading

import pytest

from support import LiveServer
from grasp_explorer.api import ApiSettings
from grasp_explorer.engine.random_systems import random_model
from grasp_explorer.frontend.compute import model_components
from grasp_explorer.frontend.panels.explore import MAX_SLIDERS
from grasp_explorer.main import build_app
from support import wait_for, wait_s
from support.viser_wire import WireClient

pytestmark = pytest.mark.slow  # uploads past the deadline, in worker processes

#: 200 "complete" contacts: t = 1200, the issue's model (seconds of work in a worker).
BIG = random_model(11, 200, 30, models=["complete"])
#: Past the in-process size (t = 45 > 40), decomposed in milliseconds.
MEDIUM = random_model(12, 15, 6, models=["hard_finger"])


def _served(settings: ApiSettings):
    app = build_app(settings)
    return app, LiveServer(app)


def _tab(app, client: WireClient):
    exp = app.state.explorer
    cid = client.server_id()
    assert wait_for(lambda: cid in exp.tabs, wait_s(10))
    return exp.tabs[cid]


def _upload(tab, model: dict) -> threading.Thread:
    """Load ``model`` in ``tab`` as an upload does, in a thread of its own (as Viser runs a callback)."""
    th = threading.Thread(target=lambda: tab.load_new_model(lambda: tab.session.load_model_dict(model, origin="upload")),
                          daemon=True)
    th.start()
    return th


def _busy(client: WireClient) -> bool:
    """The page shows the modal saying a computation is running, with *Cancel*."""
    md = client._markdown("Computing the decomposition")
    md_el = next((e for e in client.gui.values() if e.content and "Computing" in e.content), None)
    cancel = client._find("Cancel", "button", True)
    return bool(md and md_el is not None and md_el.props.get("visible", True)
                and cancel is not None and cancel.props.get("visible", True))


def _idle(client: WireClient) -> bool:
    md_el = next((e for e in client.gui.values() if e.content and "Computing" in e.content), None)
    cancel = client._find("Cancel", "button", True)
    return (md_el is None or not md_el.props.get("visible", True)) and (cancel is None or not cancel.props.get("visible", True))


def test_sizes_are_read_from_the_model():
    assert model_components(BIG) == 1200 and model_components(MEDIUM) == 45
    assert model_components({"contacts": "x"}) == 0 and model_components([]) == 0


def test_bounded_compute_waits_from_any_thread():
    """A tab's callback thread has no event loop; a thread that runs one (Playwright's sync API in a
    test, a script's) gets its work done all the same."""
    import asyncio

    from grasp_explorer.frontend.compute import LIMITS, decompose_model
    from grasp_explorer.main import BoundedCompute

    app = build_app(explorer=False)
    compute = BoundedCompute(app.state.bounds)
    try:
        async def from_a_loop():
            return compute.run(decompose_model, MEDIUM, LIMITS, ask="less", cancelled=lambda: False)
        got = []  # (in a thread of its own: this one may run Playwright's loop already)
        th = threading.Thread(target=lambda: got.append(asyncio.run(from_a_loop())))
        th.start()
        th.join(wait_s(60))
        assert got and got[0].dims["t"] == 45
        assert compute.run(decompose_model, MEDIUM, LIMITS, ask="less", cancelled=lambda: False).dims["t"] == 45
    finally:
        app.state.bounds.pool.close()


def test_an_upload_past_the_deadline_is_stopped_and_the_tab_keeps_its_state():
    settings = ApiSettings(deadline_seconds=0.2)
    app, server = _served(settings)
    with server as srv:
        with WireClient.connect(srv.url) as c:
            tab = _tab(app, c)
            before = dict(tab.session.dims)
            pool = app.state.bounds.pool
            th = _upload(tab, BIG)
            th.join(wait_s(60))
            assert not th.is_alive()
            msg = c.wait_for_markdown("took longer than", timeout=30)
            assert "took longer than 0.2 s" in tab.session.error
            assert "ask for less: fewer contacts" in msg and "nothing was changed" in msg
            assert tab.session.dims == before and app.state.bounds.timed_out >= 1
            assert pool.counts["killed"] >= 1
            c.wait(lambda: _idle(c), 10, "the busy line and Cancel hidden again")
            # The tab still works: a small model (a preset) loads in the server's process at once.
            tab.load_new_model(lambda: tab.session.load_preset("bicchi_7_3_three_joint_limb"))
            assert tab.session.preset == "bicchi_7_3_three_joint_limb" and tab.session.error is None


def test_cancel_stops_the_worker():
    app, server = _served(ApiSettings())
    with server as srv:
        with WireClient.connect(srv.url) as c:
            tab = _tab(app, c)
            before = dict(tab.session.dims)
            pool = app.state.bounds.pool
            th = _upload(tab, BIG)
            c.wait(lambda: _busy(c), 30, "the panel saying 'Computing …' with Cancel")
            killed = pool.counts["killed"]
            c.click("Cancel", exact=True)
            th.join(wait_s(30))
            assert not th.is_alive()
            c.wait_for_markdown("cancelled", timeout=10)
            assert pool.counts["killed"] == killed + 1 and tab.session.dims == before
            c.wait(lambda: _idle(c), 10, "the busy line and Cancel hidden again")
            assert app.state.bounds.in_flight == 0  # the heavy slot is free again


def test_closing_the_tab_stops_its_work():
    app, server = _served(ApiSettings())
    with server as srv:
        c = WireClient.connect(srv.url)
        tab = _tab(app, c)
        pool = app.state.bounds.pool
        th = _upload(tab, BIG)
        c.wait(lambda: _busy(c), 30, "the panel saying 'Computing …' with Cancel")
        killed = pool.counts["killed"]
        c.close()
        th.join(wait_s(30))
        assert not th.is_alive() and tab.closed
        assert pool.counts["killed"] == killed + 1
        assert wait_for(lambda: app.state.bounds.in_flight == 0, wait_s(10))
        assert tab.session.dims["t"] != 1200  # nothing drawn for a closed tab


def test_a_link_to_a_large_model_is_decomposed_in_a_worker():
    app, server = _served(ApiSettings())
    with server as srv:
        key = app.state.explorer.classroom.models.put(BIG)
        with WireClient.connect(f"{srv.url}/?model={key}", ready_timeout=None) as c:
            c.wait_for_markdown("dims: t=1200", timeout=60)
            assert app.state.bounds.pool.counts["started"] >= 1
            # Hundreds of preloads: the first MAX_SLIDERS as sliders, the rest named in a line.
            z = [e for e in c.elements("slider") if (e.label or "").startswith("z")]
            assert len(z) == MAX_SLIDERS
            c.wait_for_markdown(f"z{MAX_SLIDERS + 1} … z", timeout=10)


def test_the_optimiser_of_a_large_model_runs_in_a_worker():
    app, server = _served(ApiSettings())
    with server as srv:
        with WireClient.connect(srv.url) as c:
            tab = _tab(app, c)
            ran: list[str] = []
            compute = tab.compute
            real = compute.run

            def recording(fn, *args, **kw):
                ran.append(fn.__name__)
                return real(fn, *args, **kw)
            compute.run = recording
            try:
                tab.load_new_model(lambda: tab.session.load_model_dict(MEDIUM, origin="upload"))
                assert tab.session.dims["t"] == 45 and ran == ["decompose_model"]
                old = c.markdown("Sets the y sliders")
                c.click("Optimise y")
                c.wait_for_change("cost =", old, timeout=30)
                assert ran == ["decompose_model", "optimize_model"]
                # A preset (t = 12) is optimised in the server's process, as the API does.
                tab.load_new_model(lambda: tab.session.load_preset("bicchi_7_3_three_joint_limb"))
                old = c.markdown("cost =")
                c.click("Optimise y")
                c.wait_for_change("cost =", old, timeout=30)
                assert ran == ["decompose_model", "optimize_model"]
            finally:
                del compute.run


if __name__ == "__main__":  # pragma: no cover
    pytest.main([__file__, "-q"])


def test_in_the_browser_a_large_upload_says_computing_and_can_be_cancelled(browser, tmp_path):
    """The user's path at 1920×1080: Build → Files → upload a 200-contact model; the panel says
    "Computing …" with a red *Cancel* (screenshot 84_computing_cancel.png); *Cancel* keeps the picture;
    uploaded again and left alone, it loads (85_large_upload_loaded.png)."""
    import json

    from support import open_tab, shot

    app, server = _served(ApiSettings())
    path = tmp_path / "big_grasp.json"
    path.write_text(json.dumps({**BIG, "name": "two hundred contacts"}))
    with server as srv:
        page = open_tab(browser, srv.url)
        page.get_by_role("tab", name="Build").click()
        page.get_by_text("Files", exact=True).first.click()
        # Cancel as soon as the notice shows (the screenshot does not wait for the page to settle: the
        # worker takes a second or two, and a click after it has finished cancels nothing).  On a busy
        # machine the worker may still win; then the same model under another name (a fresh system,
        # not the stored one) is uploaded again, until a Cancel lands (a condition, not a clock).
        for attempt in range(4):
            upload = tmp_path / f"big_grasp_{attempt}.json"
            upload.write_text(json.dumps({**BIG, "name": f"two hundred contacts {attempt}"}))
            page.locator("input[type=file]").first.set_input_files(str(upload))
            page.get_by_text("Computing the decomposition").first.wait_for(timeout=wait_s(30) * 1000)
            cancel = page.get_by_role("button", name="Cancel", exact=True)
            cancel.wait_for(timeout=wait_s(10) * 1000)
            shot(page, "84_computing_cancel", moving=True)
            cancel.click()
            outcome = page.get_by_text("cancelled").or_(page.get_by_text(f"two hundred contacts {attempt}"))
            outcome.first.wait_for(timeout=wait_s(30) * 1000)
            if page.get_by_text("cancelled").count():
                break
        else:
            pytest.fail("the worker finished before every one of four Cancel clicks")
        assert page.get_by_text("Computing the decomposition").count() == 0 or \
            not page.get_by_text("Computing the decomposition").first.is_visible()
        again = tmp_path / "big_grasp_again.json"  # (a file input fires no change for the same file)
        again.write_text(path.read_text())
        page.locator("input[type=file]").first.set_input_files(str(again))
        page.get_by_text("dims: t=1200").first.wait_for(timeout=wait_s(90) * 1000)
        page.get_by_text("two hundred contacts").first.wait_for(timeout=wait_s(10) * 1000)
        shot(page, "85_large_upload_loaded")
        page.close()
