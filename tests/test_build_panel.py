"""The Build tab's panel without a browser (a Tab on a server's own gui, as tests/test_scene_frames.py
builds one): each folder's widgets make their edit — a new model from the *New model* folder, a finger,
a contact and a joint by a click with what *New contacts and fingers* says, a selected contact's field,
a fixed link from *Links* — and the panel follows the model.  tests/test_gui_build.py does the same
by hand in a real browser."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from grasp_explorer.frontend.panels.build import NEAREST, NONE


def click(tab, point, inward) -> None:
    """A click whose ray meets the object at ``point`` (model units) from outside, along ``inward``."""
    k, d = tab.scene.k, np.asarray(inward, float)
    tab.guarded(tab.build.scene_click)(SimpleNamespace(ray_origin=k * (np.asarray(point, float) - 500.0 * d),
                                                       ray_direction=d))


def test_a_grasp_built_folder_by_folder(tab):
    build, s = tab.build, tab.session
    build.new.name.value = "panel box"
    tab.guarded(lambda _: build.new_model())(None)
    assert s.loaded_as == "new" and s.draft is not None and s.model["name"] == "panel box"
    assert list(build.adding.base.options) == ["palm", "ground"] and build.adding.base.value == "palm"

    build.adding.mu.value = 0.8
    build.adding.joints.value = 3
    build.mode["finger"].value = True
    click(tab, [-50.0, 0.0, 0.0], [1.0, 0.0, 0.0])
    assert s.error is None and s.contact_names() == ["c1"] and s.joint_names() == ["j1", "j2", "j3"]
    c = s.item("contacts", "c1")
    assert c["link"] == "f1_3" and c["friction"] == 0.8 and np.allclose(c["normal"], [1, 0, 0])
    assert build.contacts.selected == "c1" and build.joint_parent.value == "f1_3"

    build.mode["finger"].value = False
    build.mode["contact"].value = True
    assert build.adding.link.value == NEAREST
    click(tab, [50.0, 0.0, 0.0], [-1.0, 0.0, 0.0])
    assert s.contact_names() == ["c1", "c2"] and build.contacts.selected == "c2"
    assert s.item("contacts", "c2")["link"] == s.nearest_link([50.0, 0.0, 0.0])

    build.mode["contact"].value = False
    build.contacts.select("c1")
    friction = build.contacts.fields["friction"][0]
    assert friction.value == 0.8 and not friction.disabled
    friction.value = 0.3  # a typed field: one undoable edit
    assert s.item("contacts", "c1")["friction"] == 0.3

    build.links.name.value = "palm2"
    tab.guarded(lambda _: tab.do(lambda: s.add_link(build.links.name.value)))(None)
    assert "palm2" in s.link_names() and "palm2" in build.links.pick.options

    joints = len(s.joint_names())
    tab.guarded(lambda _: build.add_joint())(None)
    assert len(s.joint_names()) == joints + 1 and s.model["joints"][-1]["parent"] == "f1_3"
    assert s.undo() and len(s.joint_names()) == joints


def test_nothing_selected_blanks_the_fields(tab):
    tab.do(lambda: tab.session.load_preset("bicchi_7_1_simple_gripper"), camera=True)
    build = tab.build
    build.contacts.select(NONE)
    assert all(widget.disabled for widget, *_ in build.contacts.fields.values())
    build.contacts.select("c2")
    assert build.contacts.fields["name"][0].value == "c2" and not build.contacts.fields["name"][0].disabled
