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
    # The same G as with the printed unit normal: the two unit normals agree to an ulp or two, so
    # G (normal and lever-arm entries up to ~100 mm) agrees to 1e-9 of its scale.
    np.testing.assert_allclose(s.G, ref.G, rtol=0, atol=1e-9 * np.abs(ref.G).max())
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


# ------------------------------------------------------------------ ragged, zero and ill-conditioned input
def test_ragged_matrices_are_refused_by_the_schema_naming_the_field():
    K2 = np.eye(2).tolist()
    cases = [({"matrices": {"G": [[1, 2], [3]], "K": K2}}, ("matrices", "G")),
             ({"matrices": {"G": [[1, 0]], "K": [[1, 0], [0]]}}, ("matrices", "K")),
             ({"matrices": {"G": [[1, 0]], "J": [[1], [1, 2]], "Cs": K2, "Cq": [1.0]}}, ("matrices", "J")),
             ({"matrices": {"G": [[1, 0]], "J": [[1], [1]], "Cs": K2, "Cq": [[1.0], [1.0, 2.0]]}},
              ("matrices", "Cq", "matrix")),
             (edited(structural_compliance=[[1.0] * 12] * 11 + [[1.0] * 11]), ("structural_compliance",))]
    for model, loc in cases:
        err = error_of(model)
        assert locs(err) == [loc], err.errors
        assert err.errors[0]["type"] == "matrix_shape" and err.errors[0]["msg"].startswith("rows of different lengths")


def test_a_zero_grasp_matrix_is_a_physics_error():
    """G of rank 0: no contact force acts on the object.  (The decomposition would still be defined
    — every t internal, t_p = 0 — but it describes no grasp, so the engine refuses it.)"""
    with pytest.raises(PhysicsError) as info:
        load_model({"matrices": {"G": [[0, 0]], "K": [[1, 0], [0, 1]]}})
    assert info.value.field == "matrices.G" and "rank 0" in info.value.msg
    # A System built by hand (a library user): decompose says the same, naming G.
    s = load_model({"matrices": {"G": [[1, 0]], "K": [[1, 0], [0, 1]]}})
    s.G = np.zeros((1, 2))
    with pytest.raises(PhysicsError) as info:
        decompose(s)
    assert info.value.field == "G" and "rank 0" in info.value.msg
    # Tiny but not zero is a grasp (rank decisions are relative to ||G||).
    assert decompose(load_model({"matrices": {"G": [[1e-300, 0]], "K": [[1, 0], [0, 1]]}})).rank_G == 1


def _with_stiffness(pid: str, values) -> dict:
    m = json.loads((MODELS / f"{pid}.json").read_text())
    for i, joint in enumerate(m["joints"]):
        joint["stiffness"] = values[i % len(values)]
    return m


def _exact_load_share(s) -> np.ndarray:
    """t_p = -C^-1 G^T (G C^-1 G^T)^-1 w in exact rational arithmetic (C = C_s + J C_q J^T of the floats)."""
    from fractions import Fraction as F

    def solve(M, B):
        n = len(M)
        A = [list(r) + list(b) for r, b in zip(M, B)]
        for c in range(n):
            p = next(r for r in range(c, n) if A[r][c] != 0)
            A[c], A[p] = A[p], A[c]
            A[c] = [x / A[c][c] for x in A[c]]
            for r in range(n):
                if r != c and A[r][c]:
                    f = A[r][c]
                    A[r] = [x - f * y for x, y in zip(A[r], A[c])]
        return [row[n:] for row in A]

    def mul(X, Y):
        return [[sum(a * b for a, b in zip(r, c)) for c in zip(*Y)] for r in X]

    fr = lambda a: [[F(x) for x in row] for row in np.atleast_2d(a).tolist()]
    J, Cq = fr(s.J), fr(s.Cq)
    C = [[a + b for a, b in zip(r1, r2)] for r1, r2 in zip(fr(s.Cs), mul(mul(J, Cq), [list(c) for c in zip(*J)]))]
    G, GT = fr(s.G), [list(c) for c in zip(*fr(s.G))]
    CiGT = solve(C, GT)
    lam = solve(mul(G, CiGT), [[F(x)] for x in s.wrench.tolist()])
    return -np.array([float(r[0]) for r in mul(CiGT, lam)])


@pytest.mark.parametrize("pid,values", [("bicchi_7_1_simple_gripper", [1e-12]), ("bicchi_7_2_two_joint_hand", [1e-12]),
                                        ("bicchi_7_2_two_joint_hand", [1e-12, 1e6]), ("kerr_roth_7_5", [1e-12]),
                                        ("kerr_roth_7_5", [1e6, 1e-12]), ("bicchi_7_4_limb_and_chest", [1e-12, 1e12])])
def test_the_smallest_joint_stiffness_gets_its_decomposition(pid, values):
    """The documented minimum stiffness (1e-12), alone or beside 1e6: C_s + J C_q J^T spans ~18 orders
    of magnitude, which is rounding for an eigenvalue test of C, not physics (C_s is positive definite,
    so C is).  The decomposition is exact to rounding, with a conditioning warning."""
    model = _with_stiffness(pid, values)
    if not any(model.get("load", {}).get("wrench", [])):
        model["load"] = {"wrench": [1.0, 2.0, 3.0, 40.0, 50.0, 60.0]}
    s = load_model(model)
    dec = decompose(s)
    assert any(w.startswith("ill-conditioned") for w in dec.warnings)
    ref = decompose(load_model(_with_stiffness(pid, [100.0])))
    assert dec.dims == ref.dims
    # E does not depend on the joints' compliance (the module docstring of decomposition).
    from grasp_explorer.engine.linalg import same_span
    assert same_span(dec.E, ref.E) and same_span(dec.P, ref.P)
    np.testing.assert_allclose(s.G @ dec.GKR, np.eye(s.G.shape[0]), atol=1e-10)
    exact = _exact_load_share(s)
    np.testing.assert_allclose(dec.t_p, exact, rtol=0, atol=1e-9 * np.abs(exact).max())
    r = command(s, dec, np.ones(dec.dims["e"]))
    assert all(np.all(np.isfinite(v)) for v in (r.t, r.dq, r.du))


def test_mixed_contact_compliances_and_a_badly_scaled_K_are_positive_definite():
    """Positive definiteness is judged on the equilibrated matrix: a diagonal spanning 18 orders of
    magnitude is positive definite, a matrix singular or indefinite beyond rounding is not."""
    m = copy.deepcopy(BASE)
    for i, c in enumerate(m["contacts"]):
        c["compliance"] = {"force": 1e-9 if i % 2 else 1e9, "torque": 1e-9 if i % 2 else 1e9}
    dec = decompose(load_model(m))
    assert dec.dims["e"] == 2
    G = np.eye(6, 12).tolist()
    s = load_model({"matrices": {"G": G, "K": np.diag([1e-12, 1e6] * 6).tolist()}})
    assert not any("ill-conditioned" in w for w in s.warnings)  # a diagonal inverts exactly
    # A K given directly is kept as given: symmetrised as (K + K^T) / 2, which is exact for a symmetric K.
    np.testing.assert_array_equal(decompose(s).K, np.diag([1e-12, 1e6] * 6))
    K = np.eye(12)
    K[0, 1] = K[1, 0] = 1 - 1e-14  # nearly dependent rows: positive definite, but its inverse is inaccurate
    assert any(w.startswith("ill-conditioned: matrices.K") for w in load_model({"matrices": {"G": G, "K": K.tolist()}}).warnings)
    for K, what in ((np.diag([1.0] * 11 + [-1e-6]), "indefinite"), (np.diag([1.0] * 11 + [0.0]), "singular"),
                    (np.ones((12, 12)), "singular")):
        with pytest.raises(PhysicsError) as info:
            load_model({"matrices": {"G": G, "K": K.tolist()}})
        assert info.value.field == "matrices.K" and what in info.value.msg
    with pytest.raises(PhysicsError) as info:
        load_model(edited(structural_compliance=np.diag([0.01] * 11 + [-0.01]).tolist()))
    assert info.value.field == "structural_compliance" and "not positive definite" in info.value.msg


def test_the_batched_path_agrees_at_the_smallest_stiffness():
    from grasp_explorer.engine.batch import batch_matrices, decompose_batch

    s = load_model(_with_stiffness("bicchi_7_2_two_joint_hand", [100.0]))
    k = np.array([[100.0, 100.0], [1e-12, 1e-12], [1e-12, 1e6]])
    bd = decompose_batch(batch_matrices(s, stiffness=k))
    for b in range(3):
        one = decompose(load_model(_with_stiffness("bicchi_7_2_two_joint_hand", k[b].tolist())))
        assert (bd.h[b], bd.e[b], bd.p[b]) == (one.dims["h"], one.dims["e"], one.dims["p"])
        np.testing.assert_allclose(bd.t_p[b], one.t_p, atol=1e-9 * max(1.0, np.abs(one.t_p).max()))


def test_definiteness_is_judged_against_rounding():
    from grasp_explorer.engine.linalg import definiteness, equilibrated_cholesky

    assert definiteness(np.diag([1e-12, 1e6])).verdict == "positive definite"
    assert definiteness(np.array([[1.0, 1.0], [1.0, 1.0]])).verdict == "singular"
    assert definiteness(np.array([[1.0, 2.0], [2.0, 1.0]])).verdict == "indefinite"
    assert definiteness(np.diag([1.0, -1e-20])).verdict == "singular"  # negative by less than rounding
    assert equilibrated_cholesky(np.diag([1e-12, 1e12])) is not None
