"""The scene a person sees (issue 13): no node of a previous model stays, labels sit on their elements
and do not overlap in the default view, fixed links apart, the camera fitted; in a real browser at
1920×1080, with screenshots in tests/artifacts/.
"""

from __future__ import annotations

import time

import numpy as np
import pytest

from conftest import ARTIFACTS, LiveServer
from grasp_explorer.frontend.geometry import quaternion_matrix
from grasp_explorer.frontend.scene import LABEL_PX
from grasp_explorer.main import build_app
from grasp_explorer.presets import DEFAULT_MODEL, preset_ids
from test_gui import wait_for


@pytest.fixture(scope="module")
def page_and_tab(browser):
    app = build_app()
    with LiveServer(app) as srv:
        page = browser.new_page(viewport={"width": 1920, "height": 1080})
        page.goto(srv.url)
        page.get_by_text("Connected").first.wait_for(timeout=30_000)
        page.get_by_text("dims: t=").first.wait_for(timeout=30_000)
        notice = page.locator(".mantine-Notification-closeButton")
        if notice.count():
            notice.first.click()
        tab = list(app.state.explorer.tabs.values())[-1]
        yield page, tab
        page.close()



def choose(page, tab, pid: str) -> None:
    page.get_by_label("Preset", exact=True).first.click()
    page.get_by_role("option", name=pid, exact=True).click()
    assert wait_for(lambda: tab.session.preset == pid)
    with tab.lock:  # the redraw has finished
        pass
    assert wait_for(lambda: np.linalg.norm(np.subtract(tab.client.camera.position, tab.scene.fitted.position)) < 1e-2), (
        pid, tab.client.camera.position, tab.scene.fitted.position)


def scene_nodes(tab) -> dict:
    """The tab's live scene nodes (server side), by name."""
    return {n: h for n, h in tab.client.scene._handle_from_node_name.items() if not h._impl.removed}


def model_names(tab) -> set[str]:
    m = tab.session.model
    geo = tab.session.system.geometry
    return ({c["name"] for c in m["contacts"]} | {j["name"] for j in m.get("joints", [])}
            | {j["child"] for j in m.get("joints", [])} | set(geo.fixed_links))


def check_labels_belong(tab) -> None:
    names = model_names(tab)
    nodes = scene_nodes(tab)
    labels = [n for n, h in nodes.items() if type(h).__name__ == "LabelHandle" and "/force_labels/" not in n]
    drawn = {spot.handle._impl.name for spot in tab.scene.labels}
    assert set(labels) == drawn, f"labels not of this model: {set(labels) - drawn}"
    for spot in tab.scene.labels:
        assert spot.element in names
    for n in nodes:  # every node names something of this model (or is one of the scene's own)
        parts = n.strip("/").split("/")
        if parts[0] == "world" and len(parts) >= 3 and parts[1] in ("contacts", "links", "fixed", "joints", "ghost"):
            assert parts[2] in names, f"stale node {n}"


def screen_boxes(tab) -> list[tuple[str, np.ndarray, np.ndarray]]:
    """Each shown label's box on the screen (centre, half size in pixels), projected with the client's camera."""
    cam = tab.client.camera
    R, pos = quaternion_matrix(cam.wxyz), np.asarray(cam.position)
    f = 0.5 * cam.image_height / np.tan(0.5 * cam.fov)
    out = []
    for spot in tab.scene.labels:
        if not spot.handle.visible:
            continue
        rel = R.T @ (spot.position - pos)
        c = np.array([0.5 * cam.image_width + f * rel[0] / rel[2], 0.5 * cam.image_height + f * rel[1] / rel[2]])
        half = 0.5 * np.array([(0.55 * len(spot.text) + 0.8) * LABEL_PX, 1.3 * LABEL_PX])
        ra = R.T @ (spot.anchor - pos)
        a = np.array([0.5 * cam.image_width + f * ra[0] / ra[2], 0.5 * cam.image_height + f * ra[1] / ra[2]])
        # The label sits at its element: the element's point is near the label's box (crowded scenes push labels apart).
        gap = np.maximum(np.abs(a - c) - half, 0.0)
        assert np.linalg.norm(gap) < 170, (spot.text, gap)
        out.append((spot.text, c, half))
    return out


def object_fill(tab) -> float:
    """The part of the visible canvas width the object's projection spans."""
    cam = tab.client.camera
    R, pos = quaternion_matrix(cam.wxyz), np.asarray(cam.position)
    f = 0.5 * cam.image_height / np.tan(0.5 * cam.fov)
    rel = (tab.scene.k * tab.scene.mesh.vertices - pos) @ R
    x = f * rel[:, 0] / rel[:, 2]
    y = f * rel[:, 1] / rel[:, 2]
    return max((x.max() - x.min()) / (cam.image_width - 360), (y.max() - y.min()) / cam.image_height)


def test_presets_one_after_another(page_and_tab):
    """Every preset loaded after another (a chain through all, and back): labels of this model only, at
    their elements, no stale node, no overlapping labels in the default view, the object well in view."""
    page, tab = page_and_tab
    ids = preset_ids()
    order = ids + ids[-2::-3] + [DEFAULT_MODEL]
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    shot = set()
    for pid in order:
        if pid == tab.session.preset:
            continue
        choose(page, tab, pid)
        check_labels_belong(tab)
        boxes = screen_boxes(tab)
        for a in range(len(boxes)):
            for b in range(a + 1, len(boxes)):
                ta, ca, ha = boxes[a]
                tb, cb, hb = boxes[b]
                assert not np.all(np.abs(ca - cb) < ha + hb), f"{pid}: labels {ta!r} and {tb!r} overlap"
        assert object_fill(tab) > 0.25, pid
        if pid not in shot:
            shot.add(pid)
            time.sleep(0.6)
            page.screenshot(path=str(ARTIFACTS / f"scene_default_{pid}.png"))


def test_fixed_links_apart(page_and_tab):
    page, tab = page_and_tab
    choose(page, tab, "bicchi_7_2_two_joint_hand")
    boxes = tab.scene.fixed_boxes
    assert {link for link, _ in boxes} == {"ground", "palm"}
    for a in range(len(boxes)):
        for b in range(a + 1, len(boxes)):
            assert np.linalg.norm(boxes[a][1] - boxes[b][1]) > 0.1, (boxes[a], boxes[b])
    fixed_labels = [s.text for s in tab.scene.labels if s.group == "fixed"]
    assert sorted(fixed_labels) == ["ground (fixed)", "palm (fixed)"]
    page.screenshot(path=str(ARTIFACTS / "scene_7_2_fixed_links.png"))


def test_view_buttons(page_and_tab):
    """Fit, Front, Side, Top and Model move the camera; Fit (and the model's view) give the fitted view."""
    page, tab = page_and_tab
    choose(page, tab, "bicchi_7_1_simple_gripper")
    fitted = tab.scene.fitted
    cam = tab.client.camera
    for name in ("Top", "Front", "Side", "Model", "Fit"):
        page.get_by_role("button", name=name, exact=True).click()
        want = tab.scene.named_view(name.lower())
        assert wait_for(lambda: np.linalg.norm(np.subtract(cam.position, want.position)) < 1e-2), name
        page.screenshot(path=str(ARTIFACTS / f"scene_view_{name.lower()}.png"))
    np.testing.assert_allclose(cam.position, fitted.position, atol=1e-2)
    np.testing.assert_allclose(tab.scene.named_view("model").position, fitted.position, atol=1e-6)
    # Viser's "Reset View" (in its settings menu, the second icon at the top of the panel) returns to
    # the fitted view, not to viser's default, after the camera was moved elsewhere; also after a new
    # preset, to that preset's fitted view.
    for pid in ("bicchi_7_1_simple_gripper", "bicchi_7_4_limb_and_chest"):
        choose(page, tab, pid)
        fitted = tab.scene.fitted
        page.get_by_role("button", name="Top", exact=True).click()
        top = tab.scene.named_view("top")
        assert wait_for(lambda: np.linalg.norm(np.subtract(cam.position, top.position)) < 1e-2)
        page.locator(".mantine-ActionIcon-root").nth(1).click()
        page.get_by_text("Reset View", exact=True).first.click()
        assert wait_for(lambda: np.linalg.norm(np.subtract(cam.position, fitted.position)) < 1e-2), (
            pid, cam.position, fitted.position)
        np.testing.assert_allclose(cam.look_at, fitted.target, atol=1e-2)
        page.screenshot(path=str(ARTIFACTS / f"scene_reset_view_{pid}.png"))
        page.locator(".mantine-ActionIcon-root").nth(1).click()  # back from the settings to the panel
        page.get_by_label("Preset", exact=True).first.wait_for(timeout=10_000)


def test_show_pose_moves_attached_nodes(page_and_tab):
    """show_pose moves the links' frames (contacts, cones and labels are their children) and the arrows."""
    page, tab = page_and_tab
    choose(page, tab, "bicchi_7_2_two_joint_hand")
    scene = tab.scene
    rest = {n: h.position.copy() for n, h in scene.contact_handles.items()}
    nodes_before = set(scene_nodes(tab))
    with tab.lock, tab.client.atomic():
        rows = scene.show_pose(np.array([0.2, -0.2]), np.zeros(6), tab.session.response().t, tab.explore.arrows(),
                               ghost_dq=np.array([0.3, -0.3]))
    assert len(rows) == len(tab.session.model["contacts"])
    moved = [n for n in rest if np.linalg.norm(scene.contact_handles[n].position - rest[n]) > 1e-3]
    assert sorted(moved) == ["c2", "c3"]
    arrows = scene._arrow_nodes["t"]
    tips = np.asarray(arrows.points)[:, 1]
    for name in moved:  # an arrow still points at its contact
        d = np.linalg.norm(tips - scene.contact_handles[name].position, axis=1).min()
        assert d < 0.6, d
    assert set(scene_nodes(tab)) - nodes_before <= {n for n in scene_nodes(tab) if n.startswith("/world/ghost")}
    with tab.lock, tab.client.atomic():
        scene.clear_ghost()
        tab.redraw_forces()
        scene.draw_rest()
