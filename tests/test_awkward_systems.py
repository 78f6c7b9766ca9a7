"""Valid but awkward systems still get their decomposition, with warnings."""

from __future__ import annotations

import copy
import json
from pathlib import Path

import numpy as np
import pytest

from support import assert_same_span, max_angle
from grasp_explorer.engine import command, decompose, load_model

MODELS = Path(__file__).resolve().parents[1] / "models"
EPS = np.finfo(float).eps
BASE = json.loads((MODELS / "bicchi_7_3_three_joint_limb.json").read_text())


def test_no_joints():
    m = copy.deepcopy(BASE)
    m["joints"] = []
    for c in m["contacts"]:
        c["link"] = "ground"
    dec = decompose(load_model(m))
    assert dec.dims == {"t": 12, "q": 0, "h": 6, "e": 0, "p": 6}
    assert any(w.startswith("no joints") for w in dec.warnings)
    r = command(dec.system, dec, [], z=np.ones(6))
    np.testing.assert_allclose(r.t, dec.t_p + dec.P @ np.ones(6))
    assert r.dq.shape == (0,)


def test_all_contacts_on_fixed_links():
    m = copy.deepcopy(BASE)
    m["links"] = [{"name": "palm", "fixed": True}]
    for c in m["contacts"]:
        c["link"] = "palm"
    dec = decompose(load_model(m))
    assert dec.dims["e"] == 0 and dec.dims["p"] == 6
    assert any("all contacts are on fixed links" in w for w in dec.warnings)
    assert dec.properties["redundant"]  # three joints that move nothing


def test_redundant_chain():
    """A fourth joint after the last contact adds a self-motion: ker J != 0, nothing else changes."""
    m = copy.deepcopy(BASE)
    m["joints"].append({"name": "j4", "type": "revolute", "axis": [0, 1, 0], "origin": [0, 200, 150],
                        "parent": "link3", "child": "tip", "stiffness": 100})
    dec, ref = decompose(load_model(m)), decompose(load_model(BASE))
    assert dec.properties["redundant"] and not ref.properties["redundant"]
    assert dec.dims["e"] == ref.dims["e"] and dec.dims["q"] == 4
    assert_same_span(dec.E, ref.E)
    assert dec.ker_J.shape == (4, 1)
    assert any("moves no contact" in w for w in dec.warnings)


def test_redundant_joints_that_do_move_contacts():
    """Two joints with the same axis in series on one contact: ker J is their difference."""
    m = copy.deepcopy(BASE)
    j1 = dict(m["joints"][0], name="j1b", parent="link1", child="link1b")
    m["joints"].insert(1, j1)
    m["joints"][2]["parent"] = "link1b"
    m["contacts"][0]["link"] = "link1b"
    dec = decompose(load_model(m))
    assert dec.properties["redundant"]
    np.testing.assert_allclose(np.abs(dec.ker_J[:2, 0]), [np.sqrt(0.5)] * 2, atol=1e-9)
    # The command still realises E y, without any self-motion in Δq.
    y = np.ones(dec.dims["e"])
    r = command(dec.system, dec, y)
    np.testing.assert_allclose(dec.system.K @ (dec.system.J @ r.dq - dec.system.G.T @ r.du), dec.E @ y, atol=1e-9)
    assert abs(dec.ker_J[:, 0] @ r.dq) < 1e-9


def test_indeterminate_system_gets_pseudo_inverse_solution_and_residual():
    """Three hard fingers on one line cannot resist a rotation about it: rank G = 5 < 6."""
    m = copy.deepcopy(BASE)
    for c, z in zip(m["contacts"], (0.0, 100.0, 200.0)):
        c["model"] = "hard_finger"
        c["position"] = [0.0, 0.0, z]
    m["load"] = {"wrench": [0.0, 1.0, 0.0, -100.0, 0.0, 30.0]}  # 30 N mm about the line: unbalanceable
    dec = decompose(load_model(m))
    s = dec.system
    assert dec.properties["indeterminate"] and dec.rank_G == 5 and dec.dims["h"] == 4
    assert dec.ker_GT.shape == (6, 1)
    # ker G^T is the rotation about the line (the z axis), compared as subspaces: a null vector of
    # G^T computed by the SVD is off by about eps * sigma_max / sigma_rank (here ~5e-14 rad).
    sv = np.linalg.svd(s.G, compute_uv=False)
    assert max_angle(dec.ker_GT, np.eye(6)[:, [5]]) < 100 * EPS * sv[0] / sv[dec.rank_G - 1]
    # The residual is the part of w along ker G^T, and t_p balances the rest.
    np.testing.assert_allclose(dec.residual, [0, 0, 0, 0, 0, 30.0], atol=1e-9)
    np.testing.assert_allclose(s.G @ dec.t_p, -(s.wrench - dec.residual), atol=1e-9)
    assert any(w.startswith("indeterminate") and "residual" in w for w in dec.warnings)
    ex = dec.to_dict(extras=True)["extras"]
    assert len(ex["ker_GT"]) == 6 and len(ex["ker_GT"][0]) == 1 and ex["rank_G"] == 5
    # It is the K-weighted least-squares solution: the least elastic energy t^T K^-1 t
    # among all contact forces that balance the balanceable part of the load.
    rng = np.random.default_rng(1)
    for _ in range(20):
        alt = dec.t_p + dec.A @ rng.normal(size=dec.dims["h"])
        assert dec.t_p @ s.compliance @ dec.t_p < alt @ s.compliance @ alt
    # E, P and the commands work as for any system.
    assert dec.dims["e"] + dec.dims["p"] == dec.dims["h"]
    y = np.ones(dec.dims["e"])
    r = command(s, dec, y)
    np.testing.assert_allclose(s.K @ (s.J @ r.dq - s.G.T @ r.du), dec.E @ y, atol=1e-9)


def test_two_frictionless_contacts():
    m = copy.deepcopy(BASE)
    m["contacts"] = [dict(c, model="frictionless") for c in BASE["contacts"][:2]]
    dec = decompose(load_model(m))
    assert dec.rank_G == 2 and dec.dims["h"] == 0 and dec.dims["e"] == 0
    assert any(w.startswith("not graspable") for w in dec.warnings)
    json.dumps(dec.to_dict(extras=True))  # still a complete, finite JSON document


def test_raw_matrices_give_the_same_decomposition():
    s = load_model(BASE)
    ref = decompose(s)
    by_k = decompose(load_model({"matrices": {"G": s.G.tolist(), "J": s.J.tolist(), "K": s.K.tolist()},
                                 "load": {"wrench": s.wrench.tolist()}}))
    by_c = decompose(load_model({"matrices": {"G": s.G.tolist(), "J": s.J.tolist(), "Cs": s.Cs.tolist(),
                                              "Cq": np.diag(s.Cq).tolist()},
                                 "load": {"wrench": s.wrench.tolist()}}))
    for dec in (by_k, by_c):
        assert dec.dims == ref.dims and dec.properties == ref.properties
        np.testing.assert_allclose(dec.t_p, ref.t_p, atol=1e-9)
        assert_same_span(dec.E, ref.E)
        assert_same_span(dec.P, ref.P)
    y = np.ones(ref.dims["e"])
    np.testing.assert_allclose(command(by_c.system, by_c, y).dq_actual, command(s, ref, y).dq_actual, atol=1e-9)
    r = command(by_k.system, by_k, y)
    assert r.dq_actual is None and r.warnings  # C_q is unknown when K is given directly
    np.testing.assert_allclose(r.dq, command(s, ref, y).dq, atol=1e-9)


def test_raw_matrices_without_joints_and_custom_layout():
    G = np.hstack([np.eye(6), -np.eye(6)])
    dec = decompose(load_model({"matrices": {"G": G.tolist(), "Cs": np.eye(12).tolist(),
                                             "layout": [{"contact": "a" if i < 6 else "b", "component": f"t{i}"}
                                                        for i in range(12)]}}))
    assert dec.dims == {"t": 12, "q": 0, "h": 6, "e": 0, "p": 6}
    assert dec.layout[7] == {"contact": "b", "component": "t7", "kind": "unknown"}


def test_planar_sized_raw_matrices():
    """G may have fewer than 6 rows (d = 3 for a planar system)."""
    G = np.array([[1.0, 0, -1.0, 0], [0, 1.0, 0, 1.0], [0, 1.0, 0, -1.0]])
    dec = decompose(load_model({"matrices": {"G": G.tolist(), "J": [[1.0], [0], [0], [0]], "K": np.eye(4).tolist()},
                                "load": {"wrench": [0, 1, 0]}}))
    assert dec.dims["h"] == 1 and dec.dims["e"] == 1
    # G t_p = -w to rounding: a backward-stable solve leaves a residual of order eps ||G|| ||t_p||.
    np.testing.assert_allclose(G @ dec.t_p, [0, -1, 0], atol=100 * EPS * np.linalg.norm(G, 2) * np.linalg.norm(dec.t_p))


@pytest.mark.parametrize("model", ["frictionless", "hard_finger", "soft_finger", "complete"])
def test_each_contact_model_alone(model):
    m = copy.deepcopy(BASE)
    for c in m["contacts"]:
        c["model"] = model
    dec = decompose(load_model(m))
    per = {"frictionless": (1, 0), "hard_finger": (3, 0), "soft_finger": (3, 1), "complete": (3, 3)}[model]
    assert dec.dims["t"] == 3 * sum(per)
    assert dec.dims["e"] + dec.dims["p"] == dec.dims["h"]
    comps = [e["component"] for e in dec.layout]
    assert comps[:per[0]] == {1: ["fn"], 3: ["fx", "fy", "fz"]}[per[0]]
