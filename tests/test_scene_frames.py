"""The scene's per-frame fast paths against their references, on every preset, without a browser (a
Tab on a viser server no client connects to): the batched link kinematics against ``link_frames``
(and the batched quaternions against ``quat``), the batched arrow rule (``scene.arrows.force_arrows``)
against the rule written arrow by arrow, an animation frame against the picture the same pose and forces draw outside one, and the
node set of every preset against the one pinned when the scene was split into rooms."""

from __future__ import annotations

import dataclasses
import json
import os
from pathlib import Path

import numpy as np
import pytest

import viser

from grasp_explorer.frontend.app import free_port
from grasp_explorer.frontend.geometry import LinkKinematics, link_frames, perpendicular, quat, quaternions, rotation
from grasp_explorer.frontend import scene as scene_module
from grasp_explorer.frontend.scene import Scene, force_arrows
from grasp_explorer.frontend.session import Session
from grasp_explorer.frontend.view_state import ViewState
from grasp_explorer.presets import preset_ids
from support import FakeClient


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


def reference_arrow(scene, i: int, p: np.ndarray, fh: np.ndarray, length: float, beside: bool
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The scene's arrow rule written contact by contact (``scene``: the Scene), the reference for the
    batched :func:`grasp_explorer.frontend.scene.arrows.force_arrows`: the arrow of a force along ``fh`` on the object at contact ``i`` (drawn
    at ``p``), ``length`` long, as ``(tail, tip, outer end)``.  A push ends at the contact, a pull starts
    there; either stops short of the friction cone and the fixed block (:func:`reference_standoff`); an
    arrow along the contact's own link is moved beside it; ``beside`` (t_p) moves it beside t."""
    n = scene.mech.normals[i]
    push = float(fh @ n) >= 0.0
    body = -fh if push else fh  # from the contact along the arrow
    side = np.cross(body, scene.rule.view_dir)
    side = side / np.linalg.norm(side) if np.linalg.norm(side) > 1e-6 else perpendicular(body)
    shift = np.zeros(3)
    dirs = scene.mech.link_dirs[i]
    if len(dirs):
        along = dirs @ body
        j = int(np.argmax(along))
        if along[j] > scene_module.LINK_ALONG_COS:  # the link hides the arrow: beside it, on the side it leans away from
            if (dirs[j] - along[j] * body) @ side > 0:
                side = -side
            shift = scene_module.LINK_CLEAR * side
    if beside:  # t_p beside t: the two tell apart when they coincide
        shift = shift + 0.038 * side
    near = p + reference_standoff(scene, i, -body, n) * body + shift
    far = near + length * body
    return (far, near, far) if push else (near, far, far)


def reference_standoff(scene, i: int, fh: np.ndarray, n: np.ndarray) -> float:
    """How far before contact ``i`` an arrow along ``fh`` (its body at the contact minus multiples of
    ``fh``) stops: just outside its friction cone (or its sphere, without friction) and, on a fixed
    link, clear of the block behind the contact."""
    mu = scene.mech.friction[i]
    sphere_r, cone_h = scene.style.sphere_radius, scene.style.cone_height
    stand = 1.4 * sphere_r
    if mu is not None:
        cos = float(fh @ n)
        if cos >= np.cos(np.arctan(mu)):  # inside the cone: beyond its rim
            stand = min(1.1 * cone_h / max(cos, 0.2), 3.0 * cone_h)
    box = scene.mech.contact_box[i]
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
    n_joints = len(tab.session.drawn_model.get("joints", []))
    rng = np.random.default_rng(11)
    for pose in range(3):  # at rest, then displaced (the normals turn with the links)
        with tab.lock, tab.client.atomic():
            scene.draw_mechanism(rng.normal(scale=0.2 * pose, size=n_joints), np.zeros(6))
        m = 40
        idx = rng.integers(0, len(scene.mech.contacts), size=m)
        fh = rng.normal(size=(m, 3))
        fh[:10] = -scene.mech.normals[idx[:10]]  # along the normals (inside the cones), and nearby
        fh[10:20] = scene.mech.normals[idx[10:20]] + 0.05 * fh[10:20]
        fh /= np.linalg.norm(fh, axis=1, keepdims=True)
        length = rng.uniform(0.1, 1.0, size=m)
        at = scene.mech.where[idx]
        for beside in (False, True):
            tails, tips, outers = force_arrows(scene.rule, scene.mech.normals, idx, at, fh, length, beside)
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

        def spy(dq, du, frame, arrows, ghost=None, peak=None):
            seen.update(t=np.asarray(frame.t, float), arrows=arrows, peak=peak, rows=frame.rows)
            original(dq, du, frame, arrows, ghost, peak)
        scene.show_pose = spy
        with tab.lock, tab.client.atomic():
            frame(0.3)
        del scene.show_pose
        t, arrows = seen["t"], seen["arrows"]
        L = 0.5 * arrows.gain
        unit = max(L - ARROW_STUB, 0.5 * L) / seen["peak"]
        F = np.einsum("nij,j->ni", scene.mech.F, t)
        expected = []
        for i in range(len(scene.mech.contacts)):
            fl = float(np.linalg.norm(F[i]))
            if fl > 1e-9 * (float(np.abs(t).max()) or 1.0):
                tail, tip, _ = reference_arrow(scene, i, scene.mech.where[i], F[i] / fl, ARROW_STUB + unit * fl, False)
                expected.append([tail, tip])
        np.testing.assert_allclose(np.array(scene.forces.arrow_nodes["t"].points), np.array(expected, np.float32),
                                   atol=1e-5)
        assert scene.forces.arrow_nodes["E"].visible and len(scene.forces.arrow_nodes["E"].points) >= s.dims["e"]
        rows = s.contact_rows(t)
        assert [r.inside for r in seen["rows"]] == [r.inside for r in rows]
        for r in rows:
            if r.name in scene.cone_handles:
                assert tuple(scene.cone_handles[r.name].color) == COLORS[r.state]
        done()
    finally:
        tab.explore.show["E"].value = False
        tab.set_y(np.zeros(s.dims["e"]))


# --- the node set of every preset, pinned ---------------------------------------------------------
#: What the scene drew for every preset when the scene was split into rooms (issue 23), after a
#: comparison node by node, message by message with the module before the split: per preset and step,
#: each node's kind, visibility, texts and a summary of its numbers.  Written again only with
#: GRASP_EXPLORER_WRITE_SCENE_PINS=1 (when a change of the picture is meant).
PINS = Path(__file__).with_name("scene_nodes.jsonl")
WRITE_PINS = os.environ.get("GRASP_EXPLORER_WRITE_SCENE_PINS") == "1"


def node_summary(handle) -> list:
    """A node as [kind, visible, its texts, [count, Σv, Σ|v|, Σ w v]] of every number of its properties,
    position and orientation (w: 1 … 7 by position, so that a permutation shows)."""
    impl = handle._impl
    texts, numbers = [], []

    def walk(v) -> None:
        if dataclasses.is_dataclass(v) and not isinstance(v, type):
            for f in dataclasses.fields(v):
                walk(getattr(v, f.name))
        elif isinstance(v, (list, tuple)):
            for x in v:
                walk(x)
        elif isinstance(v, np.ndarray):
            numbers.extend(np.asarray(v, float).ravel().tolist())
        elif isinstance(v, bool) or v is None or isinstance(v, str):
            texts.append(repr(v))
        elif isinstance(v, (int, float, np.floating, np.integer)):
            numbers.append(float(v))
        else:
            texts.append(type(v).__name__)
    walk(impl.props)
    walk(impl.position)
    walk(impl.wxyz)
    v = np.array(numbers, float)
    w = 1.0 + np.arange(v.size) % 7
    return [type(handle).__name__, bool(impl.visible), "|".join(texts),
            [float(f"{x:.10g}") for x in (v.size, v.sum(), np.abs(v).sum(), w @ v)]]


def scene_steps(scene, session, draw_forces, show_pose):
    """The pinned steps of one preset: (step, what ``scene`` draws then). ``draw_forces(t, arrows, where,
    peak, compare)`` and ``show_pose(dq, du, t, arrows, ghost, peak)`` call the scene's."""
    from grasp_explorer.frontend.scene import Arrows

    scene.draw_static(camera=True)
    yield "rest"
    if session.decomposition is None:
        return
    session.y = np.linspace(-0.6, 0.8, session.dims["e"])
    t, tp = session.response().t, session.load_share()
    every = Arrows(shown=frozenset({"t", "t_p", "E", "P"}), basis="all", gain=1.3)
    scene.set_labels("magnitudes", True)
    draw_forces(t, every, None, None, 0.8 * t)
    yield "forces"
    resp = session.response()
    dq = np.asarray(resp.dq if resp.dq_actual is None else resp.dq_actual, float)
    dq = dq / max(float(np.abs(dq).max(initial=0.0)), 1e-12) * 0.3 if dq.size else dq
    peak = max(float(np.abs(t).max()), float(np.abs(tp).max()), 1e-12)
    show_pose(0.7 * dq, np.full(6, 0.007), tp + 0.7 * (t - tp), every, 0.5 * dq, peak)
    yield "pose"
    scene.clear_ghost()
    scene.draw_rest()
    scene.set_labels("links", True)
    scene.set_labels("magnitudes", False)
    where = {c["name"]: np.full(3, 0.1 * i) for i, c in enumerate(session.model["contacts"][:2])}
    draw_forces(t, Arrows(shown=frozenset({"t", "E"}), basis="E1", gain=0.7), where, 2 * peak, None)
    yield "where"
    scene.set_labels("links", False)
    scene.set_labels("magnitudes", True)
    session.y = np.zeros(session.dims["e"])


def pinned_nodes(make_scene) -> dict:
    """Every preset, one after another, drawn by ``make_scene(client, session)`` -> (scene, draw_forces,
    show_pose) on a viser server no client connects to: {preset: {step: {node: summary}}}."""
    server = viser.ViserServer(host="127.0.0.1", port=free_port(), verbose=False)
    client = FakeClient(server)
    session = Session.from_preset(preset_ids()[0])
    scene, draw_forces, show_pose = make_scene(client, session)
    out: dict = {}
    try:
        for pid in preset_ids():
            session.load_preset(pid)
            out[pid] = {}
            for step in scene_steps(scene, session, draw_forces, show_pose):
                out[pid][step] = {name: node_summary(h) for name, h in sorted(client.scene._handle_from_node_name.items())
                                  if not h._impl.removed}
    finally:
        scene.closed = True
        server.stop()
    return out


def new_scene(client, session):
    scene = Scene(client, session, ViewState(), lambda fn: fn, lambda event: None)
    return (scene, lambda t, arrows, where, peak, compare: scene.draw_forces(session.force_frame(t, compare), arrows,
                                                                          where, peak),
            lambda dq, du, t, arrows, ghost, peak: scene.show_pose(dq, du, session.force_frame(t), arrows, ghost, peak))


def pin_lines(got: dict) -> list[str]:
    """The pins as lines ``[preset, step, node, kind, visible, texts, sums]``: every node at rest, then
    for each later step only the nodes it changed (``[preset, step, node, null]``: one it removed)."""
    lines = []
    for pid, steps in got.items():
        before: dict = {}
        for step, nodes in steps.items():
            for name in sorted(set(nodes) | set(before)):
                if name not in nodes:
                    lines.append(json.dumps([pid, step, name, None]))
                elif before.get(name) != nodes[name]:
                    lines.append(json.dumps([pid, step, name, *nodes[name]]))
            before = nodes
    return lines


def read_pins(lines: list[str]) -> dict:
    """:func:`pin_lines` read back: {preset: {step: {node: summary}}}."""
    out: dict = {}
    for line in lines:
        pid, step, name, *summary = json.loads(line)
        steps = out.setdefault(pid, {})
        if step not in steps:
            steps[step] = dict(list(steps.values())[-1]) if steps else {}
        if summary == [None]:
            steps[step].pop(name, None)
        else:
            steps[step][name] = summary
    return out


def check_pins(got: dict, want: dict) -> None:
    assert sorted(got) == sorted(want), "the presets changed: GRASP_EXPLORER_WRITE_SCENE_PINS=1 writes them again"
    for pid in want:
        assert list(got[pid]) == list(want[pid]), pid
        for step, nodes in want[pid].items():
            drawn = got[pid][step]
            assert sorted(drawn) == sorted(nodes), (pid, step, sorted(set(drawn) ^ set(nodes)))
            for name, (kind, visible, texts, sums) in nodes.items():
                g_kind, g_visible, g_texts, g_sums = drawn[name]
                assert (g_kind, g_visible, g_texts) == (kind, visible, texts), (pid, step, name)
                np.testing.assert_allclose(g_sums, sums, rtol=1e-8, atol=1e-8 * max(1.0, sums[2]),
                                           err_msg=f"{pid} {step} {name}")


def test_every_preset_draws_its_pinned_nodes():
    """The scene draws, for every preset, the nodes (names, kinds, visibility, texts, numbers) pinned in
    tests/scene_nodes.jsonl: at rest, with every arrow family, posed with the ghost, and drawn elsewhere."""
    got = pinned_nodes(new_scene)
    if WRITE_PINS or not PINS.exists():
        PINS.write_text("\n".join(pin_lines(got)) + "\n", encoding="utf-8")
        if not WRITE_PINS:
            pytest.fail(f"{PINS.name} was missing: written; commit it")
    check_pins(got, read_pins(PINS.read_text(encoding="utf-8").splitlines()))
