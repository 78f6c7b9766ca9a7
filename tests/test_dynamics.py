"""The linearised dynamics (Prattichizzo & Bicchi 1996): identities on presets and random systems."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.linalg import null_space

from support import assert_same_span
from grasp_explorer.engine import ModelError, decompose, load_model, respond
from grasp_explorer.engine.dynamics import (
    dynamic_model, object_mass_matrix, reproducible, rigid_body_motions, stability, step_response, transfer,
)
from grasp_explorer.engine.random_systems import random_model
from grasp_explorer.presets import preset_ids, preset_path

PRESETS = preset_ids()


def systems():
    out = [(pid, load_model(preset_path(pid))) for pid in PRESETS]
    for seed in range(40):
        rng = np.random.default_rng(seed)
        model = random_model(seed, int(rng.integers(3, 7)), int(rng.integers(1, 9)), redundant=seed % 3 == 0)
        s = load_model(model)
        if np.linalg.matrix_rank(s.G) == 6:  # Theorem 1 and Lemma 1 assume ker G^T = 0
            out.append((f"random-{seed}", s))
    return out


SYSTEMS = systems()
IDS = [name for name, _ in SYSTEMS]


@pytest.mark.parametrize("name,system", SYSTEMS, ids=IDS)
def test_lemma_1_and_stability(name, system):
    st = stability(dynamic_model(system))
    assert st.lemma_1.predicts_asymptotic_stability
    assert st.closed_loop_asymptotically_stable
    assert st.open_loop_marginal  # P_k, P_b positive semi-definite: no eigenvalue in the right half plane


@pytest.mark.parametrize("name,system", SYSTEMS, ids=IDS)
def test_reproducible_forces_are_the_quasi_static_E_and_theorem_1_holds(name, system):
    dm = dynamic_model(system)
    rp = reproducible(dm)
    E = decompose(system).E
    if E.shape[1]:
        assert_same_span(rp.F_hr, E, tol=1e-6)
    else:
        assert rp.F_hr.shape[1] == 0
    count = rp.checks["count"]
    assert count["holds"] and count["Gamma_uc"] + count["E"] + count["Gamma_r"] == system.J.shape[1]
    assert rp.checks["Z_C0_full_row_rank"]
    # Gamma = ker[J, -G^T] of the right dimension, split as eq. (4).
    rb = rigid_body_motions(system)
    S = np.hstack([system.J, -system.G.T])
    assert rb.Gamma.shape[1] == null_space(S).shape[1]
    assert np.abs(system.J @ rb.Gamma_r).max(initial=0.0) < 1e-9 * max(np.abs(system.J).max(initial=0.0), 1.0)
    if rb.Gamma_qc.shape[1]:
        assert np.abs(S @ np.vstack([rb.Gamma_qc, rb.Gamma_uc])).max() < 1e-8 * np.abs(S).max()
    # Rigid-body object motions are asymptotically reproducible, eq. (5).
    if rb.Gamma_uc.shape[1]:
        q, _ = np.linalg.qr(rp.U_r)
        resid = rb.Gamma_uc - q @ (q.T @ rb.Gamma_uc)
        assert np.abs(resid).max() < 1e-6


@pytest.mark.parametrize("name,system", SYSTEMS, ids=IDS)
def test_step_response_settles_on_the_quasi_static_answer(name, system):
    dm = dynamic_model(system)
    q = system.J.shape[1]
    dq = np.random.default_rng(1).normal(size=q) * 0.01
    tr = step_response(dm, dq, horizon=1.0, samples=50)
    qs = respond(system, dq)
    scale = max(np.abs(qs.t).max(), 1e-9)
    np.testing.assert_allclose(tr.final["t"], qs.t, atol=1e-7 * scale)
    np.testing.assert_allclose(tr.final["du"], qs.du, atol=1e-7 * max(np.abs(qs.du).max(), 1e-12))
    np.testing.assert_allclose(tr.final["dq"], qs.dq_actual, atol=1e-7 * max(np.abs(dq).max(), 1e-12))
    assert tr.time[0] == 0 and tr.t.shape == (50, system.G.shape[1])
    np.testing.assert_allclose(tr.dq[0], 0)  # starts from rest
    # The steady-state gain of the transfer matrix is the quasi-static map.
    Zu, Zt = transfer(dm, 1e-9)
    np.testing.assert_allclose(Zt @ dq, qs.dt, atol=1e-5 * scale)


@pytest.mark.parametrize("pid", ["bicchi_7_1_simple_gripper", "bicchi_7_4_limb_and_chest"])
def test_transient_converges(pid):
    system = load_model(preset_path(pid))
    dm = dynamic_model(system)
    dq = np.full(system.J.shape[1], 0.01)
    tr = step_response(dm, dq, horizon=60.0, samples=600)
    err = np.abs(tr.t - tr.final["t"]).max(axis=1)
    assert err[-1] < 1e-3 * err.max() + 1e-12
    # A wrench step alone: the steady state is the load share of that wrench (eq. 15).
    w = np.array([0, 1.0, 0, 0, 0, 0])
    tr_w = step_response(dm, None, wrench_step=w, horizon=1.0, samples=10)
    dec = decompose(system)
    np.testing.assert_allclose(tr_w.final["t"] - (-dec.GKR @ system.wrench), -dec.GKR @ w, atol=1e-8)


def test_object_mass_matrix_about_the_base_origin():
    m, c = 2.0, np.array([1.0, 2.0, 3.0])
    I = np.diag([1.0, 2.0, 3.0])
    M = object_mass_matrix(m, I, c)
    v0, w = np.array([0.1, -0.2, 0.3]), np.array([0.4, 0.5, -0.6])
    vc = v0 + np.cross(w, c)
    energy = 0.5 * m * vc @ vc + 0.5 * w @ I @ w
    x = np.concatenate([v0, w])
    assert 0.5 * x @ M @ x == pytest.approx(energy)
    assert np.all(np.linalg.eigvalsh(M) > 0)


def test_dynamics_fields_and_errors():
    m = load_model(preset_path("bicchi_7_3_three_joint_limb")).model.model_dump()
    m["dynamics"] = {"joint_inertia": [2.0, 1.0, 1.0], "servo_damping": [5.0, 5.0, 5.0], "damping_ratio": 0.5}
    dm = dynamic_model(load_model(m))
    assert dm.M[0, 0] == 2.0 and dm.Rqd[0, 0] == 5.0
    np.testing.assert_allclose(dm.B, 0.5 * dm.K)
    m["dynamics"] = {"joint_inertia": [1.0, 1.0]}
    with pytest.raises(ModelError) as info:
        dynamic_model(load_model(m))
    assert info.value.errors[0]["loc"] == ("dynamics", "joint_inertia")
    m["dynamics"] = {"servo_stiffness": [1.0, -1.0, 1.0]}
    with pytest.raises(ModelError):
        dynamic_model(load_model(m))
    dm = dynamic_model(load_model(preset_path("bicchi_7_1_simple_gripper")))
    for kwargs, field in ((dict(horizon=-1.0), "horizon"), (dict(samples=1), "samples"),
                          (dict(dq_ref=[1.0, 2.0]), "dq")):
        with pytest.raises(ModelError) as info:
            step_response(dm, **kwargs)
        assert info.value.errors[0]["loc"] == (field,)
