"""The paper's basis (``paper_basis`` in a model): validation, the span check by principal angles,
coordinate conversions, the §7 printed commands reproduced through it, the lessons' numbers, the
explorer session's API and the REST API's ``basis``."""

from __future__ import annotations

import copy
import json
import re

import httpx
import numpy as np
import pytest
from scipy.linalg import subspace_angles

from grasp_explorer.engine import ModelError, command, decompose, load_model
from grasp_explorer.engine.paper_basis import (MAX_TOLERANCE, check_paper_basis, check_printed_basis, coordinate_units,
                                               from_paper, paper_basis_usable, printed_columns_problem, to_paper)
from grasp_explorer.engine.random_systems import random_model
from grasp_explorer.frontend.inputs import InputError
from grasp_explorer.frontend.session import Session
from grasp_explorer.presets import preset_ids, preset_path

# The printed §7 commands and responses (shared/paper_examples.md), with their rounding's tolerance;
# 7.2's t: the paper's sum uses a misprinted t_p entry, so its ±1.7 is the exact ±1.646 (tolerance 0.06).
PRINTED = {
    "bicchi_7_1_simple_gripper": dict(
        E=[[0, 2, 0, 0, -1, 0, 0, -1, 0, 0, 0, 0]], y=[0.01],
        t=([0, 0.02, 0, 0, -0.51, 0, 0, -0.51, 0, 0, 0, 0], 5e-3), dq=([-0.02], 5e-4),
        du=([0, 0.5e-3, 0, 0, 0, 0], 5e-5)),
    "bicchi_7_2_two_joint_hand": dict(
        E=[[0, -2, 0, 0, 1, 6, 0, 1, -6, 0, 0, 0], [0, 0, -2, 0, 2, 1, 0, -2, 1, 0, 0, 0]], y=[-0.3, 0],
        t=([0, 0.22, 0, 0, -0.61, -1.7, 0, -0.61, 1.7, 0, 0, 0], 6e-2), dq=([1.95, -1.95], 5e-3),
        du=([0, -0.03, 0, 0, 0, 0], 5e-3)),
    "bicchi_7_3_three_joint_limb": dict(
        E=[[0, -2, 0, 0, 1, 0, 0, 1, 0, 0, 0, 0], [0, 0, 5, 0, -5, 1, 0, 5, -6, 0, 0, 0]], y=[-0.6, 0],
        t=([0, 0.20, 0, 0, -0.6, 0, 0, -0.6, 0, 0, 0, 0], 5e-2), dq=([0, -0.6, -0.6], 5e-2),
        du=([0, -0.24, 0, 0, 0, 0], 5e-3)),
    "bicchi_7_4_limb_and_chest": dict(
        E=[[0, -2, 0, 0, 1, 0, 0, 1, 0, 0, 0, 0], [0, 0, 1, 0, -1, 0, 0, 1, -1, 0, 0, 0],
           [0, 0, 0, 0, 0, 1, 0, 0, -1, 0, 0, 0]], y=[-3, 2, -3],
        t=([0, 5, 2, 0, -5, -3, 0, -1, 1, 0, 0, 0], 5e-2), dq=([-3, -1.5, -0.5], 5e-2),
        du=([0, -1.4, -0.1, -0.01, 0, 0], 5e-3)),
}
PRATTICHIZZO = [f"prattichizzo_1996_case_{k}" for k in (1, 2, 3, 4)]
EPS = np.finfo(float).eps


def conversion_rounding(dec, scale: float, which: str = "E") -> float:
    """The rounding of a round trip through the printed basis (its matrix ``R``, paper -> engine, and
    ``R^-1``) of coordinates of size ``scale``: a few eps times cond(R) times the scale."""
    R = np.asarray(getattr(dec.paper_basis, which).from_paper)
    return 100 * EPS * float(np.linalg.cond(R)) * scale


def raw(pid: str) -> dict:
    return json.loads(preset_path(pid).read_text())


def problem_locs(exc: ModelError) -> list[tuple]:
    return [tuple(e["loc"]) for e in exc.errors]


# ------------------------------------------------------------------ validation
@pytest.mark.parametrize("columns, message", [
    ([[0, 1, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0], [0, 2, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0]], "not independent"),
    ([[0] * 12], "is zero"),
    ([], "at least 1"),
    ([[1, 0], [0, 1], [1, 1]], "cannot be independent"),
    ([[0, 1, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0], [0, 1]], "rows of different lengths"),
    ([[0, 1e-150, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0], [0, 1e-150 * (1 + 1e-12), 0, 0, 0, 0, 0, 0, 0, 0, 0, 0]],
     "not independent"),
])
def test_malformed_paper_basis_is_a_model_error_naming_paper_basis_E(columns, message):
    m = raw("bicchi_7_2_two_joint_hand")
    m["paper_basis"]["E"] = columns
    with pytest.raises(ModelError) as err:
        load_model(m)
    assert problem_locs(err.value)[0][:2] == ("paper_basis", "E"), err.value.errors
    assert message in str(err.value)


def test_non_finite_and_missing_entries_name_the_field():
    m = raw("bicchi_7_2_two_joint_hand")
    m["paper_basis"]["E"][0][3] = float("nan")
    with pytest.raises(ModelError) as err:
        load_model(m)
    assert problem_locs(err.value)[0] == ("paper_basis", "E", 0, 3)
    m = raw("bicchi_7_2_two_joint_hand")
    m["paper_basis"]["P"] = [[0] * 12]
    with pytest.raises(ModelError) as err:
        load_model(m)
    assert problem_locs(err.value)[0][:2] == ("paper_basis", "P")
    m = raw("bicchi_7_2_two_joint_hand")
    del m["paper_basis"]["E"]
    with pytest.raises(ModelError) as err:
        load_model(m)
    assert problem_locs(err.value)[0] == ("paper_basis", "E")
    m = raw("bicchi_7_2_two_joint_hand")
    m["paper_basis"]["precision"] = 1.0
    with pytest.raises(ModelError) as err:
        load_model(m)
    assert problem_locs(err.value)[0] == ("paper_basis", "precision")


def test_printed_columns_rank_is_scale_aware():
    """Units do not decide independence: columns of very different sizes are a basis."""
    assert printed_columns_problem([[1e-8, 0, 0], [0, 1e8, 1e8]]) is None
    assert printed_columns_problem([[1e-8, 0, 0], [2e-8 * (1 + 1e-13), 0, 0]]) is not None


# --------------------------------------------------------- the span check
def test_presets_that_print_E_have_a_usable_paper_basis():
    for pid in list(PRINTED) + PRATTICHIZZO:
        dec = decompose(load_model(preset_path(pid)))
        assert paper_basis_usable(dec, "E"), (pid, dec.paper_basis.E.problem)
        assert not paper_basis_usable(dec, "P") and dec.paper_basis.P is None  # none printed
        # The printed columns span E exactly: the angle is rounding, that of the unit columns and of E
        # (computed from ker G and H = A^T K^-1 A, eq. 25), far below the check's 1e-8 (x cond) tolerance.
        A = dec.A
        rounding = (np.linalg.cond(dec.G) + np.linalg.cond(A.T @ dec.system.compliance @ A)) * EPS
        unit = dec.paper_basis.E.columns / np.linalg.norm(dec.paper_basis.E.columns, axis=0)
        assert dec.paper_basis.E.angle < 100 * rounding * np.linalg.cond(unit)
        assert not any("paper_basis" in w for w in dec.warnings)
    for pid in set(preset_ids()) - set(PRINTED) - set(PRATTICHIZZO):
        dec = decompose(load_model(preset_path(pid)))
        assert dec.paper_basis is None and "paper_basis" not in dec.to_dict()


def test_a_stiffness_edit_makes_the_paper_basis_unusable_never_wrong():
    m = raw("bicchi_7_2_two_joint_hand")
    m["contacts"][0]["compliance"]["force"] = 0.5  # E depends on C_s: the printed columns no longer span it
    dec = decompose(load_model(m))
    pb = dec.paper_basis.E
    assert not pb.usable and pb.from_paper is None and pb.to_paper is None
    assert pb.angle > pb.tolerance
    want = float(np.max(subspace_angles(np.array(PRINTED["bicchi_7_2_two_joint_hand"]["E"], float).T, dec.E)))
    assert pb.angle == pytest.approx(want, rel=1e-9)
    assert any(w.startswith("unusable: paper_basis.E does not span the engine's E") for w in dec.warnings)
    with pytest.raises(ModelError) as err:
        from_paper(dec, "E", [-0.3, 0])
    assert problem_locs(err.value) == [("basis",)] and "unusable" in str(err.value)
    with pytest.raises(ModelError):
        to_paper(dec, "E", dec.E.T @ np.ones(12))
    # The joints' stiffness does not enter E (Bicchi eq. 25 solved with C_s): still usable.
    m = raw("bicchi_7_2_two_joint_hand")
    m["joints"][0]["stiffness"] = 1000.0
    assert paper_basis_usable(decompose(load_model(m)), "E")


def test_an_edit_of_the_contacts_or_joints_is_reported_not_refused():
    m = raw("bicchi_7_2_two_joint_hand")
    m["contacts"][2]["model"] = "hard_finger"  # t = 11 now: the printed 12 entries do not fit
    dec = decompose(load_model(m))
    assert not dec.paper_basis.E.usable and "t = 11" in dec.paper_basis.E.problem
    m = raw("bicchi_7_2_two_joint_hand")
    m["joints"].pop(1)
    m["contacts"][1]["link"] = "palm"  # one joint: dim E = 1, two printed columns
    dec = decompose(load_model(m))
    assert not dec.paper_basis.E.usable and "dim E = 1" in dec.paper_basis.E.problem


def test_span_check_by_principal_angles_with_the_precision():
    rng = np.random.default_rng(3)
    dec = decompose(load_model(preset_path("bicchi_7_4_limb_and_chest")))
    E = dec.E
    printed = E @ rng.normal(size=(3, 3))
    outside = np.linalg.svd(E, full_matrices=True)[0][:, 3]  # orthogonal to R(E)
    for eps, precision, usable in [(0.0, 1e-8, True), (1e-11, 1e-8, True), (1e-5, 1e-8, False),
                                   (1e-5, 1e-3, True), (1e-2, 1e-3, False)]:
        cols = printed.copy()
        cols[:, 0] += eps * np.linalg.norm(cols[:, 0]) * outside
        got = check_printed_basis(E, cols.T.tolist(), "E", precision)
        assert got.usable is usable, (eps, precision, got.angle, got.tolerance)
        # The angle agrees with scipy's to its rounding: eps times the condition of the unit columns
        # (an angle of 0 comes out as rounding noise of that size, whatever the BLAS build).
        unit = cols / np.linalg.norm(cols, axis=0)
        noise = 100 * np.finfo(float).eps * np.linalg.cond(unit)
        assert got.angle == pytest.approx(float(np.max(subspace_angles(cols, E))), rel=1e-6, abs=noise)
    # A basis printed to two decimals is usable with a matching precision only.
    rounded = np.round(E @ np.array([[1.0, 0.3, 0.2], [0.1, 1.0, -0.4], [0.7, 0.5, 1.0]]), 2)
    assert not check_printed_basis(E, rounded.T.tolist(), "E").usable
    assert check_printed_basis(E, rounded.T.tolist(), "E", 5e-2).usable


def test_an_ill_conditioned_basis_with_a_coarse_precision_is_unusable():
    """The tolerance (precision x condition) is bounded: a principal angle is at most pi/2, so with
    precision 0.1 and condition ~100 a printed basis of the wrong span must not count as spanning."""
    E = np.eye(4)[:, :2]  # the engine's E: span(e1, e2)
    cols = [[0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 1.0, 0.02]]  # span(e3, e4), condition ~100
    unit = np.array(cols).T / np.linalg.norm(cols, axis=1)
    assert 50 < np.linalg.cond(unit) < 200
    got = check_printed_basis(E, cols, "E", 0.1)
    assert not got.usable and got.from_paper is None
    assert got.tolerance >= MAX_TOLERANCE and "too ill-conditioned for its precision" in got.problem, got.problem


# ------------------------------------------------------------ conversions
@pytest.mark.parametrize("seed", range(12))
def test_conversions_round_trip_on_random_systems(seed):
    rng = np.random.default_rng(seed)
    model = random_model(seed, n_contacts=3 + seed % 3, n_joints=4 + seed % 4)
    dec0 = decompose(load_model(model))
    for which in ("E", "P"):
        basis = getattr(dec0, which)
        if basis.shape[1] == 0:
            continue
        k = basis.shape[1]
        R = rng.normal(size=(k, k)) * np.exp(rng.uniform(-3, 3, size=k))  # random, invertible, badly scaled
        R += 0.5 * np.diag(np.sign(np.diag(R)) * np.abs(R).sum(axis=1))  # keep it well away from singular
        m = copy.deepcopy(model)
        m["paper_basis"] = {"E": (dec0.E @ np.eye(dec0.E.shape[1])).T.tolist()}
        m["paper_basis"][which] = (basis @ R).T.tolist()
        dec = decompose(load_model(m))
        assert paper_basis_usable(dec, which), getattr(dec.paper_basis, which).problem
        coords_paper = rng.normal(size=k)
        coords = from_paper(dec, which, coords_paper)
        np.testing.assert_allclose(basis @ coords, (basis @ R) @ coords_paper, atol=1e-9 * np.abs(R).max())
        np.testing.assert_allclose(to_paper(dec, which, coords), coords_paper, rtol=1e-8, atol=1e-10)
        eng = rng.normal(size=k)
        np.testing.assert_allclose(from_paper(dec, which, to_paper(dec, which, eng)), eng, rtol=1e-8, atol=1e-10)
        with pytest.raises(ModelError) as err:
            from_paper(dec, which, np.zeros(k + 1))
        assert problem_locs(err.value) == [({"E": "y", "P": "z"}[which],)]


def test_coordinate_units():
    dec = decompose(load_model(preset_path("bicchi_7_4_limb_and_chest")))
    assert coordinate_units(dec, "E") == ["N", "N", "N"]  # anchored to c1.fy, c2.fz, c1.fz
    assert coordinate_units(dec, "P") == ["N·mm"] * 3  # anchored to the torsions mn
    assert coordinate_units(dec, "E", paper=True) == ["N", "N", "N"]
    # A printed column acting on torques only has its coordinate in force·length: Kerr and Roth's
    # torsion pair (mn1 = mn2), the preload of §7.5.
    m = raw("kerr_roth_7_5")
    m["units"] = {"length": "m", "force": "kN"}
    m["paper_basis"] = {"E": [[0, 0, 1, 0, 0, -1, 0, 0]], "P": [[0, 0, 0, 0, 0, 0, 1, 1]]}
    dec = decompose(load_model(m))
    assert dec.paper_basis.P.usable, dec.paper_basis.P.problem
    assert coordinate_units(dec, "E", paper=True) == ["kN"] and coordinate_units(dec, "P", paper=True) == ["kN·m"]
    assert coordinate_units(dec, "E") == ["kN"] and coordinate_units(dec, "P") == ["kN·m"]
    assert dec.paper_basis.P.units == ["kN·m"]
    np.testing.assert_allclose(to_paper(dec, "P", from_paper(dec, "P", [2.5])), [2.5])
    check_paper_basis(dec, "P")


# --------------------------------------------- the printed §7 rows, through the paper basis
@pytest.mark.parametrize("pid", list(PRINTED))
def test_printed_rows_reproduced_through_the_paper_basis(pid):
    spec = PRINTED[pid]
    m = raw(pid)
    assert m["paper_basis"]["E"] == spec["E"]  # the preset carries the basis as printed
    system = load_model(m)
    dec = decompose(system)
    y = from_paper(dec, "E", spec["y"])
    resp = command(system, dec, y)
    for key in ("t", "dq", "du"):
        want, tol = spec[key]
        np.testing.assert_allclose(getattr(resp, key), want, atol=tol, err_msg=f"{pid} {key}")
    y_scale = np.abs(spec["y"]).max()
    np.testing.assert_allclose(resp.in_paper_basis.y, spec["y"], rtol=0, atol=conversion_rounding(dec, y_scale))
    # E y = E_paper y_paper: mathematically equal, to 1e-9 of the size of the printed sum.
    M = np.array(spec["E"], float).T
    np.testing.assert_allclose(dec.E @ y, M @ spec["y"], rtol=0, atol=1e-9 * (np.abs(M) @ np.abs(spec["y"])).max())


def _numbers(text: str) -> list[float]:
    return [float(x) for x in re.findall(r"-?\d+(?:\.\d+)?", text.replace("−", "-"))]


@pytest.mark.parametrize("pid", list(PRINTED))
def test_lessons_state_the_printed_command_and_it_holds(pid):
    """Each §7 lesson names the paper's y in its basis and the t and Δq it gives: those numbers hold."""
    lesson = raw(pid)["lesson"]
    assert "*Basis: paper*" in lesson
    y_text = re.search(r"y = (\([^)]*\)|[−\-\d.]+) in its basis", lesson)
    assert y_text, lesson
    y = _numbers(y_text.group(1))
    assert y == PRINTED[pid]["y"]
    system = load_model(preset_path(pid))
    dec = decompose(system)
    resp = command(system, dec, from_paper(dec, "E", y))
    # The lesson's numbers are the printed ones: they hold to the printed rounding.
    t_text = re.search(r"t = \(([^)]*)\)", lesson).group(1)
    np.testing.assert_allclose(resp.t, _numbers(t_text), atol=PRINTED[pid]["t"][1])
    dq_text = re.search(r"Δq = (\([^)]*\)|[−\-\d.]+)", lesson).group(1)
    np.testing.assert_allclose(resp.dq, _numbers(dq_text), atol=PRINTED[pid]["dq"][1])


def test_7_2_lesson_optimum_in_the_paper_basis():
    """§7.2's lesson: the paper's y leaves c2 and c3 just outside their cones; the optimum is about (−0.19, 0)."""
    from grasp_explorer.engine.optimize import optimize

    pid = "bicchi_7_2_two_joint_hand"
    assert "about (−0.19, 0) in the paper's basis" in raw(pid)["lesson"]
    s = Session.from_preset(pid)
    s.set_y_in("paper", [-0.3, 0])
    assert [r.inside for r in s.contact_rows()] == [True, False, False]
    result = optimize(s.system, s.decomposition)
    assert result.feasible
    np.testing.assert_allclose(to_paper(s.decomposition, "E", result.y), [-0.19, 0], atol=5e-3)


def test_prattichizzo_lessons_sign_of_the_squeeze():
    """Cases 1 and 2: y1 > 0 squeezes in both bases.  The engine's E is anchored to c1.fx, the first
    in the model's order of the two tied components (|E[c1.fx]| = |E[c2.fx]|), whatever the rounding."""
    for pid in PRATTICHIZZO[:2]:
        assert "paper's" in raw(pid)["lesson"]
        system = load_model(preset_path(pid))
        dec = decompose(system)
        normals = lambda t: np.array([t[0], -t[2]])  # c1 at (-1, 0) pushes along +x, c2 along -x
        base = normals(command(system, dec, [0.0]).t)
        assert dec.E_anchors == ["c1.fx"]
        assert "anchored to c1.fx" in raw(pid)["lesson"] and "y1 > 0" in raw(pid)["lesson"]
        assert np.all(normals(command(system, dec, [1.0]).t) > base)
        assert np.all(normals(command(system, dec, from_paper(dec, "E", [1.0])).t) > base)


# ------------------------------------------------------- the explorer session's API
def test_session_reads_and_sets_y_in_either_basis():
    s = Session.from_preset("bicchi_7_2_two_joint_hand")
    assert s.paper_basis_usable and not s.paper_basis_usable_for("z")
    s.set_y_in("paper", [-0.3, 0])
    np.testing.assert_allclose(s.y_in("paper"), [-0.3, 0], rtol=0, atol=conversion_rounding(s.decomposition, 0.3))
    t = s.response().t
    np.testing.assert_allclose(t[[1, 4, 5, 7, 8]], [0.22, -0.61, -1.646, -0.61, 1.646], atol=6e-3)
    y = s.y_in("engine")
    s.set_y_in("engine", y)
    np.testing.assert_array_equal(s.response().t, t)  # y_in("engine") is a copy of y: the same command
    with pytest.raises(InputError, match="basis: z cannot be given in the paper's basis"):
        s.set_z_in("paper", [0, 0, 0, 0])
    with pytest.raises(InputError, match="y: needs 2 finite numbers"):
        s.set_y_in("paper", [1.0])
    with pytest.raises(InputError, match="y: needs 2"):
        s.set_y_in("paper", [float("nan"), 0])
    with pytest.raises(InputError, match="basis: must be"):
        s.y_in("printed")
    # The pure conversions (for a link's ?basis=paper): the session is not changed.
    before = s.y.copy()
    np.testing.assert_array_equal(s.to_engine("y", "paper", [-0.3, 0]), s.y)  # what set_y_in("paper") computed
    np.testing.assert_allclose(s.from_engine("y", "paper", s.y), [-0.3, 0], rtol=0,
                               atol=conversion_rounding(s.decomposition, 0.3))
    np.testing.assert_array_equal(s.to_engine("z", "engine", [1, 2, 3, 4]), [1, 2, 3, 4])
    np.testing.assert_array_equal(s.y, before)
    with pytest.raises(ValueError, match="kind: must be"):
        s.to_engine("w", "engine", [0])
    s.load_preset("two_arm_hug")
    assert not s.paper_basis_usable
    with pytest.raises(InputError, match="prints no basis for E"):
        s.y_in("paper")
    np.testing.assert_array_equal(s.z_in("engine"), s.z)


# ------------------------------------------------------------------ REST
@pytest.fixture(scope="module")
def client(app_server):
    with httpx.Client(base_url=app_server[1].url, timeout=60) as c:
        yield c


def test_rest_command_in_the_paper_basis(client):
    spec = PRINTED["bicchi_7_2_two_joint_hand"]
    r = client.post("/api/command", json={"preset": "bicchi_7_2_two_joint_hand", "y": spec["y"], "basis": "paper"})
    assert r.status_code == 200, r.text
    doc = r.json()
    np.testing.assert_allclose(doc["t"], spec["t"][0], atol=spec["t"][1])
    np.testing.assert_allclose(doc["dq"], spec["dq"][0], atol=spec["dq"][1])
    dec = decompose(load_model(preset_path("bicchi_7_2_two_joint_hand")))
    np.testing.assert_allclose(doc["in_paper_basis"]["y"], spec["y"], rtol=0,
                               atol=conversion_rounding(dec, np.abs(spec["y"]).max()))
    assert doc["in_paper_basis"]["z"] is None
    # The same command in the engine's basis gives the same forces.
    r2 = client.post("/api/command", json={"preset": "bicchi_7_2_two_joint_hand", "y": doc["y"]})
    np.testing.assert_allclose(r2.json()["t"], doc["t"], rtol=0, atol=1e-9 * np.abs(doc["t"]).max())
    # The simulation's set-point step is the same Δq.
    r3 = client.post("/api/simulate", json={"preset": "bicchi_7_2_two_joint_hand", "y": spec["y"], "basis": "paper",
                                            "samples": 2, "horizon": 1})
    assert r3.status_code == 200, r3.text
    r4 = client.post("/api/simulate", json={"preset": "bicchi_7_2_two_joint_hand", "y": doc["y"], "samples": 2,
                                            "horizon": 1})
    np.testing.assert_allclose(r3.json()["dq"], r4.json()["dq"], rtol=0, atol=1e-9 * np.abs(r4.json()["dq"]).max())


@pytest.mark.parametrize("body, loc, text", [
    ({"preset": "two_arm_hug", "y": [0] * 8, "basis": "paper"}, ["body", "basis"], "no paper basis for E"),
    ({"preset": "bicchi_7_2_two_joint_hand", "y": [0, 0], "z": [0] * 4, "basis": "paper"}, ["body", "basis"],
     "no paper basis for P"),
    ({"preset": "bicchi_7_2_two_joint_hand", "y": [0], "basis": "paper"}, ["body", "y"], "2 entries"),
    ({"preset": "bicchi_7_2_two_joint_hand", "y": [0, 0], "basis": "printed"}, ["body", "basis"], "'paper'"),
])
def test_rest_basis_errors_are_422_naming_the_field(client, body, loc, text):
    r = client.post("/api/command", json=body)
    assert r.status_code == 422, r.text
    problem = r.json()["detail"][0]
    assert problem["loc"] == loc and text in problem["msg"], problem


def test_rest_unusable_paper_basis_is_a_422_and_a_warning(client):
    m = raw("bicchi_7_2_two_joint_hand")
    m["contacts"][0]["compliance"]["force"] = 0.5
    r = client.post("/api/command", json={"model": m, "y": [-0.3, 0], "basis": "paper"})
    assert r.status_code == 422 and r.json()["detail"][0]["loc"] == ["body", "basis"]
    assert "unusable" in r.json()["detail"][0]["msg"]
    r = client.post("/api/decompose", json={"model": m})
    doc = r.json()
    assert doc["paper_basis"]["E"]["usable"] is False and doc["paper_basis"]["E"]["from_paper"] is None
    assert any(w.startswith("unusable: paper_basis.E") for w in doc["warnings"])
    m["paper_basis"]["E"] = [[0] * 12]
    r = client.post("/api/decompose", json={"model": m})
    assert r.status_code == 422 and r.json()["detail"][0]["loc"][:4] == ["body", "model", "paper_basis", "E"]


def test_rest_decomposition_carries_the_paper_basis(client):
    doc = client.post("/api/decompose", json={"preset": "bicchi_7_4_limb_and_chest"}).json()
    pb = doc["paper_basis"]
    assert list(doc)[list(doc).index("warnings") + 1] == "paper_basis"
    cols = np.array(pb["E"]["columns"])  # t x e, basis vectors as columns (like E)
    np.testing.assert_array_equal(cols, np.array(PRINTED["bicchi_7_4_limb_and_chest"]["E"]).T)
    E = np.array(doc["E"])
    R = np.array(pb["E"]["from_paper"])
    np.testing.assert_allclose(E @ R, cols, rtol=0, atol=1e-9 * np.abs(cols).max())  # E R = E_paper: equal spans
    # to_paper = R^-1, to the rounding of an inverse: eps cond(R).
    np.testing.assert_allclose(R @ np.array(pb["E"]["to_paper"]), np.eye(3), atol=100 * EPS * np.linalg.cond(R))
    assert pb["E"]["units"] == ["N", "N", "N"] and pb["P"] is None
    assert "paper_basis" not in client.post("/api/decompose", json={"preset": "two_arm_hug"}).json()


# ------------------------------------------------------------------ CLI
def test_cli_command_in_the_paper_basis():
    from support import run_cli

    out = run_cli("command", "bicchi_7_2_two_joint_hand", "--y=-0.3,0", "--basis", "paper", "--json")
    assert out.returncode == 0, out.stderr
    doc = json.loads(out.stdout)
    spec = PRINTED["bicchi_7_2_two_joint_hand"]
    np.testing.assert_allclose(doc["t"], spec["t"][0], atol=spec["t"][1])
    dec = decompose(load_model(preset_path("bicchi_7_2_two_joint_hand")))
    np.testing.assert_allclose(doc["in_paper_basis"]["y"], spec["y"], rtol=0,
                               atol=conversion_rounding(dec, np.abs(spec["y"]).max()))
    out = run_cli("command", "two_arm_hug", "--y=0", "--basis", "paper")
    assert out.returncode == 2 and "error: basis: the model gives no paper basis for E" in out.stderr
