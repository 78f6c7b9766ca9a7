"""Parameter sweeps: the batched engine path, sweep files, surface sampling, the Dask runner, tables, CLI.

* :mod:`grasp_explorer.engine.batch` against the one-at-a-time engine: for every preset,
  ~100 random 3-D systems and ~20 random planar ones, unchanged and with the
  contacts moved, the joint stiffnesses and the load changed, G/J/C and the
  decomposition's numbers (``h e p``, ranks, properties, ``t_p``) are those of
  ``load_model`` + ``decompose`` of the edited model;
* a joint stiffness of 1e-12 (the smallest a model allows) is an ordinary, if
  ill-conditioned, point: the batched path decomposes it as the one-at-a-time path does
  (whose decomposition warns "ill-conditioned"; sweep rows carry no warnings);
* sweep validation (every bad input is a :class:`ModelError` naming its field);
  a point that genuinely cannot be decomposed gets an ``error`` while the other rows are
  unaffected, however the points are chunked, serially, on Dask and in the CLI's count.
  Positive contact compliances make ``C_s``, hence ``C = C_s + J C_q J^T``, positive
  definite whatever the joints and placements, so the failing point needs a base whose
  ``structural_compliance`` is rigid along one direction that only a joint makes compliant
  (:func:`_rigid_normal_model`: c1's normal, given only by joint j1); with c1 moved onto
  j1's axis (:func:`_axis_sweep`) the joint no longer moves it, ``C`` is singular and no
  stiffness ``K`` exists — in the batched path and the reference path alike;
* :func:`surface_samples`: on the surface, unit inward normals, deterministic grids,
  seeded random draws;
* the issue's test: a small sweep (with failing points) on a 2-worker local cluster gives
  the same table as the serial loop (and the batched path the same as the reference path);
* tables round-trip through CSV and Parquet (and fall back to CSV without pyarrow);
* ``grasp-explorer sweep`` as a subprocess (it counts the failing points; a 1e-12
  stiffness is none).
"""

from __future__ import annotations

import copy
import dataclasses
import json
import math
import subprocess
import sys
import zlib
from pathlib import Path

import numpy as np
import pytest

from grasp_explorer.engine import ModelError, PhysicsError, decompose, load_model
from grasp_explorer.engine.batch import batch_matrices, decompose_batch
from grasp_explorer.engine.random_systems import random_model
from grasp_explorer.engine.sweep import (
    MAX_POINTS, apply_point, chunks, evaluate, output_columns, parse_sweep, plan, surface_samples,
)
from grasp_explorer.presets import preset_ids, preset_path
from grasp_explorer.sweeps import SweepTable, resolve_base, run_sweep

ROOT = Path(__file__).resolve().parents[1]
GRIPPER = "bicchi_7_1_simple_gripper"  # 3 soft fingers, 1 joint, convex-hull object
PLANAR = "prattichizzo_1996_case_2"  # planar, 2 hard fingers, 2 joints, cylinder object
TP_RTOL = 1e-7
EPS = np.finfo(float).eps


def preset_model(pid: str) -> dict:
    return json.loads(preset_path(pid).read_text(encoding="utf-8"))


def random_planar_model(seed: int, n_contacts: int = 3, n_joints: int = 4) -> dict:
    """A random planar model: revolute joints about z and prismatic ones in the plane, contacts in
    z = 0 (frictionless, hard finger and complete), on chains and on the ground."""
    rng = np.random.default_rng(seed)
    chains: list[list[str]] = [[] for _ in range(max(1, min(n_joints, 3)))]
    joints = []
    for j in range(n_joints):
        ch = j % len(chains)
        parent = chains[ch][-1] if chains[ch] else "ground"
        child = f"ch{ch}_l{len(chains[ch])}"
        chains[ch].append(child)
        prismatic = rng.random() < 0.25
        a = rng.uniform(0, 2 * math.pi)
        joints.append({"name": f"j{j}", "type": "prismatic" if prismatic else "revolute",
                       "axis": [math.cos(a), math.sin(a), 0.0] if prismatic else [0.0, 0.0, 1.0],
                       "origin": [*(rng.normal(size=2) * 2.0).tolist(), 0.0], "parent": parent, "child": child,
                       "stiffness": float(10 ** rng.uniform(0, 3))})
    links = [lk for c in chains for lk in c]
    contacts = []
    for i in range(n_contacts):
        a = rng.uniform(0, 2 * math.pi)
        p = np.array([math.cos(a), math.sin(a), 0.0])
        n = -p + 0.3 * np.append(rng.normal(size=2), 0.0)
        link = "ground" if not links or rng.random() < 0.2 else links[int(rng.integers(len(links)))]
        contacts.append({"name": f"c{i}", "link": link, "position": p.tolist(),
                         "normal": (n / np.linalg.norm(n)).tolist(),
                         "model": ("frictionless", "hard_finger", "complete")[int(rng.integers(3))],
                         "compliance": {"force": float(10 ** rng.uniform(-3, -1)),
                                        "torque": float(10 ** rng.uniform(-3, -1))},
                         "friction": 0.5})
    return {"name": f"planar-{seed}", "planar": True, "joints": joints, "contacts": contacts,
            "load": {"wrench": rng.normal(size=3).tolist()},
            "object": {"shape": {"type": "cylinder", "radius": 1.0, "height": 0.2}}}


def _as_joints(model: dict) -> dict:
    """A robot preset as the version-1 model it stands for (its URDF posed into joints), so that these
    tests can edit its joints' stiffness like any other model's."""
    if model.get("robot") is None:
        return model
    from grasp_explorer.engine.robot import expand_robot
    from grasp_explorer.engine.system import _parse

    return expand_robot(_parse(model)).model_dump(exclude_none=True)


def _systems() -> list[tuple[str, dict]]:
    out = [(pid, _as_joints(preset_model(pid))) for pid in preset_ids()]
    sizes = [(1, 2), (2, 3), (3, 4), (4, 6), (5, 8), (8, 10), (12, 14)]
    for seed in range(15):  # 105 random 3-D systems
        for k, (nc, nj) in enumerate(sizes):
            kw = {"redundant": (seed + k) % 3 == 0}
            if seed % 5 == 1:
                kw["prismatic_fraction"] = 0.7
            if seed % 5 == 2:
                kw["models"] = ["hard_finger", "frictionless"]
            if seed % 5 == 3:
                kw["length"] = 1.0
            out.append((f"random-{seed}-{nc}x{nj}", random_model(100 + seed, nc, nj, **kw)))
    out.append(("random-no-joints", random_model(7, 3, 0)))
    out.append(("random-all-fixed", random_model(8, 4, 5, fixed_contact_fraction=1.0)))
    for seed in range(10):  # 20 planar ones
        for nc, nj in ((2, 3), (4, 5)):
            out.append((f"planar-{seed}-{nc}x{nj}", random_planar_model(seed, nc, nj)))
    return out


SYSTEMS = _systems()


def _amax(a, floor: float = 1.0) -> float:
    return max([floor] + ([float(np.abs(a).max())] if np.size(a) else []))


def _assert_batch_matches(mats, bd, b: int, system, label: str) -> None:
    """Point ``b`` of a batch equals the one-at-a-time ``system`` (built and decomposed on its own)."""
    dec = decompose(system)
    np.testing.assert_allclose(mats.G[b], system.G, rtol=1e-12, atol=1e-12 * _amax(system.G), err_msg=f"{label}: G")
    np.testing.assert_allclose(mats.J[b], system.J, rtol=1e-12, atol=1e-12 * _amax(system.J), err_msg=f"{label}: J")
    # C = C_s + J C_q J^T summed in another order (from a J equal to rounding): entry (i, j) sums q + 1
    # terms, each at most sqrt(C_ii C_jj) (C is positive definite), so the two agree to a few (q + 1) eps
    # of that, entry by entry (a tolerance on max |C| would hide a C_s lost beside very soft joints).
    d = np.sqrt(np.diag(system.compliance))
    bound = 100 * (system.J.shape[1] + 1) * EPS * np.outer(d, d)
    excess = np.abs(mats.C[b] - system.compliance) / bound
    assert excess.max(initial=0) <= 1, f"{label}: compliance off by {excess.max():.3g} x its rounding bound"
    np.testing.assert_allclose(mats.w[b], system.wrench, rtol=0, atol=0, err_msg=f"{label}: wrench")
    got = {"h": int(bd.h[b]), "e": int(bd.e[b]), "p": int(bd.p[b]), "rank_G": int(bd.rank_G[b]),
           "rank_J": int(bd.rank_J[b]), "t": bd.t, "q": bd.q}
    want = {**{k: dec.dims[k] for k in ("h", "e", "p", "t", "q")}, "rank_G": dec.rank_G, "rank_J": dec.rank_J}
    assert got == want, label
    assert {k: bool(v[b]) for k, v in bd.properties().items()} == dec.properties, label
    np.testing.assert_allclose(bd.t_p[b], dec.t_p, rtol=TP_RTOL, atol=TP_RTOL * _amax(dec.t_p, 0.0),
                               err_msg=f"{label}: t_p")
    np.testing.assert_allclose(bd.sigma_G[b], np.linalg.svd(system.G, compute_uv=False), rtol=1e-9,
                               atol=1e-12 * _amax(system.G), err_msg=f"{label}: sigma_G")


def _assert_identities(bd) -> None:
    assert np.array_equal(bd.e + bd.p, bd.h)
    assert np.array_equal(bd.h, bd.t - bd.rank_G)
    assert np.all((bd.e >= 0) & (bd.p >= 0) & (bd.e <= np.minimum(bd.h, bd.q)))
    assert np.all(bd.rank_G <= min(bd.d, bd.t)) and np.all(bd.rank_J <= min(bd.t, bd.q))


def _edits(model: dict, B: int, rng: np.random.Generator):
    """Random new placements (unit normals), joint stiffnesses and loads for ``B`` variants."""
    planar = bool(model.get("planar"))
    n, q = len(model["contacts"]), len(model["joints"])
    P = np.array([c["position"] for c in model["contacts"]], float)
    scale = float(np.abs(P).max()) or 1.0
    pos = P[None] + rng.normal(size=(B, n, 3)) * 0.3 * scale
    nrm = rng.normal(size=(B, n, 3))
    if planar:
        pos[..., 2] = 0.0
        nrm[..., 2] = 0.0
    nrm /= np.linalg.norm(nrm, axis=-1, keepdims=True)
    k = np.array([j["stiffness"] for j in model["joints"]], float)[None] * 10 ** rng.uniform(-1, 1, (B, q))
    force, moment = (2, 1) if planar else (3, 3)
    w = rng.normal(size=(B, force + moment)) * np.array([1.0] * force + [scale] * moment)
    return pos, nrm, k, w


def _edited(model: dict, pos, nrm, k, w) -> dict:
    m = copy.deepcopy(model)
    for c, p, nn in zip(m["contacts"], pos, nrm):
        c["position"], c["normal"] = p.tolist(), nn.tolist()
    for j, kk in zip(m["joints"], k):
        j["stiffness"] = float(kk)
    m["load"] = {"wrench": w.tolist()}
    return m


def _rigid_normal_model() -> dict:
    """The simple gripper with a ``structural_compliance``: its contacts' compliances, except that c1's
    normal force (``fy``; c1 sits at (0, 0, 100) with normal +y) has none.  There only the servo of
    j1 (revolute about the x axis through the origin) gives, so ``C = C_s + J C_q J^T`` is positive
    definite as long as j1 moves c1 along its normal: wherever c1 is off the x axis.  With c1 on the
    axis, J's row of c1.fy is zero, C is singular and no stiffness K exists: a genuine failing point."""
    m = preset_model(GRIPPER)
    system = load_model(m)
    assert system.layout[1] == {"contact": "c1", "component": "fy", "kind": "force"}
    cs = np.diag(system.Cs).copy()
    cs[1] = 0.0
    for c in m["contacts"]:
        c.pop("compliance")
    m["structural_compliance"] = np.diag(cs).tolist()
    return m


# ------------------------------------------------------------------- batched == one at a time
@pytest.mark.parametrize("label,model", SYSTEMS, ids=[s[0] for s in SYSTEMS])
def test_batch_of_the_unchanged_system_is_the_system(label, model):
    system = load_model(model)
    mats = batch_matrices(system, batch=2)
    assert mats.G.shape == (2,) + system.G.shape and mats.C.shape == (2,) + system.compliance.shape
    bd = decompose_batch(mats)
    for b in range(2):
        _assert_batch_matches(mats, bd, b, system, label)
    _assert_identities(bd)


@pytest.mark.parametrize("label,model", SYSTEMS, ids=[s[0] for s in SYSTEMS])
def test_batch_of_edited_systems_is_load_model_of_the_edits(label, model):
    """Contacts moved (positions and normals), joint stiffnesses and the load changed."""
    system = load_model(model)
    rng = np.random.default_rng(zlib.crc32(label.encode()))
    B = 4
    pos, nrm, k, w = _edits(model, B, rng)
    mats = batch_matrices(system, pos, nrm, k, w)
    bd = decompose_batch(mats)
    for b in range(B):
        _assert_batch_matches(mats, bd, b, load_model(_edited(model, pos[b], nrm[b], k[b], w[b])), f"{label}[{b}]")
    _assert_identities(bd)


@pytest.mark.parametrize("pid", [GRIPPER, "two_arm_hug", PLANAR])
def test_batch_of_partial_edits(pid):
    """Only some inputs given (the others the base system's), and only one contact moved."""
    model = preset_model(pid)
    system = load_model(model)
    pos, nrm, k, w = _edits(model, 3, np.random.default_rng(5))
    pos[:, 1:], nrm[:, 1:] = system.geometry.contact_positions[1:], system.geometry.contact_normals[1:]
    for kwargs in ({"positions": pos, "normals": nrm}, {"stiffness": k}, {"wrench": w}):
        mats = batch_matrices(system, **kwargs)
        bd = decompose_batch(mats)
        for b in range(3):
            m = _edited(model, pos[b] if "positions" in kwargs else system.geometry.contact_positions,
                        nrm[b] if "normals" in kwargs else system.geometry.contact_normals,
                        k[b] if "stiffness" in kwargs else [j["stiffness"] for j in model["joints"]],
                        w[b] if "wrench" in kwargs else system.wrench)
            _assert_batch_matches(mats, bd, b, load_model(m), f"{pid} {sorted(kwargs)}[{b}]")


@pytest.mark.parametrize("seed", range(8))
def test_batch_of_degenerate_placements(seed):
    """Contacts moved onto one point or onto a line (indeterminate G, rank boundaries) and mixed with
    generic placements in one batch: the batch groups them by rank and agrees point by point."""
    model = random_model(300 + seed, 3, 4, models=["hard_finger", "frictionless", "soft_finger"])
    system = load_model(model)
    P, N = system.geometry.contact_positions, system.geometry.contact_normals
    pos = np.stack([P, np.repeat(P[:1], 3, 0), P[[0, 0, 0]] * np.array([[1.0], [2.0], [-1.5]]), P[[1, 0, 2]]])
    nrm = np.stack([N, N, N, N[[2, 1, 0]]])
    mats = batch_matrices(system, pos, nrm)
    bd = decompose_batch(mats)
    assert len(set(bd.rank_G.tolist())) >= 2  # several rank groups in one batch
    for b in range(len(pos)):
        _assert_batch_matches(mats, bd, b, load_model(_edited(model, pos[b], nrm[b],
                                                              [j["stiffness"] for j in model["joints"]],
                                                              system.wrench)), f"seed {seed}[{b}]")
    _assert_identities(bd)


def test_batch_with_structural_compliance():
    model = random_model(11, 3, 4)
    t = load_model(model).G.shape[1]
    x = np.random.default_rng(0).normal(size=(t, t))
    for c in model["contacts"]:
        c.pop("compliance")
    model["structural_compliance"] = (1e-3 * x @ x.T + 1e-4 * np.eye(t)).tolist()
    system = load_model(model)
    pos, nrm, k, w = _edits(model, 3, np.random.default_rng(1))
    mats = batch_matrices(system, pos, nrm, k, w)
    bd = decompose_batch(mats)
    for b in range(3):
        _assert_batch_matches(mats, bd, b, load_model(_edited(model, pos[b], nrm[b], k[b], w[b])), f"[{b}]")


def test_decompose_batch_of_a_1e_12_joint_stiffness_is_the_one_at_a_time_decomposition():
    """The smallest stiffness a model allows makes C span 18 orders of magnitude; K and t_p come from
    C_s and C_q (never inverting C): the point decomposes, as load_model + decompose does (which
    warns that it is ill-conditioned)."""
    model = preset_model(GRIPPER)
    system = load_model(model)
    k = np.array([[100.0], [1e-12], [10.0]])
    mats = batch_matrices(system, stiffness=k)
    bd = decompose_batch(mats)
    for b in range(3):
        m = copy.deepcopy(model)
        m["joints"][0]["stiffness"] = float(k[b, 0])
        one = load_model(m)
        _assert_batch_matches(mats, bd, b, one, f"stiffness {k[b, 0]:g}")
        ill = [w for w in decompose(one).warnings if w.startswith("ill-conditioned")]
        assert bool(ill) == (b == 1), (k[b, 0], ill)
    _assert_identities(bd)


def test_decompose_batch_singular_compliance_names_the_point():
    """c1 moved onto j1's axis in a base with a rigid direction (see :func:`_rigid_normal_model`)."""
    model = _rigid_normal_model()
    system = load_model(model)
    decompose(system)  # the base decomposes
    P, N = system.geometry.contact_positions, system.geometry.contact_normals
    pos = np.stack([P, P, P])
    pos[1, 0] = [0.0, 0.0, 0.0]  # point 1: c1 on the axis
    pos[2, 0] = [0.0, 0.0, -40.0]  # point 2: below it, off the axis
    with pytest.raises(PhysicsError) as exc:
        decompose_batch(batch_matrices(system, positions=pos))
    assert exc.value.field == "batch[1]" and "compliance" in exc.value.msg
    # the one-at-a-time path refuses that point too ...
    w, k = system.wrench, [j["stiffness"] for j in model["joints"]]
    with pytest.raises(PhysicsError) as exc:
        decompose(load_model(_edited(model, pos[1], N, k, w)))
    assert "compliance" in exc.value.msg and "singular" in exc.value.msg
    # ... and the other two are fine, batched without it
    good = pos[[0, 2]]
    mats = batch_matrices(system, positions=good)
    bd = decompose_batch(mats)
    for b in range(2):
        _assert_batch_matches(mats, bd, b, load_model(_edited(model, good[b], N, k, w)), f"[{b}]")


def test_batch_matrices_bad_inputs():
    system = load_model(preset_path(GRIPPER))
    P = system.geometry.contact_positions
    with pytest.raises(ValueError, match="batch sizes differ"):
        batch_matrices(system, positions=np.stack([P, P]), stiffness=np.ones((3, 1)))
    for k in ([[0.0]], [[-1.0]], [[np.inf]], [[1.0, 2.0]]):
        with pytest.raises(ValueError, match="stiffness"):
            batch_matrices(system, stiffness=np.array(k))
    raw = load_model({"matrices": {"G": system.G.tolist(), "J": system.J.tolist(), "K": system.K.tolist()}})
    with pytest.raises(ValueError, match="geometry"):
        batch_matrices(raw)


# ------------------------------------------------------------------------------ sweep files
def _sweep(base=None, parameters=None, **kw) -> dict:
    return {"base": base or {"preset": GRIPPER},
            "parameters": parameters or [{"kind": "contact_surface", "contact": "c1"}], **kw}


def _model_without(key: str, pid: str = GRIPPER) -> dict:
    m = preset_model(pid)
    m.pop(key)
    return m


def _with_shape(pid: str, shape: dict) -> dict:
    m = preset_model(pid)
    m["object"] = {"shape": shape}
    return m


STIFF = {"kind": "joint_stiffness", "joints": ["j1"]}
BAD_SWEEPS = [
    ("unknown contact (surface)", _sweep(parameters=[{"kind": "contact_surface", "contact": "nope"}]),
     ("parameters", 0, "contact"), "nope"),
    ("unknown contact (path)", _sweep(parameters=[{"kind": "contact_path", "contact": "nope",
                                                   "points": [[0, 0, 0], [1, 0, 0]]}]),
     ("parameters", 0, "contact"), "nope"),
    ("unknown contact (friction)", _sweep(parameters=[{"kind": "friction", "contacts": ["c1", "nope"], "values": [1]}]),
     ("parameters", 0, "contacts"), "nope"),
    ("unknown joint", _sweep(parameters=[{**STIFF, "joints": ["j1", "nope"], "values": [1]}]),
     ("parameters", 0, "joints"), "nope"),
    ("both values and range", _sweep(parameters=[{**STIFF, "values": [1], "range": {"min": 1, "max": 2}}]),
     ("parameters", 0, "joint_stiffness"), "exactly one of 'values' and 'range'"),
    ("neither values nor range", _sweep(parameters=[{"kind": "load", "component": "fx"}]),
     ("parameters", 0, "load"), "exactly one of 'values' and 'range'"),
    ("log range with min 0", _sweep(parameters=[{**STIFF, "range": {"min": 0, "max": 2, "scale": "log"}}]),
     ("parameters", 0, "joint_stiffness", "range"), "min > 0"),
    ("log range with min < 0",
     _sweep(parameters=[{"kind": "friction", "range": {"min": -1, "max": 2, "scale": "log"}}]),
     ("parameters", 0, "friction", "range"), "min > 0"),
    ("range max < min", _sweep(parameters=[{"kind": "load", "component": "fx", "range": {"min": 3, "max": 2}}]),
     ("parameters", 0, "load", "range"), "max must be >= min"),
    ("too many grid points", _sweep(parameters=[{"kind": "load", "component": "fx", "range": {"min": 0, "max": 1}},
                                                {"kind": "load", "component": "fy", "range": {"min": 0, "max": 1}}],
                                    sampling={"points": 1001}),
     ("sampling",), str(MAX_POINTS)),
    ("too many random samples", _sweep(sampling={"method": "random", "samples": MAX_POINTS + 1}),
     ("sampling", "samples"), ""),
    ("fz on a planar model", _sweep(base={"preset": PLANAR}, parameters=[{"kind": "load", "component": "fz",
                                                                         "values": [1]}]),
     ("parameters", 0, "component"), "fx, fy, mz"),
    ("mx on a planar model", _sweep(base={"preset": PLANAR}, parameters=[{"kind": "load", "component": "mx",
                                                                         "values": [1]}]),
     ("parameters", 0, "component"), "planar"),
    ("unknown load component", _sweep(parameters=[{"kind": "load", "component": "fw", "values": [1]}]),
     ("parameters", 0, "load", "component"), ""),
    ("surface sweep without an object", _sweep(base={"model": _model_without("object")}),
     ("object", "shape"), "shape"),
    ("surface sweep on a mesh", _sweep(base={"model": _with_shape(GRIPPER, {"type": "mesh", "file": "x.stl"})}),
     ("object", "shape", "type"), "mesh"),
    ("planar surface sweep on a convex hull",
     _sweep(base={"model": _with_shape(PLANAR, {"type": "convex_hull", "points": [[0, 0, 0], [1, 0, 0], [0, 1, 0],
                                                                                  [0, 0, 1]]})}),
     ("object", "shape", "type"), "planar"),
    ("planar surface sweep on a lying cylinder",
     _sweep(base={"model": _with_shape(PLANAR, {"type": "cylinder", "radius": 1, "height": 1, "axis": [1, 0, 0]})}),
     ("object", "shape", "axis"), "along z"),
    ("planar path out of the plane", _sweep(base={"preset": PLANAR}, parameters=[
        {"kind": "contact_path", "contact": "c1", "points": [[1, 0, 0], [0, 1, 0.5]]}]),
     ("parameters", 0), "z = 0"),
    ("planar path normal out of the plane", _sweep(base={"preset": PLANAR}, parameters=[
        {"kind": "contact_path", "contact": "c1", "points": [[1, 0, 0], [0, 1, 0]], "normal": [0, 0, 1]}]),
     ("parameters", 0), "z = 0"),
    ("zero path normal", _sweep(parameters=[{"kind": "contact_path", "contact": "c1",
                                             "points": [[0, 0, 0], [1, 0, 0]], "normal": [0, 0, 0]}]),
     ("parameters", 0, "normal"), "zero"),
    ("path of one point", _sweep(parameters=[{"kind": "contact_path", "contact": "c1", "points": [[0, 0, 0]]}]),
     ("parameters", 0, "contact_path", "points"), ""),
    ("contact placed twice", _sweep(parameters=[{"kind": "contact_surface", "contact": "c1"},
                                                {"kind": "contact_path", "contact": "c1",
                                                 "points": [[0, 0, 0], [1, 0, 0]]}]),
     ("parameters",), "one parameter"),
    ("non-positive stiffness", _sweep(parameters=[{**STIFF, "values": [1, 0]}]), ("parameters", 0), "positive"),
    ("negative friction", _sweep(parameters=[{"kind": "friction", "range": {"min": -0.5, "max": 1}}]),
     ("parameters", 0), ">= 0"),
    ("unknown parameter kind", _sweep(parameters=[{"kind": "mass", "values": [1]}]), ("parameters", 0), "kind"),
    ("unknown key", _sweep(parameters=[{"kind": "friction", "values": [1], "coefficient": 1}]),
     ("parameters", 0, "friction", "coefficient"), "Extra"),
    ("no parameters", _sweep(parameters=[]) | {"parameters": []}, ("parameters",), "at least 1"),
    ("seven parameters", _sweep(parameters=[{"kind": "friction", "values": [1]}] * 7), ("parameters",), "at most 6"),
    ("unknown output", _sweep(outputs=["dims", "forces"]), ("outputs", 1), ""),
    ("no outputs", _sweep(outputs=[]), ("outputs",), ""),
    ("zero grid points", _sweep(sampling={"points": 0}), ("sampling", "points"), ""),
    ("unknown sampling method", _sweep(sampling={"method": "sobol"}), ("sampling", "method"), ""),
    ("non-finite value", _sweep(parameters=[{"kind": "load", "component": "fx", "values": [float("nan")]}]),
     ("parameters", 0, "load", "values", 0), ""),
    ("both preset and model", _sweep(base={"preset": GRIPPER, "model": preset_model(GRIPPER)}), ("base",),
     "exactly one of 'preset' and 'model'"),
    ("unknown preset", _sweep(base={"preset": "no_such_preset"}), ("base", "preset"), "no_such_preset"),
    ("base of raw matrices", _sweep(base={"model": {"matrices": {"G": [[1.0, 0.0], [0.0, 1.0]], "K": [[1.0, 0.0],
                                                                                                    [0.0, 1.0]]}}}),
     ("base",), "contacts"),
    ("invalid base model", _sweep(base={"model": {**preset_model(GRIPPER), "contacts": []}}), ("contacts",), ""),
    ("wrong version", _sweep(version=2), ("version",), ""),
]


@pytest.mark.parametrize("spec,loc,msg", [b[1:] for b in BAD_SWEEPS], ids=[b[0] for b in BAD_SWEEPS])
def test_bad_sweeps_name_the_field(spec, loc, msg):
    with pytest.raises(ModelError) as exc:
        run_sweep(spec, serial=True, progress=False)  # resolves the preset, then plans
    locs = [tuple(e["loc"]) for e in exc.value.errors]
    hit = [e for e in exc.value.errors if tuple(e["loc"])[: len(loc)] == loc]
    assert hit, f"no error at {loc}: {locs}"
    assert msg in " ".join(e["msg"] for e in hit)


def test_planar_surface_sweeps_stay_in_the_plane():
    for shape in ({"type": "sphere", "radius": 2.0}, {"type": "box", "size": [2.0, 3.0, 1.0]},
                  {"type": "cylinder", "radius": 1.5, "height": 0.2}):
        model = _with_shape(PLANAR, shape)
        p = plan(_sweep(base={"model": model}, sampling={"points": 23}), model)
        assert p.n_points == 23
        assert np.all(p.columns["c1.z"] == 0) and np.all(p.columns["c1.nz"] == 0), shape
        rows = evaluate(p)
        assert all(r["error"] == "" and r["t"] == 4 for r in rows), shape


def test_grid_is_every_combination_in_order():
    spec = _sweep(parameters=[{"kind": "contact_surface", "contact": "c1"},
                              {**STIFF, "range": {"min": 1, "max": 100, "scale": "log"}},
                              {"kind": "load", "component": "fz", "values": [0.0, -1.0]}],
                  sampling={"points": 4})
    p = plan(spec, preset_model(GRIPPER))
    assert p.n_points == 4 * 4 * 2
    np.testing.assert_allclose(np.unique(p.columns["stiffness.j1"]), [1.0, 100 ** (1 / 3), 100 ** (2 / 3), 100.0])
    np.testing.assert_array_equal(p.columns["load.fz"][:4], [0.0, -1.0, 0.0, -1.0])  # the last parameter fastest
    assert len({(x, y) for x, y in zip(p.columns["c1.x"], p.columns["c1.y"])}) == 4
    assert list(p.columns) == ["c1.x", "c1.y", "c1.z", "c1.nx", "c1.ny", "c1.nz", "stiffness.j1", "load.fz"]


def test_random_sampling_is_reproducible_from_the_seed():
    def cols(seed):
        spec = _sweep(parameters=[{"kind": "contact_surface", "contact": "c2"},
                                  {"kind": "friction", "values": [0.2, 0.4, 0.8]},
                                  {"kind": "load", "component": "fy", "range": {"min": -1, "max": 1}}],
                      sampling={"method": "random", "samples": 40, "seed": seed})
        return plan(spec, preset_model(GRIPPER)).columns
    a, b, c = cols(3), cols(3), cols(4)
    assert all(np.array_equal(a[k], b[k]) for k in a)
    assert not np.array_equal(a["c2.x"], c["c2.x"]) and not np.array_equal(a["load.fy"], c["load.fy"])
    assert set(a["friction.all"]) <= {0.2, 0.4, 0.8} and np.all(np.abs(a["load.fy"]) <= 1)


ALL_OUTPUTS = ("dims", "properties", "t_p", "quality", "optimal")


def _soft_joint_sweep(outputs=("dims", "properties", "t_p")) -> dict:
    """A joint stiffness of 1e-12 (valid in a model: the smallest positive number allowed) makes
    C_s + J C_q J^T span 18 orders of magnitude: an ill-conditioned point, but one that decomposes."""
    return _sweep(parameters=[{**STIFF, "values": [100.0, 1e-12, 10.0, 1.0]}], outputs=list(outputs))


def _axis_sweep(outputs=("dims", "properties", "t_p"), points: int = 5, extra=()) -> dict:
    """c1 of :func:`_rigid_normal_model` moved down the z axis from (0, 0, 100) to (0, 0, -100):
    with an odd number of ``points`` the middle one puts c1 exactly on j1's axis, where C is
    singular (the only failing point); ``extra`` parameters come after it."""
    return _sweep(base={"model": _rigid_normal_model()},
                  parameters=[{"kind": "contact_path", "contact": "c1", "points": [[0, 0, 100], [0, 0, -100]]},
                              *extra],
                  sampling={"points": points}, outputs=list(outputs))


@pytest.mark.parametrize("batched", [True, False])
def test_a_1e_12_joint_stiffness_is_an_ordinary_point(batched):
    spec = _soft_joint_sweep(ALL_OUTPUTS)
    base = preset_model(GRIPPER)
    p = plan(spec, base)
    rows = evaluate(p, batched=batched)
    assert [r["point"] for r in rows] == [0, 1, 2, 3] and rows[1]["stiffness.j1"] == 1e-12
    assert "warnings" not in rows[1] and list(rows[1]) == ["point"] + list(p.columns) + output_columns(p)
    for r in rows:
        assert r["error"] == "" and all(r[k] is not None for k in output_columns(p)), r
        dec = decompose(load_model(apply_point(base, parse_sweep(spec), r)))
        assert {k: r[k] for k in dec.dims} == dec.dims and {k: r[k] for k in dec.properties} == dec.properties
        np.testing.assert_allclose([r[f"t_p.{e['contact']}.{e['component']}"] for e in dec.layout], dec.t_p,
                                   rtol=TP_RTOL, atol=TP_RTOL * _amax(dec.t_p, 0.0))
        # rows carry no warnings: the point's own decomposition says it is ill-conditioned
        ill = [w for w in dec.warnings if w.startswith("ill-conditioned")]
        assert bool(ill) == (r["stiffness.j1"] == 1e-12), (r["stiffness.j1"], ill)
    # the batched path equals the reference path at that point too
    assert_rows_equal(rows, evaluate(p, batched=not batched), rtol=TP_RTOL)


@pytest.mark.parametrize("batched", [True, False])
def test_a_singular_point_gets_an_error_and_the_others_are_fine(batched):
    spec = _axis_sweep(ALL_OUTPUTS)
    base = spec["base"]["model"]
    p = plan(spec, base)
    rows = evaluate(p, batched=batched)
    assert [r["point"] for r in rows] == [0, 1, 2, 3, 4]
    assert [r["c1.z"] for r in rows] == [100.0, 50.0, 0.0, -50.0, -100.0]
    bad = rows[2]
    assert "compliance" in bad["error"] and "singular" in bad["error"]
    assert all(bad[k] is None for k in output_columns(p) if k != "error")
    # the other points, evaluated on their own (one batch without the failing point), give the same rows
    keep = [0, 1, 3, 4]
    good = evaluate(dataclasses.replace(p, columns={k: v[keep] for k, v in p.columns.items()}, n_points=4),
                    batched=batched)
    assert all(g["error"] == "" for g in good)
    for r, g in zip([rows[i] for i in keep], good):
        assert r["error"] == ""
        assert_rows_equal([dict(r, point=0)], [dict(g, point=0)], rtol=TP_RTOL)
    # the row of the failing point still gives its model (which fails on its own, the same way)
    with pytest.raises(PhysicsError) as exc:
        decompose(load_model(apply_point(base, parse_sweep(spec), bad)))
    assert "compliance" in exc.value.msg and "singular" in exc.value.msg


# ---------------------------------------------------------------------------------- surfaces
def _samples(shape: dict, n: int, planar=False, seed=None, center=(0.0, 0.0, 0.0)):
    obj = {"shape": shape, "center": list(center)}
    return surface_samples(obj, n, planar, None if seed is None else np.random.default_rng(seed))


def _axis_frame(axis):
    return np.asarray(axis, float) / np.linalg.norm(axis)


SHAPES_3D = [
    {"type": "sphere", "radius": 7.0},
    {"type": "box", "size": [2.0, 5.0, 11.0]},
    {"type": "cylinder", "radius": 3.0, "height": 10.0},
    {"type": "cylinder", "radius": 30.0, "height": 120.0, "axis": [1.0, 2.0, -0.5]},
    {"type": "convex_hull", "points": np.random.default_rng(2).normal(size=(25, 3)).tolist()},
]
CENTER = (1.0, -2.0, 3.5)


def _inside(shape: dict, x: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Signed 'depth' test: True where ``x`` is strictly inside the solid."""
    kind = shape["type"]
    if kind == "sphere":
        return np.linalg.norm(x - c, axis=1) < shape["radius"]
    if kind == "box":
        return np.all(np.abs(x - c) < 0.5 * np.asarray(shape["size"]), axis=1)
    if kind == "cylinder":
        a = _axis_frame(shape.get("axis", [0, 0, 1]))
        rel = x - c
        along = rel @ a
        radial = np.linalg.norm(rel - np.outer(along, a), axis=1)
        return (radial < shape["radius"]) & (np.abs(along) < 0.5 * shape["height"])
    from scipy.spatial import ConvexHull

    eq = ConvexHull(np.asarray(shape["points"])).equations
    return np.all(x @ eq[:, :3].T + eq[:, 3] < 0, axis=1)


def _on_surface(shape: dict, p: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Distance of each point to the surface (0 on it)."""
    kind = shape["type"]
    if kind == "sphere":
        return np.abs(np.linalg.norm(p - c, axis=1) - shape["radius"])
    if kind == "box":
        half = 0.5 * np.asarray(shape["size"])
        rel = np.abs(p - c)
        assert np.all(rel <= half * (1 + 1e-12))
        return np.min(np.abs(rel - half), axis=1)  # on (at least) one face
    if kind == "cylinder":
        a = _axis_frame(shape.get("axis", [0, 0, 1]))
        rel = p - c
        along = rel @ a
        radial = np.linalg.norm(rel - np.outer(along, a), axis=1)
        r, hh = shape["radius"], 0.5 * shape["height"]
        assert np.all(radial <= r * (1 + 1e-12)) and np.all(np.abs(along) <= hh * (1 + 1e-12))
        return np.minimum(np.abs(radial - r), np.abs(np.abs(along) - hh))  # the side or a cap
    from scipy.spatial import ConvexHull

    eq = ConvexHull(np.asarray(shape["points"])).equations
    d = p @ eq[:, :3].T + eq[:, 3]
    assert np.all(d <= 1e-9)
    return np.abs(d.max(axis=1))  # on a facet plane, inside the others


@pytest.mark.parametrize("seed", [None, 0, 17], ids=["grid", "random0", "random17"])
@pytest.mark.parametrize("shape", SHAPES_3D, ids=lambda s: s["type"] + ("-tilted" if "axis" in s else ""))
def test_surface_samples_lie_on_the_surface_with_inward_unit_normals(shape, seed):
    c = np.zeros(3) if shape["type"] == "convex_hull" else np.asarray(CENTER)  # a hull's points are absolute
    for n in (1, 2, 7, 200):
        p, nrm = _samples(shape, n, seed=seed, center=CENTER)
        assert p.shape == (n, 3) and nrm.shape == (n, 3)
        size = np.abs(p - c).max()
        assert np.all(_on_surface(shape, p, c) <= 1e-9 * size), (shape["type"], n)
        np.testing.assert_allclose(np.linalg.norm(nrm, axis=1), 1.0, atol=1e-12)
        eps = 1e-6 * size
        assert np.all(_inside(shape, p + eps * nrm, c)), (shape["type"], n, "normal points outwards")
        assert not np.any(_inside(shape, p - eps * nrm, c)), (shape["type"], n, "normal not normal to the surface")


def test_surface_normals_are_the_surface_normals():
    p, n = _samples({"type": "sphere", "radius": 2.0}, 50, center=CENTER)
    np.testing.assert_allclose(n, -(p - np.asarray(CENTER)) / 2.0, atol=1e-12)
    p, n = _samples({"type": "box", "size": [1.0, 2.0, 3.0]}, 60)
    assert np.all(np.count_nonzero(n, axis=1) == 1)  # axis-aligned face normals
    ax = np.argmax(np.abs(n), axis=1)
    np.testing.assert_allclose(p[np.arange(60), ax], -n[np.arange(60), ax] * np.array([0.5, 1.0, 1.5])[ax])


def test_grid_surface_samples_spread_by_area():
    shape = {"type": "box", "size": [1.0, 2.0, 4.0]}
    p, n = _samples(shape, 700)
    areas = {0: 8.0, 1: 4.0, 2: 2.0}  # faces normal to x, y, z (two of each)
    for ax, area in areas.items():
        for sgn in (1, -1):
            count = np.count_nonzero(n[:, ax] == -sgn)
            assert abs(count - 700 * area / 28.0) <= 1, (ax, sgn, count)
    p, _ = _samples({"type": "sphere", "radius": 1.0}, 400)
    assert abs(np.mean(p[:, 2] > 0) - 0.5) < 0.01 and np.linalg.norm(p.mean(axis=0)) < 0.01


@pytest.mark.parametrize("shape", SHAPES_3D + [{"type": "sphere", "radius": 1.0}], ids=lambda s: s["type"])
def test_surface_samples_are_deterministic_and_random_reproducible(shape):
    a = _samples(shape, 37)
    b = _samples(shape, 37)
    assert all(np.array_equal(x, y) for x, y in zip(a, b))
    r1, r2, r3 = _samples(shape, 37, seed=5), _samples(shape, 37, seed=5), _samples(shape, 37, seed=6)
    assert all(np.array_equal(x, y) for x, y in zip(r1, r2))
    assert not np.array_equal(r1[0], r3[0]) and not np.array_equal(r1[0], a[0])


@pytest.mark.parametrize("seed", [None, 3])
@pytest.mark.parametrize("shape", [{"type": "sphere", "radius": 2.0}, {"type": "box", "size": [2.0, 3.0, 9.0]},
                                   {"type": "cylinder", "radius": 1.5, "height": 4.0}], ids=lambda s: s["type"])
def test_planar_surface_samples_are_on_the_outline_in_z0(shape, seed):
    c = np.array([0.5, -1.0, 0.0])
    p, n = _samples(shape, 41, planar=True, seed=seed, center=tuple(c))
    assert p.shape == (41, 3)
    assert np.all(p[:, 2] == 0) and np.all(n[:, 2] == 0)
    np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0, atol=1e-12)
    rel = (p - c)[:, :2]
    if shape["type"] == "box":
        # On the perimeter, and the normal is the inward normal of a side the point is on.  (The
        # even walk along the perimeter can land exactly on a corner, e.g. 41 points on a 2 x 3
        # rectangle: point 20 is (-1, 1.5), with the left side's normal; so no strict "inside" test.)
        half = 0.5 * np.asarray(shape["size"][:2])
        assert np.all(np.abs(rel) <= half + 1e-12)
        assert np.all(np.count_nonzero(n[:, :2], axis=1) == 1)
        ax = np.argmax(np.abs(n[:, :2]), axis=1)
        k = np.arange(len(p))
        np.testing.assert_allclose(rel[k, ax], -n[k, ax] * half[ax], atol=1e-12)
    else:
        r = shape["radius"]
        np.testing.assert_allclose(np.linalg.norm(rel, axis=1), r, rtol=1e-12)
        np.testing.assert_allclose(n[:, :2], -rel / r, atol=1e-12)
    if seed is None:  # even along the outline: consecutive grid points are equally far apart
        perim = np.linalg.norm(np.diff(np.vstack([p, p[:1]]), axis=0), axis=1)
        if shape["type"] != "box":
            np.testing.assert_allclose(perim, perim[0], rtol=1e-9)


def test_surface_samples_refuse_what_they_cannot_sample():
    with pytest.raises(ModelError) as exc:
        surface_samples({}, 3, False, None)
    assert exc.value.errors[0]["loc"] == ("object", "shape")
    with pytest.raises(ModelError):
        surface_samples({"shape": {"type": "mesh", "file": "x.stl"}}, 3, False, None)
    with pytest.raises(ModelError):
        surface_samples({"shape": {"type": "cylinder", "radius": 1, "height": 1, "axis": [0, 1, 0]}}, 3, True, None)


# ------------------------------------------------------------------------ evaluate, run_sweep
def _row_scale(row: dict, prefix: str) -> float:
    return max([abs(v) for k, v in row.items() if k.startswith(prefix) and isinstance(v, float)] + [0.0])


def assert_rows_equal(a: list[dict], b: list[dict], rtol: float = 0.0) -> None:
    """Same rows, same keys, same values; ``rtol`` > 0: floats up to that (``t_p`` relative to the
    row's largest load share), otherwise exactly (NaN equal to NaN)."""
    assert len(a) == len(b)
    for x, y in zip(a, b):
        assert list(x) == list(y), "columns differ"
        tp = max(_row_scale(x, "t_p."), _row_scale(y, "t_p."))
        for k in x:
            u, v = x[k], y[k]
            if isinstance(u, float) and isinstance(v, float):
                if math.isnan(u) or math.isnan(v):
                    assert math.isnan(u) and math.isnan(v), (x["point"], k, u, v)
                elif rtol:
                    atol = rtol * tp if k.startswith("t_p.") else 1e-10
                    assert math.isclose(u, v, rel_tol=rtol, abs_tol=atol), (x["point"], k, u, v)
                else:
                    assert u == v, (x["point"], k, u, v)
            else:
                assert type(u) is type(v) and u == v, (x["point"], k, u, v)


EVAL_SWEEPS = {
    "gripper surface + stiffness + load": (_sweep(parameters=[
        {"kind": "contact_surface", "contact": "c1"},
        {**STIFF, "range": {"min": 1, "max": 1e4, "scale": "log"}},
        {"kind": "load", "component": "mx", "values": [0.0, 250.0]}],
        sampling={"points": 4}, outputs=["dims", "properties", "t_p", "quality"])),
    "power grasp path, random": _sweep(base={"preset": "three_finger_power_grasp"}, parameters=[
        {"kind": "contact_path", "contact": "index_tip", "points": [[0, 30, 30], [40, 0, 42], [60, -30, 30]],
         "normal": [0, -1, -1]},
        {"kind": "joint_stiffness", "joints": ["index_mcp", "index_pip"], "range": {"min": 100, "max": 1e4}}],
        sampling={"method": "random", "samples": 30, "seed": 9}),
    "hug surface with friction and optimum": _sweep(base={"preset": "two_arm_hug"}, parameters=[
        {"kind": "contact_surface", "contact": "r_hand"}, {"kind": "friction", "values": [0.2, 0.9]}],
        sampling={"points": 5}, outputs=["dims", "properties", "t_p", "quality", "optimal"]),
    "planar surface, load": _sweep(base={"preset": PLANAR}, parameters=[
        {"kind": "contact_surface", "contact": "c2"},
        {"kind": "load", "component": "mz", "range": {"min": -1, "max": 1}}],
        sampling={"points": 7}, outputs=["dims", "properties", "t_p", "quality", "optimal"]),
    "kerr-roth random surface": _sweep(base={"preset": "kerr_roth_7_5"}, parameters=[
        {"kind": "contact_surface", "contact": "c1"}, {"kind": "contact_surface", "contact": "c2"}],
        sampling={"method": "random", "samples": 25, "seed": 1}),
    "1e-12 joint stiffness": _soft_joint_sweep(),
    "contact on the joint axis (a failing point)": _axis_sweep(ALL_OUTPUTS),
}


@pytest.mark.parametrize("name", list(EVAL_SWEEPS))
def test_batched_evaluate_equals_the_reference_path(name):
    spec = EVAL_SWEEPS[name]
    resolved = resolve_base(spec)
    p = plan(dict(resolved, base={"model": resolved["base"]["model"]}), resolved["base"]["model"])
    fast, slow = evaluate(p, batched=True), evaluate(p, batched=False)
    assert_rows_equal(fast, slow, rtol=TP_RTOL)
    assert [r["point"] for r in fast] == list(range(p.n_points))
    for r in fast:
        if not r["error"] and "dims" in p.sweep.outputs:
            assert r["e"] + r["p"] == r["h"]
    if "failing point" in name:
        assert [r["point"] for r in fast if r["error"]] == [2]
    else:
        assert not any(r["error"] for r in fast)
    # chunks of any size give the same rows as the whole range, bit for bit (also when some
    # chunks contain a failing point: their other points are still evaluated batched)
    for size in (1, 4):
        assert_rows_equal([r for a, b in chunks(p.n_points, size) for r in evaluate(p, a, b)], fast)


def test_the_table_does_not_depend_on_the_chunk_size():
    """run_sweep's default chunk size depends on the number of workers; a chunk with a failing
    point must not change the other points' rows (20 loads x 5 placements of c1: every fifth
    point, c1 on j1's axis, fails)."""
    spec = _axis_sweep(["dims", "t_p"])
    spec["parameters"].insert(0, {"kind": "load", "component": "fy", "values": np.linspace(-1, 1, 20).tolist()})
    ref = run_sweep(spec, serial=True, progress=False)  # chunks of 13: most mix good and failing points
    assert len(ref.rows) == 100
    assert [r["point"] for r in ref.rows if r["error"]] == list(range(2, 100, 5))
    assert all(r["c1.z"] == 0.0 for r in ref.rows if r["error"])
    for size in (1, 7, 100):
        assert_rows_equal(run_sweep(spec, serial=True, progress=False, chunk_size=size).rows, ref.rows)


def test_rows_give_back_their_models():
    table = run_sweep(EVAL_SWEEPS["gripper surface + stiffness + load"], serial=True, progress=False)
    for i in (0, 13, len(table.rows) - 1):
        row = table.rows[i]
        dec = decompose(load_model(table.model_of(i)))
        assert {k: row[k] for k in dec.dims} == dec.dims
        np.testing.assert_allclose(dec.t_p, [row[f"t_p.{e['contact']}.{e['component']}"] for e in dec.layout],
                                   rtol=TP_RTOL, atol=TP_RTOL * np.abs(dec.t_p).max())
        m = table.model_of(row)
        c1 = next(c for c in m["contacts"] if c["name"] == "c1")
        assert c1["position"] == [row["c1.x"], row["c1.y"], row["c1.z"]]
        assert m["joints"][0]["stiffness"] == row["stiffness.j1"] and m["load"]["wrench"][3] == row["load.mx"]


def test_serial_run_sweep_batched_equals_unbatched():
    spec = EVAL_SWEEPS["hug surface with friction and optimum"]
    a = run_sweep(spec, serial=True, progress=False, chunk_size=3)
    b = run_sweep(spec, serial=True, progress=False, batched=False)
    assert a.columns == b.columns and a.sweep == b.sweep
    assert_rows_equal(a.rows, b.rows, rtol=TP_RTOL)
    assert a.columns[0] == "point" and a.columns[-1] == "error" and set(a.columns) == set(a.rows[0])


@pytest.fixture(scope="module")
def cluster():
    """A local Dask cluster like run_sweep's own (2 worker processes, 1 thread each), once per module."""
    from dask.distributed import LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                      silence_logs=40) as c:
        yield c


# c1 at 7 places along the z axis (the middle one on j1's axis: failing points), 3 stiffnesses, 2 frictions
ISSUE_SWEEP = _axis_sweep(ALL_OUTPUTS, points=7, extra=[{**STIFF, "values": [1.0, 100.0, 1000.0]},
                                                         {"kind": "friction", "values": [0.3, 1.0]}])


@pytest.mark.slow
def test_a_small_sweep_on_a_local_cluster_gives_the_same_table_as_the_serial_loop(cluster):
    calls = []
    serial = run_sweep(ISSUE_SWEEP, serial=True, progress=False)
    dist = run_sweep(ISSUE_SWEEP, scheduler=cluster.scheduler_address, chunk_size=5, progress=False,
                     on_progress=lambda done, total: calls.append((done, total)))
    assert len(serial.rows) == 7 * 3 * 2 == len(dist.rows)
    assert dist.columns == serial.columns and dist.sweep == serial.sweep
    assert_rows_equal(dist.rows, serial.rows)  # exactly, in point order
    assert len(calls) == len(chunks(42, 5)) == 9 and calls[-1] == (42, 42)
    assert [d for d, _ in calls] == sorted(d for d, _ in calls)
    assert [r["point"] for r in dist.rows if r["error"]] == list(range(18, 24))  # c1 on j1's axis
    assert all("compliance" in r["error"] and "singular" in r["error"] for r in dist.rows if r["error"])
    # the reference (one point at a time) path on the cluster, too
    slow = run_sweep(ISSUE_SWEEP, scheduler=cluster.scheduler_address, chunk_size=4, progress=False, batched=False)
    assert_rows_equal(slow.rows, serial.rows, rtol=TP_RTOL)


@pytest.mark.filterwarnings("ignore:Port 8787 is already in use:UserWarning")
@pytest.mark.slow
def test_run_sweep_on_its_own_local_cluster():
    """The default: run_sweep starts (and closes) a LocalCluster of ``workers`` processes."""
    spec = EVAL_SWEEPS["planar surface, load"]
    dist = run_sweep(spec, workers=2, chunk_size=8, progress=False)
    assert_rows_equal(dist.rows, run_sweep(spec, serial=True, progress=False).rows)


def test_progress_bar_on_stderr(capsys):
    run_sweep(EVAL_SWEEPS["1e-12 joint stiffness"], serial=True, progress=True)
    assert "sweep" in capsys.readouterr().err


# ---------------------------------------------------------------------------------- tables
@pytest.fixture(scope="module")
def table() -> SweepTable:
    return run_sweep(ISSUE_SWEEP, serial=True, progress=False)


@pytest.mark.parametrize("suffix", [".parquet", ".csv", ".txt"])
def test_table_round_trips(table, tmp_path, suffix):
    out = table.write(tmp_path / f"t{suffix}")
    assert out == tmp_path / f"t{suffix}" and out.exists()
    assert out.read_bytes()[:4] == (b"PAR1" if suffix == ".parquet" else b"# gr")
    for source in (out, str(out), out.read_bytes()):
        back = SweepTable.read(source)
        assert back.columns == table.columns and back.sweep == table.sweep
        assert_rows_equal(back.rows, table.rows)
    assert back.model_of(5) == table.model_of(5)


def test_parquet_unavailable_writes_csv(table, tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "pyarrow", None)  # `import pyarrow` raises ImportError
    out = table.write(tmp_path / "t.parquet")
    assert out == tmp_path / "t.csv" and out.exists() and not (tmp_path / "t.parquet").exists()
    assert "pyarrow" in capsys.readouterr().err
    back = SweepTable.read(out)
    assert back.columns == table.columns
    assert_rows_equal(back.rows, table.rows)


def test_reading_something_else_fails(tmp_path):
    (tmp_path / "x.csv").write_text("a,b\n1,2\n")
    with pytest.raises(ValueError, match="not a grasp-explorer sweep table"):
        SweepTable.read(tmp_path / "x.csv")
    import pyarrow as pa
    import pyarrow.parquet as pq

    pq.write_table(pa.table({"a": [1]}), tmp_path / "x.parquet")
    with pytest.raises(ValueError, match="not a grasp-explorer sweep table"):
        SweepTable.read(tmp_path / "x.parquet")


# ------------------------------------------------------------------------------------- CLI
def _cli(*args, timeout=180):
    return subprocess.run([sys.executable, "-m", "grasp_explorer.cli", "sweep", *map(str, args)], cwd=ROOT,
                          capture_output=True, text=True, timeout=timeout)


CLI_SWEEP = _sweep(base={"preset": PLANAR}, parameters=[{"kind": "contact_surface", "contact": "c1"},
                                                        {"kind": "friction", "values": [0.1, 0.6]}],
                   sampling={"points": 5}, outputs=["dims", "properties", "t_p", "optimal"])


@pytest.mark.slow
def test_cli_sweep_serial_and_on_a_local_cluster(tmp_path):
    spec = tmp_path / "sweep.json"
    spec.write_text(json.dumps(CLI_SWEEP))
    ref = run_sweep(CLI_SWEEP, serial=True, progress=False)
    out = _cli(spec, "--out", tmp_path / "serial.parquet", "--serial")
    assert out.returncode == 0, out.stderr
    assert "10 points" in out.stdout and "serial.parquet" in out.stdout
    back = SweepTable.read(tmp_path / "serial.parquet")
    assert back.columns == ref.columns
    assert_rows_equal(back.rows, ref.rows)
    out = _cli(spec, "--out", tmp_path / "dask.csv", "--workers", "2", "--chunk-size", "3", "--no-progress")
    assert out.returncode == 0, out.stderr
    assert "sweep:" not in out.stderr  # no progress bar
    back = SweepTable.read(tmp_path / "dask.csv")
    assert back.columns == ref.columns
    assert_rows_equal(back.rows, ref.rows)


def test_cli_reports_failing_points(tmp_path):
    spec = tmp_path / "sweep.json"
    spec.write_text(json.dumps(_axis_sweep()))
    out = _cli(spec, "--out", tmp_path / "o.csv", "--serial", "--no-progress")
    assert out.returncode == 0, out.stderr
    assert "5 points" in out.stdout and "1 points could not be decomposed" in out.stdout
    back = SweepTable.read(tmp_path / "o.csv")
    assert [r["point"] for r in back.rows if r["error"]] == [2] and "singular" in back.rows[2]["error"]


def test_cli_reports_no_failing_points_for_a_1e_12_joint_stiffness(tmp_path):
    spec = tmp_path / "sweep.json"
    spec.write_text(json.dumps(_soft_joint_sweep()))
    out = _cli(spec, "--out", tmp_path / "o.csv", "--serial", "--no-progress")
    assert out.returncode == 0, out.stderr
    assert "4 points" in out.stdout and "could not be decomposed" not in out.stdout


@pytest.mark.parametrize("content,field", [
    (json.dumps(_sweep(parameters=[{"kind": "contact_surface", "contact": "nope"}])), "parameters[0].contact"),
    (json.dumps(_sweep(parameters=[{**STIFF, "range": {"min": 0, "max": 1, "scale": "log"}}])),
     "parameters[0].joint_stiffness.range"),
    (json.dumps(_sweep(base={"preset": "nope"})), "base.preset"),
    ("{not json", "sweep"),
    ("[1, 2]", "sweep"),
    (None, "sweep"),  # no such file
])
def test_cli_bad_sweep_file_exits_2_naming_the_field(tmp_path, content, field):
    spec = tmp_path / "sweep.json"
    if content is not None:
        spec.write_text(content)
    out = _cli(spec, "--out", tmp_path / "o.parquet", "--serial")
    assert out.returncode == 2, (out.stdout, out.stderr)
    assert f"error: {field}" in out.stderr
    assert "Traceback" not in out.stderr and not (tmp_path / "o.parquet").exists()


# ------------------------------------------------------------------ problems found while testing (fixed)
@pytest.mark.parametrize("params,loc", [
    ([{"kind": "load", "component": "fx", "values": [0.0, 5.0]},
      {"kind": "load", "component": "fx", "values": [1.0, 2.0, 3.0]}], ("parameters", 1)),
    ([{"kind": "friction", "values": [0.2, 0.5]}, {"kind": "friction", "values": [0.9]}], ("parameters", 1, "contacts")),
    ([{"kind": "friction", "values": [0.2, 0.5]}, {"kind": "friction", "contacts": ["c1"], "values": [0.9]}],
     ("parameters", 1, "contacts")),
    ([{"kind": "joint_stiffness", "joints": ["j1"], "values": [1.0]},
      {"kind": "joint_stiffness", "joints": ["j1"], "values": [2.0]}], ("parameters", 1, "joints")),
])
def test_two_parameters_setting_one_quantity_are_refused(params, loc):
    """Otherwise the grid has every combination but the first parameter's values are silently lost."""
    with pytest.raises(ModelError) as info:
        run_sweep(_sweep(parameters=params, outputs=["t_p"]), serial=True, progress=False)
    assert tuple(info.value.errors[0]["loc"]) == loc


def test_a_flat_convex_hull_is_a_model_error():
    m = _with_shape(GRIPPER, {"type": "convex_hull", "points": [[0, 0, 0], [100, 0, 0], [0, 100, 0], [100, 100, 0]]})
    load_model(m)  # a valid model
    with pytest.raises(ModelError) as info:
        plan(_sweep(base={"model": m}), m)
    assert tuple(info.value.errors[0]["loc"][:2]) == ("object", "shape")


def test_sweep_stiffness_below_the_model_minimum_is_refused():
    m = preset_model(GRIPPER)
    m["joints"].append({"name": "j2", "axis": [0, 0, 1], "parent": "finger", "child": "spare", "stiffness": 10.0})
    spec = _sweep(base={"model": m}, parameters=[{"kind": "joint_stiffness", "joints": ["j2"], "values": [1e-13]}],
                  outputs=["dims"])
    with pytest.raises(ModelError) as info:
        plan(spec, m)
    assert tuple(info.value.errors[0]["loc"]) == ("parameters", 0)
