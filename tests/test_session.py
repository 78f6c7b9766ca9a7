"""The explorer's per-tab state (``grasp_explorer.frontend.session``) and its geometry (``grasp_explorer.frontend.geometry``).

No viser: every edit a user can make is a :class:`Session` method, checked here
against the engine (``load_model`` / ``decompose`` / ``command``) and against
independent computations (contact forces read from ``t`` through the layout,
rotation matrices, analytic ray-sphere intersections).
"""

from __future__ import annotations

import copy
import json
import math

import numpy as np
import pytest

from grasp_explorer.frontend.geometry import friction_cone, link_frames, pick_surface, rotation, shape_mesh
from grasp_explorer.frontend.session import UNDO_DEPTH, Session
from grasp_explorer.engine import command, decompose, load_model
from grasp_explorer.presets import preset_ids, preset_path

EPS = np.finfo(float).eps
S71 = "bicchi_7_1_simple_gripper"
S72 = "bicchi_7_2_two_joint_hand"
S73 = "bicchi_7_3_three_joint_limb"
#: Contact-force components per contact model (t grows by this on add_contact).
COMPONENTS = {"frictionless": 1, "hard_finger": 3, "soft_finger": 4, "complete": 6}


def _preset_dict(pid: str) -> dict:
    return json.loads(preset_path(pid).read_text(encoding="utf-8"))


def _snapshot(s: Session) -> tuple:
    """What an edit must not change when it is refused."""
    return (copy.deepcopy(s.model), dict(s.dims), s.decomposition, s.y.copy(), s.z.copy(), len(s.history))


def _assert_unchanged(s: Session, snap: tuple) -> None:
    model, dims, dec, y, z, depth = snap
    assert s.model == model
    assert s.dims == dims
    assert s.decomposition is dec
    np.testing.assert_array_equal(s.y, y)
    np.testing.assert_array_equal(s.z, z)
    assert len(s.history) == depth


def _rot_x(theta: float) -> np.ndarray:
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[1.0, 0, 0], [0, c, -s], [0, s, c]])


def _homog(R: np.ndarray, p: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, p
    return T


def _rot_about(axis, point, theta) -> np.ndarray:
    """4x4 rotation by ``theta`` about the line through ``point`` along ``axis`` (independent of Rodrigues)."""
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    # rotation matrix via the exponential of the skew matrix (scipy-free series check below uses numpy only)
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    w, V = np.linalg.eig(K)
    R = np.real(V @ np.diag(np.exp(w * theta)) @ np.linalg.inv(V))
    point = np.asarray(point, float)
    return _homog(R, point - R @ point)


def _apply_frame(frame, x) -> np.ndarray:
    R, p = frame
    return R @ np.asarray(x, float) + p


# ===================================================================== 1. presets
@pytest.fixture(scope="module", params=preset_ids())
def preset_case(request):
    pid = request.param
    return pid, Session.from_preset(pid)


def test_there_are_presets():
    assert len(preset_ids()) >= 7
    assert S71 in preset_ids() and S73 in preset_ids()


def test_from_preset_matches_engine(preset_case):
    pid, s = preset_case
    dec = decompose(load_model(preset_path(pid)))
    assert s.preset == pid
    assert s.dims == dec.dims
    assert s.error is None and s.history == []
    assert s.model == _preset_dict(pid)
    e, p = dec.dims["e"], dec.dims["p"]
    assert s.y.shape == (e,) and not s.y.any()
    assert s.z.shape == (p,) and not s.z.any()
    want = command(dec.system, dec, np.zeros(e), np.zeros(p)).t
    # The same model decomposed again (a session's own path): equal to 1e-9 of the force scale.
    np.testing.assert_allclose(s.response().t, want, rtol=0, atol=1e-9 * np.abs(want).max(initial=0))


def test_response_matches_engine_for_nonzero_sliders(preset_case):
    pid, s = preset_case
    dec = decompose(load_model(preset_path(pid)))
    rng = np.random.default_rng(len(pid))
    s = copy.copy(s)  # the module-scoped session must stay at zero sliders
    s.y = rng.normal(size=dec.dims["e"])
    s.z = rng.normal(size=dec.dims["p"])
    s.wrench = rng.normal(size=dec.system.G.shape[0])
    expected = command(dec.system, dec, s.y, s.z, s.wrench).t
    np.testing.assert_allclose(s.response().t, expected, rtol=1e-10, atol=1e-10)
    # and the wrench matters (the test above would not notice it being ignored otherwise)
    assert not np.allclose(expected, command(dec.system, dec, s.y, s.z).t)


def test_unknown_preset_is_refused():
    with pytest.raises(KeyError):
        Session.from_preset("no_such_preset")


# ===================================================================== 2. contact rows
def _independent_row(s: Session, t: np.ndarray, i: int) -> tuple[float, float, float]:
    """(fn, ft, torsion about the normal) of contact i read straight from t, the layout and the model's normal."""
    c = s.model["contacts"][i]
    n = np.asarray(c["normal"], float)
    n /= np.linalg.norm(n)
    idx = {e["component"]: k for k, e in enumerate(s.system.layout) if e["contact"] == c["name"]}
    if c["model"] == "frictionless":
        assert set(idx) == {"fn"}
        f = t[idx["fn"]] * n
    else:
        f = np.array([t[idx["fx"]], t[idx["fy"]], t[idx["fz"]]])
    fn = float(f @ n)
    ft = float(np.linalg.norm(f - fn * n))
    if c["model"] == "soft_finger":
        torque = float(t[idx["mn"]])
    elif c["model"] == "complete":  # the torsion: the moment's component about the normal
        torque = float(np.array([t[idx["mx"]], t[idx["my"]], t[idx["mz"]]]) @ n)
    else:
        torque = 0.0
    return fn, ft, torque


def _c1(s: Session):
    return next(r for r in s.contact_rows() if r.name == "c1")


def test_s71_load_share_makes_c1_adhesive_and_a_squeeze_fixes_it():
    s = Session.from_preset(S71)
    row = _c1(s)
    assert row.normal_force < 0
    assert row.inside is False
    fn0 = row.normal_force

    found = None
    for mag in np.logspace(-5, 2, 36):
        for sign in (1.0, -1.0):
            s.y = np.array([sign * mag])
            if _c1(s).normal_force > 0:
                found = s.y.copy()
                break
        if found is not None:
            break
    assert found is not None, "no y makes c1 compressive"
    row = _c1(s)
    assert row.normal_force > 0
    assert row.inside is True  # c1 has (almost) no tangential force or torsion: well inside its cone
    # the opposite squeeze makes c1 even more adhesive
    s.y = -found
    assert _c1(s).normal_force < fn0
    # fn is affine in y (t = -G_K^R w + E y)
    s.y = 2 * found
    fn2 = _c1(s).normal_force
    s.y = found
    fn1 = _c1(s).normal_force
    # The differences carry the rounding of the forces themselves: 1e-9 of their size.
    assert fn2 - fn1 == pytest.approx(fn1 - fn0, rel=0, abs=1e-9 * max(abs(fn0), abs(fn1), abs(fn2)))


@pytest.mark.parametrize("pid", [S71, S73, "three_finger_power_grasp", "two_arm_hug"])
def test_contact_rows_agree_with_an_independent_reading_of_t(pid):
    s = Session.from_preset(pid)
    rng = np.random.default_rng(7)
    s.y = rng.normal(scale=2.0, size=s.dims["e"])
    s.z = rng.normal(scale=2.0, size=s.dims["p"])
    t = s.response().t
    rows = s.contact_rows()
    assert [r.name for r in rows] == s.contact_names()
    tol = 1e-9 * np.abs(t).max()  # two readings of the same t: equal to 1e-9 of its scale
    for i, (row, c) in enumerate(zip(rows, s.model["contacts"])):
        fn, ft, torque = _independent_row(s, t, i)
        assert row.model == c["model"]
        assert row.normal_force == pytest.approx(fn, abs=tol)
        assert row.tangential_force == pytest.approx(ft, abs=tol)
        assert row.torque == pytest.approx(torque, abs=tol)
        mu = c["friction"]
        # The force's angle is known to tol / |f| (rad).
        assert row.margin == pytest.approx(math.atan(mu) - math.atan2(ft, fn),
                                           abs=tol / max(math.hypot(fn, ft), 1e-300))
        inside = fn > 0 and row.margin >= 0
        if c["model"] == "soft_finger" and abs(torque) > c["torsional_friction"] * max(fn, 0):
            inside = False
        assert row.inside is inside


def test_contact_rows_frictionless_and_complete_contacts():
    s = Session.from_preset(S71)
    assert s.add_contact([0, 50, 100], [0, 2, 0], "palm", model="frictionless", name="cf")  # non-unit normal
    assert s.add_contact([0, 0, 100], [0, 1, 0], "finger", model="complete", name="cc")
    rng = np.random.default_rng(3)
    s.y = rng.normal(size=s.dims["e"])
    s.z = rng.normal(size=s.dims["p"])
    t = s.response().t
    rows = {r.name: r for r in s.contact_rows()}
    i_f, i_c = s.contact_names().index("cf"), s.contact_names().index("cc")
    tol = 1e-9 * np.abs(t).max()  # two readings of the same t: equal to 1e-9 of its scale
    fn, ft, _ = _independent_row(s, t, i_f)
    assert ft == pytest.approx(0, abs=tol)  # a force along the normal has no tangential part
    assert rows["cf"].normal_force == pytest.approx(fn, abs=tol)
    assert rows["cf"].margin == pytest.approx(fn, abs=tol)  # frictionless: the margin is fn
    assert rows["cf"].inside is (fn > 0)
    fn, ft, torque = _independent_row(s, t, i_c)
    assert rows["cc"].normal_force == pytest.approx(fn, abs=tol)
    assert rows["cc"].tangential_force == pytest.approx(ft, abs=tol)
    assert rows["cc"].torque == pytest.approx(torque, abs=tol)
    assert rows["cc"].margin == pytest.approx(math.atan(0.5) - math.atan2(ft, fn),
                                              abs=tol / max(math.hypot(fn, ft), 1e-300))
    # an explicit t is used instead of the current one
    t2 = np.zeros_like(t)
    t2[[k for k, e in enumerate(s.system.layout) if e["contact"] == "cf"][0]] = 3.0
    rows2 = {r.name: r for r in s.contact_rows(t2)}
    assert rows2["cf"].normal_force == pytest.approx(3.0)
    assert rows2["cf"].inside is True
    assert rows2["c1"].normal_force == 0.0


# ===================================================================== 3. edits
@pytest.mark.parametrize("model", list(COMPONENTS))
def test_add_contact_grows_t_and_keeps_y(model):
    s = Session.from_preset(S72)
    dims0 = dict(s.dims)
    s.y = np.array([0.3, -0.2])
    s.z = np.arange(1.0, s.dims["p"] + 1)
    z0 = s.z.copy()
    assert s.add_contact([0, 20, 100], [0, 1, 0], "finger1", model=model) is True
    assert s.error is None
    assert s.dims["t"] == dims0["t"] + COMPONENTS[model]
    c = s.model["contacts"][-1]
    assert c["name"] == "c4" and c["model"] == model and c["link"] == "finger1"
    assert c["position"] == [0.0, 20.0, 100.0] and c["normal"] == [0.0, 1.0, 0.0]
    e = s.dims["e"]
    assert s.y.shape == (e,)
    np.testing.assert_array_equal(s.y[:2], [0.3, -0.2][:e])
    np.testing.assert_array_equal(s.y[2:], 0)
    assert s.z.shape == (s.dims["p"],)
    k = min(z0.size, s.z.size)
    np.testing.assert_array_equal(s.z[:k], z0[:k])
    np.testing.assert_array_equal(s.z[k:], 0)
    assert len(s.history) == 1
    assert s.dims == decompose(load_model(s.model)).dims


def test_add_contact_unknown_model_is_refused():
    s = Session.from_preset(S71)
    snap = _snapshot(s)
    assert s.add_contact([0, 0, 0], [0, 1, 0], "palm", model="sticky") is False
    assert "sticky" in s.error
    _assert_unchanged(s, snap)


@pytest.mark.parametrize("edit, field", [
    (lambda s: s.add_contact([0, 50, 100], [0, 0, 0], "palm"), "contacts[3].normal"),
    (lambda s: s.add_contact([0, 50, 100], [0, 1, 0], "elbow"), "contacts[3].link"),
    (lambda s: s.update_contact("c2", normal=[0, 0, 0]), "contacts[1].normal"),
    (lambda s: s.update_joint("j1", axis=[0, 0, 0]), "joints[0].axis"),
    (lambda s: s.add_joint("nowhere", "finger2", [0, 0, 0], [1, 0, 0]), "joints[1].parent"),
    (lambda s: s.add_joint("ground", "finger", [0, 0, 0], [1, 0, 0]), "joints[1].child"),
    (lambda s: s.edit(lambda m: m["contacts"][1].update(name="c1")), "contacts[1].name"),
    (lambda s: s.delete_link("palm"), "contacts[1].link"),
    (lambda s: s.add_link("finger"), "joints[0].child"),
], ids=["zero-normal", "unknown-link", "update-zero-normal", "zero-axis", "unknown-parent",
        "second-parent", "duplicate-name", "delete-used-link", "fixed-child"])
def test_invalid_edit_is_refused_and_changes_nothing(edit, field):
    s = Session.from_preset(S71)
    s.y = np.array([0.25])
    snap = _snapshot(s)
    assert edit(s) is False
    assert s.error is not None and field in s.error
    _assert_unchanged(s, snap)
    # a following valid edit clears the error
    assert s.update_contact("c1", position=[0, 0, 101]) is True
    assert s.error is None


def test_edit_function_raising_is_refused():
    s = Session.from_preset(S71)
    snap = _snapshot(s)
    assert s.edit(lambda m: m["joints"][5]) is False
    assert s.error.startswith("edit refused")
    _assert_unchanged(s, snap)


def test_update_unknown_contact_raises_keyerror():
    s = Session.from_preset(S71)
    with pytest.raises(KeyError):
        s.update_contact("nope", position=[0, 0, 0])
    with pytest.raises(KeyError):
        s.delete_joint("nope")


def test_rename_contact_to_duplicate_via_update_contact():
    s = Session.from_preset(S71)
    snap = _snapshot(s)
    assert s.update_contact("c2", name="c1") is False
    assert "contacts[1].name" in s.error
    _assert_unchanged(s, snap)


def test_rename_joint_via_update_joint():
    s = Session.from_preset(S73)
    assert s.update_joint("j3", name="elbow") is True
    assert s.joint_names() == ["j1", "j2", "elbow"]


def test_undo_restores_previous_model_exactly():
    s = Session.from_preset(S71)
    m0 = copy.deepcopy(s.model)
    dims0 = dict(s.dims)
    assert s.undo() is False  # nothing to undo yet
    assert s.model == m0
    s.y = np.array([0.4])
    assert s.add_contact([0, 50, 100], [0, 1, 0], "palm", model="frictionless")
    m1 = copy.deepcopy(s.model)
    s.y = np.array([0.9])
    assert s.delete_contact("c2")
    assert s.contact_names() == ["c1", "c3", "c4"]
    assert s.undo() is True
    assert s.model == m1 and s.dims["t"] == dims0["t"] + 1
    assert s.undo() is True
    assert s.model == m0
    assert s.dims == dims0
    np.testing.assert_array_equal(s.y, [0.4])
    assert s.preset == S71 and s.error is None
    # the restored decomposition is the model's, not a stale one
    want = Session.from_preset(S71).response().t + s.decomposition.E @ s.y
    np.testing.assert_allclose(s.response().t, want, rtol=0, atol=1e-9 * np.abs(want).max())
    assert s.undo() is False
    assert s.model == m0


def test_undo_clears_an_error():
    s = Session.from_preset(S71)
    assert s.update_contact("c1", position=[0, 0, 90])
    assert s.update_contact("c1", normal=[0, 0, 0]) is False
    assert s.error
    assert s.undo() is True
    assert s.error is None
    assert s.model == _preset_dict(S71)


def test_undo_restores_slider_values_after_in_place_slider_change():
    s = Session.from_preset(S71)
    s.y[0] = 0.3  # what Tab._slider_changed does
    assert s.update_contact("c1", position=[0, 0, 90])
    s.y[0] = 7.0  # the user moves the slider after the edit
    assert s.undo()
    np.testing.assert_array_equal(s.y, [0.3])


def test_update_contact_position():
    s = Session.from_preset(S73)
    assert s.update_contact("c3", position=(0, 100, 60)) is True
    c3 = s.model["contacts"][2]
    assert c3["position"] == [0.0, 100.0, 60.0] and all(isinstance(x, float) for x in c3["position"])
    np.testing.assert_array_equal(s.system.geometry.contact_positions[2], [0, 100, 60])
    assert s.dims == decompose(load_model(s.model)).dims
    assert s.undo() and s.model == _preset_dict(S73)


def test_delete_contact_shrinks_t_and_e():
    s = Session.from_preset(S72)
    s.y = np.array([0.5, -0.7])
    assert s.delete_contact("c3") is True  # the only contact of finger1: j1 no longer moves anything
    assert s.contact_names() == ["c1", "c2"]
    assert s.dims["t"] == 8 and s.dims["q"] == 2
    assert s.dims["e"] == 1
    np.testing.assert_array_equal(s.y, [0.5])


def test_add_update_delete_joint():
    s = Session.from_preset(S73)
    q0 = s.dims["q"]
    assert s.add_joint("link3", "link4", [0, 100, 30], [1, 0, 0]) is True
    assert s.joint_names() == ["j1", "j2", "j3", "j4"] and s.dims["q"] == q0 + 1
    assert "link4" in s.link_names()
    assert s.add_contact([0, 100, 40], [0, -1, 0], "link4", name="tip")
    assert s.system.geometry.contact_joints[-1] == [0, 1, 2, 3]
    assert s.update_joint("j4", origin=(0, 90, 30), axis=(0, 0, 2)) is True
    j4 = s.model["joints"][-1]
    assert j4["origin"] == [0.0, 90.0, 30.0] and j4["axis"] == [0.0, 0.0, 2.0]
    np.testing.assert_allclose(s.system.geometry.joint_axes[-1], [0, 0, 1])  # the engine normalises
    np.testing.assert_allclose(s.system.geometry.joint_origins[-1], [0, 90, 30])
    assert s.delete_joint("j4") is True
    assert s.dims["q"] == q0
    tip = s.model["contacts"][-1]
    assert tip["name"] == "tip" and tip["link"] == "link3"
    assert s.system.geometry.contact_joints[-1] == [0, 1, 2]


def test_delete_joint_merges_child_into_parent_s73():
    s = Session.from_preset(S73)
    assert s.delete_joint("j2") is True
    assert s.dims["q"] == 2
    assert s.joint_names() == ["j1", "j3"]
    links = {c["name"]: c["link"] for c in s.model["contacts"]}
    assert links == {"c1": "link1", "c2": "link1", "c3": "link3"}
    j3 = s.model["joints"][1]
    assert j3["parent"] == "link1" and j3["child"] == "link3"
    assert j3["origin"] == [0.0, 150.0, 150.0]  # base-frame origins do not move
    assert s.system.geometry.contact_joints == [[0], [0], [0, 1]]
    assert s.dims == decompose(load_model(s.model)).dims


def test_delete_root_joint_moves_contacts_to_ground():
    s = Session.from_preset(S73)
    assert s.delete_joint("j1") is True
    assert s.model["contacts"][0]["link"] == "ground"
    assert s.model["joints"][0]["name"] == "j2" and s.model["joints"][0]["parent"] == "ground"
    assert s.system.geometry.contact_joints == [[], [0], [0, 1]]


def test_add_and_delete_link():
    s = Session.from_preset(S73)
    assert "links" not in s.model
    assert s.add_link("base") is True
    assert s.model["links"] == [{"name": "base", "fixed": True}]
    assert "base" in s.link_names()
    assert s.add_contact([0, 50, 0], [0, 0, 1], "base", model="frictionless")
    assert s.delete_link("base") is False  # a contact is still on it
    assert "contacts[3].link" in s.error
    assert s.delete_contact("c4")
    assert s.delete_link("base") is True
    assert s.model["links"] == []
    assert "base" not in s.link_names()


def test_load_model_dict_upload_and_raw_matrices():
    s = Session.from_preset(S71)
    s.y = np.array([0.2])
    upload = _preset_dict(S73)
    upload["name"] = "my upload"
    assert s.load_model_dict(upload) is True
    assert s.preset is None and s.model == upload and s.model is not upload  # a copy
    upload["contacts"].clear()  # mutating the caller's dict afterwards changes nothing
    assert len(s.model["contacts"]) == 3
    assert s.dims == decompose(load_model(preset_path(S73))).dims
    assert s.y.shape == (s.dims["e"],) and not s.y.any()
    assert s.wrench is None
    assert len(s.history) == 1

    snap = _snapshot(s)
    raw = {"matrices": {"G": [[1, 0], [0, 1]], "J": [[1], [1]], "K": [[1, 0], [0, 1]]}}
    decompose(load_model(raw))  # the engine itself accepts it
    assert s.load_model_dict(raw) is False
    assert "geometry" in s.error
    _assert_unchanged(s, snap)

    assert s.load_model_dict({"name": "empty", "contacts": []}) is False
    assert "contacts" in s.error
    _assert_unchanged(s, snap)

    assert s.undo() is True  # back to the preset, with its slider
    assert s.preset == S71 and s.model == _preset_dict(S71)
    np.testing.assert_array_equal(s.y, [0.2])


def test_history_depth_is_bounded():
    s = Session.from_preset(S71)
    n = UNDO_DEPTH + 7
    for k in range(n):
        assert s.update_contact("c1", position=[0, 0, 100 + k + 1])
    assert len(s.history) == UNDO_DEPTH
    for _ in range(UNDO_DEPTH):
        assert s.undo() is True
    assert s.undo() is False
    # the oldest states were dropped: we are at the state after the (n - UNDO_DEPTH)th edit
    assert s.model["contacts"][0]["position"] == [0.0, 0.0, float(100 + n - UNDO_DEPTH)]


# ===================================================================== 4. geometry
NO_POINTS = np.zeros((0, 3))


@pytest.mark.parametrize("obj, lo, hi", [
    ({"shape": {"type": "box", "size": [2, 4, 6]}, "center": [1, 2, 3]}, [0, 0, 0], [2, 4, 6]),
    ({"shape": {"type": "sphere", "radius": 2}, "center": [1, 0, 0]}, [-1, -2, -2], [3, 2, 2]),
    ({"shape": {"type": "cylinder", "radius": 1, "height": 4}}, [-1, -1, -2], [1, 1, 2]),
    ({"shape": {"type": "cylinder", "radius": 1, "height": 4, "axis": [3, 0, 0]}, "center": [0, 0, 1]},
     [-2, -1, 0], [2, 1, 2]),
    ({"shape": {"type": "cylinder", "radius": 1, "height": 4, "axis": [0, -1, 0]}}, [-1, -2, -1], [1, 2, 1]),
    # tilted axis a = (1, 1, 0)/sqrt 2: half extent along x = (h/2)|a_x| + r sqrt(1 - a_x^2)
    ({"shape": {"type": "cylinder", "radius": 1, "height": 4, "axis": [1, 1, 0]}},
     [-1.5 * 2 ** 0.5, -1.5 * 2 ** 0.5, -1], [1.5 * 2 ** 0.5, 1.5 * 2 ** 0.5, 1]),
    # convex_hull points are in the base frame: center is not added
    ({"shape": {"type": "convex_hull", "points": [[0, 0, 0], [1, 0, 0], [0, 2, 0], [0, 0, 3], [0.1, 0.1, 0.1]]},
      "center": [5, 5, 5]}, [0, 0, 0], [1, 2, 3]),
], ids=["box", "sphere", "cylinder-z", "cylinder-x", "cylinder-minus-y", "cylinder-tilted", "convex-hull"])
def test_shape_mesh_bounds_and_watertight(obj, lo, hi):
    mesh = shape_mesh(obj, NO_POINTS)
    assert mesh.is_watertight
    assert mesh.volume > 0
    np.testing.assert_allclose(mesh.bounds, [lo, hi], atol=1e-9)


def test_shape_mesh_volumes():
    assert shape_mesh({"shape": {"type": "box", "size": [2, 4, 6]}}, NO_POINTS).volume == pytest.approx(48)
    assert shape_mesh({"shape": {"type": "sphere", "radius": 2}}, NO_POINTS).volume == pytest.approx(
        4 / 3 * math.pi * 8, rel=0.02)
    cyl = shape_mesh({"shape": {"type": "cylinder", "radius": 1, "height": 4, "axis": [1, 1, 1]}}, NO_POINTS)
    assert cyl.volume == pytest.approx(math.pi * 4, rel=0.01)
    # the cylinder's axis really is (1,1,1): its extent along that axis is the height
    a = np.ones(3) / math.sqrt(3)
    proj = cyl.vertices @ a
    assert proj.max() - proj.min() == pytest.approx(4, abs=1e-9)
    radial = np.linalg.norm(cyl.vertices - np.outer(proj, a), axis=1)
    assert radial.max() == pytest.approx(1, abs=1e-9)


def test_shape_mesh_missing_shape_is_hull_of_contacts():
    pts = np.array([[0, 0, 0], [3, 0, 0], [0, 2, 0], [0, 0, 1], [1, 0.5, 0.2]], float)
    for obj in (None, {}, {"center": [9, 9, 9]}):
        mesh = shape_mesh(obj, pts)
        assert mesh.is_watertight
        np.testing.assert_allclose(mesh.bounds, [[0, 0, 0], [3, 2, 1]], atol=1e-9 * 3)  # 1e-9 of the size
        assert mesh.volume == pytest.approx(1.0)  # the tetrahedron; the interior point adds nothing


@pytest.mark.parametrize("pts, radius", [
    (np.array([[0, 0, 0], [4, 0, 0]], float), 2.0),  # collinear: the sphere through the farthest contact
    (np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]], float), np.sqrt(0.5)),  # coplanar
    (np.array([[5, 5, 5]], float), 1.0),  # a single contact: a unit sphere around it
])
def test_shape_mesh_missing_shape_degenerate_contacts_give_a_sphere(pts, radius):
    mesh = shape_mesh(None, pts)
    assert mesh.is_watertight
    c = pts.mean(0)
    np.testing.assert_allclose(mesh.bounds, [c - radius, c + radius], atol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(mesh.vertices - c, axis=1), radius, rtol=1e-9)


def test_shape_mesh_for_every_preset_contains_its_contacts():
    for pid in preset_ids():
        s = Session.from_preset(pid)
        mesh = shape_mesh(s.model.get("object"), s.system.geometry.contact_positions)
        assert mesh.is_watertight, pid
        lo, hi = mesh.bounds
        P = s.system.geometry.contact_positions
        assert np.all(P >= lo - 0.5) and np.all(P <= hi + 0.5), pid


BOX = {"shape": {"type": "box", "size": [2, 4, 6]}, "center": [1, 2, 3]}  # [0,2] x [0,4] x [0,6]


@pytest.mark.parametrize("origin, direction, point, normal", [
    ([10, 2.5, 3.5], [-1, 0, 0], [2, 2.5, 3.5], [-1, 0, 0]),
    ([-7, 1, 1], [3, 0, 0], [0, 1, 1], [1, 0, 0]),
    ([0.5, -5, 4], [0, 1, 0], [0.5, 0, 4], [0, 1, 0]),
    ([1.5, 3, 20], [0, 0, -0.1], [1.5, 3, 6], [0, 0, -1]),
    ([1, 2, -1], [0.2, 0.4, 1], [1.2, 2.4, 0], [0, 0, 1]),  # oblique ray onto the bottom face
])
def test_pick_surface_box_face_and_inward_normal(origin, direction, point, normal):
    mesh = shape_mesh(BOX, NO_POINTS)
    hit = pick_surface(mesh, origin, direction)
    assert hit is not None
    p, n = hit
    np.testing.assert_allclose(p, point, atol=1e-9)
    np.testing.assert_allclose(n, normal, atol=1e-9)


@pytest.mark.parametrize("origin, direction", [
    ([10, 20, 3], [-1, 0, 0]),  # passes beside the box
    ([10, 2, 3], [1, 0, 0]),  # points away from it
    ([1, 2, 10], [1, 0, 0]),  # parallel to the top face, above it
])
def test_pick_surface_miss_returns_none(origin, direction):
    assert pick_surface(shape_mesh(BOX, NO_POINTS), origin, direction) is None


def test_pick_surface_agrees_with_analytic_sphere():
    r, c = 2.0, np.array([1.0, -2.0, 0.5])
    mesh = shape_mesh({"shape": {"type": "sphere", "radius": r}, "center": list(c)}, NO_POINTS)
    rng = np.random.default_rng(0)
    hits = misses = 0
    for _ in range(60):
        u = rng.normal(size=3)
        origin = c + 10 * u / np.linalg.norm(u)
        target = c + rng.uniform(-1, 1, size=3) * 0.5 * r  # well inside: not grazing
        d = target - origin
        d /= np.linalg.norm(d)
        # analytic first intersection of origin + s d with |x - c| = r
        oc = origin - c
        b = oc @ d
        disc = b * b - (oc @ oc - r * r)
        assert disc > 0
        s = -b - math.sqrt(disc)
        expected = origin + s * d
        p, n = pick_surface(mesh, origin, d * rng.uniform(0.1, 10))  # direction need not be unit
        hits += 1
        assert np.linalg.norm(p - expected) < 0.02 * r
        assert abs(np.linalg.norm(p - c) - r) < 0.01 * r
        assert n @ (-(expected - c) / r) > 0.99  # inward
        assert np.linalg.norm(n) == pytest.approx(1)
        # a ray whose closest approach is outside the sphere misses
        side = np.cross(d, rng.normal(size=3))
        side /= np.linalg.norm(side)
        assert pick_surface(mesh, c + 1.2 * r * side - 10 * d, d) is None
        misses += 1
    assert hits == misses == 60


def test_pick_surface_on_a_preset_mesh_gives_an_addable_contact():
    s = Session.from_preset("two_arm_hug")
    mesh = shape_mesh(s.model["object"], s.system.geometry.contact_positions)  # box [-150,150]x[0,200]x[-100,100]
    point, normal = pick_surface(mesh, [0, 100, 500], [0, 0, -1])
    np.testing.assert_allclose(point, [0, 100, 100], atol=1e-9)
    np.testing.assert_allclose(normal, [0, 0, -1], atol=1e-12)
    t0 = s.dims["t"]
    assert s.add_contact(point, normal, "chest", model="hard_finger") is True
    assert s.dims["t"] == t0 + 3
    np.testing.assert_allclose(s.system.geometry.contact_normals[-1], [0, 0, -1], atol=1e-12)  # unit: ~4000 eps


def test_link_frames_zero_motion_is_identity():
    model = _preset_dict(S73)
    for name, (R, p) in link_frames(model, np.zeros(3)).items():
        np.testing.assert_array_equal(R, np.eye(3))
        np.testing.assert_array_equal(p, 0)
    assert set(link_frames(model, np.zeros(3))) == {"ground", "link1", "link2", "link3"}


@pytest.mark.parametrize("theta", [0.3, -1.1, math.pi / 2, 2.5])
def test_link_frames_s73_first_joint_rotates_everything_about_x(theta):
    model = _preset_dict(S73)
    frames = link_frames(model, np.array([theta, 0, 0]))
    c3 = np.array(model["contacts"][2]["position"])
    length = np.abs(c3).max()  # positions in mm: compared to 1e-9 of that length
    np.testing.assert_allclose(_apply_frame(frames["link3"], c3), _rot_x(theta) @ c3, atol=1e-9 * length)
    for link in ("link1", "link2", "link3"):
        R, p = frames[link]
        np.testing.assert_allclose(R, _rot_x(theta), atol=1e-12)  # unit entries: ~4000 eps
        np.testing.assert_allclose(p, 0, atol=1e-9 * max(np.abs(j["origin"]).max() for j in model["joints"]))
    np.testing.assert_array_equal(frames["ground"][0], np.eye(3))


def test_link_frames_s73_second_joint_rotates_about_its_own_axis_only():
    model = _preset_dict(S73)
    theta = 0.7
    frames = link_frames(model, np.array([0, theta, 0]))
    o2 = np.array([0, 0, 150.0])
    c2 = np.array(model["contacts"][1]["position"])
    np.testing.assert_allclose(_apply_frame(frames["link2"], c2), _rot_x(theta) @ (c2 - o2) + o2, atol=1e-10)
    np.testing.assert_allclose(frames["link1"][0], np.eye(3))
    np.testing.assert_allclose(_apply_frame(frames["link2"], o2), o2, atol=1e-10)  # the axis stays put


def test_link_frames_s73_composition_matches_homogeneous_product():
    model = _preset_dict(S73)
    q = np.array([0.4, -0.9, 1.3])
    frames = link_frames(model, q)
    T = np.eye(4)
    expected = {}
    for k, j in enumerate(model["joints"]):  # a serial chain: T_k = T_1(q1) ... T_k(qk), original axes
        T = T @ _rot_about(j["axis"], j["origin"], q[k])
        expected[j["child"]] = T.copy()
    for link, Te in expected.items():
        R, p = frames[link]
        np.testing.assert_allclose(_homog(R, p), Te, atol=1e-9)
    # j1 and j2 together on the contact c2 of link2
    c2 = np.array(model["contacts"][1]["position"])
    o2 = np.array([0, 0, 150.0])
    q2 = np.array([q[0], q[1], 0.0])
    want = _rot_x(q[0]) @ (_rot_x(q[1]) @ (c2 - o2) + o2)
    np.testing.assert_allclose(_apply_frame(link_frames(model, q2)["link2"], c2), want, atol=1e-10)


def test_link_frames_composition_with_non_parallel_axes():
    """§7.3 with skewed axes (its own are all parallel, so rotations there commute)."""
    model = _preset_dict(S73)
    axes = ([0, 0, 1], [1, 1, 0], [0.3, -1, 2])
    for j, axis in zip(model["joints"], axes):
        j["axis"] = axis
    load_model(model)
    q = np.array([0.6, -1.2, 0.9])
    frames = link_frames(model, q)
    T = np.eye(4)
    for k, j in enumerate(model["joints"]):
        T = T @ _rot_about(j["axis"], j["origin"], q[k])
        R, p = frames[j["child"]]
        np.testing.assert_allclose(_homog(R, p), T, atol=1e-9)


def test_link_frames_prismatic_translates_child_and_composes():
    model = _preset_dict(S73)
    model["joints"][1]["type"] = "prismatic"
    model["joints"][1]["axis"] = [0, 3, 4]  # not unit: the displacement is dq along the unit axis
    load_model(model)  # still a valid model
    d = 2.5
    a = np.array([0, 0.6, 0.8])
    frames = link_frames(model, np.array([0, d, 0]))
    for link in ("link2", "link3"):
        R, p = frames[link]
        np.testing.assert_allclose(R, np.eye(3), atol=1e-12)
        np.testing.assert_allclose(p, d * a, atol=1e-12)
    np.testing.assert_allclose(frames["link1"][1], 0)
    # with j1 turned too: x -> R1 (x + d a)
    theta = 0.8
    frames = link_frames(model, np.array([theta, d, 0]))
    c3 = np.array(model["contacts"][2]["position"])
    np.testing.assert_allclose(_apply_frame(frames["link3"], c3), _rot_x(theta) @ (c3 + d * a), atol=1e-10)
    np.testing.assert_allclose(_apply_frame(frames["link2"], c3), _rot_x(theta) @ (c3 + d * a), atol=1e-10)


def test_link_frames_joint_order_does_not_matter_when_links_are_not_listed():
    model = _preset_dict(S73)
    q = np.array([0.4, -0.9, 1.3])
    ref = link_frames(model, q)
    rev = dict(model, joints=list(reversed(model["joints"])))
    got = link_frames(rev, q[::-1])
    length = max(np.abs(j["origin"]).max() for j in model["joints"])  # positions: to 1e-9 of the model's size
    for link in ref:
        np.testing.assert_allclose(got[link][0], ref[link][0], atol=1e-12)  # unit entries: ~4000 eps
        np.testing.assert_allclose(got[link][1], ref[link][1], atol=1e-9 * length)


def test_link_frames_listed_moving_link_with_child_joint_first():
    model = _preset_dict(S73)
    model["links"] = [{"name": "link1"}, {"name": "link2"}]  # fixed inferred (False): they are joint children
    model["joints"] = list(reversed(model["joints"]))  # j3, j2, j1
    load_model(model)  # the engine accepts it
    theta = 0.5
    frames = link_frames(model, np.array([0, 0, theta]))  # only j1 (now last) turns
    np.testing.assert_allclose(frames["link3"][0], _rot_x(theta), atol=1e-12)


def test_rotation_is_rodrigues():
    # Rodrigues' formula and the closed form agree to the rounding of a dozen unit-scale flops.
    np.testing.assert_allclose(rotation(np.array([1.0, 0, 0]), 0.3), _rot_x(0.3), atol=100 * EPS)
    axis = np.array([1.0, 2, 2]) / 3
    R = rotation(axis, 1.1)
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
    np.testing.assert_allclose(R @ axis, axis, atol=1e-12)
    np.testing.assert_allclose(_homog(R, np.zeros(3)), _rot_about(axis, [0, 0, 0], 1.1), atol=1e-12)


@pytest.mark.parametrize("normal", [[0, 0, 1], [1, 0, 0], [0, -0.6, 0.8], [0.95, 0.0, -np.sqrt(1 - 0.95 ** 2)]])
@pytest.mark.parametrize("mu", [0.2, 0.5, 1.5])
def test_friction_cone_apex_and_half_angle(normal, mu):
    apex = np.array([1.0, -2.0, 3.0])
    n = np.asarray(normal, float)
    height, sections = 4.0, 24
    verts, faces = friction_cone(apex, n, mu, height, sections=sections)
    assert verts.shape == (sections + 1, 3)
    np.testing.assert_allclose(verts[0], apex, atol=1e-6)
    d = verts[1:].astype(float) - apex
    axial = d @ -n
    np.testing.assert_allclose(axial, height, rtol=1e-5)  # the rim opens out of the object (along -normal)
    angles = np.arccos(np.clip(axial / np.linalg.norm(d, axis=1), -1, 1))
    np.testing.assert_allclose(angles, math.atan(mu), atol=1e-5)
    # rim points are spread round the axis, not collapsed
    radial = d - np.outer(axial, -n)
    assert np.linalg.matrix_rank(radial, tol=1e-3) == 2
    assert faces.shape == (2 * sections, 3)
    assert faces.max() == sections
    assert np.all((faces == 0).sum(axis=1) == 1)  # every face is a side triangle through the apex


# ---------------------------------------------------------------- dynamics and planar sessions
@pytest.mark.parametrize("pid", preset_ids())
def test_transient_from_the_session_settles_on_the_quasi_static_picture(pid):
    """Set-point step (the Δq of the current y), wrench step, and both: the steady state is command(y, z, w + Δw)."""
    s = Session.from_preset(pid)
    rng = np.random.default_rng(7)
    s.y = rng.normal(size=s.dims["e"])
    s.z = rng.normal(size=s.dims["p"])
    d = s.system.G.shape[0]
    dw = 0.1 * rng.normal(size=d)
    w = s.system.wrench
    for set_points, step in ((True, None), (False, dw), (True, dw)):
        run = s.transient(samples=50, set_points=set_points, wrench_step=step)
        y = s.y if set_points else np.zeros(s.dims["e"])
        expect = command(s.system, s.decomposition, y, s.z, w + (0 if step is None else step)).t
        scale = max(np.abs(expect).max(), 1.0)
        np.testing.assert_allclose(run.transient.final["t"], expect, atol=1e-8 * scale)
        np.testing.assert_allclose(run.quasi_static_t, expect, atol=1e-9 * scale)  # the same command
        # It starts from the current picture at y = 0 (load share and preload), from rest.
        start = command(s.system, s.decomposition, np.zeros(s.dims["e"]), s.z, w).t
        np.testing.assert_allclose(run.transient.t[0], start, atol=1e-9 * scale)
        assert run.normal_forces.shape == (50, len(s.contact_names()))
    # The summary is cached until the system changes.
    assert s.dynamics() is s.dynamics()


def test_dynamics_summary_motions_are_rigid():
    s = Session.from_preset("prattichizzo_1996_case_4")
    motions = s.dynamics().basis_motions()
    assert [m.kind for m in motions] == ["redundant", "coordinated", "coordinated"]
    S = np.hstack([s.system.J, -s.system.G.T])
    for m in motions:
        np.testing.assert_allclose(S @ np.concatenate([m.dq, m.du]), 0, atol=1e-12)
    assert Session.from_preset("prattichizzo_1996_case_1").dynamics().basis_motions() == []


def test_a_bad_dynamics_field_is_reported_not_raised_later():
    from grasp_explorer.engine import ModelError

    m = _preset_dict("prattichizzo_1996_case_2")
    m["dynamics"]["joint_inertia"] = [1.0, -1.0]
    s = Session()
    assert s.load_model_dict(m)  # the quasi-static model is fine ...
    with pytest.raises(ModelError) as info:  # ... the dynamics say what is wrong
        s.dynamics()
    assert ("dynamics", "joint_inertia") in [tuple(e["loc"]) for e in info.value.errors]


def test_planar_session_wrench_and_motion_coordinates():
    s = Session.from_preset("prattichizzo_1996_case_3")
    assert s.planar
    s.set_wrench((0.1, -0.2, 0.5), (0.3, 0.4, 0.05))  # fz, mx, my do not exist in the plane
    np.testing.assert_array_equal(s.wrench, [0.1, -0.2, 0.05])
    np.testing.assert_array_equal(s.spatial([1.0, 2.0, 3.0]), [1.0, 2.0, 0, 0, 0, 3.0])
    assert s.response().t.shape == (4,)
    s3 = Session.from_preset("bicchi_7_1_simple_gripper")
    s3.set_wrench((1, 2, 3), (4, 5, 6))
    np.testing.assert_array_equal(s3.wrench, [1, 2, 3, 4, 5, 6])


def test_planar_contacts_added_on_the_rim_are_put_in_the_plane():
    s = Session.from_preset("prattichizzo_1996_case_2")
    c, n = 1 / np.sqrt(2), 1 / np.sqrt(2)
    assert s.add_contact([c, c, 0.07], [-n, -n, 0.01], "f2"), s.error
    added = s.model["contacts"][-1]
    assert added["position"][2] == 0.0 and added["normal"][2] == 0.0
    assert np.linalg.norm(added["normal"]) == pytest.approx(1.0)
    assert s.dims["t"] == 6
    # A click on the top face (normal along z) has no in-plane normal: refused with a message.
    snap = _snapshot(s)
    assert not s.add_contact([0.2, 0.1, 0.1], [0.0, 0.0, -1.0], "f2")
    assert "in-plane normal" in s.error
    _assert_unchanged(s, snap)
