"""The §6 optimisation of the active internal force (server/engine/optimize.py).

Every check here recomputes what it checks without optimize.py's own helpers:
contact forces and torsions come from ``system.layout`` and the contact
normals, friction data from the model's contacts, costs from ``J``, ``E``,
``P`` and ``G_K^R`` of the decomposition.  The only convention borrowed from
the implementation is the orientation of the linearised (pyramid) cone about
each normal, which is a free choice; it is pinned by
:func:`test_pyramid_tangent_convention`.
"""

from __future__ import annotations

import copy
import functools
import json
import math

import numpy as np
import pytest
from scipy.optimize import minimize
from scipy.spatial.transform import Rotation

from grasp_explorer.engine import ModelError, decompose, load_model
from grasp_explorer.engine.optimize import contact_operators, contacts_on_the_edge, ferrari_canny, optimize
from grasp_explorer.engine.random_systems import random_model
from grasp_explorer.presets import preset_ids, preset_path

pytestmark = pytest.mark.filterwarnings("ignore::Warning")

PRESETS = preset_ids()
OBJECTIVES = ("torque", "min_squeeze", "max_margin")
CONES = ("pyramid", "exact")
SOLVERS = ("daqp", "quadprog", "clarabel")
AXES = {"x": 0, "y": 1, "z": 2}


def test_presets_present():
    assert {"bicchi_7_1_simple_gripper", "kerr_roth_7_5", "three_finger_power_grasp", "two_arm_hug"} <= set(PRESETS)


# --------------------------------------------------------------------------------------------
# Independent helpers
# --------------------------------------------------------------------------------------------


def preset_json(pid: str) -> dict:
    return json.loads(preset_path(pid).read_text(encoding="utf-8"))


@functools.lru_cache(maxsize=None)
def preset(pid: str):
    system = load_model(preset_path(pid))
    return system, decompose(system)


def build(model: dict):
    system = load_model(model)
    return system, decompose(system)


def contact_info(system):
    """Per contact: (name, mu or None, mu_t or None), from the model (not from optimize.py)."""
    out = []
    for c in system.model.contacts:
        mu = c.friction if c.model != "frictionless" else None
        mu_t = c.torsional_friction if c.model in ("soft_finger", "complete") else None
        out.append((c.name, mu, mu_t))
    return out


def breakdown(system, t):
    """Each contact's force (base frame, 3-vector) and torsion about its normal, from the layout."""
    names = [c.name for c in system.model.contacts]
    normals = system.geometry.contact_normals
    forces = np.zeros((len(names), 3))
    moments = np.zeros((len(names), 3))
    torsion = np.zeros(len(names))
    for j, entry in enumerate(system.layout):
        i = names.index(entry["contact"])
        comp = entry["component"]
        if comp == "fn":
            forces[i] += t[j] * normals[i]
        elif comp in ("fx", "fy", "fz"):
            forces[i, AXES[comp[1]]] += t[j]
        elif comp == "mn":
            torsion[i] += t[j]
        elif comp in ("mx", "my", "mz"):
            moments[i, AXES[comp[1]]] += t[j]
        else:  # pragma: no cover
            raise AssertionError(f"unknown layout component {comp}")
    torsion = torsion + np.einsum("ij,ij->i", moments, normals)
    fn = np.einsum("ij,ij->i", forces, normals)
    ft = forces - fn[:, None] * normals
    return forces, fn, ft, torsion


def tangent_pair(system, i):
    """The tangent frame contact i's pyramid is oriented by (a convention, pinned by a test): u along the
    contact's offset from the object centre projected on the tangent plane (tied to the grasp, so it turns
    with the base frame), falling back to another contact's offset, then to a base axis. A planar model's
    u is z x n (in the plane) and v = z."""
    n = system.geometry.contact_normals[i]
    if system.model.planar:
        return np.cross([0.0, 0.0, 1.0], n), np.array([0.0, 0.0, 1.0])
    obj = system.model.object
    P = system.geometry.contact_positions
    centre = np.asarray(obj.center, float) if obj is not None else P.mean(0)
    for cand in [P[i] - centre, *(P - centre)]:
        proj = cand - (cand @ n) * n
        if np.linalg.norm(proj) > 1e-3 * max(np.linalg.norm(cand), 1e-300):
            a = proj / np.linalg.norm(proj)
            a -= (a @ n) * n
            a /= np.linalg.norm(a)
            return a, np.cross(n, a)
    a = np.cross(n, [1.0, 0.0, 0.0] if abs(n[0]) < 0.9 else [0.0, 1.0, 0.0])
    a /= np.linalg.norm(a)
    return a, np.cross(n, a)


def margins(system, t, f_min=0.0, cone="pyramid", facets=8, f_max=None):
    """Every constraint as a margin (>= 0 holds), in force units, with the contact it belongs to."""
    _, fn, ft, torsion = breakdown(system, t)
    out = []
    for i, (name, mu, mu_t) in enumerate(contact_info(system)):
        out.append((name, fn[i] - f_min))
        if f_max is not None:
            out.append((name, f_max - fn[i]))
        if mu is not None:
            if system.model.planar:  # the exact wedge, two linear rows, whatever the cone setting
                u, _v = tangent_pair(system, i)
                out.append((name, mu * fn[i] - u @ ft[i]))
                out.append((name, mu * fn[i] + u @ ft[i]))
            elif cone == "exact":
                out.append((name, mu * fn[i] - np.linalg.norm(ft[i])))
            else:
                u, v = tangent_pair(system, i)
                for k in range(facets):
                    ang = 2 * math.pi * (k + 0.5) / facets
                    d = math.cos(ang) * u + math.sin(ang) * v
                    out.append((name, mu * math.cos(math.pi / facets) * fn[i] - d @ ft[i]))
        if mu_t is not None:  # |m_n| <= mu_t f_n as two linear rows (so that margins stay affine in t)
            out.append((name, fn[i] - torsion[i] / mu_t))
            out.append((name, fn[i] + torsion[i] / mu_t))
    return out


def max_violation(system, t, **kw):
    return max(-m for _, m in margins(system, t, **kw))


def t_of(dec, y, z=None, w=None):
    w = dec.system.wrench if w is None else np.asarray(w, float)
    z = np.zeros(dec.P.shape[1]) if z is None else np.asarray(z, float)
    return -dec.GKR @ w + dec.P @ z + dec.E @ np.asarray(y, float)


def normal_selector(system):
    """N with N @ t = the normal forces (from the layout)."""
    T = len(system.layout)
    return np.array([breakdown(system, np.eye(T)[j])[1] for j in range(T)]).T


def cost_of(system, dec, t, objective, W=None):
    if objective == "torque":
        tau = dec.J.T @ t
        return float(tau @ (np.eye(len(tau)) if W is None else W) @ tau)
    fn = breakdown(system, t)[1]
    return float(fn @ fn)


def linear_margins(system, dec, t0, facets=8, f_min=0.0):
    """Pyramid margins as an affine map of y: m(y) = D y + m0 (the QP's constraints)."""
    m0 = np.array([m for _, m in margins(system, t0, f_min=f_min, facets=facets)], float)
    cols = []
    for k in range(dec.E.shape[1]):
        mk = np.array([m for _, m in margins(system, t0 + dec.E[:, k], f_min=f_min, facets=facets)], float)
        cols.append(mk - m0)
    return np.array(cols).T, m0


def check_constraints(system, t, cone, facets=8, f_min=0.0, tol=None):
    """Assert every contact is compressive and inside its friction/torsion limits (independently)."""
    tol = 1e-6 * max(float(np.abs(t).max()), 1.0) if tol is None else tol
    _, fn, ft, torsion = breakdown(system, t)
    for i, (name, mu, mu_t) in enumerate(contact_info(system)):
        assert fn[i] >= f_min - tol, f"{name}: normal force {fn[i]} < f_min {f_min}"
        if mu is not None:
            assert np.linalg.norm(ft[i]) <= mu * fn[i] + tol, f"{name}: outside the friction cone"
            if cone == "pyramid" and not system.model.planar:
                u, v = tangent_pair(system, i)
                for k in range(facets):
                    ang = 2 * math.pi * (k + 0.5) / facets
                    d = math.cos(ang) * u + math.sin(ang) * v
                    assert d @ ft[i] <= mu * math.cos(math.pi / facets) * fn[i] + tol, f"{name}: facet {k}"
        if mu_t is not None:
            # in force units, as the constraint is posed: |m_n| / mu_t <= f_n (m_n = 0 when mu_t = 0)
            if mu_t > 0:
                assert abs(torsion[i]) / mu_t <= fn[i] + tol, f"{name}: torsion {torsion[i]} > mu_t f_n"
            else:
                assert abs(torsion[i]) <= tol, f"{name}: torsion {torsion[i]} with no torsional friction"


# --------------------------------------------------------------------------------------------
# 1. Feasible results satisfy the constraints; t = -G_K^R w + P z + E y
# --------------------------------------------------------------------------------------------


def test_pyramid_tangent_convention():
    for pid in PRESETS:
        system, _ = preset(pid)
        ops = contact_operators(system)
        for i, n in enumerate(system.geometry.contact_normals):
            u, v = tangent_pair(system, i)
            assert np.allclose(ops.tangents[i], [u, v], atol=1e-12)
            assert abs(u @ n) < 1e-12 and abs(v @ n) < 1e-12 and abs(u @ v) < 1e-12


@pytest.mark.parametrize("cone", CONES)
@pytest.mark.parametrize("objective", OBJECTIVES)
@pytest.mark.parametrize("pid", PRESETS)
def test_feasible_result_satisfies_constraints(pid, objective, cone):
    system, dec = preset(pid)
    r = optimize(system, dec, objective=objective, cone=cone)
    assert r.feasible, f"{pid} is expected to be graspable ({r.violated[:3]})"
    assert r.violated == [] and not any(w.startswith("infeasible") for w in r.warnings)
    assert r.y.shape == (dec.E.shape[1],) and np.all(np.isfinite(r.y))
    scale = max(float(np.abs(r.t).max()), 1.0)
    assert np.allclose(r.t, t_of(dec, r.y), rtol=0, atol=1e-9 * scale)
    assert np.allclose(dec.G @ r.t, -system.wrench, atol=1e-9 * scale * max(1.0, np.abs(dec.G).max()))
    check_constraints(system, r.t, cone)
    assert np.allclose(r.tau, dec.J.T @ r.t, atol=1e-9 * scale * max(1.0, np.abs(dec.J).max()))
    if objective == "max_margin":
        # The cost is the common margin by which every constraint holds (f_max rows excluded).
        common = min(m for _, m in margins(system, r.t, cone=cone))
        assert r.cost == pytest.approx(common, abs=1e-6 * scale)
        assert r.cost > 0
    else:
        # The cost is |v|^2 (v: the torques or normal forces), which may be ~0 (§7.1's torque optimum):
        # v to 1e-9 of its scale, d = 1e-9 |scale|, puts |v|^2 within d (2 |v| + d).
        want = cost_of(system, dec, r.t, objective)
        scale = np.abs(dec.J.T) @ np.abs(r.t) if objective == "torque" else np.abs(r.t)
        d = 1e-9 * float(np.linalg.norm(scale))
        assert r.cost == pytest.approx(want, rel=0, abs=d * (2 * math.sqrt(max(want, 0.0)) + d))


@pytest.mark.parametrize("pid", PRESETS)
def test_space_A_feasible_results_satisfy_constraints(pid):
    system, dec = preset(pid)
    for objective in OBJECTIVES:
        for cone in CONES:
            r = optimize(system, dec, objective=objective, cone=cone, space="A")
            assert r.x.shape == (dec.A.shape[1],)
            scale = max(float(np.abs(r.t).max()), 1.0)
            assert np.allclose(r.t, -dec.GKR @ system.wrench + dec.A @ r.x, atol=1e-9 * scale)
            if r.feasible:
                check_constraints(system, r.t, cone)


def test_identity_with_preload_and_wrench():
    rng = np.random.default_rng(3)
    for pid in PRESETS:
        system, dec = preset(pid)
        z = rng.normal(size=dec.P.shape[1]) * 0.1
        w = system.wrench * 0.5
        r = optimize(system, dec, objective="torque", z=z, wrench=w)
        assert r.y.shape == (dec.E.shape[1],)
        scale = max(float(np.abs(r.t).max()), 1.0)
        assert np.allclose(r.t, t_of(dec, r.y, z, w), atol=1e-9 * scale)
        if r.feasible:
            check_constraints(system, r.t, "pyramid")


def test_f_min_and_f_max_respected():
    system, dec = preset("two_arm_hug")
    r = optimize(system, dec, objective="min_squeeze", f_min=2.0, f_max=40.0)
    assert r.feasible
    check_constraints(system, r.t, "pyramid", f_min=2.0)
    fn = breakdown(system, r.t)[1]
    assert fn.max() <= 40.0 + 1e-6 and fn.min() >= 2.0 - 1e-6
    loose = optimize(system, dec, objective="min_squeeze", f_min=0.0)
    assert r.cost >= loose.cost - 1e-9 * loose.cost  # tighter bounds cannot lower the optimum
    tight = optimize(system, dec, objective="min_squeeze", f_min=5.0)
    assert tight.feasible and breakdown(system, tight.t)[1].min() >= 5.0 - 1e-6
    assert tight.cost > loose.cost * (1 + 1e-6)  # f_min = 5 binds (the loose optimum has 3.56)


@pytest.mark.parametrize("cone", CONES)
@pytest.mark.parametrize("pid", ("bicchi_7_1_simple_gripper", "two_arm_hug"))
def test_max_margin_is_the_largest_common_margin(pid, cone):
    """With high friction the normal-force rows f_n - f_min >= s bind too; no y has a larger common margin."""
    m = preset_json(pid)
    for c in m["contacts"]:
        c["friction"] = 4.0 * c["friction"]
    system, dec = build(m)
    f_min, f_max = 0.5, 20.0
    r = optimize(system, dec, objective="max_margin", cone=cone, f_min=f_min, f_max=f_max)
    assert r.feasible and r.cost > 0
    check_constraints(system, r.t, cone, f_min=f_min)
    assert breakdown(system, r.t)[1].max() <= f_max + 1e-6

    def common(t):
        return min(m for _, m in margins(system, t, f_min=f_min, cone=cone))

    scale = max(float(np.abs(r.t).max()), 1.0)
    assert r.cost == pytest.approx(common(r.t), abs=1e-6 * scale)
    fn = breakdown(system, r.t)[1]
    assert (fn - f_min).min() == pytest.approx(r.cost, abs=1e-6 * scale)  # a normal-force row binds
    rng = np.random.default_rng(4)
    for _ in range(200):
        y = r.y + rng.normal(size=r.y.size) * 10 ** rng.uniform(-4, 0)
        t = t_of(dec, y)
        if breakdown(system, t)[1].max() <= f_max:
            assert common(t) <= r.cost + 1e-7 * scale


# --------------------------------------------------------------------------------------------
# 2. Optimality
# --------------------------------------------------------------------------------------------


def unconstrained_torque_optimum(dec, W=None, z=None):
    """The paper's y* = -(E^T J W J^T E)^-1 E^T J W J^T (P z - G_K^R w)."""
    E, J = dec.E, dec.J
    W = np.eye(J.shape[1]) if W is None else W
    z = np.zeros(dec.P.shape[1]) if z is None else z
    rhs = dec.P @ z - dec.GKR @ dec.system.wrench
    return -np.linalg.solve(E.T @ J @ W @ J.T @ E, E.T @ J @ W @ J.T @ rhs)


def _unconstrained_cases():
    cases = []
    m = preset_json("bicchi_7_1_simple_gripper")
    for c in m["contacts"]:
        c["friction"] = 100.0
        c["torsional_friction"] = 1e4
    cases.append(("7.1 high friction", m))
    for seed in range(60):
        m = random_model(seed, n_contacts=4, n_joints=8, models=["hard_finger", "soft_finger"])
        for c in m["contacts"]:
            c["friction"] = 100.0
        cases.append((f"random {seed}", m))
    return cases


def test_torque_returns_unconstrained_optimum_when_feasible():
    rng = np.random.default_rng(0)
    found = 0
    for name, model in _unconstrained_cases():
        system, dec = build(model)
        if dec.E.shape[1] == 0:
            continue
        for W in (None, "spd"):
            if W == "spd":
                q = dec.J.shape[1]
                B = rng.normal(size=(q, q))
                W = B @ B.T + q * np.eye(q)
            ys = unconstrained_torque_optimum(dec, W)
            ts = t_of(dec, ys)
            scale = max(float(np.abs(ts).max()), 1.0)
            if max_violation(system, ts) > -1e-6 * scale:  # not strictly feasible: skip
                continue
            found += W is None
            v0 = cost_of(system, dec, t_of(dec, np.zeros_like(ys)), "torque", W)
            for cone in CONES:
                r = optimize(system, dec, objective="torque", cone=cone, W=W)
                assert r.feasible, name
                assert np.abs(r.t - ts).max() <= 1e-5 * scale, (name, cone, r.y, ys)
                assert r.cost <= cost_of(system, dec, ts, "torque", W) + 1e-8 * max(v0, 1.0), (name, cone)
    assert found >= 3, "too few cases with a feasible unconstrained optimum"


def _interior_point(system, dec):
    """A strictly feasible y (the max-margin optimum), checked independently."""
    r = optimize(system, dec, objective="max_margin", cone="pyramid")
    m = min(m for _, m in margins(system, r.t))
    assert m > 0
    return r.y


@pytest.mark.parametrize("pid", PRESETS)
def test_pyramid_torque_optimum_matches_slsqp(pid):
    system, dec = preset(pid)
    r = optimize(system, dec, objective="torque", cone="pyramid")
    assert r.feasible
    t0 = t_of(dec, np.zeros(dec.E.shape[1]))
    D, m0 = linear_margins(system, dec, t0)
    JT_E, JT_t0 = dec.J.T @ dec.E, dec.J.T @ t0
    scale = max(r.cost, float(JT_t0 @ JT_t0), 1.0)

    def f(y):
        tau = JT_t0 + JT_E @ y
        return float(tau @ tau) / scale

    def jac(y):
        return 2 * JT_E.T @ (JT_t0 + JT_E @ y) / scale

    best = math.inf
    for start in (r.y, _interior_point(system, dec), np.zeros_like(r.y)):
        sol = minimize(f, start, jac=jac, method="SLSQP",
                       constraints=[{"type": "ineq", "fun": lambda y: D @ y + m0, "jac": lambda y: D}],
                       options={"maxiter": 1000, "ftol": 1e-14})
        if (D @ sol.x + m0).min() >= -1e-9 * max(float(np.abs(t0).max()), 1.0):
            best = min(best, sol.fun * scale)
    assert math.isfinite(best), "SLSQP found no feasible point"
    assert r.cost <= best + 1e-7 * scale, (r.cost, best)
    assert r.cost == pytest.approx(best, rel=1e-4, abs=1e-7 * scale)  # SLSQP really solved it


@pytest.mark.parametrize("cone", CONES)
@pytest.mark.parametrize("objective", ("torque", "min_squeeze"))
@pytest.mark.parametrize("pid", PRESETS)
def test_no_feasible_perturbation_is_cheaper(pid, objective, cone):
    system, dec = preset(pid)
    r = optimize(system, dec, objective=objective, cone=cone)
    assert r.feasible
    y_int = _interior_point(system, dec)
    rng = np.random.default_rng(11)
    best = cost_of(system, dec, r.t, objective)
    span = max(float(np.linalg.norm(y_int - r.y)), 1e-9)
    scale = max(best, cost_of(system, dec, t_of(dec, y_int), objective), 1e-12)
    feasible = 0
    for k in range(400):
        lam = 10 ** rng.uniform(-5, 0)
        delta = rng.normal(size=r.y.size)
        delta *= (lam * 0.02 if k % 2 else 1e-4 * 10 ** rng.uniform(-4, 0)) * span / np.linalg.norm(delta)
        y = r.y + (lam * (y_int - r.y) if k % 2 else 0.0) + delta
        t = t_of(dec, y)
        if max_violation(system, t, cone=cone) <= 0:
            feasible += 1
            assert cost_of(system, dec, t, objective) >= best - 1e-7 * scale, (k, lam)
    assert feasible >= 100


# --------------------------------------------------------------------------------------------
# 3. Solver agreement (pyramid)
# --------------------------------------------------------------------------------------------


def _feasible_random_case(seed):
    """A random system with a load and preload for which a known y is strictly feasible."""
    rng = np.random.default_rng(1000 + seed)
    nc, nj = 4 + seed % 5, 4 + (seed * 7) % 9
    system, dec = build(random_model(seed, n_contacts=nc, n_joints=nj))
    normals = system.geometry.contact_normals
    forces = []
    for i, c in enumerate(system.model.contacts):
        n = normals[i]
        tang = rng.normal(size=3)
        tang -= n * (n @ tang)
        tang *= 0.3 * (c.friction or 0.0) / np.linalg.norm(tang)
        forces.append(n * rng.uniform(1.0, 2.0) + tang)
    target = np.zeros(len(system.layout))
    names = [c.name for c in system.model.contacts]
    for j, entry in enumerate(system.layout):
        i, comp = names.index(entry["contact"]), entry["component"]
        if comp in ("fx", "fy", "fz"):
            target[j] = forces[i][AXES[comp[1]]]
        elif comp == "fn":
            target[j] = forces[i] @ normals[i]
    w = -dec.G @ target
    coords = np.linalg.lstsq(np.hstack([dec.E, dec.P]), target + dec.GKR @ w, rcond=None)[0]
    y0, z = coords[: dec.E.shape[1]], coords[dec.E.shape[1]:]
    assert np.allclose(t_of(dec, y0, z, w), target, atol=1e-8 * np.abs(target).max())
    return system, dec, {"wrench": w, "z": z, "f_min": 0.5}, y0


AGREEMENT_CASES = [("preset", pid) for pid in PRESETS] + [("random", seed) for seed in range(20)]


@pytest.mark.parametrize("objective", ("torque", "min_squeeze"))
@pytest.mark.parametrize("kind,key", AGREEMENT_CASES)
def test_solvers_agree(kind, key, objective):
    if kind == "preset":
        system, dec = preset(key)
        kw, y_ref = {}, np.zeros(dec.E.shape[1])
    else:
        system, dec, kw, y_ref = _feasible_random_case(key)
        assert max_violation(system, t_of(dec, y_ref, kw["z"], kw["wrench"]), f_min=0.5) < 0
    results = [optimize(system, dec, objective=objective, cone="pyramid", solver=s, **kw) for s in SOLVERS]
    assert all(r.feasible for r in results)
    assert [r.solver for r in results] == list(SOLVERS)
    t_ref = t_of(dec, y_ref, kw.get("z"), kw.get("wrench"))
    scale = max(cost_of(system, dec, t_ref, objective), max(r.cost for r in results), 1.0)
    tscale = max(max(float(np.abs(r.t).max()) for r in results), 1.0)
    N = normal_selector(system)
    unique_y = np.linalg.matrix_rank((dec.J.T if objective == "torque" else N) @ dec.E) == dec.E.shape[1]
    if objective == "torque":
        assert unique_y  # J^T E is injective (E meets ker J^T = P only in 0)
    for r in results:
        check_constraints(system, r.t, "pyramid", f_min=kw.get("f_min", 0.0))
        assert r.cost == pytest.approx(results[0].cost, abs=1e-6 * scale)
        # The optimal torques / normal forces are unique (strictly convex in them) ...
        image = dec.J.T if objective == "torque" else N
        assert np.abs(image @ (r.t - results[0].t)).max() <= 1e-5 * tscale * max(1.0, np.abs(image).max())
        # ... and so is y when they determine it.
        if unique_y:
            assert np.abs(dec.E @ (r.y - results[0].y)).max() <= 1e-5 * tscale


def test_solvers_agree_on_infeasible_random_systems():
    """The raw random systems (random load, few joints) are mostly infeasible: same verdict, same least violation."""
    infeasible = 0
    for seed in range(20):
        system, dec = build(random_model(seed, n_contacts=4 + seed % 5, n_joints=4 + (seed * 3) % 9))
        results = [optimize(system, dec, objective="torque", solver=s) for s in SOLVERS]
        assert len({r.feasible for r in results}) == 1, seed
        if not results[0].feasible:
            infeasible += 1
            v = [max_violation(system, r.t) for r in results]
            scale = max(float(np.abs(results[0].t).max()), 1.0)
            assert max(v) - min(v) <= 1e-5 * scale, (seed, v)
            assert min(v) > 0
    assert infeasible >= 5


# --------------------------------------------------------------------------------------------
# 4. Exact cone vs linearised pyramid
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("objective", ("torque", "min_squeeze"))
@pytest.mark.parametrize("pid", PRESETS)
def test_pyramid_converges_to_exact_cone_from_above(pid, objective):
    system, dec = preset(pid)
    exact = optimize(system, dec, objective=objective, cone="exact")
    assert exact.feasible
    costs = []
    for facets in (4, 8, 16, 32, 64):
        r = optimize(system, dec, objective=objective, cone="pyramid", facets=facets)
        assert r.feasible and r.facets == facets
        costs.append(r.cost)
    scale = max(max(costs), exact.cost, 1.0)
    tol = 1e-6 * scale
    # The inscribed 2N-gon contains the N-gon (its vertices include them), and all are inside the cone:
    # the feasible sets are nested, so the optimum can only improve as facets double.
    for a, b in zip(costs, costs[1:]):
        assert b <= a + tol
    for c in costs:
        assert c >= exact.cost - tol
    assert costs[-1] - exact.cost <= 0.01 * max(abs(exact.cost), 1e-9) + tol


def test_pyramid_is_conservative_in_the_margin():
    """An inscribed pyramid's common margin never exceeds the exact cone's."""
    for pid in PRESETS:
        system, dec = preset(pid)
        ex = optimize(system, dec, objective="max_margin", cone="exact", f_max=50.0)
        py = optimize(system, dec, objective="max_margin", cone="pyramid", f_max=50.0, facets=64)
        assert py.cost <= ex.cost + 1e-6 * max(ex.cost, 1.0)
        assert py.cost >= 0.95 * ex.cost  # close at 64 facets


# --------------------------------------------------------------------------------------------
# 5. Infeasible grasp: the least-violating y
# --------------------------------------------------------------------------------------------


@functools.lru_cache(maxsize=None)
def slippery_gripper():
    m = preset_json("bicchi_7_1_simple_gripper")
    for c in m["contacts"]:
        c["friction"] = 0.05
    return build(m)


@pytest.mark.parametrize("cone", CONES)
@pytest.mark.parametrize("objective", OBJECTIVES)
def test_infeasible_least_violating(objective, cone):
    system, dec = slippery_gripper()
    assert dec.E.shape[1] == 1
    r = optimize(system, dec, objective=objective, cone=cone)
    assert r.feasible is False
    assert any(w.startswith("infeasible") for w in r.warnings)
    assert r.y.shape == (1,) and np.all(np.isfinite(r.y)) and np.all(np.isfinite(r.t))
    names = {c.name for c in system.model.contacts}
    assert r.violated and {v["contact"] for v in r.violated} <= names
    assert all(v["violation"] > 0 for v in r.violated)
    # The contacts named are exactly those that violate something (independently recomputed).
    v_best = max_violation(system, r.t, cone=cone)
    tol = 1e-6 * max(float(np.abs(r.t).max()), 1.0)
    bad = {name for name, m in margins(system, r.t, cone=cone) if m < -tol}
    assert bad == {v["contact"] for v in r.violated}
    assert v_best > 0.01
    # Least violating: no y (dense scan of the single coordinate, and random draws) does better.
    rng = np.random.default_rng(5)
    ys = np.concatenate([np.linspace(-5, 5, 2001), r.y[0] + np.linspace(-0.01, 0.01, 201),
                         rng.normal(scale=10.0, size=300)])
    best_scan = min(max_violation(system, t_of(dec, [y]), cone=cone) for y in ys)
    assert v_best <= best_scan + 1e-7, (v_best, best_scan)


# --------------------------------------------------------------------------------------------
# 6. Optimising over A = ker G instead of E
# --------------------------------------------------------------------------------------------


def check_outside_E(system, dec, r, z=None, w=None):
    """outside_E is the part of the optimum's internal force along P beyond the given preload."""
    w = system.wrench if w is None else w
    z = np.zeros(dec.P.shape[1]) if z is None else z
    internal = r.t + dec.GKR @ w
    scale = max(float(np.abs(r.t).max()), 1.0)
    assert np.abs(dec.G @ internal).max() <= 1e-8 * scale * max(1.0, np.abs(dec.G).max())
    coords = np.linalg.lstsq(np.hstack([dec.E, dec.P]), internal, rcond=None)[0]
    e = dec.E.shape[1]
    outside = dec.P @ (coords[e:] - z)
    assert np.allclose(r.outside_E, outside, atol=1e-7 * scale)
    assert np.allclose(r.y, coords[:e], atol=1e-7 * scale)
    norm = float(np.linalg.norm(outside))
    if norm <= 1e-9 * scale:
        assert r.realisable is True
        assert not any(x.startswith("not realisable") for x in r.warnings)
    elif norm >= 1e-4 * scale:
        tie = "the optimum over ker G is not unique: an equally good one lies in R(E) (the optimum over E)"
        if r.realisable:  # allowed only as a tie: the optimum over E reaches the same cost
            assert tie in r.warnings, r.warnings
            rE = optimize(system, dec, objective=r.objective, cone=r.cone, facets=r.facets, z=z, wrench=w)
            close = 1e-6 * max(abs(r.cost), 1.0)
            assert rE.feasible and (rE.cost <= r.cost + close if r.objective != "max_margin" else rE.cost >= r.cost - close)
        else:
            assert any(x.startswith("not realisable") for x in r.warnings)
    return norm


_A_CASES = []
for _pid in PRESETS:
    for _obj in OBJECTIVES:
        for _cone in CONES:
            _marks = ()
            _A_CASES.append(pytest.param(_pid, _obj, _cone, marks=_marks, id=f"{_pid}-{_obj}-{_cone}"))


@pytest.mark.parametrize("pid,objective,cone", _A_CASES)
def test_space_A_no_worse_than_E(pid, objective, cone):
    system, dec = preset(pid)
    rE = optimize(system, dec, objective=objective, cone=cone)
    rA = optimize(system, dec, objective=objective, cone=cone, space="A")
    assert rE.feasible
    assert rA.space == "A" and rA.x is not None
    assert rA.feasible, "ker G contains R(E): the A problem is feasible whenever the E problem is"
    assert rA.violated == []
    scale = max(abs(rE.cost), 1.0)
    if objective == "max_margin":
        assert rA.cost >= rE.cost - 1e-6 * scale
    else:
        assert rA.cost <= rE.cost + 1e-6 * scale
    check_outside_E(system, dec, rA)


def test_kerr_roth_optimum_over_ker_G_needs_torsion_preload():
    """A torque about the contact line: over ker G the torsion pair (P) shifts torsion to the lower
    finger, which presses harder, so less squeeze is needed; the joints cannot produce that."""
    system, dec = preset("kerr_roth_7_5")
    assert (dec.E.shape[1], dec.P.shape[1]) == (1, 1)
    w = system.wrench.copy()
    w[5] = 20.0  # N mm about z, the line through both contacts
    rE = optimize(system, dec, objective="min_squeeze", wrench=w)
    rA = optimize(system, dec, objective="min_squeeze", wrench=w, space="A")
    assert rE.feasible and rA.feasible
    check_constraints(system, rE.t, "pyramid")
    check_constraints(system, rA.t, "pyramid")
    assert rA.cost < rE.cost - 1.0  # 8.48 vs 12.89
    assert rA.realisable is False
    assert any(x.startswith("not realisable") for x in rA.warnings)
    norm = check_outside_E(system, dec, rA, w=w)
    assert norm > 1.0
    # The missing part is the torsion pair: only the mn components.
    torque_rows = [j for j, e in enumerate(system.layout) if e["component"] == "mn"]
    force_rows = [j for j in range(len(system.layout)) if j not in torque_rows]
    assert np.abs(rA.outside_E[force_rows]).max() <= 1e-9 * norm
    assert np.abs(rA.outside_E[torque_rows]).min() >= 0.5 * norm / math.sqrt(2)
    # The E optimum splits the torsion equally (its torsions are the load share's).
    torsion_E = breakdown(system, rE.t)[3]
    assert torsion_E[0] == pytest.approx(-torsion_E[1], abs=1e-9)
    # With the same preload z supplied, the A optimum becomes realisable by E.
    coords = np.linalg.lstsq(np.hstack([dec.E, dec.P]), rA.t + dec.GKR @ w, rcond=None)[0]
    rE2 = optimize(system, dec, objective="min_squeeze", wrench=w, z=coords[1:])
    assert rE2.cost == pytest.approx(rA.cost, rel=1e-6)
    rA2 = optimize(system, dec, objective="min_squeeze", wrench=w, z=coords[1:], space="A")
    assert rA2.realisable is True


def test_space_A_realisable_when_E_attains_the_optimum():
    system, dec = preset("bicchi_7_1_simple_gripper")
    rA = optimize(system, dec, objective="torque", cone="exact", space="A")
    assert rA.feasible
    rE = optimize(system, dec, objective="torque", cone="pyramid")  # the pyramid is inside the exact cone
    check_constraints(system, rE.t, "exact")
    assert rE.cost <= rA.cost + 1e-12  # an E point is optimal over ker G (costs are >= 0)
    assert rA.realisable is True


# --------------------------------------------------------------------------------------------
# 7. Quality indices
# --------------------------------------------------------------------------------------------


def rotate_model(model: dict, R: np.ndarray) -> dict:
    """The same grasp in a rotated base frame."""
    m = copy.deepcopy(model)
    for c in m["contacts"]:
        c["position"] = (R @ np.asarray(c["position"], float)).tolist()
        c["normal"] = (R @ np.asarray(c["normal"], float)).tolist()
    for j in m.get("joints", []):
        j["axis"] = (R @ np.asarray(j["axis"], float)).tolist()
        j["origin"] = (R @ np.asarray(j.get("origin", [0.0, 0.0, 0.0]), float)).tolist()
    obj = m.get("object")
    if obj:
        obj["center"] = (R @ np.asarray(obj.get("center", [0.0, 0.0, 0.0]), float)).tolist()
        obj.pop("shape", None)  # shapes only draw the object
        if "inertia" in obj:
            obj["inertia"] = (R @ np.asarray(obj["inertia"]) @ R.T).tolist()
    if m.get("load"):
        w = np.asarray(m["load"]["wrench"], float)
        m["load"]["wrench"] = np.concatenate([R @ w[:3], R @ w[3:]]).tolist()
    return m


def fc(system, facets=8):
    return ferrari_canny(system, contact_operators(system), facets).epsilon


@pytest.mark.parametrize("pid", PRESETS)
def test_quality_sigma_and_isotropy(pid):
    system, dec = preset(pid)
    r = optimize(system, dec)
    s = np.linalg.svd(system.G, compute_uv=False)
    assert r.quality["sigma_min_G"] == pytest.approx(s.min(), rel=1e-9)
    assert r.quality["isotropy_G"] == pytest.approx(s.min() / s.max(), rel=1e-9)
    assert 0 < r.quality["isotropy_G"] <= 1
    assert r.quality["ferrari_canny_epsilon"] == fc(system)
    friction = [m["margin"] for m, (_, mu, _) in zip(r.contacts, contact_info(system)) if mu is not None]
    assert r.quality["friction_margin"] == pytest.approx(min(friction))
    # margin = atan(mu) - atan2(|f_t|, f_n), recomputed
    _, fn, ft, _ = breakdown(system, r.t)
    for i, (name, mu, _) in enumerate(contact_info(system)):
        assert r.contacts[i]["contact"] == name
        assert r.contacts[i]["normal_force"] == pytest.approx(fn[i], abs=1e-9)
        if mu is not None and fn[i] > 1e-6:
            expected = math.atan(mu) - math.atan2(np.linalg.norm(ft[i]), fn[i])
            assert r.contacts[i]["margin"] == pytest.approx(expected, abs=1e-7)


def test_ferrari_canny_force_closure():
    for pid in ("three_finger_power_grasp", "two_arm_hug"):
        system, _ = preset(pid)
        eps, note = ferrari_canny(system, contact_operators(system))
        assert eps > 0.05, (pid, note)
    system, _ = preset("kerr_roth_7_5")
    eps, note = ferrari_canny(system, contact_operators(system))
    assert eps == 0.0 and "no force closure" in note  # two contacts on a line


def _wrench_points(system, facets):
    """Cone edges n + mu (cos a u + sin a v), a = 2 pi k / facets, and their moments about the object
    centre over L = the largest contact distance (the documented definition), from the model."""
    centre = np.asarray(system.model.object.center, float)
    rel = system.geometry.contact_positions - centre
    L = float(np.linalg.norm(rel, axis=1).max())
    pts = []
    for i, (_, mu, _) in enumerate(contact_info(system)):
        if mu is None:
            continue
        n = system.geometry.contact_normals[i]
        u, v = tangent_pair(system, i)
        for k in range(facets):
            a = 2 * math.pi * k / facets
            f = n + mu * (math.cos(a) * u + math.sin(a) * v)
            pts.append(np.concatenate([f, np.cross(rel[i], f) / L]))
    return np.array(pts)


def _ray_exit(points, u):
    """The largest r with r u in the convex hull of the points (an LP, no qhull)."""
    from scipy.optimize import linprog

    m = len(points)
    c = np.zeros(m + 1)
    c[-1] = -1.0
    A_eq = np.vstack([np.hstack([points.T, -u[:, None]]), np.concatenate([np.ones(m), [0.0]])[None, :]])
    b_eq = np.concatenate([np.zeros(points.shape[1]), [1.0]])
    res = linprog(c, A_eq=A_eq, b_eq=b_eq, bounds=[(0, None)] * m + [(None, None)], method="highs")
    assert res.status == 0
    return -res.fun


@pytest.mark.parametrize("pid", ("bicchi_7_1_simple_gripper", "three_finger_power_grasp", "two_arm_hug"))
def test_ferrari_canny_is_the_inscribed_ball_radius(pid):
    """epsilon = min over directions of the distance from the origin to the hull boundary: every ray leaves
    the hull at >= epsilon, and the ray along the nearest facet's normal leaves it at epsilon."""
    from scipy.spatial import ConvexHull

    system, _ = preset(pid)
    eps = fc(system)
    pts = _wrench_points(system, 8)
    hull = ConvexHull(pts, qhull_options="QJ")
    k = int(np.argmax(hull.equations[:, -1]))  # nearest facet: offset closest to 0
    normal = hull.equations[k, :-1]
    assert _ray_exit(pts, normal) == pytest.approx(eps, rel=1e-6)
    rng = np.random.default_rng(2)
    for _ in range(30):
        u = rng.normal(size=6)
        assert _ray_exit(pts, u / np.linalg.norm(u)) >= eps * (1 - 1e-7)


def test_ferrari_canny_grows_with_friction():
    base = preset_json("three_finger_power_grasp")
    values = []
    for factor in (0.5, 1.0, 1.5):
        m = copy.deepcopy(base)
        for c in m["contacts"]:
            c["friction"] *= factor
        values.append(fc(load_model(m)))
    assert values[0] < values[1] < values[2]


def test_rotation_about_x_changes_nothing():
    """The pyramid is oriented by the grasp, so a rotation of the base frame changes neither epsilon,
    sigma_min(G) nor the pyramid optima."""
    R = Rotation.from_euler("x", 0.7).as_matrix()
    for pid in PRESETS:
        model = preset_json(pid)
        if any(abs(np.asarray(c["normal"], float)[0]) >= 0.85 * np.linalg.norm(c["normal"]) for c in model["contacts"]):
            continue
        s1, d1 = preset(pid)
        s2, d2 = build(rotate_model(model, R))
        # epsilon is 0.0 exactly when there is no force closure (a rank decision, in any frame), else relative.
        assert fc(s2) == pytest.approx(fc(s1), rel=1e-9, abs=0)
        r1, r2 = optimize(s1, d1), optimize(s2, d2)
        assert r2.cost == pytest.approx(r1.cost, rel=1e-6, abs=1e-9)
        assert r2.quality["sigma_min_G"] == pytest.approx(r1.quality["sigma_min_G"], rel=1e-9)


@pytest.mark.parametrize("seed", range(3))
def test_frame_independent_quantities_under_any_rotation(seed):
    R = Rotation.random(random_state=seed).as_matrix()
    for pid in ("bicchi_7_3_three_joint_limb", "three_finger_power_grasp", "two_arm_hug", "kerr_roth_7_5"):
        s1, d1 = preset(pid)
        s2, d2 = build(rotate_model(preset_json(pid), R))
        q1, q2 = optimize(s1, d1).quality, optimize(s2, d2).quality
        assert q2["sigma_min_G"] == pytest.approx(q1["sigma_min_G"], rel=1e-9)
        assert q2["isotropy_G"] == pytest.approx(q1["isotropy_G"], rel=1e-9)
        for objective in ("torque", "min_squeeze"):
            c1 = optimize(s1, d1, objective=objective, cone="exact").cost
            c2 = optimize(s2, d2, objective=objective, cone="exact").cost
            assert c2 == pytest.approx(c1, rel=1e-6, abs=1e-8)
        # The pyramid is oriented by the grasp, so even the linearised epsilon is frame independent.
        e1, e2 = fc(s1), fc(s2)
        assert e2 == pytest.approx(e1, rel=1e-6, abs=0)  # 0.0 exactly without force closure (kerr_roth_7_5)


@pytest.mark.parametrize("seed", range(4))
def test_ferrari_canny_invariant_under_base_rotation(seed):
    R = Rotation.random(random_state=seed).as_matrix()
    for pid in ("bicchi_7_1_simple_gripper", "three_finger_power_grasp", "two_arm_hug"):
        s1, _ = preset(pid)
        s2, _ = build(rotate_model(preset_json(pid), R))
        assert fc(s2) == pytest.approx(fc(s1), rel=1e-6)


@pytest.mark.slow
def test_ferrari_canny_robust_to_qhull_precision():
    system, _ = preset("two_arm_hug")
    reference = fc(system, 16)
    assert reference > 0.3
    assert fc(system, 52) == pytest.approx(reference, rel=0.02)


# --------------------------------------------------------------------------------------------
# 8. Bad arguments
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("kwargs,loc", [
    ({"objective": "nope"}, "objective"),
    ({"cone": "nope"}, "cone"),
    ({"space": "B"}, "space"),
    ({"facets": 2}, "facets"),
    ({"facets": 65}, "facets"),
    ({"f_min": -1.0}, "f_min"),
    ({"f_min": math.nan}, "f_min"),
    ({"f_max": 0.0}, "f_max"),
    ({"f_min": 2.0, "f_max": 1.0}, "f_max"),
    ({"f_min": 2.0, "f_max": 2.0}, "f_max"),
    ({"solver": "nope"}, "solver"),
    ({"solver": "daqp", "cone": "exact"}, "solver"),
    ({"solver": "quadprog", "cone": "exact"}, "solver"),
    ({"z": [0.0, 0.0]}, "z"),
    ({"z": []}, "z"),
    ({"z": [0.0] * 6}, "z"),
    ({"wrench": [0.0] * 5}, "wrench"),
    ({"W": -np.eye(6)}, "W"),
    ({"W": np.zeros((6, 6))}, "W"),
    ({"W": np.diag([1.0, 1.0, 1.0, 1.0, 1.0, -1e-3])}, "W"),
    ({"W": np.eye(5)}, "W"),
])
def test_bad_arguments(kwargs, loc):
    system, dec = preset("kerr_roth_7_5")  # q = 6, p = 1
    with pytest.raises(ModelError) as err:
        optimize(system, dec, **kwargs)
    assert err.value.errors[0]["loc"] == (loc,)


def test_good_boundary_arguments_accepted():
    system, dec = preset("kerr_roth_7_5")
    for facets in (3, 64):
        assert optimize(system, dec, facets=facets).facets == facets
    assert optimize(system, dec, solver="clarabel", cone="exact").solver == "clarabel"
    assert optimize(system, dec, W=np.diag(np.arange(1.0, 7.0)), z=[0.1]).feasible


# --------------------------------------------------------------------------------------------
# Torsional friction 0 (allowed by the model format)
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("cone", CONES)
def test_zero_torsional_friction(cone):
    m = preset_json("kerr_roth_7_5")
    for c in m["contacts"]:
        c["torsional_friction"] = 0.0
    system, dec = build(m)
    r = optimize(system, dec, cone=cone)
    assert r.feasible
    check_constraints(system, r.t, cone)
    assert abs(breakdown(system, r.t)[3]).max() <= 1e-9
    # The preset's optimum has no torsion either, so it is the same; so is mu_t -> 0.
    s1, d1 = preset("kerr_roth_7_5")
    assert r.y == pytest.approx(optimize(s1, d1, cone=cone).y, rel=1e-6)
    tiny = preset_json("kerr_roth_7_5")
    for c in tiny["contacts"]:
        c["torsional_friction"] = 1e-9
    s2, d2 = build(tiny)
    assert r.y == pytest.approx(optimize(s2, d2, cone=cone).y, rel=1e-4)


# An optimum that leaves a contact unloaded or on its cone's surface says so (issue 24: a fresh grasp
# reported "Feasible" with a friction margin of 0 rad).
@pytest.mark.parametrize("pid", PRESETS)
def test_an_optimum_on_the_edge_says_so_and_one_inside_does_not(pid):
    s = load_model(preset_path(pid))
    dec = decompose(s)
    for objective in ("torque", "max_margin"):
        res = optimize(s, dec, objective=objective)
        if not res.feasible:
            continue
        unloaded, on_surface = contacts_on_the_edge(res.contacts)
        said = [w for w in res.warnings if w.startswith("feasible only on the edge")]
        assert bool(said) == bool(unloaded or on_surface), (objective, res.warnings)
        for name in unloaded + on_surface:
            assert name in said[0]
        if objective == "max_margin" and res.cost > 1e-6 * max(1.0, float(np.abs(res.t).max())):
            # A positive common margin: every contact presses, strictly inside its cone.
            assert not said and min(m["margin"] for m in res.contacts) > 0, res.warnings


def test_a_squeeze_asked_for_moves_the_optimum_off_the_edge():
    s = load_model(preset_path("bicchi_7_1_simple_gripper"))
    dec = decompose(s)
    edge = optimize(s, dec, objective="torque")
    assert contacts_on_the_edge(edge.contacts)[0] and any(w.startswith("feasible only on the edge") for w in edge.warnings)
    squeezed = optimize(s, dec, objective="torque", f_min=0.05)
    assert squeezed.feasible and not contacts_on_the_edge(squeezed.contacts)[0]


def test_the_optimise_tab_says_feasible_only_on_the_edge(tab):
    """The Optimise tab's verdict: "Feasible only on the edge" with the engine's reason, "Feasible" for
    an optimum that keeps every contact strictly inside (an offline tab, no browser)."""
    tab.do(lambda: tab.session.load_preset("bicchi_7_1_simple_gripper"), camera=True)
    tab.optimize.objective.value = "torque"
    tab.optimize.solve()
    text = tab.optimize.result_md.content
    assert text.startswith("**Feasible only on the edge**") and "c1 carries no normal force" in text, text
    tab.optimize.objective.value = "max_margin"
    tab.optimize.solve()
    assert tab.optimize.result_md.content.startswith("**Feasible**"), tab.optimize.result_md.content
