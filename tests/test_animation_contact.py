"""Issue 24: animations that keep contact.  Every animation of every preset (the Animate tab's swing,
with and without the set-point ghost, the Dynamics tab's rigid-body motions and transients), and of
seeded random systems, drawn on an offline tab: in every frame, read back from the scene's nodes, each
contact's point on its link (the link frame's pose applied to the contact node) and the object's point
under it (the object node's pose applied to the contact's rest point) are at most
DEFORMATION_FRACTION of the scene's diagonal apart, no distance between two contacts changes by more
than that, each contact node is its link's child at its rest place, and once the animation ends (or
is stopped) every node is back where the static picture has it."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from grasp_explorer.engine.random_systems import random_model
from grasp_explorer.frontend.geometry import quaternion_matrix
from grasp_explorer.frontend.motion import DEFORMATION_FRACTION, DrawnContacts, keep_contact
from grasp_explorer.presets import preset_ids

#: The y the issue measured with, in the paper's basis (and 0.5 in every engine coordinate for all).
PAPER_Y = {"bicchi_7_2_two_joint_hand": [-0.3, 0.0], "bicchi_7_4_limb_and_chest": [-3.0, 2.0, -3.0]}
PHASES = 97  # frames drawn per animation (not a divisor of the checks' spacing)


def drawn_contacts(tab) -> tuple[np.ndarray, np.ndarray]:
    """(contact points on their links, the object's points under them), display units, from the nodes."""
    scene, geo = tab.scene, tab.session.system.geometry
    po, Ro = np.asarray(scene.obj_handle.position, float), quaternion_matrix(scene.obj_handle.wxyz)
    on_link, on_object = [], []
    for i, c in enumerate(tab.session.model["contacts"]):
        node, rest = scene.contact_handles[c["name"]].node, scene.k * geo.contact_positions[i]
        link = geo.contact_links[i]
        # Each contact stays on its link: its node is the link frame's child, at its rest place on it.
        np.testing.assert_allclose(np.asarray(node.position, float), rest, atol=1e-9 * scene.extent)
        h = scene.link_handles.get(link)
        if h is None:  # a fixed link's contact: in the world
            assert node.name == f"/world/contacts/{c['name']}"
            on_link.append(np.asarray(node.position, float))
        else:
            assert node.name == f"{h.name}/contacts/{c['name']}"
            on_link.append(np.asarray(h.position, float) + quaternion_matrix(h.wxyz) @ rest)
        on_object.append(po + Ro @ rest)
    return np.array(on_link), np.array(on_object)


def contact_error(on_link: np.ndarray, on_object: np.ndarray) -> tuple[float, float]:
    """(the largest gap between a contact's two points, the largest change of a distance between two
    contacts), display units (the object is rigid: its points keep their distances)."""
    gap = float(np.linalg.norm(on_link - on_object, axis=1).max(initial=0.0))
    change = max((abs(np.linalg.norm(on_link[i] - on_link[j]) - np.linalg.norm(on_object[i] - on_object[j]))
                  for i, j in itertools.combinations(range(len(on_link)), 2)), default=0.0)
    return gap, change


def static_nodes(tab) -> dict:
    scene = tab.scene
    nodes = {n: (tuple(h.position), tuple(h.wxyz)) for n, h in scene.link_handles.items()}
    nodes["object"] = (tuple(scene.obj_handle.position), tuple(scene.obj_handle.wxyz))
    return nodes


def assert_same_nodes(tab, static: dict, what: str) -> None:
    now = static_nodes(tab)
    for name, (p, q) in static.items():
        np.testing.assert_allclose(now[name][0], p, atol=1e-9 * tab.scene.extent, err_msg=f"{what}: {name}")
        np.testing.assert_allclose(np.abs(np.dot(now[name][1], q)), 1.0, atol=1e-9, err_msg=f"{what}: {name}")
    assert not any(h.visible for h in tab.scene.ghost_handles.values()), what


class Captured:
    """The tab's animator, replaced: ``start`` keeps the frame and done callbacks (drawn by the test)."""

    def __init__(self, tab) -> None:
        self.frame = self.done = None
        tab.animator.start = self.start

    def start(self, duration, frame, done=None, **options) -> None:
        self.frame, self.done = frame, done


def check_animation(tab, captured: Captured, what: str, stop_at: float = 1.0) -> float:
    """Draw the captured animation's frames up to ``stop_at`` (then its last frame and done(), as a stop
    does), checking every frame; the largest gap or change, as a fraction of the scene."""
    assert captured.frame is not None, f"{what}: nothing played"
    extent, worst = tab.scene.extent, 0.0
    for phase in np.linspace(0.0, stop_at, PHASES):
        captured.frame(float(phase))
        gap, change = contact_error(*drawn_contacts(tab))
        worst = max(worst, gap / extent, change / extent)
        assert gap <= DEFORMATION_FRACTION * extent, f"{what} at {phase:.3f}: a contact {gap / extent:.3f} off the object"
        assert change <= DEFORMATION_FRACTION * extent, \
            f"{what} at {phase:.3f}: a distance between contacts changes by {change / extent:.3f} of the scene"
    captured.frame(1.0)  # a stopped animation draws its last frame, then done()
    captured.done()
    captured.frame = captured.done = None
    return worst


def states(tab, pid: str) -> list[tuple[str, np.ndarray]]:
    s = tab.session
    out = [("y=0.5", np.full(s.dims["e"], 0.5))]
    if pid in PAPER_Y:
        out.append(("paper y", s.to_engine("y", "paper", PAPER_Y[pid])))
    return out


def check_every_animation(tab, name: str) -> dict:
    s = tab.session
    captured = Captured(tab)
    worst = {}
    for label, y in states(tab, name):
        tab.guarded(lambda: tab.set_y(y))()
        static = static_nodes(tab)
        for kind in tab.animate.motion_kind.options:  # the actual motion, and with the set-point ghost
            tab.animate.motion_kind.value = kind
            tab.animate.play()
            worst[(label, "play", kind)] = check_animation(tab, captured, f"{name} {label} play {kind}")
            assert_same_nodes(tab, static, f"{name} {label} after play")
        tab.animate.motion_kind.value = tab.animate.motion_kind.options[0]
        for stop_at in (1.0, 0.4):  # played to its end, and stopped on the way
            tab.dynamics.play_transient()
            what = f"{name} {label} transient (to {stop_at})"
            worst[(label, "transient", stop_at)] = check_animation(tab, captured, what, stop_at)
            assert not tab.dynamics.playing and not tab.dynamics.at_sample, what
            assert_same_nodes(tab, static, f"after the {what}")
        for m in s.dynamics().basis_motions():
            tab.dynamics.play_motion(m)
            worst[(label, m.label)] = check_animation(tab, captured, f"{name} {label} motion {m.label}")
            assert_same_nodes(tab, static, f"{name} {label} after motion {m.label}")
    return worst


@pytest.mark.parametrize("pid", preset_ids())
def test_every_animation_of_every_preset_keeps_contact(tab, pid):
    tab.guarded(lambda: tab._preset_chosen(pid))()
    assert tab.session.preset == pid
    worst = check_every_animation(tab, pid)
    # Something is shown moving: a magnification is not lowered to nothing.
    assert max(worst.values()) > 0.2 * DEFORMATION_FRACTION, (pid, worst)


@pytest.mark.parametrize("seed", [3, 8])
def test_random_systems_keep_contact(tab, seed):
    model = random_model(seed, 4, 5)
    tab.guarded(lambda: tab.load_new_model(lambda: tab.session.load_model_dict(model)))()
    assert tab.session.decomposition is not None
    check_every_animation(tab, f"random {seed}")


def test_keep_contact_bounds_the_drawn_second_order_error():
    """A rigid-body motion has no first-order deformation, yet drawn at a large gain its finite rotations
    part the contacts: keep_contact lowers the gain until the drawn error is within the bound."""
    from grasp_explorer.frontend.session import Session

    s = Session.from_preset("kerr_roth_7_5")
    motion = max(s.dynamics().basis_motions(), key=lambda m: np.abs(s.spatial(m.du)[3:]).max())
    drawn = DrawnContacts(s.model, s.system.geometry)
    dq, du6 = np.asarray(motion.dq, float)[None], s.spatial(motion.du)[None]
    assert np.abs(du6[0, 3:]).max() > 0.1 * np.linalg.norm(du6)  # the object turns
    pts = s.system.geometry.contact_positions
    extent = float(np.linalg.norm(pts.max(0) - pts.min(0)))
    huge = 1.5 / float(np.abs(np.concatenate([dq[0], du6[0, 3:]])).max())  # rotations of 1.5 rad
    assert drawn.error(huge * dq, huge * du6) > DEFORMATION_FRACTION * extent  # the error being bounded
    g = keep_contact(drawn, dq, du6, huge, extent)
    assert 0 < g < huge
    assert drawn.error(g * dq, g * du6) <= DEFORMATION_FRACTION * extent
    assert keep_contact(drawn, dq, du6, g, extent) == g  # a gain that keeps contact is kept


def replay_poses(rec: dict) -> list[tuple[float, dict[str, tuple[np.ndarray, np.ndarray]]]]:
    """The poses (position, rotation) of every scene node after each instant of an exported
    recording, in time order (a node's pose composes none of its parents': see drawn_in_export)."""
    poses: dict[str, list] = {}
    out = []
    messages = sorted(rec["messages"], key=lambda tm: tm[0])  # a stable sort: the order within an instant
    for n, (t, m) in enumerate(messages):
        name = m.get("name")
        if m["type"] == "SetPositionMessage":
            poses.setdefault(name, [np.zeros(3), np.eye(3)])[0] = np.asarray(m["position"], float)
        elif m["type"] == "SetOrientationMessage":
            poses.setdefault(name, [np.zeros(3), np.eye(3)])[1] = quaternion_matrix(m["wxyz"])
        if n + 1 == len(messages) or messages[n + 1][0] != t:
            out.append((t, {k: (v[0].copy(), v[1].copy()) for k, v in poses.items()}))
    return out


def drawn_in_export(poses: dict, model: dict) -> tuple[np.ndarray, np.ndarray]:
    """(contact points on their links, the object's points under them) of one instant of an export:
    a contact node's position is its place on its link frame (the link at rest is the identity)."""
    on_link, on_object = [], []
    po, Ro = poses.get("/world/object", (np.zeros(3), np.eye(3)))
    for c in model["contacts"]:
        name = next(n for n in poses if n.endswith(f"/contacts/{c['name']}"))
        local = poses[name][0]
        frame = name.rsplit("/contacts/", 1)[0]
        p, R = poses.get(frame, (np.zeros(3), np.eye(3))) if frame.startswith("/world/links/") else (np.zeros(3), np.eye(3))
        on_link.append(p + R @ local)
        on_object.append(po + Ro @ local)
    return np.array(on_link), np.array(on_object)


@pytest.mark.parametrize("pid", sorted(PAPER_Y))
def test_exported_animation_keeps_contact(pid, tmp_path):
    """The frames embedded in an HTML export with the transient (§7.2 and §7.4 at the paper's y): every
    instant keeps contact, and the file ends on its still picture."""
    from test_export_html import recording

    from grasp_explorer.frontend import export
    from grasp_explorer.frontend.scene import Scene
    from grasp_explorer.frontend.session import Session
    from grasp_explorer.main import use_exporter
    from grasp_explorer.presets import read_preset

    use_exporter()
    s = Session.from_preset(pid)
    y = [float(v) for v in s.to_engine("y", "paper", PAPER_Y[pid])]
    model = read_preset(pid)
    page = export.export_html(export.ExportRequest(model=model, preset=pid, y=y,
                                                   transient=export.TransientSpec())).html
    (tmp_path / f"{pid}.html").write_text(page, encoding="utf-8")
    instants = replay_poses(recording(page))
    extent = Scene.extent.fget(None)  # the scene's diagonal, display units
    assert len(instants) > 120
    moved = 0.0
    for t, poses in instants:
        on_link, on_object = drawn_in_export(poses, model)
        gap, change = contact_error(on_link, on_object)
        assert gap <= DEFORMATION_FRACTION * extent, f"{pid} at {t:.3f} s: a contact {gap / extent:.3f} off the object"
        assert change <= DEFORMATION_FRACTION * extent, f"{pid} at {t:.3f} s: contacts part by {change / extent:.3f}"
        moved = max(moved, float(np.abs(on_link - drawn_in_export(instants[0][1], model)[0]).max()) / extent)
    assert moved > 0.01, f"{pid}: nothing moves in the export ({moved:.4f})"
    last = instants[-1][1]
    for name, (p, R) in last.items():  # the still picture again: every moving node at rest
        if name == "/world/object" or (name.startswith("/world/links/") and name.count("/") == 3):
            np.testing.assert_allclose(p, 0.0, atol=1e-9 * extent, err_msg=name)
            np.testing.assert_allclose(R, np.eye(3), atol=1e-9, err_msg=name)


def test_a_follower_replays_keeping_contact():
    """A presenter plays Δq/Δu and the transient on §7.2 at the paper's y: the follower's replays (its
    own magnification, from the presenter's settings) keep contact in every frame and end static."""
    import viser

    from grasp_explorer.frontend.app import free_port
    from grasp_explorer.frontend.model_store import ModelStore
    from grasp_explorer.frontend.panels.teach import Classroom
    from grasp_explorer.frontend.presenter import PresenterRegistry
    from grasp_explorer.frontend.tab import Tab
    from support import FakeClient, wait_for

    pid = "bicchi_7_2_two_joint_hand"
    servers = [viser.ViserServer(host="127.0.0.1", port=free_port(), verbose=False) for _ in range(2)]
    classroom = Classroom(PresenterRegistry(), ModelStore())
    a, b = FakeClient(servers[0]), FakeClient(servers[1])
    b.client_id = 2
    teacher, student = Tab(a, classroom=classroom), Tab(b, classroom=classroom)
    try:
        teacher.teach.toggle_presenting()
        assert wait_for(lambda: student.teach.presenter_pick.value == "Presenter 1", 10)
        student.teach.follow()
        teacher.do(lambda: teacher.session.load_preset(pid), camera=True)
        teacher.set_y(teacher.session.to_engine("y", "paper", PAPER_Y[pid]))
        assert wait_for(lambda: student.session.preset == pid
                        and np.allclose(student.session.y, teacher.session.y), 10)
        Captured(teacher)  # the presenter's own frames are not drawn; it only publishes
        captured = Captured(student)
        static = static_nodes(student)
        teacher.animate.play()
        assert wait_for(lambda: captured.frame is not None, 10)
        check_animation(student, captured, "follower's Play Δq/Δu")
        assert_same_nodes(student, static, "follower after Play Δq/Δu")
        teacher.dynamics.play_transient()
        assert wait_for(lambda: captured.frame is not None, 10)
        check_animation(student, captured, "follower's transient")
        assert_same_nodes(student, static, "follower after the transient")
    finally:
        teacher.close()
        student.close()
        for server in servers:
            server.stop()


def test_a_typed_magnification_that_breaks_contact_is_said(tab):
    """A magnification typed by hand is played as typed; the Animate readout says when its drawn
    contacts leave the object by more than the automatic bound, and says nothing when they do not."""
    pid = "bicchi_7_2_two_joint_hand"
    tab.guarded(lambda: tab._preset_chosen(pid))()
    tab.guarded(lambda: tab.set_y(tab.session.to_engine("y", "paper", PAPER_Y[pid])))()
    animate = tab.animate
    auto = animate._auto_value
    assert "leave the object" not in animate.response_md.content
    animate.magnify.value = 4 * auto
    assert not animate.auto.value
    assert "leave the object" in animate.response_md.content, animate.response_md.content
    animate.magnify.value = 0.5 * auto
    assert "leave the object" not in animate.response_md.content
    animate.auto.value = True
    assert animate.magnify.value == pytest.approx(auto, rel=1e-3)


def test_drawn_contacts_are_the_scene_s_kinematics():
    """DrawnContacts' batched error equals its one-motion points (LinkKinematics.frames_many is
    frames row by row; the batched rotations are rotation_vector's), on a random system's motions."""
    from grasp_explorer.frontend.session import Session

    s = Session.from_preset("three_finger_power_grasp")
    geo = s.system.geometry
    drawn = DrawnContacts(s.model, geo)
    rng = np.random.default_rng(5)
    dq = rng.normal(scale=0.6, size=(7, s.dims["q"]))
    du6 = np.hstack([rng.normal(scale=5.0, size=(7, 3)), rng.normal(scale=0.6, size=(7, 3))])
    scale = float(np.abs(geo.contact_positions).max())
    R, p = drawn.kinematics.frames_many(dq)
    for n in range(7):
        R1, p1 = drawn.kinematics.frames(dq[n])
        np.testing.assert_allclose(R[n], R1, atol=1e-12)
        np.testing.assert_allclose(p[n], p1, atol=1e-12 * scale)
        one = drawn.error(dq[n:n + 1], du6[n:n + 1])
        on_links, on_object = drawn.points(dq[n], du6[n])
        gap = float(np.linalg.norm(on_links - on_object, axis=1).max())
        assert gap <= one * (1 + 1e-9)
    many = drawn.error(dq, du6)
    assert many == pytest.approx(max(drawn.error(dq[n:n + 1], du6[n:n + 1]) for n in range(7)), rel=1e-9)
