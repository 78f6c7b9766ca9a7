"""The Build tab on a robot model without a browser (the Allegro hand holding a sphere): a click on the
object adds a contact on the link whose mesh is nearest, which the contact's link dropdown (the URDF's
links) changes; a click on a link's mesh adds one on that link at the object's nearest surface point;
each is one undoable edit, stored in the world, with the model's other contacts' friction and
compliance, and the decomposition follows (a hard finger: t + 3).  tests/test_robot_picking.py tests
the geometry; tests/test_gui_build_robot.py clicks the sphere in a real browser."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from grasp_explorer.frontend import robot_picking as rp
from grasp_explorer.frontend.panels.build import NEAREST

SPHERE = "allegro_fingertip_sphere"


def click(tab, point, inward) -> None:
    """A click whose ray meets the object at ``point`` (model units) from outside, along ``inward``."""
    k, d = tab.scene.k, np.asarray(inward, float) / np.linalg.norm(inward)
    tab.guarded(tab.build.scene_click)(SimpleNamespace(ray_origin=k * (np.asarray(point, float) - 500.0 * d),
                                                       ray_direction=d))


@pytest.fixture
def hand(tab):
    """The tab on the fingertip-sphere preset, *Add contact on click* ticked: (tab, centre, radius)."""
    tab.load_new_model(lambda: tab.session.load_preset(SPHERE))  # a fresh copy each test (one tab a module)
    assert tab.session.error is None and tab.session.preset == SPHERE
    tab.build.adding.link.value = NEAREST
    tab.build.mode["contact"].value = True
    obj = tab.session.model["object"]
    yield tab, np.asarray(obj["center"], float), float(obj["shape"]["radius"])
    tab.build.mode["contact"].value = False


def facets(tab, c, r) -> tuple[float, float]:
    """The drawn sphere's faceting: how far inside r its faces come, and their largest angle to the radius."""
    mesh = tab.scene.mesh
    inner = float(np.min(np.einsum("ij,ij->i", mesh.face_normals, mesh.triangles[:, 0] - c)))
    radial = (mesh.triangles - c) / np.linalg.norm(mesh.triangles - c, axis=2, keepdims=True)
    return r - inner, float(np.arccos(np.einsum("ij,ikj->ik", mesh.face_normals, radial).min()))


def contact_point(s, name) -> np.ndarray:
    return np.asarray(s.item("contacts", name)["position"], float)


def test_a_click_on_the_sphere_goes_on_the_nearest_fingertip(hand):
    tab, c, r = hand
    s, build = tab.session, tab.build
    dims = dict(s.dims)
    sag, _angle = facets(tab, c, r)
    for finger, link in (("index", "link_3.0_tip"), ("thumb", "link_15.0_tip")):
        p = contact_point(s, finger)
        before = s.contact_names()
        click(tab, c + r * (p - c) / np.linalg.norm(p - c), c - p)  # on the sphere, at the fingertip
        assert s.error is None
        new = [n for n in s.contact_names() if n not in before]
        assert len(new) == 1 and build.contacts.selected == new[0]
        added = s.item("contacts", new[0])
        assert added["link"] == link == build.contacts.fields["link"][0].value
        # Stored in the world: on the drawn sphere where the ray met it, next to the finger's own contact.
        q = np.asarray(added["position"], float)
        assert r - sag - 1e-9 * r <= np.linalg.norm(q - c) <= r + 1e-9 * r
        assert np.linalg.norm(q - p) < 0.05 * r
    # Like the model's other contacts: a hard finger with their friction and compliance; new names.
    first = s.model["contacts"][0]
    for name in ("c1", "c2"):
        added = s.item("contacts", name)
        assert added["model"] == "hard_finger"
        assert added["friction"] == first["friction"] and added["compliance"] == first["compliance"]
    assert s.dims["t"] == dims["t"] + 6 and s.dims["q"] == dims["q"]  # two hard fingers, the same 16 joints
    assert s.system.robot.body["link_3.0_tip"] in {c.link for c in s.system.model.contacts}


def test_the_link_dropdown_lists_the_urdf_links_and_changes_the_link(hand):
    tab, c, r = hand
    s, build = tab.session, tab.build
    links = list(s.robot.tree.links)
    assert list(build.adding.link.options) == [NEAREST] + links
    p = contact_point(s, "index")
    click(tab, c + r * (p - c) / np.linalg.norm(p - c), c - p)
    name = build.contacts.selected
    field = build.contacts.fields["link"][0]
    assert field.value == "link_3.0_tip" and list(field.options) == links and not field.disabled
    where = contact_point(s, name)
    field.value = "link_3.0"  # the user picks another link: one edit, the point stays in the world
    assert s.error is None and s.item("contacts", name)["link"] == "link_3.0"
    np.testing.assert_array_equal(contact_point(s, name), where)
    assert s.undo() and s.item("contacts", name)["link"] == "link_3.0_tip"
    # A link chosen in *New contact link* takes the next click, wherever it lands.
    build.adding.link.value = "palm_link"
    click(tab, c + r * (p - c) / np.linalg.norm(p - c), c - p)
    assert s.item("contacts", build.contacts.selected)["link"] == "palm_link"


def test_a_click_on_a_link_puts_the_contact_on_the_nearest_sphere_point(hand):
    tab, c, r = hand
    s, build = tab.session, tab.build
    t = s.dims["t"]
    sag, angle = facets(tab, c, r)
    middle = contact_point(s, "middle")
    click_at = middle + 4.0 * (middle - c) / r + np.array([0.0, 2.0, 0.0])  # on the finger, off the sphere
    tab.guarded(lambda _: build.contact_from_link_click("link_7.0_tip", click_at))(None)
    assert s.error is None and s.dims["t"] == t + 3
    added = s.item("contacts", build.contacts.selected)
    p, n = np.asarray(added["position"], float), np.asarray(added["normal"], float)
    assert added["link"] == "link_7.0_tip"
    # On the sphere (to its faceting), the inward normal: n = (c - p) / r to the facets' angle.
    assert r - sag - 1e-9 * r <= np.linalg.norm(p - c) <= r + 1e-9 * r
    assert abs(np.linalg.norm(n) - 1.0) < 1e-9 and n @ (c - p) / np.linalg.norm(c - p) >= np.cos(angle)
    # The nearest point: where the sphere is nearest the click (the exact sphere's point to the faceting).
    exact = c + r * (click_at - c) / np.linalg.norm(click_at - c)
    assert np.linalg.norm(p - exact) <= 2.0 * np.sqrt(2.0 * r * sag) + 1e-9 * r
    ref, ref_n = rp.nearest_object_point(tab.scene.mesh, click_at)
    np.testing.assert_array_equal(p, ref)
    np.testing.assert_array_equal(n, ref_n)
    assert s.undo() and s.dims["t"] == t


def test_a_pointer_event_on_a_link_mesh(hand):
    """What a link mesh's on_click gives (a ray in scene units): the contact goes on that link, where the
    sphere is nearest the point the ray met; with no click mode ticked, nothing happens."""
    tab, c, r = hand
    s, build = tab.session, tab.build
    mesh = rp.posed_link_meshes(s.robot)["link_11.0_tip"]
    k_face = int(np.argmax(mesh.area_faces))  # the tip's largest face, outward
    target, out = mesh.triangles_center[k_face], mesh.face_normals[k_face]
    event = SimpleNamespace(ray_origin=tuple(tab.scene.k * (target + 200.0 * out)), ray_direction=tuple(-out))
    before = len(s.contact_names())
    tab.guarded(lambda e: build.link_click("link_11.0_tip", e))(event)
    assert s.error is None and len(s.contact_names()) == before + 1
    added = s.item("contacts", build.contacts.selected)
    hit = rp.pick_link(s.robot, "link_11.0_tip", target + 200.0 * out, -out)
    assert added["link"] == "link_11.0_tip"
    np.testing.assert_array_equal(added["position"], rp.nearest_object_point(tab.scene.mesh, hit)[0])
    build.mode["contact"].value = False
    tab.guarded(lambda e: build.link_click("link_11.0_tip", e))(event)
    assert len(s.contact_names()) == before + 1


def test_robot_models_add_contacts_only_and_bad_links_are_refused(hand):
    tab, c, r = hand
    s, build = tab.session, tab.build
    assert build.mode["finger"].disabled and build.mode["joint"].disabled and build.add_joint_button.disabled
    assert not build.mode["contact"].disabled
    before = s.contact_names()
    tab.guarded(lambda _: build.contact_from_link_click("no_such_link", c + [0.0, 0.0, 2.0 * r]))(None)
    assert s.contact_names() == before
    assert tab.error_md.visible and "no link named" in tab.error_md.content
    build.mode["contact"].value = False
    tab.guarded(lambda _: tab._preset_chosen("bicchi_7_1_simple_gripper"))(None)
    assert not build.mode["finger"].disabled and not build.mode["joint"].disabled
    assert not build.add_joint_button.disabled


def test_new_contact_options_follow_a_robot_models_contacts_only():
    from grasp_explorer.frontend.edits import new_contact_options

    tab_values = {"model": "soft_finger", "friction": 0.5, "torsional_friction": 1.0,
                  "compliance": {"force": 0.05, "torque": 0.01}}
    hard = {"name": "a", "link": "l", "position": [0, 0, 0], "normal": [0, 0, 1], "model": "hard_finger",
            "friction": 0.8, "compliance": {"force": 0.2}}
    robot = {"robot": {"urdf": "robots/x/y.urdf"}, "contacts": [hard]}
    # A robot's: its last contact's friction and force compliance; what that contact lacks, the tab's.
    assert new_contact_options(robot, tab_values) == {**tab_values, "friction": 0.8,
                                                      "compliance": {"force": 0.2, "torque": 0.01}}
    # Any other model, or a robot without contacts yet: the tab's values as they are.
    assert new_contact_options({"contacts": [hard]}, tab_values) == tab_values
    assert new_contact_options({"robot": robot["robot"], "contacts": []}, tab_values) == tab_values
    frictionless = {**tab_values, "model": "frictionless", "friction": 0.0}
    assert new_contact_options(robot, frictionless)["friction"] == 0.0
    assert tab_values["compliance"] == {"force": 0.05, "torque": 0.01}  # not changed in place
