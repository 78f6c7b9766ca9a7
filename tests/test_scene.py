"""The scene a person sees (issue 13): no node of a previous model stays, labels sit on their elements
(or have a leader line to them), inside the visible canvas, and do not overlap in the default view,
fixed links apart, the camera fitted, small forces drawn as arrows outside the object and beside their
links, faces shaded apart by the lights; in a real browser at 1920×1080, with screenshots in
tests/artifacts/.
"""

from __future__ import annotations

import numpy as np
import pytest

from grasp_explorer.frontend.geometry import quaternion_matrix
from grasp_explorer.frontend.scene import ARROW_STUB, LABEL_PX, LEADER_PX, PANEL_PX
from grasp_explorer.presets import DEFAULT_MODEL, preset_ids
from support import ARTIFACTS, open_tab, settled_screenshot, shot, tab_of, wait_for, wait_ms


@pytest.fixture(scope="module")
def page_and_tab(browser, app_server):
    app, srv = app_server
    page = open_tab(browser, srv.url, (1920, 1080))
    yield page, tab_of(app)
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
    m = tab.session.drawn_model  # a robot model's joints and bodies are those its URDF expands to
    geo = tab.session.system.geometry
    return ({c["name"] for c in m["contacts"]} | {j["name"] for j in m.get("joints", [])}
            | {j["child"] for j in m.get("joints", [])} | set(geo.fixed_links))


def check_labels_belong(tab) -> None:
    names = model_names(tab)
    nodes = scene_nodes(tab)
    labels = [n for n, h in nodes.items() if type(h).__name__ == "LabelHandle" and "/force_labels/" not in n
              and not n.startswith("/world/axes/")]  # (the axis triad's x, y, z: every model's)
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
        # The label sits at its element: the element's point is near the label's box (crowded scenes push labels
        # apart, or off arrows and cones: one farther than 170 px has a leader line to its element).
        gap = np.maximum(np.abs(a - c) - half, 0.0)
        assert np.linalg.norm(gap) < 170 or f"{spot.handle.name}/leader" in tab.scene.nodes, (spot.text, gap)
        assert np.linalg.norm(gap) < 450, (spot.text, gap)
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
    shown = set()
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
        if pid not in shown:
            shown.add(pid)
            shot(page, f"scene_default_{pid}")


def test_fixed_links_apart(page_and_tab):
    page, tab = page_and_tab
    choose(page, tab, "bicchi_7_2_two_joint_hand")
    boxes = tab.scene.fixed_boxes
    assert {link for link, _ in boxes} == {"ground", "palm"}
    for a in range(len(boxes)):
        for b in range(a + 1, len(boxes)):
            assert np.linalg.norm(boxes[a][1] - boxes[b][1]) > 0.1, (boxes[a], boxes[b])
    fixed_labels = [s.text for s in tab.scene.labels if s.group == "fixed"]
    assert sorted(fixed_labels) == sorted(f"{link} (fixed)" for link, _ in boxes)  # one label per block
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
        page.get_by_label("Preset", exact=True).first.wait_for(timeout=wait_ms(10_000))


def test_show_pose_moves_attached_nodes(page_and_tab):
    """show_pose moves the links' frames (contacts, cones and labels are their children) and the arrows."""
    page, tab = page_and_tab
    choose(page, tab, "bicchi_7_2_two_joint_hand")
    scene = tab.scene
    rest = {n: h.position.copy() for n, h in scene.contact_handles.items()}
    nodes_before = set(scene_nodes(tab))
    with tab.lock, tab.client.atomic():
        frame = tab.session.force_frame()
        scene.show_pose(np.array([0.2, -0.2]), np.zeros(6), frame, tab.explore.arrows(), ghost=np.array([0.3, -0.3]))
    assert len(frame.rows) == len(tab.session.model["contacts"])
    moved = [n for n in rest if np.linalg.norm(scene.contact_handles[n].position - rest[n]) > 1e-3]
    assert sorted(moved) == ["c2", "c3"]
    arrows = scene.forces.arrow_nodes["t"]
    ends = np.asarray(arrows.points).reshape(-1, 3)  # tails and tips: a push ends at its contact, a pull starts there
    for name in moved:  # an arrow still sits at its contact
        d = np.linalg.norm(ends - scene.contact_handles[name].position, axis=1).min()
        assert d < 0.3, d
    assert set(scene_nodes(tab)) - nodes_before <= {n for n in scene_nodes(tab) if n.startswith("/world/ghost")}
    with tab.lock, tab.client.atomic():
        scene.clear_ghost()
        tab.redraw_forces()
        scene.draw_rest()


#: How far (pixels) a label's box may end from its element's point without a leader line: the
#: layout's LEADER_PX plus the difference between its box estimate and the (smaller) one of these tests.
NEAR_PX = LEADER_PX + 12


def projector(tab):
    """Pixel coordinates (x right, y down) of scene points for the client's camera, and the camera."""
    cam = tab.client.camera
    R, pos = quaternion_matrix(cam.wxyz), np.asarray(cam.position)
    f = 0.5 * cam.image_height / np.tan(0.5 * cam.fov)

    def px(x):
        rel = (np.asarray(x, float) - pos) @ R
        return np.stack([0.5 * cam.image_width + f * rel[..., 0] / rel[..., 2],
                         0.5 * cam.image_height + f * rel[..., 1] / rel[..., 2]], -1)
    return px, cam


def fresh(page, tab, pid: str) -> None:
    """``pid`` loaded anew (its default view, whatever the previous test did to the camera)."""
    if pid == tab.session.preset:
        choose(page, tab, DEFAULT_MODEL if pid != DEFAULT_MODEL else "two_arm_hug")
    choose(page, tab, pid)


def test_labels_on_their_elements_inside_the_canvas(page_and_tab):
    """In the default view of every preset, each shown label's box ends within NEAR_PX of its element's
    point, or a leader line runs from next to the element to the edge of the box; every box lies inside
    the visible canvas (left of the panel, which covers PANEL_PX); the text is at least 20 px."""
    assert LABEL_PX >= 20
    page, tab = page_and_tab
    worst = {}
    for pid in preset_ids():
        fresh(page, tab, pid)
        px, cam = projector(tab)
        width, height = cam.image_width - PANEL_PX, cam.image_height
        nodes = scene_nodes(tab)
        shown = [spot for spot in tab.scene.labels if spot.handle.visible]
        assert shown, pid
        for spot in shown:
            c, a = px(spot.position), px(spot.anchor)
            half = 0.5 * np.array([(0.55 * len(spot.text) + 0.8) * LABEL_PX, 1.3 * LABEL_PX])
            assert np.all(c - half >= 0) and c[0] + half[0] <= width and c[1] + half[1] <= height, (
                f"{pid}: label {spot.text!r} leaves the visible canvas", c, half)
            gap = float(np.linalg.norm(np.maximum(np.abs(a - c) - half, 0.0)))
            leader = nodes.get(spot.handle._impl.name + "/leader")
            if leader is None:
                assert gap <= NEAR_PX, f"{pid}: label {spot.text!r} ends {gap:.0f} px from its element, no leader"
                worst[pid] = max(worst.get(pid, 0.0), gap)
                continue
            # The leader is a child of the label (shown with it): from next to the element to the box.
            ends = px(np.asarray(leader.points, float).reshape(-1, 3) + spot.position)
            layout_half = 0.5 * np.array([(0.56 * len(spot.text) + 1.0) * LABEL_PX, 1.45 * LABEL_PX])
            assert np.linalg.norm(ends[0] - a) < 40, (pid, spot.text, ends[0], a)
            assert np.all(np.abs(ends[1] - c) <= layout_half + 3), (pid, spot.text, ends[1], c)
    print("largest label gap without a leader (px):", {k: round(v) for k, v in worst.items()})


def t_arrows(tab) -> np.ndarray:
    """The arrows of t drawn now: (n, 2, 3) tails and tips, display units."""
    h = tab.scene.forces.arrow_nodes.get("t")
    return np.asarray(h.points, float) if h is not None and h.visible else np.zeros((0, 2, 3))


def contact_forces(tab) -> np.ndarray:
    """Each contact's force on the object for the current t (contacts × 3)."""
    return np.einsum("nij,j->ni", tab.scene.mech.F, tab.session.response().t)


def outside_object(tab, x: np.ndarray) -> np.ndarray:
    """How far points ``x`` (display units) are outside the (convex) object at rest: the largest
    face-plane distance (negative inside)."""
    mesh = tab.scene.mesh
    local = np.asarray(x, float) / tab.scene.k
    d = np.einsum("fj,nfj->nf", mesh.face_normals, local[:, None, :] - mesh.triangles[None, :, 0])
    return d.max(1) * tab.scene.k


def test_small_forces_read_as_arrows_outside_the_object(page_and_tab):
    """§7.4 at y = 0: the chest takes almost all of the load, c2 and c3 next to nothing, and c1's force is
    adhesive.  Every contact still gets an arrow at least ARROW_STUB long (its head and a shaft), a
    larger force a longer one; the adhesive pull starts at c1 and points away from the object; no arrow
    enters the object.  On every preset the arrows of t keep the order of the forces' magnitudes."""
    page, tab = page_and_tab
    fresh(page, tab, "bicchi_7_4_limb_and_chest")
    s, scene = tab.session, tab.scene
    assert not np.any(s.y) and not np.any(s.z)
    F = contact_forces(tab)
    mags = np.linalg.norm(F, axis=1)
    assert mags.min() < 0.01 * mags.max()  # the case of the issue: tiny forces next to a large one
    pts = t_arrows(tab)
    assert len(pts) == len(F)
    lengths = np.linalg.norm(pts[:, 1] - pts[:, 0], axis=1)
    assert lengths.min() >= ARROW_STUB - 1e-6, lengths
    for u in np.linspace(0.0, 1.0, 25):
        assert outside_object(tab, pts[:, 0] + u * (pts[:, 1] - pts[:, 0])).min() > 0.0, u
    n = scene.mech.normals
    c1 = [c["name"] for c in s.model["contacts"]].index("c1")
    assert F[c1] @ n[c1] < 0  # adhesive: the force on the object points out of it
    tail, tip = pts[c1]
    assert np.linalg.norm(tail - scene.mech.where[c1]) < 0.3  # starts at c1 (past its cone and block) ...
    assert (tip - tail) @ n[c1] < -0.9 * np.linalg.norm(tip - tail)  # ... and points away from the object
    page.screenshot(path=str(ARTIFACTS / "scene_small_forces_7_4.png"))
    for pid in ("two_arm_hug", "three_finger_power_grasp", "bicchi_7_1_simple_gripper"):
        fresh(page, tab, pid)
        mags = np.linalg.norm(contact_forces(tab), axis=1)
        pts = t_arrows(tab)
        drawn = mags > 1e-9 * np.abs(tab.session.response().t).max()
        lengths = np.linalg.norm(pts[:, 1] - pts[:, 0], axis=1)
        order = np.argsort(mags[drawn])
        assert np.all(np.diff(lengths[order]) >= -1e-9), (pid, mags[drawn][order], lengths[order])
        assert lengths.min() >= ARROW_STUB - 1e-6, pid


def segment_distance(a0, a1, b0, b1) -> float:
    """The least distance between two segments (sampled finely enough for these tests)."""
    u = np.linspace(0.0, 1.0, 200)[:, None]
    pa, pb = a0 + u * (a1 - a0), b0 + u * (b1 - b0)
    return float(np.linalg.norm(pa[:, None] - pb[None], axis=2).min())


def test_arrow_beside_its_link(page_and_tab):
    """1996 case 4: c2's force on the disk runs along finger 2's only link; its arrow is drawn beside
    the link (clear of its capsule), still ending next to c2."""
    page, tab = page_and_tab
    fresh(page, tab, "prattichizzo_1996_case_4")
    s, scene = tab.session, tab.scene
    geo = s.system.geometry
    i = [c["name"] for c in s.model["contacts"]].index("c2")
    j = [jt["name"] for jt in s.model["joints"]].index("f2_j1")
    joint, contact = scene.k * geo.joint_origins[j], scene.mech.where[i]
    link_dir = (joint - contact) / np.linalg.norm(joint - contact)
    f = contact_forces(tab)[i]
    assert -f / np.linalg.norm(f) @ link_dir > np.cos(np.radians(10))  # the arrow would lie on the link
    tail, tip = t_arrows(tab)[i]
    assert segment_distance(tail, tip, contact, joint) > 0.022 + 0.016  # link radius + shaft radius
    assert np.linalg.norm(tip - contact) < 0.3
    page.screenshot(path=str(ARTIFACTS / "scene_arrow_beside_link_1996_4.png"))


def test_lights_shade_the_faces_apart(page_and_tab):
    """Viser's default lights give way to a key, a fill and a back light and a sky and an ambient light;
    the object is drawn with its vertices split at its sharp edges, and in the default view of §7.1 the
    two largest faces of the prism one sees are shaded apart on the screen."""
    page, tab = page_and_tab
    fresh(page, tab, "bicchi_7_1_simple_gripper")
    nodes = scene_nodes(tab)
    for name in ("key", "fill", "back", "sky", "ambient"):
        assert f"/world/lights/{name}" in nodes, name
    scene = tab.scene
    mesh = scene.mesh
    assert len(scene.obj_handle.vertices) > len(mesh.vertices)  # one normal per flat face
    path = ARTIFACTS / "scene_lights_7_1.png"
    settled_screenshot(page, path)  # the picture of the view the camera reports, not a frame before it
    from PIL import Image
    image = np.asarray(Image.open(path).convert("L"), float)
    px, cam = projector(tab)
    eye = np.asarray(cam.position)
    rng = np.random.default_rng(0)
    shades = []
    groups = np.unique(np.round(mesh.face_normals, 3), axis=0, return_inverse=True)[1].ravel()
    for g in np.unique(groups):  # the convex object's faces: its triangles of one normal
        facet = np.flatnonzero(groups == g)
        normal, area = mesh.face_normals[facet[0]], float(mesh.area_faces[facet].sum())
        tri = mesh.triangles[facet] * scene.k
        centre = tri.mean((0, 1))
        if normal @ (eye - centre) <= 0:
            continue  # a face turned away
        w = rng.dirichlet(np.ones(3), size=(80,))
        pick = tri[rng.integers(len(tri), size=80)]
        q = px(np.einsum("nk,nkj->nj", 0.8 * w + 0.2 / 3, pick)).round().astype(int)
        ok = (q[:, 0] >= 0) & (q[:, 0] < cam.image_width - PANEL_PX) & (q[:, 1] >= 0) & (q[:, 1] < cam.image_height)
        shades.append((area, float(np.median(image[q[ok, 1], q[ok, 0]]))))
    shades.sort(reverse=True)
    assert len(shades) >= 2, shades
    (_, first), (_, second) = shades[:2]
    print("the two largest faces seen:", round(first), round(second))
    assert abs(first - second) >= 8, shades
