"""A model's ``robot`` section at the engine's level (README "Robots").

* A hand-written three-joint URDF (a fixed joint between, a contact on a link welded on by it) gives
  the decomposition of the same system written by hand as a version-1 model without ``robot``.
* Mimic joints (``J = J_all A``, by finite difference with the mimic joint moving along; ``C_q`` over
  the servoed joints only), a floating base (six more columns, by finite difference), held joints
  (their links merged), joint limits (reported, not enforced).
* Bad input: a :class:`ModelError` naming the field.
* Random URDF trees: the theory's identities at tolerances from the condition numbers, and ``J``
  against the finite difference of :mod:`support.urdf_fd` (yourdfpy's own FK).
"""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest
from scipy.linalg import null_space

from support import max_angle
from support.random_urdf import random_robot
from support.urdf_fd import EPS, SeparateFK, fd_jacobian, fd_tolerance
from grasp_explorer.engine import decompose, load_model
from grasp_explorer.engine.errors import ModelError
from grasp_explorer.engine.model import Model
from grasp_explorer.engine.robot import pose_robot
from grasp_explorer.engine.system import actuation_matrix
from grasp_explorer.engine.urdf import parse_urdf, read_urdf

LIMIT = '<limit lower="-2" upper="2" effort="1" velocity="1"/>'
#: base_link -j1 (z, 50 mm up)- l1 -j2 (y, 100 mm along x)- l2 =pad_weld (80 mm)= pad;
#: l2 -j3 (continuous, z, 100 mm along x)- l3 =tip_weld (50 mm)= tip.
ARM = f"""<robot name="arm">
  <link name="base_link"/><link name="l1"/><link name="l2"/><link name="pad"/><link name="l3"/><link name="tip"/>
  <joint name="j1" type="revolute"><parent link="base_link"/><child link="l1"/>
    <origin xyz="0 0 0.05"/><axis xyz="0 0 1"/>{LIMIT}</joint>
  <joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/>
    <origin xyz="0.1 0 0"/><axis xyz="0 1 0"/>{LIMIT}</joint>
  <joint name="pad_weld" type="fixed"><parent link="l2"/><child link="pad"/><origin xyz="0.08 0 0"/></joint>
  <joint name="j3" type="continuous"><parent link="l2"/><child link="l3"/><origin xyz="0.1 0 0"/><axis xyz="0 0 1"/></joint>
  <joint name="tip_weld" type="fixed"><parent link="l3"/><child link="tip"/><origin xyz="0.05 0 0"/></joint>
</robot>"""
Q = {"j1": math.pi / 2, "j2": math.pi / 2, "j3": 0.4}
STIFFNESS = {"j1": 300.0, "j2": 200.0, "j3": 100.0}
#: At Q, by hand: j1 turns l1's x to world y, j2 (about l1's y = world -x) turns l2's x to world -z,
#: so j2 sits at (0, 100, 50) about (-1, 0, 0), the pad at (0, 100, -30), j3 at (0, 100, -50) about l2's
#: z = world y, and the tip 50 mm from j3 along (-sin 0.4, 0, -cos 0.4).
TIP = np.array([0.0, 100.0, -50.0]) + 50.0 * np.array([-math.sin(0.4), 0.0, -math.cos(0.4)])
CONTACTS = [
    {"name": "pad", "link": "pad", "position": [0.0, 112.0, -30.0], "normal": [0.0, -1.0, 0.2], "model": "soft_finger",
     "compliance": {"force": 0.02, "torque": 0.001}},
    {"name": "tip", "link": "tip", "position": (TIP + [0.0, -12.0, 0.0]).tolist(), "normal": [0.1, 1.0, 0.0],
     "compliance": {"force": 0.01}},
    {"name": "palm", "link": "base_link", "position": [20.0, 40.0, -60.0], "normal": [-0.3, 0.2, 1.0],
     "compliance": {"force": 0.05}},
]
WRENCH = [1.0, -2.0, 0.5, 30.0, -10.0, 20.0]


def arm(urdf: str = ARM, contacts=None, **robot) -> dict:
    section = {"urdf_xml": urdf, "configuration": dict(Q),
               "stiffness": {"default": 1.0, "joints": dict(STIFFNESS)}}
    section.update(robot)
    return {"version": 1, "name": "arm", "units": {"length": "mm", "force": "N"}, "robot": section,
            "contacts": copy.deepcopy(CONTACTS if contacts is None else contacts), "load": {"wrench": WRENCH}}


def by_hand() -> dict:
    """The same system as a version-1 model: each joint's world axis and origin at Q written out, the
    links welded by fixed joints named after their parent (pad -> l2, tip -> l3)."""
    contacts = copy.deepcopy(CONTACTS)
    for c, body in zip(contacts, ("l2", "l3", "base_link")):
        c["link"] = body
    return {"version": 1, "name": "arm", "units": {"length": "mm", "force": "N"},
            "links": [{"name": "base_link", "fixed": True}],
            "joints": [
                {"name": "j1", "axis": [0, 0, 1], "origin": [0, 0, 50], "parent": "base_link", "child": "l1",
                 "stiffness": STIFFNESS["j1"]},
                {"name": "j2", "axis": [-1, 0, 0], "origin": [0, 100, 50], "parent": "l1", "child": "l2",
                 "stiffness": STIFFNESS["j2"]},
                {"name": "j3", "axis": [0, 1, 0], "origin": [0, 100, -50], "parent": "l2", "child": "l3",
                 "stiffness": STIFFNESS["j3"]},
            ],
            "contacts": contacts, "load": {"wrench": WRENCH}}


def same_decomposition(a, b, rounding: float) -> None:
    """Two systems decompose alike: G, J, K equal, E and P the same spans, t_p = -G_K^R w equal.

    ``rounding`` is the relative size of the difference between their inputs; a subspace moves by at
    most about that times the condition number of the matrix it comes from (Wedin), so the angles are
    held to ``1e3 * rounding * kappa``."""
    da, db = decompose(a), decompose(b)
    assert da.dims == db.dims
    for name in ("G", "J", "K"):
        x, y = getattr(a, name), getattr(b, name)
        np.testing.assert_allclose(x, y, rtol=0, atol=1e3 * rounding * np.abs(y).max(), err_msg=name)
    kappa = np.linalg.cond(a.G @ a.K @ a.G.T) * np.linalg.cond(a.K)
    for name in ("E", "P"):
        x, y = getattr(da, name), getattr(db, name)
        if y.shape[1]:
            assert max_angle(x, y) < 1e3 * rounding * kappa, name
    np.testing.assert_allclose(da.t_p, db.t_p, rtol=0, atol=1e3 * rounding * kappa * np.abs(db.t_p).max())


def test_the_three_joint_urdf_decomposes_as_the_same_system_written_by_hand():
    robot, hand = load_model(arm()), load_model(by_hand())
    assert robot.joint_names == ["j1", "j2", "j3"] and robot.dims == hand.dims == (6, 10, 3)
    assert robot.robot.body["pad"] == "l2" and robot.robot.body["tip"] == "l3"  # welded through the fixed joints
    assert [c.link for c in robot.model.contacts] == ["l2", "l3", "base_link"]
    dec = decompose(robot)
    assert dec.dims["e"] and dec.dims["p"], "a test of E and P needs both non-empty"
    same_decomposition(robot, hand, rounding=100 * EPS)  # cos(pi/2) = 6e-17, times lengths of 1e2 mm
    for x, y in zip(robot.model.joints, by_hand()["joints"]):
        np.testing.assert_allclose(x.axis, y["axis"], atol=1e-15)
        np.testing.assert_allclose(x.origin, y["origin"], atol=1e-12)


def test_the_pad_contact_rotates_with_its_welded_link():
    """Its torque row (soft finger, on a link welded through a fixed joint) is the normal's component of
    the parent's joints' axes."""
    s = load_model(arm())
    row = [i for i, e in enumerate(s.layout) if e["contact"] == "pad" and e["kind"] == "torque"]
    n = np.array(CONTACTS[0]["normal"]) / np.linalg.norm(CONTACTS[0]["normal"])
    np.testing.assert_allclose(s.J[row[0]], [n @ [0, 0, 1], n @ [-1, 0, 0], 0.0], atol=1e-15)


def test_J_is_the_finite_difference_of_yourdfpys_fk():
    doc = arm()
    s = load_model(doc)
    fk = SeparateFK(ARM, doc["robot"])
    h = 1e-5
    np.testing.assert_allclose(s.J, fd_jacobian(fk, doc, s.joint_names, h), rtol=0, atol=fd_tolerance(doc, h, 3))


# --- mimic joints -------------------------------------------------------------------------------------------

MIMIC = ARM.replace(
    '<joint name="j3" type="continuous"><parent link="l2"/>',
    '<link name="l2m"/><joint name="jm" type="revolute"><parent link="l2"/><child link="l2m"/><origin xyz="0.05 0.01 0"/>'
    '<axis xyz="0 0.6 0.8"/><mimic joint="j2" multiplier="0.5" offset="0.1"/>' + LIMIT + '</joint>'
    '<joint name="j3" type="continuous"><parent link="l2m"/>')


def test_a_mimic_joint_moves_with_its_source_J_is_J_all_A():
    doc = arm(MIMIC)
    s = load_model(doc)
    assert s.joint_names == ["j1", "j2", "j3"]  # jm has no column (no servo)
    jm = next(j for j in s.model.joints if j.name == "jm")
    assert jm.mimic is not None and jm.mimic.joint == "j2" and jm.mimic.multiplier == 0.5
    # J against yourdfpy moving jm along (yourdfpy applies <mimic> itself: jm = 0.5 j2 + 0.1).
    fk = SeparateFK(MIMIC, doc["robot"])
    h = 1e-5
    np.testing.assert_allclose(s.J, fd_jacobian(fk, doc, s.joint_names, h), rtol=0, atol=fd_tolerance(doc, h, 4))
    # J = J_all A: the same joints, jm given a servo of its own.
    free = s.model.model_dump(exclude_none=True)
    for j in free["joints"]:
        if j["name"] == "jm":
            j.pop("mimic")
            j["stiffness"] = 1.0
    J_all = load_model(free).J
    A = actuation_matrix(s.model.joints)
    order = [j.name for j in s.model.joints]  # tree order: j1, j2, jm, j3
    assert A.shape == (4, 3) and A[order.index("jm")].tolist() == [0.0, 0.5, 0.0]
    np.testing.assert_allclose(s.J, J_all @ A, rtol=0, atol=1e3 * EPS * np.abs(s.J).max())
    # jm's column is added into j2's: the coupling is there, J is not just the servoed joints' columns.
    servoed = [order.index(n) for n in s.joint_names]
    assert np.abs(s.J - J_all[:, servoed]).max() > 1e-3 * np.abs(s.J).max()


@pytest.mark.parametrize("source,follower", [("prismatic", "revolute"), ("revolute", "prismatic"),
                                             ("prismatic", "prismatic")])
def test_a_mimic_across_kinds_counts_the_urdfs_metres_as_model_lengths(source, follower):
    """A URDF multiplier is rad per metre (or metres per rad): J's prismatic columns are per mm, so the
    coupling is converted (J checked against yourdfpy moving the mimic joint along)."""
    urdf = MIMIC.replace('<joint name="j2" type="revolute">', f'<joint name="j2" type="{source}">')
    urdf = urdf.replace('<joint name="jm" type="revolute">', f'<joint name="jm" type="{follower}">')
    doc = arm(urdf, configuration={**Q, "j2": 0.03})
    s = load_model(doc)
    fk = SeparateFK(urdf, doc["robot"])
    h = 1e-5
    np.testing.assert_allclose(s.J, fd_jacobian(fk, doc, s.joint_names, h), rtol=0, atol=fd_tolerance(doc, h, 4))


def test_a_mimic_joint_has_no_compliance_of_its_own():
    s = load_model(arm(MIMIC))
    np.testing.assert_allclose(s.Cq, np.diag([1 / STIFFNESS[n] for n in ("j1", "j2", "j3")]), rtol=1e-15)


@pytest.mark.parametrize("key", ["configuration", "actuated", "fixed"])
def test_a_mimic_joint_cannot_be_set_actuated_or_fixed(key):
    value = {"jm": 0.3} if key == "configuration" else ["jm"]
    extra = {key: value} if key != "configuration" else {"configuration": {**Q, **value}}
    with pytest.raises(ModelError) as err:
        load_model(arm(MIMIC, **extra))
    assert err.value.errors[0]["loc"][:2] == ("robot", key) and "j2" in err.value.errors[0]["msg"]


# --- floating base, held joints, limits ------------------------------------------------------------------

def test_a_floating_base_adds_six_columns_checked_by_finite_difference():
    base = {"position": [10.0, -20.0, 30.0], "wxyz": [0.9, 0.1, -0.3, 0.2], "floating": True,
            "stiffness": {"translation": 500.0, "rotation": 2e5}}
    doc = arm(base=base)
    s = load_model(doc)
    assert s.joint_names == ["base_x", "base_y", "base_z", "base_rx", "base_ry", "base_rz", "j1", "j2", "j3"]
    fk = SeparateFK(ARM, doc["robot"])
    h = 1e-5
    fd = fd_jacobian(fk, doc, s.joint_names, h)
    np.testing.assert_allclose(s.J, fd, rtol=0, atol=fd_tolerance(doc, h, 3))
    # The palm contact (on the root) now moves with the base; translations move every point alike.
    palm = [i for i, e in enumerate(s.layout) if e["contact"] == "palm"]
    np.testing.assert_allclose(s.J[palm][:, :3], np.eye(3), atol=1e-15)
    np.testing.assert_allclose(np.diag(s.Cq)[:6], [1 / 500.0] * 3 + [1 / 2e5] * 3, rtol=1e-15)


def test_held_joints_merge_their_links_and_keep_the_other_columns():
    full = load_model(arm())
    for held in (arm(fixed=["j2"]), arm(actuated=["j1", "j3"])):
        s = load_model(held)
        assert s.joint_names == ["j1", "j3"] and s.robot.held == ["j2"]
        assert s.robot.body["l2"] == s.robot.body["pad"] == "l1" and s.robot.body["tip"] == "l3"
        assert [j.parent for j in s.model.joints] == ["base_link", "l1"]
        assert [c.link for c in s.model.contacts] == ["l1", "l3", "base_link"]
        np.testing.assert_allclose(s.J, full.J[:, [0, 2]], rtol=0, atol=1e3 * EPS * np.abs(full.J).max())
        np.testing.assert_allclose(s.Cq, np.diag([1 / STIFFNESS["j1"], 1 / STIFFNESS["j3"]]), rtol=1e-15)


def test_every_joint_held_welds_the_robot_to_its_base():
    s = load_model(arm(fixed=["j1", "j2", "j3"]))
    assert s.joint_names == [] and set(s.robot.body.values()) == {"base_link"}
    assert any("no joints" in w for w in s.warnings)


def test_joint_limits_are_reported_not_enforced():
    doc = arm(configuration={**Q, "j1": 2.5})  # limit [-2, 2]
    s = load_model(doc)
    warning = [w for w in s.warnings if "'j1'" in w]
    assert len(warning) == 1 and "outside its limits" in warning[0] and "not enforced" in warning[0]
    j2 = next(j for j in s.model.joints if j.name == "j2")
    np.testing.assert_allclose(j2.axis, [-math.sin(2.5), math.cos(2.5), 0.0], atol=1e-15)  # posed at 2.5, not at 2
    assert not [w for w in load_model(arm()).warnings if "limits" in w]
    # A continuous joint has no limits to leave.
    assert not [w for w in load_model(arm(configuration={**Q, "j3": 40.0})).warnings if "limits" in w]


# --- bad input --------------------------------------------------------------------------------------------

def loc_of(doc) -> tuple:
    with pytest.raises(ModelError) as err:
        load_model(doc)
    return err.value.errors[0]["loc"], err.value.errors[0]["msg"]


def with_joint(extra: str) -> str:
    return ARM.replace("</robot>", extra + "</robot>")


@pytest.mark.parametrize("urdf,words", [
    ("<robot name='r'><link name='a'></robot>", "malformed XML"),
    ("<?xml version='1.0'?><!DOCTYPE robot [<!ENTITY big 'x'>]><robot name='r'><link name='&big;'/></robot>", "DTD"),
    ("<robot name='r'><link name='a'/></robot><!ENTITY x 'y'>", "entities"),
    ("<robo name='r'/>", "not <robot>"),
    (ARM.replace('<child link="l3"/>', '<child link="l9"/>'), "unknown child link 'l9'"),
    (ARM.replace('<parent link="l2"/><child link="pad"/>', '<parent link="nowhere"/><child link="pad"/>'),
     "unknown parent link 'nowhere'"),
    (ARM.replace('<link name="tip"/>', '<link name="tip"/><link name="stray"/>'), "2 root links"),
    (with_joint('<joint name="back" type="revolute"><parent link="tip"/><child link="l1"/><axis xyz="1 0 0"/>'
                + LIMIT + '</joint>'), "already has parent joint"),
    (ARM.replace('<joint name="j1" type="revolute"><parent link="base_link"/>',
                 '<joint name="j1" type="revolute"><parent link="tip"/>'), "cycle"),
    (ARM.replace('<origin xyz="0.1 0 0"/><axis xyz="0 1 0"/>', '<origin xyz="nan 0 0"/><axis xyz="0 1 0"/>'),
     "origin is not finite"),
    (ARM.replace('<axis xyz="0 1 0"/>', '<axis xyz="0 inf 0"/>'), "axis is not finite"),
    (ARM.replace('<axis xyz="0 1 0"/>', '<axis xyz="0 0 0"/>'), "axis is zero"),
    (ARM.replace(LIMIT, '<limit lower="nan" upper="2" effort="1" velocity="1"/>', 1), "limits are not finite"),
    (ARM.replace('type="continuous"', 'type="floating"'), "floating joint is not supported"),
    (ARM.replace('type="continuous"', 'type="spinning"'), "unknown type"),
    (ARM.replace('name="j3"', 'name="j2"'), "defined twice"),
])
def test_a_bad_urdf_is_refused_at_robot_urdf_xml_naming_the_element(urdf, words):
    loc, msg = loc_of(arm(urdf))
    assert loc[:2] == ("robot", "urdf_xml") and words in msg, (loc, msg)


@pytest.mark.parametrize("robot,contact_link,loc,words", [
    ({"configuration": {**Q, "j9": 0.1}}, None, ("robot", "configuration", "j9"), "unknown joint 'j9'"),
    ({"configuration": {**Q, "pad_weld": 0.1}}, None, ("robot", "configuration", "pad_weld"), "fixed in the URDF"),
    ({"actuated": ["j1", "j7"]}, None, ("robot", "actuated", "j7"), "unknown"),
    ({"fixed": ["tip_weld"]}, None, ("robot", "fixed", "tip_weld"), "fixed in the URDF"),
    ({"stiffness": {"default": 1.0, "joints": {"jx": 5.0}}}, None, ("robot", "stiffness", "joints", "jx"), "unknown"),
    ({}, "l7", ("contacts", 0, "link"), "unknown link 'l7'"),
])
def test_an_unknown_name_is_refused_naming_its_field(robot, contact_link, loc, words):
    doc = arm(**robot)
    if contact_link:
        doc["contacts"][0]["link"] = contact_link
    got, msg = loc_of(doc)
    assert got == loc and words in msg, (got, msg)


@pytest.mark.parametrize("change,loc,words", [
    ({"units": {"length": "in", "force": "N"}}, ("units", "length"), "m, cm, mm"),
    ({"robot": {"urdf": "../server/x.urdf"}}, ("robot", "urdf"), ""),
    ({"robot": {"urdf": "robots/../../etc/x.urdf"}}, ("robot", "urdf"), ""),
    ({"robot": {"urdf": "/etc/x.urdf"}}, ("robot", "urdf"), ""),
    ({"robot": {"urdf": "allegro_right_hand.urdf"}}, ("robot", "urdf"), "robots/<folder>"),
    ({"robot": {"urdf": "robots/allegro_hand_description/urdf/none.urdf"}}, ("robot", "urdf"), "no URDF"),
    ({"robot": {"urdf": "robots/allegro_hand_description/urdf/allegro_right_hand.urdf", "urdf_xml": ARM}},
     ("robot",), "exactly one"),
    ({"robot": {"configuration": {"j1": float("nan")}}}, ("robot", "configuration", "j1"), ""),
    ({"joints": [{"name": "x", "axis": [0, 0, 1], "child": "c", "stiffness": 1}]}, (), "links and joints"),
])
def test_a_bad_robot_section_is_refused_naming_its_field(change, loc, words):
    doc = arm()
    for key, value in change.items():
        if key == "robot":
            if "urdf" in value and "urdf_xml" not in value:
                doc["robot"].pop("urdf_xml")
            doc["robot"].update(value)
        else:
            doc[key] = value
    got, msg = loc_of(doc)
    assert tuple(got[:len(loc)]) == loc and words in msg, (got, msg)


def test_a_missing_mesh_or_one_outside_the_robots_folder_is_refused(tmp_path):
    folder = tmp_path / "robot"
    (folder / "urdf").mkdir(parents=True)
    (tmp_path / "outside.stl").write_bytes(b"solid x\nendsolid x\n")
    for name, words in (("package://robot/meshes/gone.stl", "not in the robot's folder"),
                        ("../../outside.stl", "not in the robot's folder"),
                        ("meshes/notes.txt", "not a mesh file")):
        xml = ARM.replace('<link name="tip"/>', f'<link name="tip"><visual><geometry><mesh filename="{name}"/>'
                                                 '</geometry></visual></link>')
        path = folder / "urdf" / "arm.urdf"
        path.write_text(xml)
        with pytest.raises(ModelError) as err:
            read_urdf(path, folder)
        assert "link 'tip'" in str(err.value) and words in str(err.value), str(err.value)
    (folder / "meshes").mkdir()
    (folder / "meshes" / "tip.stl").write_bytes(b"solid x\nendsolid x\n")
    xml = ARM.replace('<link name="tip"/>', '<link name="tip"><visual><geometry><mesh filename="package://robot/meshes/'
                                             'tip.stl"/></geometry></visual></link>')
    tree = parse_urdf(xml, folder, folder / "urdf")
    assert tree.visuals[0].path == (folder / "meshes" / "tip.stl").resolve()


# --- random URDF trees ------------------------------------------------------------------------------------

RANDOM = range(40)


def random_system(seed: int):
    rng = np.random.default_rng(1000 + seed)
    doc = random_robot(seed, n_links=int(rng.integers(2, 9)), n_contacts=int(rng.integers(2, 6)),
                       floating=seed % 5 == 4)
    return doc, load_model(doc)


@pytest.mark.parametrize("seed", RANDOM)
def test_random_urdf_trees_satisfy_the_identities(seed):
    """G E = 0, G P = 0, J^T P = 0 and dim E + dim P = dim ker G (Bicchi eq. 29), each residual held to
    the rounding of what produced it: E and P are combinations of an orthonormal basis of ker G from a
    backward-stable SVD, so ``||G E||, ||G P|| <= 10 t eps ||G||``; that basis is accurate to about
    ``eps kappa_G`` (kappa_G = sigma_max / sigma_min of G's non-zero singular values), and J^T sees its
    error: ``||J^T P|| <= 10 t eps kappa_G ||J||``.  The rank of G must have a clear gap (else its
    dimensions are no test)."""
    doc, s = random_system(seed)
    dec = decompose(s)
    G, J = s.G, s.J
    t = G.shape[1]
    sv = np.linalg.svd(G, compute_uv=False)
    rank = int(np.sum(sv > 1e-9 * sv[0]))
    assert sv[rank - 1] > 1e-6 * sv[0] and (rank == sv.size or sv[rank] < 1e-12 * sv[0]), "no clear rank gap"
    kappa_G = sv[0] / sv[rank - 1]
    g, j = sv[0], np.linalg.norm(J, 2) if J.size else 0.0
    assert np.linalg.norm(G @ dec.E, 2) <= 10 * t * EPS * g
    assert np.linalg.norm(G @ dec.P, 2) <= 10 * t * EPS * g
    assert dec.P.shape[1] == 0 or np.linalg.norm(J.T @ dec.P, 2) <= 10 * t * EPS * kappa_G * j
    assert dec.dims["e"] + dec.dims["p"] == dec.dims["h"] == t - rank == null_space(G, rcond=1e-9).shape[1]
    assert dec.E.shape[1] <= J.shape[1]


@pytest.mark.parametrize("seed", RANDOM)
def test_random_urdf_trees_J_is_the_finite_difference_of_yourdfpys_fk(seed):
    doc, s = random_system(seed)
    fk = SeparateFK(doc["robot"]["urdf_xml"], doc["robot"])
    h = 1e-5
    fd = fd_jacobian(fk, doc, s.joint_names, h)
    np.testing.assert_allclose(s.J, fd, rtol=0, atol=fd_tolerance(doc, h, len(fk.urdf.robot.joints)))


def test_the_random_trees_cover_what_they_are_for():
    """Among the seeds: prismatic, continuous, mimic and fixed joints, floating bases, torque rows."""
    kinds, mimic, floating, torque = set(), 0, 0, 0
    for seed in RANDOM:
        doc, s = random_system(seed)
        xml = doc["robot"]["urdf_xml"]
        kinds |= {k for k in ("prismatic", "continuous", "fixed", "revolute") if f'type="{k}"' in xml}
        mimic += "<mimic" in xml and any(j.mimic for j in s.model.joints)
        floating += bool(doc["robot"]["base"].get("floating"))
        rows = [e["kind"] == "torque" for e in s.layout]
        torque += any(rows) and bool(np.any(s.J[rows]))
    assert kinds == {"prismatic", "continuous", "fixed", "revolute"} and mimic >= 3 and floating >= 3 and torque >= 5


def test_pose_robot_expands_to_a_plain_version_1_model():
    posed = pose_robot(Model.model_validate(arm()))
    assert posed.expanded.robot is None and [j.name for j in posed.expanded.joints] == ["j1", "j2", "j3"]
    assert load_model(posed.expanded.model_dump(exclude_none=True)).J.tolist() == load_model(arm()).J.tolist()


@pytest.mark.parametrize("urdf,words", [
    (ARM.replace('"l3"', '"' + "l" * 70 + '"'), "at most 64 characters"),
    (ARM.replace('<origin xyz="0.1 0 0"/><axis xyz="0 0 1"/>', '<origin xyz="1e300 0 0"/><axis xyz="0 0 1"/>'),
     "less than or equal"),
])
def test_a_urdf_the_model_format_cannot_hold_is_refused_not_a_crash(urdf, words):
    """A URDF name over 64 characters or a length over the format's bound: a ModelError naming the joint."""
    loc, msg = loc_of(arm(urdf))
    assert loc == ("robot", "urdf_xml") and "joint 'j3'" in msg and words in msg, (loc, msg)


@pytest.mark.parametrize("value", [float("nan"), float("inf"), -1e20])
def test_repose_refuses_a_configuration_value_that_is_not_finite(value):
    from grasp_explorer.engine.robot import repose

    with pytest.raises(ModelError) as err:
        repose(Model.model_validate(arm()), {"j1": value})
    assert err.value.errors[0]["loc"] == ("robot", "configuration", "j1")


@pytest.mark.parametrize("seed", range(5))
def test_posing_in_one_pass_gives_the_numbers_of_link_transforms_and_joint_frames(seed):
    """pose_robot's fused pass (posed_tree) against the two functions it stands for, to the last bit."""
    from grasp_explorer.engine.robot import base_transform, robot_tree
    from grasp_explorer.engine.urdf import _axis_angle, _scaled, joint_frames, joint_values, posed_tree

    model = Model.model_validate(random_robot(seed, n_links=8))
    tree, base, q = robot_tree(model), base_transform(model), model.robot.configuration
    poses, frames = posed_tree(tree, q, base, 1000.0)
    # The definition, written out: T_child = T_parent T_origin M(q).
    values, want = joint_values(tree, q), {tree.root: base}
    for j in tree.joints:
        T = want[j.parent] @ _scaled(j.T_origin, 1000.0)
        if j.moving:
            M = np.eye(4)
            if j.revolute:
                M[:3, :3] = _axis_angle(j.axis, values[j.name])
            else:
                M[:3, 3] = j.axis * values[j.name] * 1000.0
            T = T @ M
        want[j.child] = T
    assert poses.keys() == want.keys() and all(np.array_equal(poses[k], want[k]) for k in want)
    expected = joint_frames(tree, poses, 1000.0)
    assert frames.keys() == expected.keys()
    assert all(np.array_equal(frames[k][0], expected[k][0]) and np.array_equal(frames[k][1], expected[k][1])
               for k in expected)


@pytest.mark.parametrize("relative", ["robots/allegro_hand_description/urdf/allegro_right_hand.urdf",
                                      "robots/human_description/robots/human.urdf"])
def test_the_shipped_robots_meshes_resolve_inside_their_folders(relative):
    from grasp_explorer.engine.robot import urdf_file
    from grasp_explorer.engine.urdf import resolve_mesh

    path, folder = urdf_file(relative)
    tree = read_urdf(path, folder)
    meshes = [v for v in tree.visuals if v.kind == "mesh"]
    assert len(meshes) >= 11
    for v in meshes:
        assert v.path is not None and v.path.is_file() and folder in v.path.parents, v.filename
        assert resolve_mesh(v.filename, folder, path.parent) == v.path  # with or without the folder's real path given
