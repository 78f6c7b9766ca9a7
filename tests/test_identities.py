"""The theory's identities on hundreds of seeded random systems.

Mixed contact models, several chains rooted at the ground and at fixed links,
contacts on fixed links, prismatic joints, redundant chains, systems with no
joints and indeterminate ones.  Everything is checked against independent
computations (scipy's null_space / orth with their own default tolerances),
never against stored numbers.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.linalg import null_space, orth

from support import assert_same_span
from grasp_explorer.engine.decomposition import (active_internal_forces_direct, active_internal_forces_nullspace,
                                                 preload_forces_nullspace)
from grasp_explorer.engine import (command, decompose,
                           load_model, respond)
from grasp_explorer.engine.random_systems import random_model

SEEDS = range(300)


def make(seed: int):
    rng = np.random.default_rng(10_000 + seed)
    model = random_model(
        seed,
        n_contacts=int(rng.integers(1, 8)),
        n_joints=int(rng.integers(0, 10)),
        n_fixed_links=int(rng.integers(0, 3)),
        redundant=seed % 3 == 0,
    )
    system = load_model(model)
    return model, system, decompose(system)


def rel(x: np.ndarray, scale: float) -> float:
    return float(np.abs(x).max() / scale) if x.size else 0.0


@pytest.mark.parametrize("seed", SEEDS)
def test_decomposition_identities(seed):
    _, s, dec = make(seed)
    G, J, K = s.G, s.J, s.K
    d, t = G.shape
    q = J.shape[1]
    dims = dec.dims
    # G E = 0 and J^T P = 0 (relative to the norms of what multiplies them).
    assert rel(G @ dec.E, np.abs(G).max()) < 1e-10
    assert rel(G @ dec.P, np.abs(G).max()) < 1e-10
    assert rel(J.T @ dec.P, max(np.abs(J).max(initial=0), 1e-300)) < 1e-10
    # e + p = h = dim ker G, against an independent null space.
    assert dims["e"] + dims["p"] == dims["h"] == null_space(G).shape[1]
    assert dims["e"] <= q
    # Orthonormal, canonical bases.
    for basis in (dec.A, dec.E, dec.P):
        np.testing.assert_allclose(basis.T @ basis, np.eye(basis.shape[1]), atol=1e-10)
    # E by eq. (25) solved blockwise = E by the literal null space of Q (eq. 25) = eq. (23).
    assert_same_span(dec.E, active_internal_forces_nullspace(dec.A, K, J, G).basis, tol=1e-6)
    assert_same_span(dec.E, active_internal_forces_direct(dec.GKR, G, K, J).basis, tol=1e-6)
    # P by eq. (27) solved blockwise = literal eq. (27) = ker G ∩ ker J^T computed in one go.
    assert_same_span(dec.P, preload_forces_nullspace(dec.A, J).basis, tol=1e-6)
    assert_same_span(dec.P, null_space(np.vstack([G, J.T])), tol=1e-6)
    # Eq. (29)-(30): R(P) ⊕ R(E) = ker G and R(P) ⊕ R(E) ⊕ R(G_K^R) = R^t.
    if dims["h"]:
        assert_same_span(np.hstack([dec.E, dec.P]), dec.A, tol=1e-6)
    rank_G = np.linalg.matrix_rank(G)
    assert np.linalg.matrix_rank(np.hstack([dec.E, dec.P, orth(dec.GKR)])) == dims["h"] + rank_G == t
    # The particular solution balances the load (exactly when G has full row rank).
    if rank_G == d:
        np.testing.assert_allclose(G @ dec.t_p, -s.wrench, atol=1e-9 * np.abs(s.wrench).max())
    # Properties (Definition 1 of the 1996 paper) against independent ranks.
    rank_J = np.linalg.matrix_rank(J) if q else 0
    assert dec.properties == {
        "defective": rank_J < t, "indeterminate": rank_G < d, "redundant": rank_J < q,
        "graspable": t - rank_G > 0, "hyperstatic": dims["p"] > 0,
    }


@pytest.mark.parametrize("seed", SEEDS)
def test_theorem_1_dimension_count(seed):
    """#E = q - #Γ_r - #Γ_uc with #Γ_uc + #Γ_r = dim ker[J, -G^T] - dim ker G^T (1996, Theorem 1 (a))."""
    _, s, dec = make(seed)
    S = np.hstack([s.J, -s.G.T])
    gamma = null_space(S).shape[1]
    ker_GT = s.G.shape[0] - np.linalg.matrix_rank(s.G)
    assert dec.dims["e"] == s.J.shape[1] - (gamma - ker_GT)


@pytest.mark.parametrize("seed", SEEDS)
def test_command_realises_the_active_force(seed):
    _, s, dec = make(seed)
    e, p = dec.dims["e"], dec.dims["p"]
    rng = np.random.default_rng(seed)
    y, z = rng.normal(size=e), rng.normal(size=p)
    r = command(s, dec, y, z)
    active = dec.E @ y
    scale = max(np.abs(active).max(initial=0.0), 1e-12)
    # K (J Δq - G^T Δu) = E y (eq. 14 with Δt = E y).
    assert rel(s.K @ (s.J @ r.dq - s.G.T @ r.du) - active, scale) < 1e-6
    # t = -G_K^R w + E y + P z (eq. 31), tau = J^T t, the preload loads no joint.
    # The terms are summed in another order than command() does: equal to 1e-9 of the terms' size
    # (what cancels in t can be much larger than t itself).
    load, preload = -dec.GKR @ s.wrench, dec.P @ z
    terms = (np.abs(load) + np.abs(active) + np.abs(preload)).max(initial=0)
    np.testing.assert_allclose(r.t, load + active + preload, rtol=0, atol=1e-9 * terms)
    np.testing.assert_allclose(r.tau, s.J.T @ r.t, atol=1e-9 * (1 + np.abs(r.tau).max(initial=0)))
    # Δq_actual = Δq - C_q J^T E y, to 1e-9 of the size of its two terms.
    yielded = s.Cq @ s.J.T @ active
    terms = max(np.abs(r.dq).max(initial=0), (np.abs(s.Cq) @ np.abs(s.J.T) @ np.abs(active)).max(initial=0))
    np.testing.assert_allclose(r.dq_actual, r.dq - yielded, rtol=0, atol=1e-9 * terms)
    # Δq is free of redundant and rigid-body motions: orthogonal to ker [J, -G^T] (eq. 26, orthonormal B).
    gamma = null_space(np.hstack([s.J, -s.G.T]))
    if gamma.size:
        motion = np.concatenate([r.dq, r.du])
        assert rel(gamma.T @ motion, max(np.abs(motion).max(initial=0), 1e-12)) < 1e-6
    # The forward map of that Δq gives back the same active force (eq. 22-23).
    back = respond(s, r.dq, decomposition=dec)
    assert rel(back.dt - active, scale) < 1e-6
    np.testing.assert_allclose(back.y, y, atol=1e-6 * (1 + np.abs(y).max(initial=0)))
    if dec.rank_G == s.G.shape[0]:
        np.testing.assert_allclose(back.du, r.du, atol=1e-6 * (1 + np.abs(r.du).max(initial=0)))


@pytest.mark.parametrize("seed", range(60))
def test_forward_map_lands_in_active_forces(seed):
    """Any Δq produces an internal force in R(E), and Δu solves G K G^T Δu = G K J Δq (eq. 21-23)."""
    _, s, dec = make(seed)
    q = s.J.shape[1]
    dq = np.random.default_rng(seed).normal(size=q)
    r = respond(s, dq)
    push = np.abs(s.K @ s.J @ dq).max(initial=0.0)  # the force scale of this Δq
    if push == 0.0:
        return
    assert rel(s.G @ r.dt, np.abs(s.G).max() * push) < 1e-9
    # Δt lies in R(E): its component outside R(E) is rounding, relative to the force scale.
    outside = r.dt - dec.E @ (dec.E.T @ r.dt)
    assert rel(outside, push) < 1e-8
    if dec.rank_G == s.G.shape[0]:
        lhs = s.G @ s.K @ s.G.T @ r.du
        rhs = s.G @ s.K @ s.J @ dq
        np.testing.assert_allclose(lhs, rhs, atol=1e-8 * (1 + np.abs(rhs).max(initial=0)))


@pytest.mark.parametrize("seed", range(40))
def test_bases_are_deterministic(seed):
    """Same model, same basis: y means the same thing on every call and for every copy of the model."""
    model, s, dec = make(seed)
    again = decompose(load_model(model))
    for key in ("A", "E", "P", "t_p", "GKR"):
        np.testing.assert_array_equal(getattr(dec, key), getattr(again, key))
    # Each basis vector is positive at its anchor component and the anchors pick a triangular block.
    for basis, piv in ((dec.E, dec.E_pivots), (dec.P, dec.P_pivots)):
        if basis.shape[1]:
            block = basis[piv]
            assert np.all(np.diag(block) > 0)
            np.testing.assert_allclose(np.triu(block, 1), 0, atol=1e-10)
