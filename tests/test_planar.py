"""Planar systems (``"planar": true``, d = 3) and the two planar devices of the 1996 paper (§5, Table 3)
that its text determines: a unit disk squeezed between two fingers, unit masses, K = B = R = I."""

from __future__ import annotations

import copy

import numpy as np
import pytest

from helpers import assert_same_span
from server.engine import ModelError, command, decompose, load_model, respond
from server.engine.dynamics import dynamic_model, reproducible, rigid_body_motions, stability, step_response

UNIT = {"force": 1.0, "torque": 1.0}  # K = I


def contact(name, link, x, nx):
    return {"name": name, "link": link, "position": [x, 0.0, 0.0], "normal": [nx, 0.0, 0.0],
            "model": "hard_finger", "compliance": UNIT, "friction": 0.5}


def prismatic(name, child, origin):
    return {"name": name, "type": "prismatic", "axis": [1.0, 0.0, 0.0], "origin": origin, "parent": "ground",
            "child": child, "stiffness": 1.0}


DYN = {"joint_inertia": [1.0, 1.0], "object_mass": 1.0, "object_inertia": np.eye(3).tolist(),
       "contact_damping": np.eye(4).tolist(), "servo_stiffness": [1.0, 1.0], "servo_damping": [1.0, 1.0]}

CASE_2 = {  # two prismatic fingers along x
    "name": "1996 case 2", "planar": True,
    "joints": [prismatic("j1", "f1", [-2.0, 0.0, 0.0]), prismatic("j2", "f2", [2.0, 0.0, 0.0])],
    "contacts": [contact("c1", "f1", -1.0, 1.0), contact("c2", "f2", 1.0, -1.0)],
    "object": {"shape": {"type": "cylinder", "radius": 1.0, "height": 0.2}, "center": [0, 0, 0], "mass": 1.0},
    "dynamics": DYN,
}
CASE_1 = copy.deepcopy(CASE_2)  # one finger moves, the other is a fixed palm
CASE_1["name"] = "1996 case 1"
CASE_1["joints"] = CASE_1["joints"][:1]
CASE_1["links"] = [{"name": "palm", "fixed": True}]
CASE_1["contacts"][1]["link"] = "palm"
CASE_1["dynamics"] = dict(DYN, joint_inertia=[1.0], servo_stiffness=[1.0], servo_damping=[1.0])


def test_planar_layout_and_matrices():
    s = load_model(CASE_2)
    assert s.G.shape == (3, 4) and s.J.shape == (4, 2)
    assert [e["component"] for e in s.layout] == ["fx", "fy", "fx", "fy"]
    # G columns (d; c x d) restricted to (fx, fy, mz): c1 at (-1, 0): fx -> (1, 0, 0), fy -> (0, 1, -1).
    np.testing.assert_allclose(s.G[:, 1], [0, 1, -1])
    np.testing.assert_allclose(s.J[:, 0], [1, 0, 0, 0])


def test_case_2_one_rigid_motion_and_the_squeeze():
    s = load_model(CASE_2)
    dec = decompose(s)
    assert dec.dims == {"t": 4, "q": 2, "h": 1, "e": 1, "p": 0}
    assert_same_span(dec.E, np.array([[1.0, 0, -1, 0]]).T)
    rb = rigid_body_motions(s)
    # Γ = [Γ_qc; Γ_uc] = (1, 1 | 1, 0, 0): both fingers and the object translate along x together.
    assert rb.Gamma_r.shape[1] == 0 and rb.Gamma_uc.shape[1] == 1
    assert_same_span(np.vstack([rb.Gamma_qc, rb.Gamma_uc]), np.array([[1.0, 1, 1, 0, 0]]).T)
    dm = dynamic_model(s)
    rp = reproducible(dm)
    assert rp.checks["count"] == {"Gamma_uc": 1, "E": 1, "Gamma_r": 0, "q": 2, "holds": True}
    assert rp.checks["Z_C0_full_row_rank"] and rp.C.shape[0] == 2
    assert stability(dm)["closed_loop_asymptotically_stable"]


def test_case_1_can_only_squeeze():
    s = load_model(CASE_1)
    dec = decompose(s)
    assert dec.dims == {"t": 4, "q": 1, "h": 1, "e": 1, "p": 0}
    assert_same_span(dec.E, np.array([[1.0, 0, -1, 0]]).T)
    rb = rigid_body_motions(s)
    assert rb.Gamma.shape[1] == 0  # Γ = 0: no rigid-body motion at all
    rp = reproducible(dynamic_model(s))
    assert rp.C.shape[0] == 1 and rp.checks["Z_C0_full_row_rank"]  # one output: the squeeze


def test_planar_transient_settles_on_the_quasi_static_answer():
    s = load_model(CASE_2)
    dq = [0.1, -0.1]  # squeeze
    tr = step_response(dynamic_model(s), dq, horizon=40.0, samples=400)
    qs = respond(s, dq)
    np.testing.assert_allclose(tr.final["t"], qs.t, atol=1e-9)
    np.testing.assert_allclose(tr.t[-1], qs.t, atol=1e-3)
    y = decompose(s).E.T @ qs.dt
    r = command(s, decompose(s), y)
    np.testing.assert_allclose(s.K @ (s.J @ r.dq - s.G.T @ r.du), qs.dt, atol=1e-9)


@pytest.mark.parametrize("edit,loc", [
    (lambda m: m["contacts"][0].__setitem__("position", [-1.0, 0.0, 0.5]), ("contacts", 0, "position", 2)),
    (lambda m: m["contacts"][0].__setitem__("normal", [1.0, 0.0, 0.5]), ("contacts", 0, "normal", 2)),
    (lambda m: m["contacts"][0].__setitem__("model", "soft_finger"), ("contacts", 0, "model")),
    (lambda m: m["joints"][0].__setitem__("axis", [0.0, 0.0, 1.0]), ("joints", 0, "axis")),
    (lambda m: m["joints"][0].update(type="revolute", axis=[1.0, 0.0, 0.0]), ("joints", 0, "axis")),
    (lambda m: m.__setitem__("load", {"wrench": [0, 0, 0, 0, 0, 0]}), ("load", "wrench")),
])
def test_planar_bad_input(edit, loc):
    m = copy.deepcopy(CASE_2)
    edit(m)
    with pytest.raises(ModelError) as info:
        load_model(m)
    assert loc in [tuple(e["loc"]) for e in info.value.errors]
