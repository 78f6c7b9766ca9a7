"""Issue 13 in a real browser: Play Δq/Δu shows the actual motion (the contacts stay on the object,
cones and arrows stay on their contacts), loop / pause / speed / stop work, and on a feasible
optimum the table, the cones' colours and the optimiser agree.  Screenshots at 1920×1080 in
tests/artifacts/ (look at them)."""

from __future__ import annotations

import time

import numpy as np
import pytest
import trimesh

from grasp_explorer.frontend.geometry import link_frames, quaternion_matrix
from grasp_explorer.presets import preset_ids

from support import wait_ms
from support import choose, dims_text, open_tab, row_input, shot, tab_of, wait_for


def open_big(browser, url):
    return open_tab(browser, url, size=(1920, 1080))


def world_of_contact(scene, name: str) -> np.ndarray:
    """Where contact ``name`` is in the scene graph: its node's pose composed with its link frame's."""
    node = scene.contact_handles[name].node
    local = np.asarray(node.position, float)
    parent = node.name.rsplit("/contacts/", 1)[0]
    for link, h in scene.link_handles.items():
        if h.name == parent:
            return np.asarray(h.position, float) + quaternion_matrix(h.wxyz) @ local
    return local


def surface_distance(mesh: trimesh.Trimesh, x: np.ndarray) -> float:
    """Distance from ``x`` to a convex mesh's surface (inside: to the nearest face plane; outside: the
    largest face-plane distance, exact off a face, a lower bound off an edge)."""
    assert mesh.is_convex, "the presets' objects are convex"
    d = np.einsum("ij,ij->i", mesh.face_normals, x - mesh.triangles[:, 0])
    return float(abs(d.max()))


class Recorder:
    """Wraps the scene's show_pose: after each frame, what the scene graph says (server-side handles)."""

    def __init__(self, tab) -> None:
        self.tab, self.samples = tab, []
        scene = tab.scene
        self.original = scene.show_pose

        def show_pose(dq, du, frame, arrows, ghost=None, peak=None):
            self.original(dq, du, frame, arrows, ghost, peak)
            names = [c["name"] for c in tab.session.model["contacts"]]
            arrows_t = scene.forces.arrow_nodes.get("t")
            self.samples.append({
                "dq": np.array(dq, float), "du": np.array(du, float),
                "contacts": {n: world_of_contact(scene, n) for n in names},
                "cones": {n: h.name for n, h in scene.cone_handles.items()},
                "nodes": {n: scene.contact_handles[n].node.name for n in names},
                # The end of each arrow of t at its contact: the tip of a push, the tail of a pull.
                "tips": None if arrows_t is None or not arrows_t.visible else np.array(arrows_t.points),
                "object": (np.array(scene.obj_handle.position, float), quaternion_matrix(scene.obj_handle.wxyz)),
            })
        scene.show_pose = show_pose

    def close(self) -> None:
        del self.tab.scene.show_pose


def set_y(tab, value: float) -> None:
    tab.guarded(lambda: tab.set_y(np.full(tab.session.dims["e"], value)))()


def play_and_record(page, tab) -> Recorder:
    rec = Recorder(tab)
    try:
        page.get_by_role("button", name="Play Δq/Δu").click()
        # Started: busy, or (the click returning only once the browser has rendered the 1.6 s swing,
        # as on a loaded machine) its frames already drawn.
        assert wait_for(lambda: tab.animator.busy or rec.samples, 10)
        assert wait_for(lambda: not tab.animator.busy, 20)
    finally:
        rec.close()
    return rec


def test_play_shows_the_actual_motion_on_every_preset(browser, app_server):
    app, srv = app_server
    page = open_big(browser, srv.url)
    tab = tab_of(app)
    page.get_by_role("tab", name="Animate").click()
    worst = {}
    for pid in preset_ids():
        choose(page, "Preset", pid)
        page.get_by_text(dims_text(pid)).first.wait_for(timeout=wait_ms(15_000))
        if tab.session.dims["e"] == 0:
            continue
        set_y(tab, 0.5)
        assert tab.animate.auto.value  # the default: automatic magnification, actual motion
        scene, s = tab.scene, tab.session
        geo = s.system.geometry
        k, extent = scene.k, scene.extent
        mesh: trimesh.Trimesh = scene.mesh
        rest = {n: world_of_contact(scene, n) for n in s.contact_names()}
        rec = play_and_record(page, tab)
        assert len(rec.samples) >= 10, pid
        peak_move, surface, tip_gap = 0.0, 0.0, 0.0
        for smp in rec.samples:
            frames = link_frames(s.drawn_model, smp["dq"])
            p_obj, R_obj = smp["object"]
            for i, name in enumerate(s.contact_names()):
                R, p = frames.get(geo.contact_links[i], (np.eye(3), np.zeros(3)))
                expected = k * (R @ geo.contact_positions[i] + p)
                # The contact node sits where its link puts it (it is attached to the link).
                np.testing.assert_allclose(smp["contacts"][name], expected, atol=1e-6 * extent)
                # Its cone is its child (drawn where the contact is).
                if name in smp["cones"]:
                    assert smp["cones"][name].startswith(smp["nodes"][name] + "/"), (pid, name)
                # It stays on the object's surface (the object moved by du), up to a small deformation.
                local = R_obj.T @ (smp["contacts"][name] - p_obj) / k
                surface = max(surface, surface_distance(mesh, local) * k / extent)
                peak_move = max(peak_move, float(np.linalg.norm(smp["contacts"][name] - rest[name])) / extent)
            if smp["tips"] is not None:  # every arrow of t ends (or, a pull, starts) next to its contact
                where = np.array(list(smp["contacts"].values()))
                for ends in smp["tips"]:
                    gap = min(float(np.linalg.norm(where - end, axis=1).min()) for end in ends)
                    tip_gap = max(tip_gap, gap / extent)
        worst[pid] = (peak_move, surface, tip_gap)
        assert surface < 0.05, f"{pid}: a contact leaves the object's surface by {surface:.3f} of the scene"
        assert tip_gap < 0.15, f"{pid}: an arrow ends {tip_gap:.3f} of the scene away from its contact"
        assert peak_move > 0.005 or pid == "kerr_roth_7_5", f"{pid}: nothing visibly moves ({peak_move:.4f})"
        # Back at rest, the picture of the sliders again.
        for name in s.contact_names():
            np.testing.assert_allclose(world_of_contact(scene, name), rest[name], atol=1e-6 * extent)
    print(worst)
    page.close()


def test_loop_pause_speed_and_stop(browser, app_server):
    app, srv = app_server
    page = open_big(browser, srv.url)
    tab = tab_of(app)
    pid = "bicchi_7_1_simple_gripper"
    choose(page, "Preset", pid)
    page.get_by_text(dims_text(pid)).first.wait_for(timeout=wait_ms(15_000))
    set_y(tab, 0.5)
    page.get_by_role("tab", name="Animate").click()
    page.get_by_text("Loop", exact=True).first.click()
    assert wait_for(lambda: tab.animate.playback.loop.value, 5)
    speed = row_input(page, "Speed")
    speed.fill("2")
    speed.press("Enter")
    assert wait_for(lambda: tab.animate.playback.speed.value == 2.0, 5)
    page.get_by_role("button", name="Play Δq/Δu").click()
    assert wait_for(lambda: tab.animator.busy, 10)
    assert tab.animator.speed == 2.0 and tab.animator.loop
    time.sleep(2.5)  # more than three plays at speed 2 (0.8 s each)
    assert tab.animator.busy, "a looping animation keeps playing"
    page.get_by_role("button", name="Pause / resume").click()
    assert wait_for(lambda: tab.animator.paused, 5)
    time.sleep(0.2)
    held = tab.scene.contact_handles["c3"].position.copy()
    n = len(tab.animator.frame_times)
    time.sleep(0.6)
    assert len(tab.animator.frame_times) == n and np.array_equal(held, tab.scene.contact_handles["c3"].position)
    page.get_by_role("button", name="Pause / resume").click()
    assert wait_for(lambda: not tab.animator.paused and len(tab.animator.frame_times) > n, 5)
    page.get_by_role("button", name="Stop", exact=True).click()
    assert wait_for(lambda: not tab.animator.busy, 5)
    # The same controls on the Dynamics tab: a looping transient, stopped.
    pid = "prattichizzo_1996_case_4"
    choose(page, "Preset", pid)
    page.get_by_text(dims_text(pid)).first.wait_for(timeout=wait_ms(15_000))
    set_y(tab, -0.1)
    page.get_by_role("tab", name="Dynamics").click()
    tab.dynamics.playback.loop.value = True
    tab.dynamics.playback.speed.value = 4.0
    page.get_by_role("button", name="Play transient").click()
    assert wait_for(lambda: tab.animator.busy, 10)
    assert tab.animator.speed == 4.0
    time.sleep(2.0)  # a transient plays in 3 s / 4
    assert tab.animator.busy
    page.get_by_role("button", name="Stop", exact=True).click()
    assert wait_for(lambda: not tab.animator.busy, 5)
    assert not tab.dynamics.playing
    tab.dynamics.playback.loop.value = False
    page.close()


def test_feasible_optimum_table_cones_and_optimiser_agree(browser, app_server):
    app, srv = app_server
    page = open_big(browser, srv.url)
    tab = tab_of(app)
    for pid in ("bicchi_7_1_simple_gripper", "bicchi_7_4_limb_and_chest", "two_arm_hug"):
        choose(page, "Preset", pid)
        page.get_by_text(dims_text(pid)).first.wait_for(timeout=wait_ms(15_000))
        page.get_by_role("tab", name="Optimise").click()
        tab.optimize.result_md.content = ""
        page.get_by_role("button", name="Optimise y").click()
        assert wait_for(lambda: tab.optimize.result_md.content.startswith(("**Feasible", "**Infeasible**")), 15)
        if pid == "bicchi_7_1_simple_gripper":
            assert tab.optimize.result_md.content.startswith("**Feasible")
        if not tab.optimize.result_md.content.startswith("**Feasible"):
            continue
        page.get_by_text("Feasible", exact=False).first.wait_for(timeout=wait_ms(5_000))
        rows = tab.session.contact_rows()
        assert all(r.inside for r in rows), [(r.name, r.margin) for r in rows]
        from grasp_explorer.frontend.scene import COLORS

        states = {r.name: r.state for r in rows}  # inside (or on the cone's surface: the boundary)
        for name, h in tab.scene.cone_handles.items():
            assert states[name] in ("inside", "boundary") and tuple(h.color) == COLORS[states[name]], (pid, name)
        page.get_by_role("tab", name="Explore").click()
        table = page.get_by_role("table").first
        table.wait_for(timeout=wait_ms(5_000))
        text = table.inner_text()
        assert "✗" not in text and "e-1" not in text, text
        if pid == "bicchi_7_1_simple_gripper":
            shot(page, "13_optimum_table_and_cones_7_1")
    page.close()


@pytest.mark.parametrize("pid, name", [("bicchi_7_1_simple_gripper", "7_1"), ("bicchi_7_4_limb_and_chest", "7_4"),
                                       ("three_finger_power_grasp", "three_finger"), ("two_arm_hug", "two_arm_hug")])
def test_screenshot_mid_animation(browser, app_server, pid, name):
    app, srv = app_server
    page = open_big(browser, srv.url)
    tab = tab_of(app)
    choose(page, "Preset", pid)
    page.get_by_text(dims_text(pid)).first.wait_for(timeout=wait_ms(15_000))
    box = row_input(page, "y1 (")  # y set with the slider's field, as a teacher would
    box.fill("0.5")
    box.press("Enter")
    assert wait_for(lambda: tab.session.y[0] == 0.5, 10)
    if tab.session.dims["e"] > 1:
        set_y(tab, 0.5)
    page.get_by_role("tab", name="Animate").click()
    page.get_by_role("button", name="Play Δq/Δu").click()
    if not wait_for(lambda: tab.animator.busy, 3):  # a long panel still settling may swallow the click
        tab.guarded(tab.animate.play)()
    assert wait_for(lambda: tab.animator.busy, 10), tab.error_md.content
    # About the peak of the 1.6 s play: 0.75 s of it played (the animation's time, whatever the machine's load).
    assert wait_for(lambda: tab.animator.thread is not None and tab.animator.thread.played >= 0.75, 10)
    tab.animator.pause()
    shot(page, f"14_animation_peak_{name}")
    tab.animator.stop()
    assert wait_for(lambda: not tab.animator.busy, 5)
    page.close()
