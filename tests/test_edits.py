"""The edits of a model document (``grasp_explorer.frontend.edits``): each a function from a document to a
new one that never mutates its input, refuses what it cannot do with the panel's line (EditRefused) and
names an item that is not there (NoSuchItem, a KeyError).  What the session makes of them (undo, the
engine's verdict) is in test_session.py and test_session_build.py."""

from __future__ import annotations

import copy

import numpy as np
import pytest

from grasp_explorer.engine import decompose, load_model
from grasp_explorer.frontend import edits
from grasp_explorer.frontend.edits import EDITED, EditRefused, NoSuchItem
from grasp_explorer.presets import read_preset

S71 = "bicchi_7_1_simple_gripper"  # ground -j1-> finger (c1); palm (c2, c3)
PLANAR = "prattichizzo_1996_case_1"  # ground -j1-> finger (c1); palm (c2)

#: One call of every edit, valid on §7.1's gripper, and what its document must show.
EDITS = {
    "add_contact": (lambda m: edits.add_contact(m, [0, 0, 50], [0, 1, 0], "finger"),
                    lambda m: m["contacts"][-1]["name"] == "c4" and m["contacts"][-1]["link"] == "finger"),
    "update_item": (lambda m: edits.update_item(m, "contacts", "c1", position=(0, 0, 90), friction=0.3),
                    lambda m: m["contacts"][0]["position"] == [0.0, 0.0, 90.0] and m["contacts"][0]["friction"] == 0.3),
    "delete_item": (lambda m: edits.delete_item(m, "contacts", "c3"), lambda m: edits.contact_names(m) == ["c1", "c2"]),
    "add_joint": (lambda m: edits.add_joint(m, "finger", "tip", [0, 0, 80], [1, 0, 0]),
                  lambda m: m["joints"][-1] == {"name": "j2", "type": "revolute", "axis": [1.0, 0.0, 0.0],
                                                "origin": [0.0, 0.0, 80.0], "parent": "finger", "child": "tip",
                                                "stiffness": 100.0}),
    "add_chained_joint": (lambda m: edits.add_chained_joint(m, "finger", [0, 0, 80], [1, 0, 0], "prismatic", 5.0),
                          lambda m: m["joints"][-1]["child"] == "link1" and m["joints"][-1]["type"] == "prismatic"),
    "delete_joint": (lambda m: edits.delete_joint(m, "j1"),
                     lambda m: m["joints"] == [] and m["contacts"][0]["link"] == "ground"),
    "add_link": (lambda m: edits.add_link(m, "palm2"), lambda m: m["links"][-1] == {"name": "palm2", "fixed": True}),
    "rename_link": (lambda m: edits.rename_link(m, "finger", "  digit "),
                    lambda m: m["joints"][0]["child"] == "digit" and m["contacts"][0]["link"] == "digit"),
    "add_finger": (lambda m: edits.add_finger(m, [0, 0, 50], [0, 1, 0], 3, 20.0, "palm"),
                   lambda m: [j["child"] for j in m["joints"][1:]] == ["f1_1", "f1_2", "f1_3"]
                   and m["contacts"][-1]["link"] == "f1_3" and m["contacts"][-1]["name"] == "c4"),
    "mark_edited": (lambda m: edits.mark_edited(m, "preset"),
                    lambda m: m["name"].endswith(EDITED) and m["lesson"].startswith("*Edited from")),
}


@pytest.mark.parametrize("name", sorted(EDITS))
def test_an_edit_gives_a_new_document_and_leaves_its_input_alone(name):
    edit, shows = EDITS[name]
    model = read_preset(S71)
    before = copy.deepcopy(model)
    out = edit(model)
    assert model == before  # the input is not mutated ...
    assert out is not model and out != model and shows(out)
    out["contacts"][0]["position"][0] = 123.0  # ... and shares nothing with the output
    assert model == before


@pytest.mark.parametrize("name", ["add_contact", "update_item", "add_joint", "add_link", "rename_link",
                                  "add_finger"])
def test_a_valid_edit_gives_a_model_the_engine_takes(name):
    out = EDITS[name][0](read_preset(S71))
    assert decompose(load_model(out)).dims["t"] > 0


def test_unknown_items_are_named():
    model = read_preset(S71)
    for call in (lambda: edits.update_item(model, "contacts", "nope", friction=0.1),
                 lambda: edits.delete_item(model, "links", "nope"), lambda: edits.delete_joint(model, "nope")):
        with pytest.raises(NoSuchItem, match="nope"):
            call()
    assert issubclass(NoSuchItem, KeyError) and edits.item(model, "joints", "nope") is None


@pytest.mark.parametrize("call, line", [
    (lambda m: edits.add_contact(m, [0, 0, 0], [0, 1, 0], "finger", "sticky"), "unknown contact model"),
    (lambda m: edits.add_chained_joint(m, "nowhere", [0, 0, 0], [1, 0, 0]), "Joint parent"),
    (lambda m: edits.add_chained_joint(m, "finger", [0, 0, 0], [1, 0, 0], "ball"), "Joint type"),
    (lambda m: edits.rename_link(m, "finger", " "), "needs a name"),
    (lambda m: edits.rename_link(m, "finger", "palm"), "exists already"),
    (lambda m: edits.add_finger(m, [0, 0, 50], [0, 1, 0], 7, 20.0, "palm"), "Joints per finger"),
    (lambda m: edits.add_finger(m, [0, 0, 50], [0, 1, 0], 2, float("nan"), "palm"), "finger segment"),
])
def test_an_edit_that_cannot_be_made_says_why(call, line):
    model = read_preset(S71)
    before = copy.deepcopy(model)
    with pytest.raises(EditRefused, match=line):
        call(model)
    assert model == before


def test_no_change_returns_the_input_itself():
    """The session records no edit for these (same name; an edited or a new model keeps its name)."""
    model = read_preset(S71)
    assert edits.rename_link(model, "finger", "finger") is model
    assert edits.mark_edited(model, "new") is model
    edited = edits.mark_edited(model, "upload")
    assert edits.mark_edited(edited, "preset") is edited and edited["name"] == model["name"] + EDITED


def test_a_planar_model_s_new_contacts_and_fingers_stay_in_the_plane():
    model = read_preset(PLANAR)
    out = edits.add_contact(model, [0.5, 0.5, 0.3], [0.0, -2.0, 1.0], "finger")
    c = out["contacts"][-1]
    assert c["position"] == [0.5, 0.5, 0.0] and c["normal"] == [0.0, -1.0, 0.0]
    with pytest.raises(EditRefused, match="in-plane normal"):
        edits.add_contact(model, [0, 0, 1], [0, 0, 1], "finger")
    finger = edits.add_finger(model, [0.0, 1.0, 0.2], [0.0, -1.0, 0.0], 2, 0.5, "palm")
    assert all(j["origin"][2] == 0.0 and j["axis"] in ([0.0, 0.0, 1.0], [0.0, 0.0, -1.0]) for j in finger["joints"][1:])
    assert finger["contacts"][-1]["position"] == [0.0, 1.0, 0.0]
    decompose(load_model(finger))


def test_delete_joint_merges_its_child_into_its_parent():
    model = edits.add_joint(read_preset(S71), "finger", "tip", [0, 0, 80], [1, 0, 0])
    model = edits.add_contact(model, [0, 0, 120], [0, 1, 0], "tip")
    out = edits.delete_joint(model, "j1")
    assert [(j["parent"], j["child"]) for j in out["joints"]] == [("ground", "tip")]
    assert [c["link"] for c in out["contacts"]] == ["ground", "palm", "palm", "tip"]


def test_reading_the_items_of_a_document():
    model = read_preset(S71)
    assert edits.link_names(model) == ["ground", "palm", "finger"]
    assert edits.joint_names(model) == ["j1"] and edits.contact_names(model) == ["c1", "c2", "c3"]
    assert edits.free_name("c", ["c1", "c3"]) == "c2"
    assert edits.base_link(["ground", "palm"]) == "palm" and edits.base_link(["ground"]) == "ground"
    np.testing.assert_array_equal(edits.link_points(model, "finger"), [[0, 0, 0], [0, 0, 100]])
    assert edits.nearest_link(model, [0, 0, 10], "palm") == "finger"
    assert edits.nearest_link({"joints": []}, [0, 0, 10], "palm") == "palm"
    origin = edits.chained_joint_origin(model, "finger", 20.0, [0, 50, 100])
    assert min(np.linalg.norm(np.subtract(origin, j["origin"])) for j in model["joints"]) >= 4.0
