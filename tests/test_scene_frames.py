"""The scene's per-frame fast paths against their references, on every preset, without a browser (a
Tab on a viser server no client connects to): the batched link kinematics against ``link_frames``
(and the batched quaternions against ``quat``), the batched arrows against ``Scene._arrow`` arrow by
arrow, and an animation frame against the picture the same pose and forces draw outside one."""

from __future__ import annotations

import numpy as np
import pytest

from grasp_explorer.frontend.geometry import LinkKinematics, link_frames, quaternions, rotation
from grasp_explorer.frontend import scene as scene_module
from grasp_explorer.frontend.scene import quat
from grasp_explorer.presets import preset_ids
from support import offline_tab


@pytest.fixture(scope="module")
def tab():
    with offline_tab() as tab:
        yield tab


@pytest.mark.parametrize("pid", preset_ids())
def test_batched_kinematics_is_link_frames(tab, pid):
    tab.do(lambda: tab.session.load_preset(pid), camera=True)
    model = tab.session.model
    kin = LinkKinematics(model)
    rng = np.random.default_rng(7)
    for _ in range(20):
        dq = rng.normal(scale=1.5, size=len(model.get("joints", [])))
        R, p = kin.frames(dq)
        ref = link_frames(model, dq)
        # Positions are in model units (mm, up to hundreds): the two evaluation orders agree to 1e-9
        # of the model's length scale (its joint origins and the prismatic displacements dq).
        length = max([float(np.abs(dq).max(initial=0))] + [float(np.abs(j["origin"]).max())
                                                            for j in model.get("joints", [])])
        for link, (R_ref, p_ref) in ref.items():
            np.testing.assert_allclose(R[kin.row[link]], R_ref, atol=1e-12)  # unit entries: ~4000 eps
            np.testing.assert_allclose(p[kin.row[link]], p_ref, rtol=0, atol=1e-9 * length)
        np.testing.assert_allclose(quaternions(R), [quat(m) for m in R], atol=1e-12)


def test_batched_quaternions_every_branch():
    mats = [rotation(axis, angle) for axis in np.eye(3) for angle in (0.0, 0.3, 2.5, np.pi, -3.0)]
    np.testing.assert_allclose(quaternions(np.array(mats)), [quat(m) for m in mats], atol=1e-12)


def reference_arrow(self, i: int, p: np.ndarray, fh: np.ndarray, length: float, beside: bool
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The scene's arrow rule written contact by contact (``self``: the Scene), the reference for the
    batched :meth:`Scene._arrows`: the arrow of a force along ``fh`` on the object at contact ``i`` (drawn
    at ``p``), ``length`` long, as ``(tail, tip, outer end)``.  A push ends at the contact, a pull starts
    there; either stops short of the friction cone and the fixed block (:func:`reference_standoff`); an
    arrow along the contact's own link is moved beside it; ``beside`` (t_p) moves it beside t."""
    n = self._normals[i]
    push = float(fh @ n) >= 0.0
    body = -fh if push else fh  # from the contact along the arrow
    side = np.cross(body, self._view_dir)
    side = side / np.linalg.norm(side) if np.linalg.norm(side) > 1e-6 else scene_module._perpendicular(body)
    shift = np.zeros(3)
    dirs = self._link_dirs[i]
    if len(dirs):
        along = dirs @ body
        j = int(np.argmax(along))
        if along[j] > scene_module.LINK_ALONG_COS:  # the link hides the arrow: beside it, on the side it leans away from
            if (dirs[j] - along[j] * body) @ side > 0:
                side = -side
            shift = scene_module.LINK_CLEAR * side
    if beside:  # t_p beside t: the two tell apart when they coincide
        shift = shift + 0.038 * side
    near = p + reference_standoff(self, i, -body, n) * body + shift
    far = near + length * body
    return (far, near, far) if push else (near, far, far)


def reference_standoff(self, i: int, fh: np.ndarray, n: np.ndarray) -> float:
    """How far before contact ``i`` an arrow along ``fh`` (its body at the contact minus multiples of
    ``fh``) stops: just outside its friction cone (or its sphere, without friction) and, on a fixed
    link, clear of the block behind the contact."""
    mu = self._friction[i]
    stand = 1.4 * self._sphere_r
    if mu is not None:
        cos = float(fh @ n)
        if cos >= np.cos(np.arctan(mu)):  # inside the cone: beyond its rim
            stand = min(1.1 * self._cone_h / max(cos, 0.2), 3.0 * self._cone_h)
    box = self._contact_box[i]
    if box is not None:  # the block's bounding sphere, along the arrow's body
        b = -float(box @ fh)
        disc = b * b - float(box @ box) + 0.75 * scene_module.FIXED_BOX ** 2
        if disc > 0 and b + np.sqrt(disc) > 0:
            stand = max(stand, b + float(np.sqrt(disc)) + 0.01)
    return stand


@pytest.mark.parametrize("pid", preset_ids())
def test_batched_arrows_are_arrow_by_arrow(tab, pid):
    tab.do(lambda: tab.session.load_preset(pid), camera=True)
    scene = tab.scene
    n_joints = len(tab.session.model.get("joints", []))
    rng = np.random.default_rng(11)
    for pose in range(3):  # at rest, then displaced (the normals turn with the links)
        with tab.lock, tab.client.atomic():
            scene.draw_mechanism(rng.normal(scale=0.2 * pose, size=n_joints), np.zeros(6))
        m = 40
        idx = rng.integers(0, len(scene._contacts), size=m)
        fh = rng.normal(size=(m, 3))
        fh[:10] = -scene._normals[idx[:10]]  # along the normals (inside the cones), and nearby
        fh[10:20] = scene._normals[idx[10:20]] + 0.05 * fh[10:20]
        fh /= np.linalg.norm(fh, axis=1, keepdims=True)
        length = rng.uniform(0.1, 1.0, size=m)
        at = scene._where[idx]
        for beside in (False, True):
            tails, tips, outers = scene._arrows(idx, at, fh, length, beside)
            for k in range(m):
                ref = reference_arrow(scene, int(idx[k]), at[k], fh[k], float(length[k]), beside)
                for got, want in zip((tails[k], tips[k], outers[k]), ref):
                    np.testing.assert_allclose(got, want, atol=1e-9, err_msg=f"{pid} arrow {k} beside={beside}")


@pytest.mark.parametrize("pid", ["bicchi_7_2_two_joint_hand", "three_finger_power_grasp", "two_arm_hug"])
def test_animation_frame_draws_the_arrows_of_its_pose(tab, pid):
    """A frame of Play Δq/Δu draws t's arrows where the reference arrow rule puts them for the frame's pose and
    forces (contact by contact, in contact order), the basis arrows too, and the cones of its contact rows."""
    from grasp_explorer.frontend.scene import ARROW_STUB, COLORS

    tab.do(lambda: tab.session.load_preset(pid), camera=True)
    s, scene = tab.session, tab.scene
    tab.set_y(np.full(s.dims["e"], 0.5))
    tab.explore.show["E"].value = True  # the basis arrows too
    try:
        frame, done, _ = tab.animate.prepare()
        seen = {}
        original = scene.show_pose

        def spy(dq, du, t, arrows, ghost_dq=None, peak=None):
            seen.update(t=np.asarray(t, float), arrows=arrows, peak=peak)
            seen["rows"] = original(dq, du, t, arrows, ghost_dq, peak)
            return seen["rows"]
        scene.show_pose = spy
        with tab.lock, tab.client.atomic():
            frame(0.3)
        del scene.show_pose
        t, arrows = seen["t"], seen["arrows"]
        L = 0.5 * arrows.gain
        unit = max(L - ARROW_STUB, 0.5 * L) / seen["peak"]
        F = np.einsum("nij,j->ni", scene._F, t)
        expected = []
        for i in range(len(scene._contacts)):
            fl = float(np.linalg.norm(F[i]))
            if fl > 1e-9 * (float(np.abs(t).max()) or 1.0):
                tail, tip, _ = reference_arrow(scene, i, scene._where[i], F[i] / fl, ARROW_STUB + unit * fl, False)
                expected.append([tail, tip])
        np.testing.assert_allclose(np.array(scene._arrow_nodes["t"].points), np.array(expected, np.float32),
                                   atol=1e-5)
        assert scene._arrow_nodes["E"].visible and len(scene._arrow_nodes["E"].points) >= s.dims["e"]
        rows = s.contact_rows(t)
        assert [r.inside for r in seen["rows"]] == [r.inside for r in rows]
        for r in rows:
            if r.name in scene.cone_handles:
                assert tuple(scene.cone_handles[r.name].color) == COLORS["inside" if r.inside else "outside"]
        done()
    finally:
        tab.explore.show["E"].value = False
        tab.set_y(np.zeros(s.dims["e"]))
