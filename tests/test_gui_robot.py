"""Issue 25 in a real browser at 1920×1080: the robot presets draw their URDF meshes, a joint slider
moves the finger and its contact, Play moves the meshes with the fingertips staying on the object.
Screenshots in tests/artifacts/ (look at them)."""

from __future__ import annotations

import numpy as np
import pytest

from grasp_explorer.frontend.geometry import link_frames, quaternion_matrix

from support import open_on_preset, row_input, shot, wait_for
from test_gui_animation import play_and_record, set_y, surface_distance, world_of_contact

ROBOTS = ("allegro_fingertip_sphere", "allegro_power_cylinder", "human_hug_box")


def mesh_nodes(tab) -> list[str]:
    return [n for n in tab.scene.nodes if "/robot/" in n and n.rsplit("/", 1)[-1].startswith("visual")
            and not n.startswith("/world/ghost")]


def frame_world(tab, name: str) -> np.ndarray:
    """Where the node ``name`` is in the world (its parents' poses applied)."""
    table = tab.client.scene._handle_from_node_name
    R, p = np.eye(3), np.zeros(3)
    parts = name.split("/")
    for i in range(2, len(parts) + 1):
        h = table.get("/".join(parts[:i]))
        if h is not None:
            p, R = p + R @ np.asarray(h.position, float), R @ quaternion_matrix(h.wxyz)
    return p


@pytest.mark.browser
@pytest.mark.parametrize("pid", ROBOTS)
def test_robot_preset_draws_its_meshes(browser, app_server, pid):
    app, srv = app_server
    page, tab = open_on_preset(browser, app, srv, pid)
    try:
        with tab.lock:
            meshes = mesh_nodes(tab)
            links = {v.link for v in tab.session.robot.tree.visuals}
        assert {n.split("/")[-2] for n in meshes} == links
        # The canvas shows the hand: the meshes' node messages reached the client (it rendered them).
        shot(page, f"robot_{pid}")
    finally:
        page.close()


@pytest.mark.browser
def test_a_joint_slider_moves_the_finger_and_its_contact(browser, app_server):
    app, srv = app_server
    page, tab = open_on_preset(browser, app, srv, "allegro_fingertip_sphere")
    try:
        page.get_by_role("tab", name="Build").click()
        page.get_by_text("Robot joints").first.wait_for()
        s = tab.session
        tip = "/world/links/link_3.0/robot/link_3.0_tip"
        before_tip, before_contact = frame_world(tab, tip), world_of_contact(tab.scene, "index")
        before = float(s.model["robot"]["configuration"]["joint_1.0"])
        field = row_input(page, "joint_1.0")
        field.fill(f"{before - 0.35:.3f}")
        field.press("Enter")
        assert wait_for(lambda: abs(s.model["robot"]["configuration"]["joint_1.0"] - (before - 0.35)) < 1e-3, 15)
        with tab.lock:
            after_tip, after_contact = frame_world(tab, tip), world_of_contact(tab.scene, "index")
            k, extent = tab.scene.k, tab.scene.extent
            contact = next(c for c in s.model["contacts"] if c["name"] == "index")
            # The finger's mesh moved, and the contact with it: drawn where the engine carried it.
            np.testing.assert_allclose(after_contact, k * np.asarray(contact["position"]), atol=1e-6 * extent)
            assert np.linalg.norm(after_tip - before_tip) > 0.03 * extent
            np.testing.assert_allclose(np.linalg.norm(after_contact - after_tip), np.linalg.norm(before_contact - before_tip),
                                       atol=1e-6 * extent)  # the contact rides on its link
        shot(page, "robot_allegro_slider_moved")
    finally:
        page.close()


@pytest.mark.browser
@pytest.mark.parametrize("pid", ROBOTS)
def test_play_moves_the_meshes_and_the_fingertips_stay_on(browser, app_server, pid):
    app, srv = app_server
    page, tab = open_on_preset(browser, app, srv, pid)
    try:
        page.get_by_role("tab", name="Animate").click()
        set_y(tab, 0.5)
        s, scene = tab.session, tab.scene
        geo, k, extent = s.system.geometry, scene.k, scene.extent
        frames = [n.rsplit("/", 1)[0] for n in mesh_nodes(tab) if n.startswith("/world/links/")]
        rest = {f: frame_world(tab, f) for f in frames}
        mesh_moves: list[float] = []
        plain = scene.show_pose

        def spy(*args, **kwargs):  # after each frame: how far the meshes' frames are from rest
            plain(*args, **kwargs)
            mesh_moves.append(max(np.linalg.norm(frame_world(tab, f) - rest[f]) for f in frames) / extent)
        scene.show_pose = spy  # (play_and_record wraps it, and removes both when done)
        rec = play_and_record(page, tab)
        assert len(rec.samples) >= 10
        surface = 0.0
        for smp in rec.samples:
            fk = link_frames(s.drawn_model, smp["dq"])
            p_obj, R_obj = smp["object"]
            for i, name in enumerate(s.contact_names()):
                R, p = fk.get(geo.contact_links[i], (np.eye(3), np.zeros(3)))
                np.testing.assert_allclose(smp["contacts"][name], k * (R @ geo.contact_positions[i] + p), atol=1e-6 * extent)
                local = R_obj.T @ (smp["contacts"][name] - p_obj) / k
                surface = max(surface, surface_distance(scene.mesh, local) * k / extent)
        assert max(mesh_moves) > 0.005, f"{pid}: the meshes do not move ({max(mesh_moves):.4f} of the scene)"
        # A picture mid-swing (the hand squeezing): looped, paused away from rest, then stopped.
        tab.animate.playback.loop.value = True
        page.get_by_role("button", name="Play Δq/Δu").click()
        assert wait_for(lambda: tab.animator.busy, 10)
        swing = [0.0]

        def away() -> bool:
            with tab.lock:
                swing[0] = max(np.linalg.norm(frame_world(tab, f) - rest[f]) for f in frames) / extent
            return swing[0] > 0.5 * max(mesh_moves)
        assert wait_for(away, 10)
        page.get_by_role("button", name="Pause / resume").click()
        assert wait_for(lambda: tab.animator.paused, 5)
        shot(page, f"robot_{pid}_playing", moving=True)
        page.get_by_role("button", name="Stop", exact=True).click()
        assert wait_for(lambda: not tab.animator.busy, 10)
        tab.animate.playback.loop.value = False
        assert surface < 0.05, f"{pid}: a contact leaves the object by {surface:.3f} of the scene"
    finally:
        page.close()
