"""Results do not depend on the last bit (issue: "Results that do not depend on the last bit").

Where rounding could decide (which of two tied coordinates anchors a basis vector, and so its sign
and order), a rule with a tolerance decides (:func:`grasp_explorer.engine.linalg.canonical_basis`).
So the reported ``E``, ``P``, ``t_p`` and a command's ``Δq`` must not move, beyond ``1e-7`` of their
scale, when

* every number of the model is perturbed by ``1e-13`` relative (far below any printed digit, but
  enough to change which of two exactly tied projections LAPACK's pivoted QR used to pick), on every
  preset and on random systems with an exact mirror symmetry (every coordinate has a tied twin);
* the same computation runs in another process with another BLAS thread count.

The bases are compared entry by entry on purpose: the engine promises the same *basis*, not only the
same span (slider labels, anchors and what a link's ``y=`` means depend on it).
"""

from __future__ import annotations

import copy
import json
import os
import subprocess
import sys

import numpy as np
import pytest

from grasp_explorer.engine import PhysicsError, command, decompose, load_model, optimize
from grasp_explorer.engine.linalg import PIVOT_RTOL, canonical_basis
from grasp_explorer.engine.random_systems import random_model
from grasp_explorer.presets import preset_ids, preset_path

#: How far a reported result may move, relative to its scale.
MOVE = 1e-7
#: The relative perturbation of every number of the model.
NOISE = 1e-13
MIRRORED_SEEDS = range(8)


def perturbed(model: dict, rng: np.random.Generator, rel: float = NOISE) -> dict:
    """``model`` with every number (but ``version``) multiplied by ``1 + rel N(0, 1)``."""

    def walk(x, key=None):
        if isinstance(x, dict):
            return {k: walk(v, k) for k, v in x.items()}
        if isinstance(x, list):
            return [walk(v, key) for v in x]
        if isinstance(x, (int, float)) and not isinstance(x, bool) and key != "version":
            return float(x) * (1.0 + rel * rng.standard_normal())
        return x

    return walk(copy.deepcopy(model))


def mirrored_model(seed: int) -> dict:
    """A random system and its mirror image through the plane x = 0, in one model: every contact
    component has a twin whose projections onto ker G, E and P tie exactly.

    Positions, origins, normals and prismatic axes are vectors (``S v``, ``S = diag(-1, 1, 1)``);
    revolute axes are pseudovectors (``-S a``).  The load is mirror-symmetric: ``(0, fy, fz, mx, 0, 0)``.
    """
    m = random_model(seed, n_contacts=2 + seed % 2, n_joints=3 + seed % 3, n_fixed_links=1,
                     fixed_contact_fraction=0.3)
    S = np.diag([-1.0, 1.0, 1.0])
    roots = {"ground"} | {link["name"] for link in m["links"]}
    twin = lambda link: link if link in roots else f"{link}_m"
    joints = [dict(j, name=f"{j['name']}_m", parent=twin(j["parent"]), child=twin(j["child"]),
                   origin=(S @ j["origin"]).tolist(),
                   axis=((-S if j["type"] == "revolute" else S) @ j["axis"]).tolist()) for j in m["joints"]]
    contacts = [dict(c, name=f"{c['name']}_m", link=twin(c["link"]), position=(S @ c["position"]).tolist(),
                     normal=(S @ c["normal"]).tolist()) for c in m["contacts"]]
    w = m["load"]["wrench"]
    return dict(m, name=f"mirrored-{seed}", joints=m["joints"] + joints, contacts=m["contacts"] + contacts,
                load={"wrench": [0.0, w[1], w[2], w[3], 0.0, 0.0]})


def reported(model: dict) -> dict[str, np.ndarray]:
    """What the engine reports and a user reads: E, P, t_p and the Δq (and Δu) of a unit command."""
    system = load_model(model)
    dec = decompose(system)
    res = command(system, dec, np.ones(dec.E.shape[1]))
    return {"E": dec.E, "P": dec.P, "t_p": dec.t_p, "dq": res.dq, "du": res.du,
            "E_pivots": dec.E_pivots, "P_pivots": dec.P_pivots}


def assert_unmoved(a: dict, b: dict, what: str) -> None:
    for key in ("E_pivots", "P_pivots"):
        assert np.array_equal(a[key], b[key]), f"{what}: the anchors of {key[0]} moved: {a[key]} -> {b[key]}"
    for key in ("E", "P", "t_p", "dq", "du"):
        x, y = np.asarray(a[key]), np.asarray(b[key])
        assert x.shape == y.shape, f"{what}: {key} changed shape {x.shape} -> {y.shape}"
        if key in ("E", "P"):
            scale = 1.0  # unit columns
        elif key in ("dq", "du"):  # one least-norm motion (eq. 26): Δu may be zero while Δq is not
            scale = float(np.abs(np.concatenate([a["dq"], a["du"]])).max(initial=0.0))
        else:
            scale = float(np.abs(x).max(initial=0.0))
        scale = max(scale, 1e-300)
        moved = float(np.abs(x - y).max(initial=0.0)) / scale
        assert moved <= MOVE, f"{what}: {key} moved by {moved:.3g} of its scale"


def preset_model(pid: str) -> dict:
    return json.loads(preset_path(pid).read_text())


MODELS = [pytest.param(preset_model(pid), id=pid) for pid in preset_ids()] + [
    pytest.param(mirrored_model(seed), id=f"mirrored-{seed}") for seed in MIRRORED_SEEDS]


def test_mirrored_systems_have_exact_ties():
    """The random mirrored systems are what they claim: for every component of t, its twin's projection
    onto ker G is the same, so without a tie rule rounding picks the anchors."""
    for seed in MIRRORED_SEEDS:
        model = mirrored_model(seed)
        system = load_model(model)
        dec = decompose(system)
        assert dec.dims["h"] > 0 and dec.dims["e"] > 0, (seed, dec.dims)
        names = [f"{e['contact']}.{e['component']}" for e in system.layout]
        proj = np.einsum("ij,ij->i", dec.A, dec.A)
        for i, name in enumerate(names):
            contact, comp = name.split(".")
            if not contact.endswith("_m"):
                j = names.index(f"{contact}_m.{comp}")
                assert abs(proj[i] - proj[j]) <= 1e-12, (seed, name)


@pytest.mark.parametrize("model", MODELS)
def test_results_do_not_move_when_every_number_moves_by_1e_13(model):
    base = reported(model)
    for k in range(3):
        assert_unmoved(base, reported(perturbed(model, np.random.default_rng(k))), f"perturbation {k}")


@pytest.mark.parametrize("objective", ["torque", "min_squeeze", "max_margin"])
@pytest.mark.parametrize("model", MODELS)
def test_the_optimum_does_not_move_when_every_number_moves_by_1e_13(model, objective):
    """The §6 optimum (or the least-violating choice: every mirrored system is infeasible) is a rule's
    choice among equal optima (the least-norm y within TIE_RTOL of the best), not the solver's path:
    it moves with the model's 1e-13, not with which vertex an active-set method met first."""

    def optimum(m):
        system = load_model(m)
        res = optimize(system, decompose(system), objective=objective)
        return res.feasible, res.t, res.cost

    feasible, t, cost = optimum(model)
    scale = max(float(np.abs(t).max(initial=0.0)), 1e-300)
    for k in range(2):
        f2, t2, cost2 = optimum(perturbed(model, np.random.default_rng(10 + k)))
        assert f2 == feasible
        moved = float(np.abs(t - t2).max()) / scale
        assert moved <= MOVE, f"perturbation {k}: t moved by {moved:.3g} of its scale"
        assert cost2 == pytest.approx(cost, rel=MOVE, abs=MOVE * scale)


_CHILD = """
import json, sys
import numpy as np
sys.path.insert(0, sys.argv[1])
from test_last_bit import MIRRORED_SEEDS, mirrored_model, preset_model, reported
from grasp_explorer.presets import preset_ids
models = {pid: preset_model(pid) for pid in preset_ids()}
models.update({f"mirrored-{s}": mirrored_model(s) for s in MIRRORED_SEEDS})
out = {name: {k: np.asarray(v).tolist() for k, v in reported(m).items()} for name, m in models.items()}
print(json.dumps(out))
"""


@pytest.mark.parametrize("threads", ["2", "1"])
def test_results_do_not_depend_on_the_blas_thread_count(threads):
    env = dict(os.environ, OPENBLAS_NUM_THREADS=threads, OMP_NUM_THREADS=threads, MKL_NUM_THREADS=threads)
    here = os.path.dirname(os.path.abspath(__file__))
    run = subprocess.run([sys.executable, "-c", _CHILD, here], env=env, capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stderr[-3000:]
    theirs = json.loads(run.stdout)
    models = {pid: preset_model(pid) for pid in preset_ids()}
    models.update({f"mirrored-{s}": mirrored_model(s) for s in MIRRORED_SEEDS})
    assert set(theirs) == set(models)
    for name, model in models.items():
        mine = reported(model)
        other = {k: np.asarray(v, dtype=float if k not in ("E_pivots", "P_pivots") else int).reshape(np.shape(mine[k]))
                 for k, v in theirs[name].items()}
        assert_unmoved(mine, other, f"{name} with OPENBLAS_NUM_THREADS={threads}")


def test_a_near_tie_is_decided_by_the_order_not_by_rounding():
    """Two coordinates whose projections differ by 1e-12 (either way) tie: the first wins, with a positive
    entry; without the tolerance (tie_rtol=0) the sign of the 1e-12 decides, and the basis flips."""
    for first_larger in (True, False):
        d = 1e-12 if first_larger else -1e-12
        v = np.array([[1.0 + d], [-1.0], [0.5]])
        v /= np.linalg.norm(v)
        cb = canonical_basis(v)
        assert cb.pivots.tolist() == [0] and cb.basis[0, 0] > 0
        raw = canonical_basis(v, tie_rtol=0.0)
        assert raw.pivots.tolist() == ([0] if first_larger else [1])
    # A real difference, beyond the tolerance, is not a tie.
    v = np.array([[1.0], [-(1.0 + 10 * PIVOT_RTOL)], [0.5]])
    assert canonical_basis(v / np.linalg.norm(v)).pivots.tolist() == [1]


def test_canonical_basis_depends_only_on_the_subspace():
    """Any orthonormal basis of the same subspace (rotated, reflected, reordered) gives the same canonical
    basis, also when coordinates tie exactly (a mirror-symmetric subspace)."""
    rng = np.random.default_rng(5)
    half = np.linalg.qr(rng.normal(size=(5, 3)))[0]
    v = np.linalg.qr(np.vstack([half, half[::-1] * np.array([[1.0], [-1.0], [1.0], [-1.0], [1.0]])]))[0]
    ref = canonical_basis(v)
    for _ in range(20):
        q = np.linalg.qr(rng.normal(size=(3, 3)))[0]
        got = canonical_basis(v @ q)
        assert got.pivots.tolist() == ref.pivots.tolist()
        np.testing.assert_allclose(got.basis, ref.basis, atol=1e-12)


@pytest.mark.parametrize("pid", ["bicchi_7_3_three_joint_limb", "bicchi_7_2_two_joint_hand"])
def test_a_steady_state_is_decided_by_a_tolerance_not_by_an_exact_zero_pivot(pid):
    """With every joint at the documented least stiffness (1e-12) the three-joint limb holds the object by
    its joints alone: its closed loop has no steady state (its A's singular values span 2e-19; LU met an
    exact zero pivot on one install and not on another).  The hand has one (1e-8).  Every number moved by
    1e-13 relative, the answer stays."""
    from grasp_explorer.engine.dynamics import dynamic_model, step_response

    base = preset_model(pid)
    for joint in base["joints"]:
        joint["stiffness"] = 1.000001e-12  # (moved by 1e-13 relative, still at least the minimum)
    rng = np.random.default_rng(7)
    answers = set()
    for model in [base] + [perturbed(base, rng) for _ in range(5)]:
        dm = dynamic_model(load_model(model))
        try:
            tr = step_response(dm, dq_ref=np.full(dm.q, 1e-3), horizon=1.0, samples=5)
            answers.add("steady" if np.all(np.isfinite(tr.final["t"])) else "not finite")
        except PhysicsError as exc:
            answers.add("none" if "no steady state" in str(exc) else str(exc))
    assert answers == ({"none"} if pid == "bicchi_7_3_three_joint_limb" else {"steady"}), answers
