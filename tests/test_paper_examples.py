"""The worked examples of Bicchi 1993 §7 (values as restated in shared/paper_examples.md).

Printed figures are rounded, often to one or two significant digits; each check
uses the precision the paper printed.  Subspaces are compared by principal
angles (any basis of the same span is right), never entry by entry.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from support import assert_in_span, assert_same_span
from grasp_explorer.engine import command, decompose, load_model

MODELS = Path(__file__).resolve().parents[1] / "models"
a = 50.0
EPS = np.finfo(float).eps
r2, r3 = math.sqrt(2), math.sqrt(3)

FILES = {
    "7.1": "bicchi_7_1_simple_gripper",
    "7.2": "bicchi_7_2_two_joint_hand",
    "7.3": "bicchi_7_3_three_joint_limb",
    "7.4": "bicchi_7_4_limb_and_chest",
}
DIMS = {"7.1": (6, 1, 5), "7.2": (6, 2, 4), "7.3": (6, 2, 4), "7.4": (6, 3, 3)}

# Particular solutions t_p = -G_K^R w as printed, with the absolute tolerance of their rounding.
# 7.3: the sign of the entry printed ±0.0001 is uncertain in the scan; it is compared in magnitude.
T_P = {
    "7.1": ([0, -0.0002, 0, 0, -0.4999, 0, 0, -0.4999, 0, 0, 0, 0], 5e-5),
    "7.2": ([0, -0.38, 0, 0, -0.31, 0.15, 0, -0.31, -0.15, 0, 0, 0], 5e-3),
    "7.3": ([0, -0.998, 0.0006, 0, -0.0016, 0.0001, 0, -0.0004, -0.0007, 0, 0, 0], 5e-5),
    "7.4": ([0, -0.998, 0.001, 0, -0.002, -0.001, 0, 0, 0, 0, 0, 0], 5e-4),
}

# Active-force bases as printed (columns); 7.4's scan is scrambled, these are the
# columns consistent with its printed y, t and Δq.
E_PRINTED = {
    "7.1": [[0, 2, 0, 0, -1, 0, 0, -1, 0, 0, 0, 0]],
    "7.2": [[0, -2, 0, 0, 1, 6, 0, 1, -6, 0, 0, 0], [0, 0, -2, 0, 2, 1, 0, -2, 1, 0, 0, 0]],
    "7.3": [[0, -2, 0, 0, 1, 0, 0, 1, 0, 0, 0, 0], [0, 0, 5, 0, -5, 1, 0, 5, -6, 0, 0, 0]],
    "7.4": [[0, -2, 0, 0, 1, 0, 0, 1, 0, 0, 0, 0], [0, 0, 1, 0, -1, 0, 0, 1, -1, 0, 0, 0],
            [0, 0, 0, 0, 0, 1, 0, 0, -1, 0, 0, 0]],
}

# Preload columns as printed.  The column with entries ±sqrt 2, -2a/sqrt 3, a, a
# that every P of §7 prints is garbled in the scan (it is not in ker G: G p has
# norm 2.9), so it is left out; every other printed column must lie in R(P).
_P_COMMON = [[-2, 0, 0, 1, 0, 0, 1, 0, 0, 0, -4 * a, 4 * a], [0, 0, 0, 0, 0, 0, 0, 0, 0, r3, 1, 1]]
P_PRINTED = {
    "7.1": _P_COMMON + [[0, 0, -2, 0, 2, 1, 0, -2, 1, 0, 0, 0], [0, 0, 0, 0, 0, 1, 0, 0, -1, 0, 0, 0]],
    "7.2": _P_COMMON + [[0, 4, 0, 0, -2, 1, 0, -2, -1, 0, 0, 0]],
    "7.3": _P_COMMON + [[0, 0, 1, 0, -1, -3, 0, 1, 2, 0, 0, 0]],
    "7.4": _P_COMMON,
}
P_GARBLED = [0, 0, 0, r2, 0, 0, -r2, 0, 0, -2 * a / r3, a, a]

# The internal-force basis A printed in §7 (columns).
A_PRINTED = np.array([
    [0, 0, 0, -2, 0, 0], [2, 2, 0, 0, 0, 0], [1, -1, 0, 0, 0, 0],
    [0, 0, 0, 1, 1, 0], [-2, 0, 0, 0, 0, 0], [-1, 0, 1, 0, 0, 0],
    [0, 0, 0, 1, -1, 0], [0, -2, 0, 0, 0, 0], [0, 1, -1, 0, 0, 0],
    [0, 0, 0, 0, 0, r3], [0, 0, 0, -4 * a, 2 * a / r3, 1], [0, 0, 0, 4 * a, 2 * a / r3, 1],
])

# Commanded y (in the printed E basis) and the responses: (values, absolute tolerance).
# 7.2 t: the paper's own sum uses its garbled t_p entry 0.1 instead of 0.15, so
# its printed ±1.7 is the exact ±1.646 off by 0.054; the tolerance there is 0.06.
COMMANDS = {
    "7.1": dict(y=[0.01], t=([0, 0.02, 0, 0, -0.51, 0, 0, -0.51, 0, 0, 0, 0], 5e-3),
                dq=([-0.02], 5e-4), du=([0, 0.5e-3, 0, 0, 0, 0], 5e-5)),
    "7.2": dict(y=[-0.3, 0], t=([0, 0.22, 0, 0, -0.61, -1.7, 0, -0.61, 1.7, 0, 0, 0], 6e-2),
                dq=([1.95, -1.95], 5e-3), du=([0, -0.03, 0, 0, 0, 0], 5e-3)),
    "7.3": dict(y=[-0.6, 0], t=([0, 0.20, 0, 0, -0.6, 0, 0, -0.6, 0, 0, 0, 0], 5e-2),
                dq=([0, -0.6, -0.6], 5e-2), du=([0, -0.24, 0, 0, 0, 0], 5e-3)),
    "7.4": dict(y=[-3, 2, -3], t=([0, 5, 2, 0, -5, -3, 0, -1, 1, 0, 0, 0], 5e-2),
                dq=([-3, -1.5, -0.5], 5e-2), du=([0, -1.4, -0.1, -0.01, 0, 0], 5e-3)),
}


@pytest.fixture(scope="module", params=list(FILES))
def case(request):
    system = load_model(MODELS / f"{FILES[request.param]}.json")
    return request.param, system, decompose(system)


def test_dimensions(case):
    sec, system, dec = case
    h, e, p = DIMS[sec]
    assert dec.dims == {"t": 12, "q": len(system.joint_names), "h": h, "e": e, "p": p}
    assert dec.properties == {"defective": True, "indeterminate": False, "redundant": False,
                              "graspable": True, "hyperstatic": True}


def test_internal_forces_match_printed_A(case):
    _, _, dec = case
    assert_same_span(dec.A, A_PRINTED)


def test_particular_solution(case):
    sec, system, dec = case
    want, tol = T_P[sec]
    got = dec.t_p.copy()
    if sec == "7.3":
        got[5] = abs(got[5])
    np.testing.assert_allclose(got, want, atol=tol)
    np.testing.assert_allclose(system.G @ dec.t_p, -system.wrench, atol=1e-9)


def test_active_forces_span_printed_E(case):
    sec, _, dec = case
    assert_same_span(dec.E, np.array(E_PRINTED[sec], float).T)


def test_preload_forces_contain_printed_P(case):
    sec, system, dec = case
    printed = np.array(P_PRINTED[sec], float).T
    # The printed columns are genuine preloads ...
    assert np.abs(system.G @ printed).max() < 1e-9 and np.abs(system.J.T @ printed).max() < 1e-9
    # ... and lie in R(P), whose dimension is the paper's.
    assert_in_span(printed, dec.P)
    # The garbled printed column is not a preload at all (so it is right to leave it out).
    assert np.linalg.norm(system.G @ np.array(P_GARBLED)) > 1.0


def test_commanded_response(case):
    sec, system, dec = case
    spec = COMMANDS[sec]
    active = np.array(E_PRINTED[sec], float).T @ np.array(spec["y"], float)
    y = dec.E.T @ active  # the same active force in our (orthonormal) basis
    np.testing.assert_allclose(dec.E @ y, active, atol=1e-10)
    resp = command(system, dec, y)
    for key in ("t", "dq", "du"):
        want, tol = spec[key]
        np.testing.assert_allclose(getattr(resp, key), want, atol=tol, err_msg=f"§{sec} {key}")
    # The joint set-point change realises exactly the chosen active force (eq. 14 with Δt = E y).
    np.testing.assert_allclose(system.K @ (system.J @ resp.dq - system.G.T @ resp.du), active, atol=1e-9)


def test_7_3_object_rotation_is_about_a_thousandth():
    """7.3 prints Δu's rotation about x as ±0.001 (its sign is uncertain in the scan)."""
    system = load_model(MODELS / f"{FILES['7.3']}.json")
    dec = decompose(system)
    y = dec.E.T @ (np.array(E_PRINTED["7.3"], float).T @ [-0.6, 0])
    assert abs(abs(command(system, dec, y).du[3]) - 0.001) < 5e-4


def test_7_1_servo_absorbs_the_set_point_change():
    """§7.1: Δq = -0.02 rad but the joint actually turns Δq - C_q J^T E y ≈ -1.5e-5 rad."""
    system = load_model(MODELS / f"{FILES['7.1']}.json")
    dec = decompose(system)
    y = dec.E.T @ (0.01 * np.array(E_PRINTED["7.1"][0], float))
    resp = command(system, dec, y)
    assert resp.dq_actual[0] == pytest.approx(-1.5e-5, abs=5e-7)


def test_jacobians_as_printed():
    s71 = load_model(MODELS / f"{FILES['7.1']}.json")
    want = np.zeros(12)
    want[1] = -2 * a
    # J's entries are lever arms (mm) from a few products: equal to 1e-9 of their scale, the printed integers.
    np.testing.assert_allclose(s71.J[:, 0], want, rtol=0, atol=1e-9 * np.abs(want).max())
    s73 = load_model(MODELS / f"{FILES['7.3']}.json")
    J73 = np.zeros((12, 3))
    J73[1] = [-100, 0, 0]
    J73[4] = [-150, 0, 0]
    J73[5] = [100, 100, 0]
    J73[7] = [-50, 100, 100]
    J73[8] = [100, 100, -50]
    np.testing.assert_allclose(s73.J, J73, rtol=0, atol=1e-9 * np.abs(J73).max())
    s72 = load_model(MODELS / f"{FILES['7.2']}.json")
    J72 = np.zeros((12, 2))
    J72[4, 1], J72[5, 1], J72[7, 0], J72[8, 0] = 50, 100, -50, 100
    np.testing.assert_allclose(s72.J, J72, rtol=0, atol=1e-9 * np.abs(J72).max())


def test_stiffness_matrices_as_printed():
    K71 = load_model(MODELS / f"{FILES['7.1']}.json").K
    want = np.diag([20.0] * 9 + [100.0] * 3)
    want[1, 1] = 1 / (0.05 + 0.04 * a**2)
    # K = (C_s + J C_q J^T)^-1 is computed by a factorisation: accurate to eps cond(C) relative to ||K||.
    np.testing.assert_allclose(K71, want, rtol=0, atol=100 * EPS * np.linalg.cond(want) * np.abs(want).max())
    K72 = load_model(MODELS / f"{FILES['7.2']}.json").K
    np.testing.assert_allclose(K72[4:6, 4:6], [[16, -8], [-8, 4]], atol=0.05)
    np.testing.assert_allclose(K72[7:9, 7:9], [[16, 8], [8, 4]], atol=0.05)
    K73 = load_model(MODELS / f"{FILES['7.3']}.json").K
    idx = [1, 4, 5, 7, 8]
    printed = np.array([
        [14, -8.8, 1.9, -0.63, -1.3],
        [-8.8, 6.8, 2.8, -0.94, -1.9],
        [1.9, 2.8, 12, -4.1, -8.2],
        [-0.63, -0.94, -4.1, 1.4, 2.7],
        [-1.3, -1.9, -8.2, 2.7, 5.5],
    ])
    np.testing.assert_allclose(K73[np.ix_(idx, idx)], printed, rtol=0.05, atol=0.02)
