"""Proposition 2: a change of units or of base frame transforms the results accordingly.

Under ``t' = T_t t``, ``w' = T_w w`` (and ``K' = T_t K T_t^T``, ``G' = T_w G T_t^-1``,
``J' = T_t^-T J``) the particular solution becomes ``T_t t_p`` and the
subspaces ``T_t R(E)``, ``T_t R(P)``.
"""

from __future__ import annotations

import copy

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from support import assert_same_span
from grasp_explorer.engine import command, decompose, load_model
from grasp_explorer.engine.random_systems import random_model


def _model(seed):
    rng = np.random.default_rng(seed)
    return random_model(seed, int(rng.integers(2, 7)), int(rng.integers(1, 9)), n_fixed_links=1,
                        redundant=seed % 4 == 0)


def change_length_unit(model: dict, lam: float) -> dict:
    """Express a model in a length unit ``1/lam`` times the old one (mm -> m: lam = 1e-3)."""
    m = copy.deepcopy(model)
    for c in m["contacts"]:
        c["position"] = [lam * x for x in c["position"]]
        c["compliance"]["force"] *= lam  # length / force
        c["compliance"]["torque"] /= lam  # rad / (force * length)
    for j in m["joints"]:
        j["origin"] = [lam * x for x in j["origin"]]
        j["stiffness"] *= lam if j["type"] == "revolute" else 1 / lam  # force*length/rad or force/length
    w = m["load"]["wrench"]
    m["load"]["wrench"] = w[:3] + [lam * x for x in w[3:]]
    return m


def change_force_unit(model: dict, mu: float) -> dict:
    """Express a model in a force unit ``1/mu`` times the old one (N -> kN: mu = 1e-3)."""
    m = copy.deepcopy(model)
    for c in m["contacts"]:
        c["compliance"]["force"] /= mu
        c["compliance"]["torque"] /= mu
    for j in m["joints"]:
        j["stiffness"] *= mu
    m["load"]["wrench"] = [mu * x for x in m["load"]["wrench"]]
    return m


def rotate_base(model: dict, R: np.ndarray, shift: np.ndarray | None = None) -> dict:
    """The same system seen from a base frame rotated by ``R^T`` (vectors map as ``v -> R v``)."""
    m = copy.deepcopy(model)
    for c in m["contacts"]:
        c["position"] = (R @ c["position"]).tolist()
        c["normal"] = (R @ c["normal"]).tolist()
    for j in m["joints"]:
        j["origin"] = (R @ j["origin"]).tolist()
        j["axis"] = (R @ j["axis"]).tolist()
    w = np.array(m["load"]["wrench"])
    m["load"]["wrench"] = np.concatenate([R @ w[:3], R @ w[3:]]).tolist()
    return m


def force_transform(system, force_scale, torque_map) -> np.ndarray:
    """``T_t``: how each component of ``t`` transforms (per contact and kind)."""
    t = len(system.layout)
    T = np.zeros((t, t))
    i = 0
    while i < t:
        entry = system.layout[i]
        if entry["component"] in ("fx", "mx"):
            block = force_scale(entry["kind"]) * torque_map(entry["kind"])
            T[i:i + 3, i:i + 3] = block
            i += 3
        else:  # fn, mn: scalars along the (rotated) normal
            T[i, i] = force_scale(entry["kind"])
            i += 1
    return T


def check(model, model2, T, motion_map=None):
    s1, s2 = load_model(model), load_model(model2)
    d1, d2 = decompose(s1), decompose(s2)
    assert d1.dims == d2.dims and d1.properties == d2.properties
    if not d1.properties["indeterminate"]:
        # (For an indeterminate system t_p is a least-squares solution: its Euclidean
        # residual in wrench space mixes forces and moments, so it is unit-dependent.)
        np.testing.assert_allclose(d2.t_p, T @ d1.t_p, atol=1e-8 * (1 + np.abs(T @ d1.t_p).max()))
    for key in ("E", "P"):
        b1, b2 = getattr(d1, key), getattr(d2, key)
        if b1.shape[1]:
            assert_same_span(b2, T @ b1, tol=1e-6)
    if d1.dims["e"] and motion_map is not None:
        y1 = np.random.default_rng(0).normal(size=d1.dims["e"])
        active2 = T @ (d1.E @ y1)
        r1 = command(s1, d1, y1)
        r2 = command(s2, d2, d2.E.T @ active2)
        np.testing.assert_allclose(r2.dt, T @ r1.dt, atol=1e-7 * (1 + np.abs(r1.dt).max()))
        if not d1.properties["indeterminate"]:
            np.testing.assert_allclose(r2.t, T @ r1.t, atol=1e-7 * (1 + np.abs(r1.t).max()))
        gamma = np.linalg.matrix_rank(np.hstack([s1.J, -s1.G.T])) < s1.J.shape[1] + 6
        if not gamma:  # Δq, Δu are unique: they must transform exactly
            jq, ju = motion_map
            np.testing.assert_allclose(r2.dq, jq * r1.dq, atol=1e-6 * (1 + np.abs(r1.dq).max()))
            np.testing.assert_allclose(r2.du, ju @ r1.du, atol=1e-6 * (1 + np.abs(r1.du).max()))


@pytest.mark.parametrize("seed", range(40))
def test_length_unit(seed):
    model = _model(seed)
    lam = 1e-3
    s = load_model(model)
    T = force_transform(s, lambda kind: 1.0 if kind == "force" else lam, lambda kind: np.eye(3))
    jq = np.array([1.0 if j["type"] == "revolute" else lam for j in model["joints"]])
    check(model, change_length_unit(model, lam), T, (jq, np.diag([lam] * 3 + [1.0] * 3)))


@pytest.mark.parametrize("seed", range(40))
def test_force_unit(seed):
    model = _model(seed)
    mu = 1e-3
    s = load_model(model)
    T = force_transform(s, lambda kind: mu, lambda kind: np.eye(3))
    check(model, change_force_unit(model, mu), T, (np.ones(len(model["joints"])), np.eye(6)))


@pytest.mark.parametrize("seed", range(40))
def test_base_rotation(seed):
    model = _model(seed)
    R = Rotation.random(random_state=seed).as_matrix()
    s = load_model(model)
    T = force_transform(s, lambda kind: 1.0, lambda kind: R)
    check(model, rotate_base(model, R), T, (np.ones(len(model["joints"])), np.kron(np.eye(2), R)))


@pytest.mark.parametrize("seed", range(20))
def test_general_linear_change_of_variables(seed):
    """Prop. 2 with arbitrary non-singular T_t, T_w on raw matrices: t_p' = T_t t_p."""
    s = load_model(_model(seed))
    rng = np.random.default_rng(seed)
    t = s.G.shape[1]
    Tt = np.eye(t) + 0.5 * rng.normal(size=(t, t)) / np.sqrt(t)  # well conditioned: Prop. 2, not conditioning, is tested
    Tw = np.eye(6) + 0.3 * rng.normal(size=(6, 6))
    G2 = Tw @ s.G @ np.linalg.inv(Tt)
    K2 = Tt @ s.K @ Tt.T
    J2 = np.linalg.inv(Tt).T @ s.J
    base = load_model({"matrices": {"G": s.G.tolist(), "J": s.J.tolist(), "K": s.K.tolist()},
                       "load": {"wrench": s.wrench.tolist()}})
    moved = load_model({"matrices": {"G": G2.tolist(), "J": J2.tolist(), "K": (0.5 * (K2 + K2.T)).tolist()},
                        "load": {"wrench": (Tw @ s.wrench).tolist()}})
    d1, d2 = decompose(base), decompose(moved)
    assert d1.dims == d2.dims
    if not d1.properties["indeterminate"]:
            np.testing.assert_allclose(d2.t_p, Tt @ d1.t_p, atol=1e-7 * (1 + np.abs(Tt @ d1.t_p).max()))
    for key in ("E", "P"):
        if getattr(d1, key).shape[1]:
            assert_same_span(getattr(d2, key), Tt @ getattr(d1, key), tol=1e-6)
