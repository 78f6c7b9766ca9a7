"""Issue 25 on an offline tab: a robot preset draws its URDF visual meshes under its bodies' frames
(so that every pose moves them), a joint slider poses the robot as one undoable edit (the contact
moves with its link, the object stays), the Animate tab's swing moves the meshes with their bodies
and keeps the fingertips on the object, and the Build tab offers no edit of URDF-derived joints."""

from __future__ import annotations

import time

import numpy as np
import pytest

from grasp_explorer.engine.urdf import link_transforms
from grasp_explorer.engine.robot import base_transform
from grasp_explorer.engine import Model
from grasp_explorer.frontend.geometry import quaternion_matrix
from grasp_explorer.frontend.robot_sliders import MAX_SLIDERS, slider_range

from test_animation_contact import Captured, check_animation

ROBOTS = ("allegro_fingertip_sphere", "allegro_power_cylinder", "human_hug_box")


def load(tab, pid: str) -> None:
    tab.guarded(lambda: tab._preset_chosen(pid))()
    assert tab.session.preset == pid and tab.session.error is None


def mesh_nodes(tab) -> dict[str, list[str]]:
    """Each URDF link's visual mesh nodes in the scene."""
    out: dict[str, list[str]] = {}
    for name in tab.scene.nodes:
        parts = name.split("/")
        if "robot" in parts and parts[-1].startswith("visual") and not name.startswith("/world/ghost"):
            out.setdefault(parts[-2], []).append(name)
    return out


def world_pose(tab, name: str) -> tuple[np.ndarray, np.ndarray]:
    """(R, p) of node ``name`` in the world, its parents' poses applied."""
    table = tab.client.scene._handle_from_node_name
    R, p = np.eye(3), np.zeros(3)
    parts = name.split("/")
    for i in range(2, len(parts) + 1):
        h = table.get("/".join(parts[:i]))
        if h is None:
            continue
        p = p + R @ np.asarray(h.position, float)
        R = R @ quaternion_matrix(h.wxyz)
    return R, p


@pytest.mark.parametrize("pid", ROBOTS)
def test_every_visual_is_drawn_under_its_body(tab, pid):
    load(tab, pid)
    posed = tab.session.robot
    drawn = mesh_nodes(tab)
    links = {v.link for v in posed.tree.visuals}
    assert set(drawn) == links, links ^ set(drawn)
    for link, names in drawn.items():
        body = posed.body[link]
        parent = f"/world/links/{body}/robot/{link}" if body in tab.scene.link_handles else f"/world/robot/{link}"
        assert all(n.startswith(parent + "/") for n in names), (link, names)
        # The link's frame is where the URDF puts the link (display units).
        R, p = world_pose(tab, parent)
        T = posed.poses[link]
        np.testing.assert_allclose(p, tab.scene.k * T[:3, 3], atol=1e-9 * tab.scene.extent)
        np.testing.assert_allclose(R, T[:3, :3], atol=1e-9)
    # The sticks are not drawn where the meshes are (a body without a visual keeps them); the contacts' are.
    with_meshes = {posed.body[link] for link in drawn}
    assert not [n for n in tab.scene.nodes if n.startswith("/world/links/") and n.endswith("/body")
                and n.split("/")[3] in with_meshes]
    assert all(f"{h.node.name}/sphere" in tab.scene.nodes for h in tab.scene.contact_handles.values())


@pytest.mark.parametrize("pid", ROBOTS)
def test_labels_of_a_robot_stay_few(tab, pid):
    load(tab, pid)
    assert tab.view_state.labels["joints"] is False  # 16 joints: joint labels off by default
    fixed = [s for s in tab.scene.labels if s.group == "fixed"]
    assert len(fixed) <= len(tab.session.drawn_model.get("links", []))


def test_a_joint_slider_moves_the_finger_and_its_contact(tab):
    load(tab, "allegro_fingertip_sphere")
    s = tab.session
    folder = tab.build.robot
    assert folder.folder.visible and len(folder.sliders) == len(s.robot.actuated) <= MAX_SLIDERS
    before_doc = s.model
    contact = next(c for c in before_doc["contacts"] if c["link"] == "link_3.0_tip")
    T0 = s.robot.poses["link_3.0_tip"]
    obj_vertices = np.array(tab.scene.obj_handle.vertices)
    obj_pose = (tuple(tab.scene.obj_handle.position), tuple(tab.scene.obj_handle.wxyz))
    slider = folder.sliders["joint_1.0"]
    lo, hi = slider_range(s.robot.tree.joint("joint_1.0"))
    new = float(np.clip(s.model["robot"]["configuration"]["joint_1.0"] - 0.3, lo, hi))
    slider.value = new  # as the browser's slider does (viser calls the callback)
    assert s.error is None and s.model is not before_doc
    assert s.model["robot"]["configuration"]["joint_1.0"] == pytest.approx(new, rel=1e-9)
    # The contact moved with its link: its new place is the link's change of pose applied to the old.
    T1 = s.robot.poses["link_3.0_tip"]
    moved = next(c for c in s.model["contacts"] if c["name"] == contact["name"])
    expect = (T1 @ np.linalg.inv(T0) @ np.append(contact["position"], 1.0))[:3]
    size = float(np.linalg.norm(np.ptp(np.array([c["position"] for c in s.model["contacts"]]), axis=0)))
    np.testing.assert_allclose(moved["position"], expect, atol=1e-9 * size)
    assert np.linalg.norm(np.subtract(moved["position"], contact["position"])) > 0.05 * size  # it did move
    # The scene draws it there, and the fingertip's mesh frame at the link's new pose.
    k = tab.scene.k
    np.testing.assert_allclose(tab.scene.contact_handles[contact["name"]].position, k * np.asarray(moved["position"]),
                               atol=1e-9 * tab.scene.extent)
    R, p = world_pose(tab, f"/world/links/{s.robot.body['link_3.0_tip']}/robot/link_3.0_tip")
    np.testing.assert_allclose(p, k * T1[:3, 3], atol=1e-9 * tab.scene.extent)
    # An independent check: the URDF posed afresh at the new configuration.
    model = Model.model_validate(s.model)
    again = link_transforms(s.robot.tree, model.robot.configuration, base_transform(model), s.robot.scale)
    np.testing.assert_allclose(again["link_3.0_tip"], T1, atol=1e-9 * size)
    # The object stayed.
    np.testing.assert_array_equal(np.array(tab.scene.obj_handle.vertices), obj_vertices)
    assert (tuple(tab.scene.obj_handle.position), tuple(tab.scene.obj_handle.wxyz)) == obj_pose
    # One undo restores the document and the drawing.
    tab.guarded(lambda: tab.do(s.undo))()
    assert s.model == before_doc
    np.testing.assert_allclose(tab.scene.contact_handles[contact["name"]].position, k * np.asarray(contact["position"]),
                               atol=1e-9 * tab.scene.extent)
    assert float(folder.sliders["joint_1.0"].value) == pytest.approx(before_doc["robot"]["configuration"]["joint_1.0"],
                                                                   abs=(hi - lo) / 100)


def test_a_bad_joint_value_is_refused_with_a_message(tab):
    load(tab, "allegro_fingertip_sphere")
    s = tab.session
    before = s.model
    assert s.set_robot_joints({"joint_1.0": float("nan")}) is False and "finite" in s.error
    assert s.set_robot_joints({"no_such_joint": 0.1}) is False and "no_such_joint" in s.error
    assert s.model is before


def test_the_build_tab_offers_no_edit_of_urdf_joints(tab):
    load(tab, "allegro_power_cylinder")
    assert tab.build.add_joint_button.disabled and tab.build.mode["finger"].disabled
    assert set(tab.session.link_names()) == set(tab.session.robot.tree.links)
    load(tab, "bicchi_7_2_two_joint_hand")
    assert not tab.build.add_joint_button.disabled and not tab.build.robot.folder.visible


@pytest.mark.parametrize("pid", ROBOTS)
def test_play_moves_the_meshes_and_keeps_the_fingertips_on(tab, pid):
    load(tab, pid)
    s = tab.session
    tab.guarded(lambda: tab.set_y(np.full(s.dims["e"], 0.5)))()
    captured = Captured(tab)
    frames = [f"/world/links/{s.robot.body[link]}/robot/{link}" for link in {v.link for v in s.robot.tree.visuals}
              if s.robot.body[link] in tab.scene.link_handles]
    rest = [world_pose(tab, f)[1] for f in frames]
    moved = []
    original = captured.start

    tab.animate.play()
    frame_fn = captured.frame

    def spy(phase: float) -> None:
        frame_fn(phase)
        moved.append(max(np.linalg.norm(world_pose(tab, f)[1] - r) for f, r in zip(frames, rest)))
    captured.frame = spy
    worst = check_animation(tab, captured, f"{pid} play")
    assert worst > 0.0
    assert max(moved) > 1e-3 * tab.scene.extent, "the meshes do not move with their body"
    del original


def test_a_slider_edit_is_quick(tab):
    """The server's time of a slider edit through to the redraw (the issue's aim: under 30 ms)."""
    load(tab, "allegro_fingertip_sphere")
    s = tab.session
    slider = tab.build.robot.sliders["joint_5.0"]
    base = float(slider.value)
    times = []
    for i in range(12):
        start = time.perf_counter()
        slider.value = base + (0.01 if i % 2 else -0.01)
        times.append(time.perf_counter() - start)
        assert s.error is None
    assert float(np.median(times[1:])) < 0.5  # generous on a loaded machine; the README gives the measured figure
