"""Bad input gets a clear error naming the field, never a crash or a silent wrong answer."""

from __future__ import annotations

import copy
import json
import math
from pathlib import Path

import numpy as np
import pytest

from grasp_explorer.engine import Limits, ModelError, PhysicsError, command, decompose, load_model, respond

MODELS = Path(__file__).resolve().parents[1] / "models"
BASE = json.loads((MODELS / "bicchi_7_3_three_joint_limb.json").read_text())


def edited(**changes):
    m = copy.deepcopy(BASE)
    for path, value in changes.items():
        *head, last = path.split("__")
        node = m
        for key in head:
            node = node[int(key)] if key.isdigit() else node[key]
        if value is DELETE:
            del node[int(last) if last.isdigit() else last]
        else:
            node[int(last) if last.isdigit() else last] = value
    return m


DELETE = object()


def error_of(model) -> ModelError:
    with pytest.raises(ModelError) as info:
        load_model(model)
    return info.value


def locs(err: ModelError) -> list[tuple]:
    return [tuple(e["loc"]) for e in err.errors]


@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf])
def test_non_finite_numbers(value):
    err = error_of(edited(contacts__1__position=[0.0, value, 150.0]))
    assert ("contacts", 1, "position", 1) in locs(err)
    err = error_of(edited(joints__0__stiffness=value))
    assert ("joints", 0, "stiffness") in locs(err)
    err = error_of(edited(load__wrench=[0, 1, value, 0, 0, 0]))
    assert ("load", "wrench", 2) in locs(err)


def test_nan_in_a_json_file(tmp_path):
    path = tmp_path / "m.json"
    path.write_text(json.dumps(BASE).replace('"normal": [\n', '"normal": [').replace("[0.0, 1.0, 0.0]", "[0.0, NaN, 0.0]", 1))
    err = error_of(path)
    assert any(loc[:2] == ("contacts", 0) for loc in locs(err))


def test_zero_normal_is_rejected_and_non_unit_normal_is_normalised():
    err = error_of(edited(contacts__2__normal=[0.0, 0.0, 0.0]))
    assert locs(err) == [("contacts", 2, "normal")]
    assert "zero" in str(err)
    s = load_model(edited(contacts__2__normal=[0.0, -math.sqrt(3), 1.0]))  # twice the unit normal
    ref = load_model(BASE)
    np.testing.assert_allclose(s.G, ref.G, atol=1e-12)
    assert any("contacts[2].normal" in w and "normalised" in w for w in s.warnings)
    assert not any("normalised" in w for w in ref.warnings)  # 0.8660254037844386 is unit to 1e-6


def test_zero_joint_axis():
    err = error_of(edited(joints__1__axis=[0, 0, 0]))
    assert locs(err) == [("joints", 1, "axis")]


def test_unknown_links():
    err = error_of(edited(contacts__0__link="lnk1"))
    assert locs(err) == [("contacts", 0, "link")]
    assert "unknown link 'lnk1'" in str(err) and "link1" in str(err)
    err = error_of(edited(joints__1__parent="nowhere"))
    assert ("joints", 1, "parent") in locs(err)


def test_duplicate_names():
    err = error_of(edited(contacts__2__name="c1"))
    assert locs(err) == [("contacts", 2, "name")]
    err = error_of(edited(joints__2__name="j1"))
    assert locs(err) == [("joints", 2, "name")]


def test_cycles():
    m = edited(joints__0__parent="link2")  # link1's parent is link2, link2's parent is link1
    err = error_of(m)
    assert any(loc[0] == "joints" and loc[-1] == "parent" for loc in locs(err))
    assert "cycle" in str(err)


def test_two_parent_joints():
    err = error_of(edited(joints__2__child="link2"))
    assert ("joints", 2, "child") in locs(err)


def test_fixed_link_cannot_be_moved_and_floating_link_is_refused():
    m = copy.deepcopy(BASE)
    m["links"] = [{"name": "link2", "fixed": True}]
    assert ("joints", 1, "child") in locs(error_of(m))
    m["links"] = [{"name": "floating", "fixed": False}]
    assert ("links", 0, "fixed") in locs(error_of(m))
    m = edited(joints__0__child="ground")
    assert ("joints", 0, "child") in locs(error_of(m))


def test_empty_contact_list():
    assert locs(error_of(edited(contacts=[]))) == [("contacts",)]
    assert locs(error_of(edited(contacts=DELETE))) == [("contacts",)]


@pytest.mark.parametrize("value", [0.0, -1.0])
def test_non_positive_stiffness_and_compliance(value):
    assert ("joints", 1, "stiffness") in locs(error_of(edited(joints__1__stiffness=value)))
    assert ("contacts", 0, "compliance", "force") in locs(error_of(edited(contacts__0__compliance__force=value)))
    assert ("contacts", 0, "compliance", "torque") in locs(error_of(edited(contacts__0__compliance__torque=value)))


def test_missing_compliance():
    assert locs(error_of(edited(contacts__1__compliance=DELETE))) == [("contacts", 1, "compliance")]
    assert locs(error_of(edited(contacts__1__compliance={"force": 0.05}))) == [("contacts", 1, "compliance", "torque")]


def test_singular_stiffness():
    t = 12
    with pytest.raises(PhysicsError) as info:
        load_model(edited(structural_compliance=np.zeros((t, t)).tolist()))
    assert info.value.field == "structural_compliance" and "singular" in str(info.value)
    with pytest.raises(PhysicsError) as info:
        load_model({"matrices": {"G": np.eye(6, 12).tolist(), "K": np.diag([1.0] * 11 + [0.0]).tolist()}})
    assert info.value.field == "matrices.K"
    with pytest.raises(PhysicsError):
        load_model({"matrices": {"G": np.eye(6, 12).tolist(), "Cs": np.zeros((12, 12)).tolist(),
                                 "J": np.ones((12, 1)).tolist(), "Cq": [0.01]}})


def test_wrong_matrix_shapes():
    G = np.eye(6, 12).tolist()
    assert locs(error_of({"matrices": {"G": G, "J": np.ones((11, 2)).tolist(), "K": np.eye(12).tolist()}})) == [("matrices", "J")]
    assert locs(error_of({"matrices": {"G": G, "K": np.eye(11).tolist()}})) == [("matrices", "K")]
    assert locs(error_of({"matrices": {"G": [[1, 2], [3]], "K": np.eye(2).tolist()}})) == [("matrices", "G")]
    assert locs(error_of({"matrices": {"G": G, "J": np.ones((12, 2)).tolist(), "Cs": np.eye(12).tolist(),
                                       "Cq": [1.0]}})) == [("matrices", "Cq")]
    assert locs(error_of({"matrices": {"G": G, "K": np.eye(12).tolist(), "Cs": np.eye(12).tolist()}})) == [("matrices", "K")]
    assert locs(error_of(edited(structural_compliance=np.eye(11).tolist()))) == [("structural_compliance",)]
    assert locs(error_of({"matrices": {"G": G, "K": np.eye(12).tolist()}, "load": {"wrench": [1, 2, 3]}})) == [("load", "wrench")]
    asym = np.eye(12)
    asym[0, 1] = 0.5
    assert locs(error_of({"matrices": {"G": G, "K": asym.tolist()}})) == [("matrices", "K")]


def test_geometry_and_matrices_together():
    m = copy.deepcopy(BASE)
    m["matrices"] = {"G": np.eye(6, 12).tolist(), "K": np.eye(12).tolist()}
    assert locs(error_of(m)) == [("matrices",)]


def test_wrong_types_and_unknown_fields_are_named():
    assert ("contacts", 0, "model") in locs(error_of(edited(contacts__0__model="sticky")))
    assert ("joints", 0, "type") in locs(error_of(edited(joints__0__type="spherical")))
    assert ("contacts", 0, "normall") in locs(error_of(edited(contacts__0__normall=[0, 1, 0])))
    assert ("contacts", 0, "position") in locs(error_of(edited(contacts__0__position=[0, 1])))
    assert ("version",) in locs(error_of(edited(version=2)))


def test_oversized_models():
    m = copy.deepcopy(BASE)
    m["contacts"] = [dict(BASE["contacts"][0], name=f"c{i}") for i in range(201)]
    assert locs(error_of(m)) == [("contacts",)]
    with pytest.raises(ModelError):
        load_model(BASE, limits=Limits(max_joints=2))


def test_unreadable_files(tmp_path):
    assert "cannot read" in str(error_of(tmp_path / "missing.json"))
    bad = tmp_path / "bad.json"
    bad.write_text("{ not json")
    assert "not valid JSON" in str(error_of(bad))
    assert "JSON object" in str(error_of([1, 2, 3]))


def test_command_arguments_are_checked():
    s = load_model(BASE)
    dec = decompose(s)
    for kwargs, field in ((dict(y=[1.0]), "y"), (dict(y=[1.0, math.nan]), "y"), (dict(y=[0, 0], z=[1]), "z"),
                          (dict(y=[0, 0], wrench=[1, 2]), "wrench"), (dict(y=[0, math.inf]), "y"),
                          (dict(y="abc"), "y")):
        with pytest.raises(ModelError) as info:
            command(s, dec, **kwargs)
        assert locs(info.value) == [(field,)]
    with pytest.raises(ModelError) as info:
        respond(s, [1.0, 2.0], decomposition=dec)
    assert locs(info.value) == [("dq",)]


def test_every_problem_is_reported_at_once():
    m = edited(contacts__0__link="nope", joints__1__axis=[0, 0, 0], contacts__2__name="c1")
    assert set(locs(error_of(m))) >= {("contacts", 0, "link"), ("joints", 1, "axis"), ("contacts", 2, "name")}
