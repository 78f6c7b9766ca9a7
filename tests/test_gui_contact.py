"""Issue 24 in a real browser: on §7.2 at the paper's y = (−0.3, 0), Play Δq/Δu and Play transient keep
contact in every frame drawn (the scene nodes the page is sent, read back after each frame: each
contact within 3 % of the scene of the object's point under it, no distance between contacts changed
by more), and once they end the nodes are those of the static picture; an HTML export with the
transient plays in Chromium from file://.  Screenshots at 1920×1080 in tests/artifacts/ (look at
them: during and after the transient the contacts sit on the prism's faces, not on its edge)."""

from __future__ import annotations

import numpy as np
import pytest

from grasp_explorer.frontend.motion import DEFORMATION_FRACTION

from support import ARTIFACTS, choose, dims_text, open_tab, shot, tab_of, wait_for, wait_ms
from test_animation_contact import PAPER_Y, contact_error, drawn_contacts, static_nodes

PID = "bicchi_7_2_two_joint_hand"

pytestmark = pytest.mark.browser


class Frames:
    """Wraps the scene's show_pose: after each frame, the contacts as the scene's nodes draw them."""

    def __init__(self, tab) -> None:
        self.tab, self.errors = tab, []
        scene = tab.scene
        original = scene.show_pose

        def show_pose(*args, **kwargs):
            original(*args, **kwargs)
            self.errors.append(contact_error(*drawn_contacts(tab)))
        scene.show_pose = show_pose

    def close(self) -> None:
        del self.tab.scene.show_pose

    def check(self, what: str) -> float:
        assert len(self.errors) >= 5, f"{what}: {len(self.errors)} frames"
        extent = self.tab.scene.extent
        gap = max(g for g, _ in self.errors) / extent
        change = max(c for _, c in self.errors) / extent
        assert gap <= DEFORMATION_FRACTION, f"{what}: a contact {gap:.3f} of the scene off the object"
        assert change <= DEFORMATION_FRACTION, f"{what}: a distance between contacts changes by {change:.3f}"
        return max(gap, change)


def assert_static(tab, static: dict, what: str) -> None:
    now = static_nodes(tab)
    for name, (p, q) in static.items():
        np.testing.assert_allclose(now[name][0], p, atol=1e-9 * tab.scene.extent, err_msg=f"{what}: {name}")
        assert abs(abs(float(np.dot(now[name][1], q))) - 1.0) < 1e-9, f"{what}: {name} turned"


def test_play_and_transient_keep_contact_on_7_2(browser, app_server):
    app, srv = app_server
    page = open_tab(browser, srv.url, size=(1920, 1080))
    tab = tab_of(app)
    choose(page, "Preset", PID)
    page.get_by_text(dims_text(PID)).first.wait_for(timeout=wait_ms(15_000))
    s = tab.session
    tab.guarded(lambda: tab.set_y(s.to_engine("y", "paper", PAPER_Y[PID])))()
    static = static_nodes(tab)
    # Play Δq/Δu.
    page.get_by_role("tab", name="Animate").click()
    frames = Frames(tab)
    try:
        page.get_by_role("button", name="Play Δq/Δu").click()
        assert wait_for(lambda: tab.animator.busy or frames.errors, 10)
        assert wait_for(lambda: not tab.animator.busy, 20)
    finally:
        frames.close()
    worst_play = frames.check("Play Δq/Δu")
    assert_static(tab, static, "after Play Δq/Δu")
    # Play transient: paused midway for a picture, then to its end.
    page.get_by_role("tab", name="Dynamics").click()
    frames = Frames(tab)
    try:
        page.get_by_role("button", name="Play transient").click()
        assert wait_for(lambda: tab.animator.busy, 10), tab.error_md.content
        assert wait_for(lambda: tab.animator.thread is not None
                        and tab.animator.thread.played >= 0.3 * tab.animator.thread.duration, 15)
        tab.animator.pause()
        shot(page, "24_transient_midway_7_2")
        tab.animator.resume()
        assert wait_for(lambda: not tab.animator.busy and not tab.dynamics.playing, 30)
    finally:
        frames.close()
    worst_transient = frames.check("Play transient")
    # Ended: the static picture again, on the Dynamics tab and on the Explore tab.
    assert wait_for(lambda: not tab.dynamics.at_sample, 5)
    assert_static(tab, static, "after the transient")
    shot(page, "24_transient_ended_7_2")
    page.get_by_role("tab", name="Explore").click()
    assert_static(tab, static, "after the transient, on the Explore tab")
    shot(page, "24_transient_ended_explore_7_2")
    print({"play": worst_play, "transient": worst_transient})
    page.close()


def test_exported_transient_plays_from_a_file(browser, tmp_path):
    """The export of §7.2 with the transient (its frames checked in tests/test_animation_contact.py)
    opened from file:// in Chromium: the scene is drawn and moves; a picture for a person to look at."""
    from grasp_explorer.frontend import export
    from grasp_explorer.frontend.session import Session
    from grasp_explorer.main import use_exporter
    from grasp_explorer.presets import read_preset

    from test_gui_share import scene_pixels

    use_exporter()
    y = [float(v) for v in Session.from_preset(PID).to_engine("y", "paper", PAPER_Y[PID])]
    page_html = export.export_html(export.ExportRequest(model=read_preset(PID), preset=PID, y=y,
                                                        transient=export.TransientSpec())).html
    path = tmp_path / "7_2_transient.html"
    path.write_text(page_html, encoding="utf-8")
    context = browser.new_context(viewport={"width": 1920, "height": 1080})
    try:
        page = context.new_page()
        page.goto(path.as_uri())
        page.locator("canvas").first.wait_for(timeout=wait_ms(30_000))
        first, later = tmp_path / "first.png", ARTIFACTS / "24_export_transient_7_2.png"
        ARTIFACTS.mkdir(parents=True, exist_ok=True)
        assert wait_for(lambda: page.screenshot(path=str(first)) is not None
                        and scene_pixels(first).std(axis=(0, 1)).max() > 10, 30), "the scene is not drawn"

        def moved() -> bool:
            page.screenshot(path=str(later))
            return np.abs(scene_pixels(later) - scene_pixels(first)).max(axis=2).astype(bool).mean() > 0.002
        assert wait_for(moved, 30), "the recording does not play"
    finally:
        context.close()
