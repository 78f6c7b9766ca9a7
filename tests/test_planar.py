"""Planar systems (``"planar": true``, d = 3) and the two planar devices of the 1996 paper (§5, Table 3)
that its text determines: a unit disk squeezed between two fingers, unit masses, K = B = R = I."""

from __future__ import annotations

import copy
import json

import numpy as np
import pytest

from support import assert_same_span
from grasp_explorer.engine import ModelError, command, decompose, load_model, respond
from grasp_explorer.engine.dynamics import dynamic_model, reproducible, rigid_body_motions, stability, step_response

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
    assert stability(dm).closed_loop_asymptotically_stable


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


# ------------------------------------------------------------------ the 1996 presets (Table 3)
from support import assert_in_span  # noqa: E402
from grasp_explorer.engine.optimize import contact_operators, ferrari_canny, optimize  # noqa: E402
from grasp_explorer.presets import preset_path  # noqa: E402

SQUEEZE = np.array([[1.0, 0.0, -1.0, 0.0]]).T


def preset(case: int):
    return load_model(preset_path(f"prattichizzo_1996_case_{case}"))


@pytest.mark.parametrize("case,gamma,gamma_r,gamma_uc", [(1, 0, 0, 0), (2, 1, 0, 1), (3, 3, 0, 3), (4, 3, 1, 2)])
def test_1996_presets_classification(case, gamma, gamma_r, gamma_uc):
    """Γ, Γ_r, Γ_uc and E as the text prints them (case 3: Γ_uc of full rank; case 4: 2 + 1 + 1 = q)."""
    s = preset(case)
    dec = decompose(s)
    assert s.G.shape[0] == 3 and dec.dims["e"] == 1 and dec.dims["p"] == 0
    assert_same_span(dec.E, SQUEEZE)
    rb = rigid_body_motions(s)
    assert (rb.Gamma.shape[1], rb.Gamma_r.shape[1], rb.Gamma_uc.shape[1]) == (gamma, gamma_r, gamma_uc)
    if gamma_uc:
        assert np.linalg.matrix_rank(rb.Gamma_uc) == gamma_uc
    # Null to the rank tolerance (relative 1e-9 of the matrix's norm; rounding is ~1e-16 of it).
    if gamma:  # Γ really is rigid: [J, -G^T] Γ = 0, and Γ_r moves no contact
        S = np.hstack([s.J, -s.G.T])
        np.testing.assert_allclose(S @ rb.Gamma, 0, atol=1e-9 * np.linalg.norm(S, 2) * np.linalg.norm(rb.Gamma, 2))
    if gamma_r:
        np.testing.assert_allclose(s.J @ rb.Gamma_r, 0,
                                   atol=1e-9 * np.linalg.norm(s.J, 2) * np.linalg.norm(rb.Gamma_r, 2))
    rp = reproducible(dynamic_model(s))
    assert rp.checks["count"]["holds"] and rp.checks["Z_C0_full_row_rank"]
    assert rp.C.shape[0] == s.J.shape[1] == gamma_uc + 1 + gamma_r
    assert_same_span(rp.F_hr, SQUEEZE)
    st = stability(dynamic_model(s))
    assert st.closed_loop_asymptotically_stable and st.lemma_1.predicts_asymptotic_stability


def test_1996_printed_output_matrices_of_cases_1_and_2():
    """C of Theorem 1: case 1 [1 | 0 0 0 | 1 | 0 0 0]; case 2 rows [0 0 | 1 0 0 | 0 0 | 0 0 0] and
    [1 -1 | 0 0 0 | 1 -1 | 0 0 0] (state Δq, Δu, q̇, u̇; K = B = I). Compared as row spaces."""
    c1 = reproducible(dynamic_model(preset(1))).C
    assert_same_span(c1.T, np.array([[1.0, 0, 0, 0, 1, 0, 0, 0]]).T)
    c2 = reproducible(dynamic_model(preset(2))).C
    printed = np.array([[0.0, 0, 1, 0, 0, 0, 0, 0, 0, 0], [1, -1, 0, 0, 0, 1, -1, 0, 0, 0]])
    assert_same_span(c2.T, printed.T)
    # The order is the theorem's: the object motion first, then the internal force.
    assert_same_span(c2[:1].T, printed[:1].T)


@pytest.mark.parametrize("case", [1, 2, 3, 4])
def test_1996_presets_transients_settle_on_the_quasi_static_squeeze(case):
    s = preset(case)
    dec = decompose(s)
    y = np.array([-0.1])
    r = command(s, dec, y)
    dm = dynamic_model(s)
    tr = step_response(dm, r.dq, horizon=float(dynamic_settling(dm)), samples=400)
    # The steady state (A x = -B u, cond(A) < 100 here) is the quasi-static t: to 1e-9 of its scale.
    np.testing.assert_allclose(tr.final["t"], r.t, rtol=0, atol=1e-9 * np.abs(r.t).max())
    np.testing.assert_allclose(tr.t[-1], r.t, atol=1e-3 * np.abs(r.t).max())
    np.testing.assert_allclose(tr.final["du"], r.du, atol=1e-9)


def dynamic_settling(dm):
    from grasp_explorer.engine.dynamics import settling_horizon

    return settling_horizon(stability(dm).eigenvalues_closed)


# ------------------------------------------------------------------ planar friction and quality
def _tetra_epsilon(points: np.ndarray) -> float:
    """Radius of the largest origin-centred ball in the tetrahedron of 4 points (by its 4 face planes)."""
    eps = np.inf
    for k in range(4):
        a, b, c = (points[j] for j in range(4) if j != k)
        n = np.cross(b - a, c - a)
        n /= np.linalg.norm(n)
        side = np.sign(n @ (points[k] - a))  # the opposite vertex is inside
        dist = side * (n @ (np.zeros(3) - a))  # signed distance of the origin, > 0 inside
        eps = min(eps, dist)
    return max(eps, 0.0)


def test_planar_ferrari_canny_is_the_tetrahedron_of_the_two_wedges():
    """Two antipodal contacts on the unit disk, mu = 0.8: four edge wrenches (fx, fy, mz)."""
    s = preset(1)
    mu = 0.8
    pts = []
    for c, n in (((-1.0, 0.0, 0.0), (1.0, 0.0, 0.0)), ((1.0, 0.0, 0.0), (-1.0, 0.0, 0.0))):
        c, n = np.array(c), np.array(n)
        u = np.array([-n[1], n[0], 0.0])
        for f in (n + mu * u, n - mu * u):
            pts.append([f[0], f[1], np.cross(c, f)[2]])
    eps, note = ferrari_canny(s, contact_operators(s))
    assert "planar" in note
    assert eps == pytest.approx(_tetra_epsilon(np.array(pts)), rel=1e-9)
    assert eps > 0.4


def test_planar_friction_is_the_exact_wedge_whatever_the_cone_setting():
    """Case 1 with a push of 0.1 along -y shared by the two contacts: each needs f_n >= 0.05 / mu."""
    s = preset(1)
    dec = decompose(s)
    results = [optimize(s, dec, objective="min_squeeze", cone="pyramid", facets=f) for f in (3, 4, 8, 64)]
    results.append(optimize(s, dec, objective="min_squeeze", cone="exact"))
    need = 0.05 / 0.8
    for r in results:
        assert r.feasible
        normals = [m["normal_force"] for m in r.contacts]
        np.testing.assert_allclose(normals, [need, need], rtol=1e-5)
        assert any("planar" in w for w in r.warnings)


@pytest.mark.parametrize("angle", [0.3, 1.9])
def test_planar_results_turn_with_the_system(angle):
    """Rotating a planar preset about z changes no cost, margin or quality index (frame independence)."""
    base = json.loads(preset_path("prattichizzo_1996_case_3").read_text())
    c, s_ = np.cos(angle), np.sin(angle)
    R = np.array([[c, -s_, 0], [s_, c, 0], [0, 0, 1]])
    turned = copy.deepcopy(base)
    for item in turned["contacts"]:
        item["position"] = (R @ item["position"]).tolist()
        item["normal"] = (R @ item["normal"]).tolist()
    for j in turned["joints"]:
        j["origin"] = (R @ j["origin"]).tolist()
        j["axis"] = (R @ j["axis"]).tolist()
    w = np.array(base["load"]["wrench"])
    turned["load"]["wrench"] = [*(R[:2, :2] @ w[:2]), w[2]]
    out = []
    for m in (base, turned):
        sys_ = load_model(m)
        out.append((optimize(sys_, decompose(sys_)), rigid_body_motions(sys_), sys_))
    (a, rba, sa), (b, rbb, sb) = out
    assert a.cost == pytest.approx(b.cost, rel=1e-6, abs=1e-12)
    assert a.quality["ferrari_canny_epsilon"] == pytest.approx(b.quality["ferrari_canny_epsilon"], rel=1e-9)
    assert a.quality["friction_margin"] == pytest.approx(b.quality["friction_margin"], abs=1e-6)
    assert rba.Gamma.shape == rbb.Gamma.shape


def test_planar_presets_validate_the_plane():
    m = json.loads(preset_path("prattichizzo_1996_case_4").read_text())
    m["joints"][1]["axis"] = [1.0, 0.0, 0.0]
    with pytest.raises(ModelError) as info:
        load_model(m)
    assert ("joints", 1, "axis") in [tuple(e["loc"]) for e in info.value.errors]
    assert_in_span(SQUEEZE, decompose(preset(4)).E)
