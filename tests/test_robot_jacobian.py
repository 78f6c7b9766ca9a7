"""The robot presets' Jacobians against two computations that share no code with the engine's.

1. A central finite difference of every contact point (force rows) and of its link's orientation
   (torque rows), posed by yourdfpy's own forward kinematics from the same URDF
   (:mod:`support.urdf_fd`; not ``engine.urdf.link_transforms``), the base at ``robot.base`` and the
   URDF's metres times 1000 (the presets measure in mm).  Tolerance: the central difference's
   truncation bound ``h² r / 6`` plus its rounding ``n eps |c| / h`` (:func:`support.urdf_fd.fd_tolerance`).
2. Pinocchio's frame Jacobian (``LOCAL_WORLD_ALIGNED``) of a frame added at the contact point on its
   link, projected on the contact's directions, its columns mapped by joint name (Pinocchio orders the
   joints otherwise), the base's rotation applied and metres turned into mm.  Both are exact formulas in
   floating point, so they agree to rounding: ``64 n eps |c|``.

At each preset's configuration and at seeded random configurations within the joint limits (the
contacts carried with their links by ``engine.robot.repose``, whose carried positions are checked
against yourdfpy's too).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from support.urdf_fd import EPS, SeparateFK, fd_jacobian, fd_tolerance, rows
from grasp_explorer.engine import load_model
from grasp_explorer.engine.model import Model
from grasp_explorer.engine.robot import repose

ROOT = Path(__file__).resolve().parents[1]
MODELS = ROOT / "models"
PRESETS = ("allegro_fingertip_sphere", "allegro_power_cylinder", "human_hug_box")
#: Random configurations per preset (seeded): a handful, each a full FD and Pinocchio check.
SEEDS = (0, 1, 2)
H = 1e-5  # rad: the step that balances truncation (h²) against rounding (1/h) at coordinates of 1e2-1e3 mm

_FK: dict[str, SeparateFK] = {}
_PIN: dict[str, pin.Model] = {}


def document(preset: str) -> dict:
    return json.loads((MODELS / f"{preset}.json").read_text(encoding="utf-8"))


def urdf_path(doc: dict) -> Path:
    return MODELS / doc["robot"]["urdf"]


def separate_fk(doc: dict) -> SeparateFK:
    key = doc["robot"]["urdf"]
    if key not in _FK:
        _FK[key] = SeparateFK(urdf_path(doc), doc["robot"], doc.get("units", {}).get("length", "mm"))
    fk = _FK[key]
    fk.configuration = dict(doc["robot"].get("configuration", {}))
    return fk


def random_configuration(doc: dict, seed: int) -> dict[str, float]:
    """Every moving joint (held ones too) uniform within its limits, seeded."""
    rng = np.random.default_rng(seed)
    limits = separate_fk(doc).limits()
    return {name: float(rng.uniform(lo, hi)) for name, (lo, hi) in sorted(limits.items())}


def configurations():
    for preset in PRESETS:
        yield pytest.param(preset, None, id=f"{preset}-preset")
        for seed in SEEDS:
            yield pytest.param(preset, seed, id=f"{preset}-random{seed}")


def posed_document(preset: str, seed):
    """The preset's document at its own configuration or at a random one (contacts carried along)."""
    doc = document(preset)
    if seed is None:
        return doc
    moved = repose(Model.model_validate(doc), random_configuration(doc, seed))
    return moved.model_dump(exclude_none=True)


def chain_bound(doc: dict) -> int:
    """The most joints between the root and a contact's link (yourdfpy's tree): what rounding grows with."""
    return separate_fk(doc).longest_chain([c["link"] for c in doc["contacts"]])


def test_the_presets_are_robots_in_mm_with_their_contacts_on_urdf_links():
    for preset in PRESETS:
        doc = document(preset)
        assert doc["units"]["length"] == "mm"
        fk = separate_fk(doc)
        links = set(fk.urdf.link_map)
        assert doc["contacts"] and all(c["link"] in links for c in doc["contacts"])


@pytest.mark.parametrize("preset,seed", list(configurations()))
def test_J_is_the_finite_difference_of_the_contacts_posed_by_yourdfpy(preset, seed):
    doc = posed_document(preset, seed)
    system = load_model(doc)
    fk = separate_fk(doc)
    assert set(system.joint_names) <= set(fk.names)
    assert system.J.shape == (len(system.layout), len(system.joint_names))
    # The layout's rows are the contacts' directions: forces of all contacts, then torques.
    kinds = [e["kind"] for e in system.layout]
    assert kinds == sorted(kinds, key=lambda k: k != "force")
    fd = fd_jacobian(fk, doc, system.joint_names, H)
    tol = fd_tolerance(doc, H, chain_bound(doc))
    scale = float(np.abs(fd).max())
    assert scale > 100 * tol, "the finite difference is no test if J is below its own error"
    err = np.abs(system.J - fd)
    worst = np.unravel_index(int(np.argmax(err)), err.shape)
    assert err.max() <= tol, (f"J differs from the finite difference by {err.max():.3g} (tolerance {tol:.3g}) at "
                              f"{system.layout[worst[0]]}, joint {system.joint_names[worst[1]]}")


@pytest.mark.parametrize("preset,seed", [p for p in configurations() if p.values[1] is not None])
def test_repose_carries_each_contact_with_its_link_as_yourdfpy_poses_it(preset, seed):
    doc = document(preset)
    moved = posed_document(preset, seed)
    fk = separate_fk(doc)
    links = sorted({c["link"] for c in doc["contacts"]})
    before = fk.poses(links, doc["robot"]["configuration"])
    after = fk.poses(links, moved["robot"]["configuration"])
    size = max(abs(x) for c in doc["contacts"] for x in c["position"])
    for c0, c1 in zip(doc["contacts"], moved["contacts"]):
        D = after[c0["link"]] @ np.linalg.inv(before[c0["link"]])
        want = D[:3, :3] @ np.asarray(c0["position"], float) + D[:3, 3]
        np.testing.assert_allclose(c1["position"], want, rtol=0, atol=1e3 * chain_bound(doc) * EPS * size)
        n0 = np.asarray(c0["normal"], float)
        np.testing.assert_allclose(np.asarray(c1["normal"]) / np.linalg.norm(c1["normal"]),
                                   D[:3, :3] @ n0 / np.linalg.norm(n0), rtol=0, atol=1e3 * chain_bound(doc) * EPS)


# --- Pinocchio -------------------------------------------------------------------------------------------

def pinocchio_model(doc: dict) -> pin.Model:
    key = doc["robot"]["urdf"]
    if key not in _PIN:
        _PIN[key] = pin.buildModelFromUrdf(str(urdf_path(doc)))
    return _PIN[key]


def pinocchio_q(model: pin.Model, configuration: dict) -> np.ndarray:
    q = pin.neutral(model)
    for jid in range(1, model.njoints):
        joint, name = model.joints[jid], model.names[jid]
        value = float(configuration.get(name, 0.0))
        if joint.nq == 1:
            q[joint.idx_q] = value
        else:  # a continuous joint: (cos, sin)
            q[joint.idx_q:joint.idx_q + 2] = (np.cos(value), np.sin(value))
    return q


def pinocchio_jacobian(doc: dict, columns: list[str]) -> np.ndarray:
    """Each contact's point Jacobian from Pinocchio, in the model's frame and unit, projected as J's rows."""
    base = pinocchio_model(doc)
    model = pin.Model(base)  # a copy: the contact frames are added to it
    R = separate_fk(doc).R
    scale = 1000.0  # URDF m -> mm
    data = model.createData()
    q = pinocchio_q(model, doc["robot"]["configuration"])
    pin.forwardKinematics(model, data, q)
    pin.updateFramePlacements(model, data)
    p_base = np.asarray(doc["robot"]["base"]["position"], float)
    fids = []
    for i, c in enumerate(doc["contacts"]):
        link = model.getFrameId(c["link"])
        assert link < len(model.frames), c["link"]
        parent = model.frames[link].parentJoint
        point = R.T @ (np.asarray(c["position"], float) - p_base) / scale  # in the URDF root's frame, m
        placement = data.oMi[parent].inverse() * pin.SE3(np.eye(3), point)
        fids.append(model.addFrame(pin.Frame(f"contact_{i}", parent, link, placement, pin.FrameType.OP_FRAME)))
    data = model.createData()
    pin.computeJointJacobians(model, data, q)
    pin.updateFramePlacements(model, data)
    motions: dict[str, list] = {name: [] for name in columns}
    for fid in fids:
        Jf = pin.getFrameJacobian(model, data, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)  # (6, nv), root axes
        for name in columns:
            v = Jf[:, model.joints[model.getJointId(name)].idx_v]
            motions[name].append((R @ v[:3] * scale, R @ v[3:]))
    return np.array([rows(doc["contacts"], motions[name]) for name in columns]).T


@pytest.mark.parametrize("preset,seed", list(configurations()))
def test_J_is_pinocchios_contact_jacobian(preset, seed):
    doc = posed_document(preset, seed)
    system = load_model(doc)
    model = pinocchio_model(doc)
    assert all(model.existJointName(n) for n in system.joint_names)
    theirs = pinocchio_jacobian(doc, system.joint_names)
    size = max([abs(x) for c in doc["contacts"] for x in c["position"]]
               + [abs(x) for x in doc["robot"]["base"]["position"]])
    tol = 64 * chain_bound(doc) * EPS * size
    err = np.abs(system.J - theirs)
    assert np.abs(theirs).max() > 1e6 * tol
    assert err.max() <= tol, f"J differs from Pinocchio's by {err.max():.3g} (tolerance {tol:.3g})"


def test_pinocchio_orders_the_allegro_joints_otherwise_so_columns_are_mapped_by_name():
    """The mapping by name is needed: a positional comparison would pair the thumb with the middle finger."""
    doc = document("allegro_fingertip_sphere")
    system = load_model(doc)
    pin_order = [pinocchio_model(doc).names[i] for i in range(1, pinocchio_model(doc).njoints)]
    assert pin_order != system.joint_names and sorted(pin_order) == sorted(system.joint_names)
