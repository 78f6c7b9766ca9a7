"""What the Build tab shows around a grasp being built, without a browser: the axis triad (x, y, z at a
corner of the model's box, outside it, apart from the force colours), the camera and the display scale kept while
fingers are added (refitted only for a new model or by *Fit*), and the hint while no cone is satisfied."""

from __future__ import annotations

import numpy as np

from grasp_explorer.frontend.scene import COLORS, FORCE_COLORS
from test_build_panel import click
from test_colors import delta_e


def fresh_grasp(tab):
    build = tab.build
    build.new.name.value = "hinted box"
    tab.guarded(lambda _: build.new_model())(None)
    build.adding.joints.value = 2
    build.mode["finger"].value = True
    return build


def test_axis_triad_at_the_corner(tab):
    tab.load_new_model(lambda: tab.session.load_preset("bicchi_7_2_two_joint_hand"))
    nodes = tab.scene.nodes
    lines = nodes["/world/axes/lines"]
    pts = np.asarray(lines.points, float)
    assert pts.shape == (3, 2, 3)
    corner = pts[0, 0]
    fit = tab.scene.mech.fit_points()
    lo, hi = fit.min(0), fit.max(0)
    assert np.all((corner < lo) | (corner > hi))  # at a corner of the model's box, outside it
    for i, axis in enumerate("xyz"):
        d = pts[i, 1] - pts[i, 0]
        assert np.allclose(pts[i, 0], corner) and d[i] > 0 and np.allclose(np.delete(d, i), 0)  # along +x, +y, +z
        label = nodes[f"/world/axes/{axis}"]
        assert label.text == axis
        assert np.dot(np.asarray(label.position) - corner, d) > np.dot(d, d)  # beyond its axis' tip
        # Muted, and apart from every colour of the force scheme.
        for key, rgb in FORCE_COLORS.items():
            assert delta_e(COLORS[f"axis_{axis}"], rgb, "normal") > 12.0, (axis, key)


def test_camera_and_scale_kept_while_fingers_are_added(tab):
    build = fresh_grasp(tab)
    k0, fitted0 = tab.scene.k, tab.scene.fitted
    cam = tab.client.camera
    cam.position, cam.look_at = (1.0, -4.0, 2.0), (0.1, 0.0, 0.0)  # the user turned the view
    for point, inward in (([-50.0, 0.0, 0.0], [1.0, 0.0, 0.0]), ([50.0, 0.0, 0.0], [-1.0, 0.0, 0.0]),
                          ([0.0, 0.0, 50.0], [0.0, 0.0, -1.0])):
        click(tab, point, inward)
        assert tab.session.error is None
        assert tab.scene.k == k0  # the display scale stays: what was in view stays its size
        assert np.allclose(cam.position, (1.0, -4.0, 2.0)) and np.allclose(cam.look_at, (0.1, 0.0, 0.0))
    assert len(tab.session.contact_names()) == 3
    assert tab.scene.fitted != fitted0  # the fitted view follows the model (for *Fit*), the camera does not
    tab.view.view("Fit")
    assert np.allclose(cam.position, tab.scene.fitted.position)


def test_a_new_model_refits(tab):
    tab.load_new_model(lambda: tab.session.load_preset("two_arm_hug"))
    k_hug = tab.scene.k
    tab.load_new_model(lambda: tab.session.load_preset("bicchi_7_1_simple_gripper"))
    assert tab.scene.k != k_hug
    assert np.allclose(tab.client.camera.position, tab.scene.fitted.position)


def test_cone_hint_on_a_fresh_grasp(tab):
    build = fresh_grasp(tab)
    assert not build.cone_hint.visible  # a draft: nothing to squeeze yet
    click(tab, [-50.0, 0.0, 0.0], [1.0, 0.0, 0.0])
    click(tab, [50.0, 0.0, 0.0], [-1.0, 0.0, 0.0])
    s = tab.session
    assert s.decomposition is not None
    states = [r.state for r in s.force_frame().rows]
    assert "inside" not in states
    assert build.cone_hint.visible
    assert "Optimise y" in build.cone_hint.content and "preload" in build.cone_hint.content
    # A squeeze: both fingers push along their normals (opposed and collinear: an internal force, in
    # ker G = E ⊕ P), set as y and z: both contacts inside their cones, and the hint goes.
    from grasp_explorer.engine.optimize import contact_operators
    ops = contact_operators(s.system)
    F = np.vstack(ops.force)
    v = np.linalg.pinv(F) @ np.concatenate([np.asarray(n, float) for n in ops.normals])
    d = s.decomposition
    if s.contact_rows(v)[0].normal_force < 0:  # (the sign that pushes)
        v = -v
    v *= 10.0 * (1.0 + float(np.abs(s.load_share()).max()))  # a squeeze well above the load
    s.y, s.z = np.asarray(d.E).T @ v, np.asarray(d.P).T @ v  # (E and P orthonormal, E ⊥ P)
    tab.show_state()
    assert [r.state for r in s.force_frame().rows] == ["inside", "inside"]
    assert not build.cone_hint.visible
