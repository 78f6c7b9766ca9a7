"""Sweeps over a robot model (README "Robots"): a joint's stiffness is set through ``robot.stiffness.joints``,
and the batched path (one stack of matrices for the whole range) agrees with loading every point on its own."""

import numpy as np

from grasp_explorer.engine import decompose, load_model
from grasp_explorer.engine.sweep import apply_point, evaluate, plan
from grasp_explorer.presets import read_preset


def test_a_robot_joints_stiffness_sweeps_batched_as_point_by_point():
    base = read_preset("allegro_fingertip_sphere")
    sweep = {"base": {"preset": "allegro_fingertip_sphere"}, "outputs": ["dims", "t_p"],
             "parameters": [{"kind": "joint_stiffness", "joints": ["joint_1.0", "joint_13.0"], "values": [200.0, 5000.0]}]}
    p = plan(sweep, base)
    batched, single = evaluate(p, 0, p.n_points, batched=True), evaluate(p, 0, p.n_points, batched=False)
    cols = [c for c in batched[0] if c.startswith("t_p")]
    scale = max(abs(r[c]) for r in single for c in cols)
    for b, s in zip(batched, single):
        assert not b["error"] and not s["error"]
        assert max(abs(b[c] - s[c]) for c in cols) <= 1e-9 * scale
    # The point's model is the robot document with the override, and it is what the row describes.
    m = apply_point(base, sweep, batched[1])
    assert m["robot"]["stiffness"]["joints"] == {"joint_1.0": 5000.0, "joint_13.0": 5000.0}
    system = load_model(m)
    k = 1.0 / np.diag(system.Cq)
    assert k[system.joint_names.index("joint_1.0")] == 5000.0 and k[system.joint_names.index("joint_0.0")] == 1000.0
    tp = decompose(system).t_p
    assert np.allclose([batched[1][c] for c in cols], tp, atol=1e-9 * scale)
    # A changed stiffness changes the load share (else this test could not fail).
    assert max(abs(batched[0][c] - batched[1][c]) for c in cols) > 1e-6 * scale


def test_a_sweep_names_only_the_robots_actuated_joints():
    import pytest

    from grasp_explorer.engine import ModelError

    sweep = {"base": {"preset": "human_hug_box"}, "outputs": ["dims"],
             "parameters": [{"kind": "joint_stiffness", "joints": ["middle_lumbar_Z"], "values": [1.0]}]}
    base = read_preset("human_hug_box")  # the torso is held: its lumbar joint has no servo
    with pytest.raises(ModelError, match="no joint named 'middle_lumbar_Z'"):
        plan(sweep, base)
    sweep["parameters"][0]["joints"] = ["left_elbow_Z"]
    assert plan(sweep, base).n_points == 1


def test_a_robot_joint_sweep_reposes_the_robot_and_carries_its_contacts():
    """Sweeping the thumb's flexion: each point is the preset reposed (the thumb's contact moves with its link,
    the other contacts and the object stay), and its row is that model's decomposition."""
    from grasp_explorer.engine.robot import repose
    from grasp_explorer.engine.system import _parse

    base = read_preset("allegro_fingertip_sphere")
    q0 = base["robot"]["configuration"]["joint_14.0"]
    sweep = {"base": {"preset": "allegro_fingertip_sphere"}, "outputs": ["dims", "t_p"],
             "parameters": [{"kind": "robot_joint", "joint": "joint_14.0", "values": [q0 - 0.2, q0, q0 + 0.2]}]}
    p = plan(sweep, base)
    rows = evaluate(p, 0, p.n_points)
    assert [r["joint.joint_14.0"] for r in rows] == [q0 - 0.2, q0, q0 + 0.2]
    cols = [c for c in rows[0] if c.startswith("t_p")]
    for r in rows:
        m = apply_point(base, sweep, r)
        assert m == repose(_parse(base), {"joint_14.0": r["joint.joint_14.0"]}).model_dump(exclude_none=True)
        tp = decompose(load_model(m)).t_p
        assert np.allclose([r[c] for c in cols], tp, atol=1e-9 * np.abs(tp).max())
    moved = {c["name"]: np.linalg.norm(np.subtract(c["position"], c0["position"]))
             for c, c0 in zip(apply_point(base, sweep, rows[2])["contacts"], base["contacts"])}
    assert moved["thumb"] > 1.0 and max(v for k, v in moved.items() if k != "thumb") == 0.0
    assert rows[1]["error"] == "" and np.allclose([rows[1][c] for c in cols], decompose(load_model(base)).t_p)


def test_a_robot_joint_parameter_needs_a_moving_joint_of_a_robot():
    import pytest

    from grasp_explorer.engine import ModelError

    with pytest.raises(ModelError, match="no moving URDF joint named 'joint_3.0_tip'"):
        plan({"base": {"preset": "x"}, "parameters": [{"kind": "robot_joint", "joint": "joint_3.0_tip", "values": [0.1]}]},
             read_preset("allegro_fingertip_sphere"))
    with pytest.raises(ModelError, match="needs a model with a robot"):
        plan({"base": {"preset": "x"}, "parameters": [{"kind": "robot_joint", "joint": "j1", "values": [0.1]}]},
             read_preset("bicchi_7_1_simple_gripper"))
