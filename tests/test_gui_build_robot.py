"""The Build tab on a robot model in a real browser (1920×1080): on the Allegro hand's fingertip grasp of a
sphere, *Add contact on click* and a click on the sphere next to the index fingertip add a contact on
``link_3.0_tip`` (the link whose mesh is nearest), shown in *Selected contact* with the URDF's links to
choose from; the header's t grows by 3.  tests/test_build_robot.py tests the same offline.

Screenshots: tests/artifacts/41_build_robot_*.png.
"""

from __future__ import annotations

import numpy as np

from support import open_on_preset, scroll_to, screen_point, shot, wait_for, wait_ms
from grasp_explorer.frontend.geometry import pick_surface
from grasp_explorer.frontend.robot_picking import posed_link_meshes

SPHERE = "allegro_fingertip_sphere"


def visible_point_near(tab, contact: str, link: str):
    """A point of the drawn sphere within 12 mm of ``contact``, facing the camera, that the camera's ray
    meets first (neither the sphere nor a link's mesh in front of it: a click on a link's mesh puts the
    contact on that link) and whose nearest link is ``link``: (the point, its place in display units)."""
    s = tab.session
    c = np.asarray(s.model["object"]["center"], float)
    r = float(s.model["object"]["shape"]["radius"])
    p0 = np.asarray(s.item("contacts", contact)["position"], float)
    eye = np.asarray(tab.client.camera.position, float) / tab.scene.k
    links = posed_link_meshes(s.robot)
    best = None
    rng = np.random.default_rng(41)
    for v in rng.normal(size=(400, 3)):
        q = p0 + 12.0 * v / np.linalg.norm(v)
        q = c + r * (q - c) / np.linalg.norm(q - c)
        hit = pick_surface(tab.scene.mesh, eye, q - eye)
        if hit is None or np.linalg.norm(hit[0] - q) > 0.5:  # hidden behind the sphere itself
            continue
        if any((h := pick_surface(m, eye, q - eye)) is not None and np.linalg.norm(h[0] - eye) < np.linalg.norm(q - eye)
               for m in links.values()):  # a link's mesh is in front (the click would land on the link)
            continue
        facing = float((q - c) @ (eye - q)) / (r * np.linalg.norm(eye - q))
        if facing > 0.35 and s.nearest_link(hit[0]) == link and (best is None or facing > best[0]):
            best = (facing, hit[0])
    assert best is not None, f"no point of the sphere near {contact} faces the camera"
    return best[1]


def look_at_the_contact(tab, contact: str) -> None:
    """The camera moved to look at the sphere's centre from outside ``contact`` and below (the palm-down hand
    above the sphere is then behind it, and the sphere's side next to the contact is in sight)."""
    s, k = tab.session, tab.scene.k
    c = np.asarray(s.model["object"]["center"], float)
    r = float(s.model["object"]["shape"]["radius"])
    out = np.asarray(s.item("contacts", contact)["position"], float) - c
    view = out / np.linalg.norm(out) + np.array([0.0, 0.0, -0.7])  # from below: the hand is above the sphere
    eye = c + 7.0 * r * view / np.linalg.norm(view)
    cam = tab.client.camera
    with tab.client.atomic():
        cam.up_direction = (0.0, 0.0, 1.0)
        cam.position = tuple(k * eye)  # viser moves look_at with the position: set it after
        cam.look_at = tuple(k * c)
    assert wait_for(lambda: np.linalg.norm(np.asarray(cam.position) / k - eye) < 1e-3 * r, 20)


def test_a_click_on_the_sphere_adds_a_contact_on_the_nearest_fingertip(browser, app_server):
    app, srv = app_server
    page, tab = open_on_preset(browser, app, srv, SPHERE)
    page.get_by_role("tab", name="Build").click()
    page.get_by_label("Add contact on click").click()
    assert wait_for(lambda: tab.build.mode["contact"].value, 10)
    assert tab.build.mode["finger"].disabled and tab.build.mode["joint"].disabled
    t = tab.session.dims["t"]
    look_at_the_contact(tab, "index")
    point = visible_point_near(tab, "index", "link_3.0_tip")
    bb = page.locator("canvas").first.bounding_box()
    x, y = screen_point(tab, bb, tab.scene.k * point)
    page.mouse.move(x - 15, y)
    page.mouse.move(x, y)
    shot(page, "41_build_robot_hover_on_the_sphere")
    page.mouse.click(x, y)
    assert wait_for(lambda: len(tab.session.contact_names()) == 5, 10)
    s = tab.session
    added = s.item("contacts", s.contact_names()[-1])
    assert added["link"] == "link_3.0_tip"
    assert wait_for(lambda: tab.build.contacts.selected == added["name"], 10)  # the click's callback ends
    # Where the click met the sphere (the pixel's ray: within a few pixels' worth of the point aimed at).
    mm_per_pixel = np.linalg.norm(np.asarray(tab.client.camera.position) / tab.scene.k - point) \
        * 2.0 * np.tan(0.5 * float(tab.client.camera.fov)) / bb["height"]
    assert np.linalg.norm(np.asarray(added["position"]) - point) < 3.0 * mm_per_pixel
    d = s.dims
    assert d["t"] == t + 3
    page.get_by_text(f"dims: t={d['t']} q={d['q']}").first.wait_for(timeout=wait_ms(10_000))
    scroll_to(page.get_by_text("Selected contact", exact=True).first)
    link_box = page.get_by_label("Contact link", exact=True).first
    assert wait_for(lambda: link_box.input_value() == "link_3.0_tip", 10)
    shot(page, "41_build_robot_contact_on_the_index_tip")
    link_box.click()
    assert page.get_by_role("option", name="link_15.0_tip", exact=True).is_visible()
    page.get_by_role("option", name="link_3.0", exact=True).click()
    assert wait_for(lambda: s.item("contacts", added["name"])["link"] == "link_3.0", 10)
    page.close()
