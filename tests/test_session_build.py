"""The Build tab's session methods and rules (pure Python, no browser): blank models and drafts, fingers,
chained joints, names of edited models and their files, the preset box's label."""

from __future__ import annotations

import json

import numpy as np
import pytest

from support import assert_same_span
from grasp_explorer.engine import decompose, load_model
from grasp_explorer.frontend.edits import (LOADS, blank_model, draft_system, edited_name, file_stem,
                                           finger_joints, free_origin)
from grasp_explorer.frontend.inputs import InputError
from grasp_explorer.frontend.session import DEFAULT_FRICTION, Session
from grasp_explorer.presets import DEFAULT_MODEL, preset_path

S72 = "bicchi_7_2_two_joint_hand"


def box_session(mass: float = 0.5) -> Session:
    s = Session.from_preset(DEFAULT_MODEL)
    assert s.new_model(blank_model("box grasp", "box", [100, 100, 100], mass)) is True
    return s


def test_a_blank_model_is_a_draft_drawn_without_forces():
    s = box_session()
    assert s.draft is not None and s.decomposition is None and s.error is None
    assert s.model["object"]["shape"] == {"type": "box", "size": [100.0, 100.0, 100.0]}
    assert s.model["load"]["wrench"] == pytest.approx([0, 0, -0.5 * 9.81, 0, 0, 0])
    assert s.system is s.draft and s.system.geometry.contact_positions.shape == (0, 3)
    assert s.dims == {"t": 0, "q": 0, "h": 0, "e": 0, "p": 0}
    assert s.draft.missing.startswith("add contacts")
    assert s.y.size == 0 and s.z.size == 0
    with pytest.raises(InputError, match="not decomposed yet"):
        s.response()
    assert s.loaded_as == "new" and s.preset is None and s.source_label() == "(new: box grasp)"
    # Undo goes back to the preset and its decomposition.
    assert s.undo() is True
    assert s.draft is None and s.preset == DEFAULT_MODEL and s.dims == decompose(load_model(preset_path(DEFAULT_MODEL))).dims


@pytest.mark.parametrize("shape, size, want", [
    ("sphere", [80, 1, 1], {"type": "sphere", "radius": 40.0}),
    ("cylinder", [60, 1, 120], {"type": "cylinder", "radius": 30.0, "height": 120.0, "axis": [0.0, 0.0, 1.0]}),
])
def test_blank_shapes_and_a_load_free_model(shape, size, want):
    m = blank_model("x", shape, size, None, LOADS[1])
    assert m["object"]["shape"] == want and "mass" not in m["object"]
    assert m["load"]["wrench"] == [0.0] * 6
    draft_system(m)  # a valid draft


@pytest.mark.parametrize("kwargs, field", [
    ({"shape": "cone"}, "Shape"),
    ({"size": [100, 0, 100]}, "Size"),
    ({"mass": -1.0}, "Mass"),
    ({"mass": None}, "Load"),  # gravity needs a mass
    ({"length": "inch"}, "Length unit"),
])
def test_blank_model_refuses_bad_fields_naming_them(kwargs, field):
    args = {"name": "x", "shape": "box", "size": [100, 100, 100], "mass": 0.5, **kwargs}
    with pytest.raises(ValueError, match=field):
        blank_model(**args)


def test_a_draft_with_a_bad_joint_is_refused_naming_the_field():
    s = box_session()
    snapshot = s.model
    assert s.add_joint("palm", "l1", [0, -100, 0], [0, 0, 0]) is False
    assert "joints[0].axis" in s.error and s.model is snapshot


def test_three_fingers_make_the_engines_decomposition():
    s = box_session()
    for point, normal in (([-50, -10, 5], [1, 0, 0]), ([50, 25, -20], [-1, 0, 0]), ([50, -25, -20], [-1, 0, 0])):
        assert s.add_finger(point, normal, 2, 43.3, contact={"model": "hard_finger", "friction": 0.8}) is True
    assert s.draft is None
    assert [len(s.model["contacts"]), len(s.model["joints"])] == [3, 6]
    assert {j["parent"] for j in s.model["joints"] if j["child"].endswith("_1")} == {"palm"}
    assert [c["link"] for c in s.model["contacts"]] == ["f1_2", "f2_2", "f3_2"]
    assert all(c["friction"] == 0.8 for c in s.model["contacts"])
    ref = decompose(load_model(json.loads(json.dumps(s.model))))
    assert s.dims == {"t": 9, "q": 6, "h": 3, "e": 2, "p": 1} and ref.dims["e"] > 0
    assert_same_span(s.decomposition.E, ref.E)
    origins = np.array([j["origin"] for j in s.model["joints"]])
    gaps = np.linalg.norm(origins[:, None] - origins[None], axis=2) + 1e9 * np.eye(6)
    assert gaps.min() > 10.0  # never stacked
    # Every joint is outside the box.
    assert (np.abs(origins).max(axis=1) > 50.0).all()
    assert s.file_name() == "box_grasp.json" and s.model["name"] == "box grasp"  # a new model is not "(edited)"


def test_finger_joints_bend_so_the_contact_moves_along_and_across_the_normal():
    origins, axis = finger_joints([50, 0, 0], [-1, 0, 0], 2, 10.0)
    np.testing.assert_allclose(origins[-1], [60, 0, 0])  # the last joint out along the outward normal
    np.testing.assert_allclose(origins[0], [60, 0, 10])  # the base up the face
    assert abs(np.dot(axis, [1, 0, 0])) < 1e-12
    # The two joints' contact velocities (axis × lever) span the plane of the normal and the face direction.
    v = np.array([np.cross(axis, np.subtract([50, 0, 0], o)) for o in origins])
    assert np.linalg.matrix_rank(v, tol=1e-9 * np.linalg.norm(v, 2)) == 2
    planar_origins, planar_axis = finger_joints([50, 0, 0], [-1, 0, 0], 3, 10.0, planar=True)
    assert planar_axis in ([0.0, 0.0, 1.0], [0.0, 0.0, -1.0]) and all(o[2] == 0 for o in planar_origins)


def test_new_contact_uses_the_given_friction_not_a_silent_default():
    s = box_session()
    assert s.add_contact([0, 0, 50], [0, 0, -1], "palm", "soft_finger", friction=0.3, torsional_friction=2.0,
                         compliance={"force": 0.02, "torque": 0.005}) is True
    c = s.model["contacts"][0]
    assert (c["friction"], c["torsional_friction"], c["compliance"]) == (0.3, 2.0, {"force": 0.02, "torque": 0.005})
    assert s.add_contact([0, 0, -50], [0, 0, 1], "palm") is True
    assert s.model["contacts"][1]["friction"] == DEFAULT_FRICTION


def test_chained_joints_go_to_the_link_end_never_stacked():
    s = box_session()
    assert s.add_finger([-50, 0, 0], [1, 0, 0], 1, 40.0) is True
    taken = [j["origin"] for j in s.model["joints"]]
    o = s.chained_joint_origin("f1_1", 40.0, [0, 0, 0])
    assert min(np.linalg.norm(np.subtract(taken, o), axis=1)) >= 8.0
    assert s.add_chained_joint("f1_1", o, [0, 1, 0]) is True
    assert s.model["joints"][-1]["parent"] == "f1_1" and s.model["joints"][-1]["child"] == "link1"
    o2 = s.chained_joint_origin("f1_1", 40.0, [0, 0, 0])
    assert min(np.linalg.norm(np.subtract([j["origin"] for j in s.model["joints"]], o2), axis=1)) >= 8.0
    assert s.add_chained_joint("nowhere", o2, [0, 1, 0]) is False and "Joint parent" in s.error
    assert s.add_chained_joint("f1_1", o2, [0, 1, 0], type_="ball") is False and "Joint type" in s.error
    assert free_origin([0, 0, 0], [[0, 0, 0]], 10.0, [1, 0, 0]) == [10.0, 0.0, 0.0]


def test_nearest_link_and_rename_link():
    s = box_session()
    assert s.nearest_link([0, 0, 0]) == "palm"  # no joint yet: the base link
    assert s.add_finger([-50, 0, 0], [1, 0, 0], 2, 40.0) is True
    last = s.model["joints"][-1]
    assert s.nearest_link(last["origin"]) == last["child"]
    assert s.rename_link("f1_2", "index_tip") is True
    assert s.model["contacts"][0]["link"] == "index_tip" and s.model["joints"][-1]["child"] == "index_tip"
    assert s.rename_link("index_tip", "palm") is False and "exists already" in s.error


def test_an_edited_preset_is_named_so_and_downloads_as_its_own_file():
    s = Session.from_preset(S72)
    name, lesson = s.model["name"], s.model["lesson"]
    assert s.file_name() == f"{S72}.json" and not s.edited
    assert s.update_item("contacts", "c1", friction=0.6) is True
    assert s.model["name"] == f"{name} (edited)" and s.edited
    assert s.model["lesson"].startswith(f"*Edited from **{name}**.*") and lesson.splitlines()[0] in s.model["lesson"]
    assert s.file_name() == f"{S72}_edited.json"
    assert s.update_item("contacts", "c1", friction=0.7) is True
    assert s.model["name"] == f"{name} (edited)"  # once
    assert s.undo() and s.undo() and s.model["name"] == name and s.file_name() == f"{S72}.json"


def test_an_upload_is_named_in_the_preset_box_and_its_edits_too():
    s = Session.from_preset(S72)
    upload = json.loads(preset_path("kerr_roth_7_5").read_text())
    upload["name"] = "my grasp"
    assert s.load_model_dict(upload, origin="upload") is True
    assert s.source_label() == "(uploaded: my grasp)" and s.file_name() == "my_grasp.json"
    assert s.update_item("contacts", "c1", friction=0.9) is True
    assert s.source_label() == "(uploaded: my grasp (edited))" and s.file_name() == "my_grasp_edited.json"
    assert s.undo() and s.source_label() == "(uploaded: my grasp)"
    assert s.undo() and s.source_label() is None and s.preset == S72


def test_deleting_every_contact_of_a_preset_gives_a_draft_and_undo_returns():
    s = Session.from_preset(S72)
    for c in list(s.contact_names()):
        assert s.delete_contact(c) is True
    assert s.draft is not None and s.decomposition is None
    assert s.system.geometry.joint_origins.shape == (2, 3)
    assert s.undo() and s.decomposition is not None and len(s.contact_names()) == 1


def test_names():
    assert edited_name("a (edited)") == "a (edited)" and edited_name("a") == "a (edited)"
    assert len(edited_name("x" * 64)) == 64
    assert file_stem("§7.4 Three-joint limb (edited)") == "7.4_Three-joint_limb_edited"
    assert file_stem("***") == "model"


def test_a_finger_on_a_planar_model_stays_in_the_plane():
    s = Session.from_preset("prattichizzo_1996_case_1")
    c = s.model["contacts"][0]
    q = len(s.model["joints"])
    assert s.add_finger(c["position"], c["normal"], 2, 0.5) is True
    new = s.model["joints"][q:]
    assert all(j["origin"][2] == 0.0 and abs(abs(j["axis"][2]) - 1.0) < 1e-12 for j in new)
    assert s.model["contacts"][-1]["position"][2] == 0.0
    assert s.add_finger([0, 0, 0], [0, 0, 1], 2, 0.5) is False and "in-plane normal" in s.error
    assert s.add_finger(c["position"], c["normal"], 9, 0.5) is False and "Joints per finger" in s.error


def test_dynamics_of_a_draft_is_a_clear_error():
    s = box_session()
    with pytest.raises(InputError, match="add contacts"):
        s.dynamics()
