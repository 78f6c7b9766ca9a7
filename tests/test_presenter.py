"""The presenter registry without a browser (grasp_explorer.frontend.presenter): who presents and
follows, the token, coalescing and throttling, release on close, bounds."""

from __future__ import annotations

import threading
import time
from contextlib import contextmanager

import numpy as np
import pytest

from grasp_explorer.frontend.presenter import INTERVALS, PresenterError, PresenterRegistry
from support import drawn, same_drawing
from support import wait_for as eventually


class Tab:
    """A listener that records what it gets."""

    def __init__(self, slow: float = 0.0) -> None:
        self.got: list[tuple[str, object]] = []
        self.releases: list[str] = []
        self.lists = 0
        self.slow = slow
        self.lock = threading.Lock()

    def receive(self, kind, payload):
        if self.slow:
            time.sleep(self.slow)
        with self.lock:
            self.got.append((kind, payload))

    def released(self, message):
        self.releases.append(message)

    def presenters_changed(self):
        self.lists += 1

    def of(self, kind):
        with self.lock:
            return [p for k, p in self.got if k == kind]


@pytest.fixture
def reg():
    r = PresenterRegistry()
    yield r
    r.close()


def test_followers_get_the_presenter_s_changes_and_others_nothing(reg):
    teacher, a, b, bystander = Tab(), Tab(), Tab(), Tab()
    reg.start(1, "Teacher", teacher)
    reg.publish(1, "model", {"preset": "p"})
    reg.follow(2, 1, a)
    assert eventually(lambda: a.of("model") == [{"preset": "p"}])  # the latest state at once
    reg.follow(3, 1, b)
    reg.publish(1, "state", {"y": [1.0]})
    assert eventually(lambda: a.of("state") == [{"y": [1.0]}] and b.of("state") == [{"y": [1.0]}])
    assert bystander.got == [] and teacher.got == []
    reg.detach(3)
    reg.publish(1, "state", {"y": [2.0]})
    assert eventually(lambda: a.of("state")[-1] == {"y": [2.0]})
    time.sleep(0.3)
    assert b.of("state") == [{"y": [1.0]}]
    assert [(p.name, p.followers) for p in reg.presenters()] == [("Teacher", 1)]
    # publishing from a tab that does not present does nothing
    reg.publish(2, "state", {"y": [9.0]})
    time.sleep(0.3)
    assert all(p != {"y": [9.0]} for p in a.of("state") + b.of("state"))


def test_a_dragged_slider_is_coalesced_and_its_last_value_arrives(reg):
    teacher, follower = Tab(), Tab()
    reg.start(1, "T", teacher)
    reg.follow(2, 1, follower)
    start = time.monotonic()
    k = 0
    while time.monotonic() - start < 1.0:  # a slider dragged at ~200 updates/s for a second
        reg.publish(1, "state", {"y": [k]})
        reg.publish(1, "camera", {"at": k})
        k += 1
        time.sleep(0.005)
    last = k - 1
    assert eventually(lambda: follower.of("state") and follower.of("state")[-1] == {"y": [last]})
    assert eventually(lambda: follower.of("camera")[-1] == {"at": last})
    states, cameras = follower.of("state"), follower.of("camera")
    # at most one per interval (plus the first, sent at once, and the trailing one)
    assert len(states) <= 1.0 / INTERVALS["state"] + 3, len(states)
    assert len(cameras) <= 1.0 / INTERVALS["camera"] + 3, len(cameras)
    assert k > 100


def test_an_animation_goes_at_once_after_the_state_it_plays(reg):
    teacher, follower = Tab(), Tab()
    reg.start(1, "T", teacher)
    reg.follow(2, 1, follower)
    reg.publish(1, "state", {"y": [0]})
    assert eventually(lambda: follower.of("state"))
    reg.publish(1, "state", {"y": [5]})  # within the interval: waits ...
    reg.publish(1, "animation", {"what": "play"})  # ... but the event flushes it first
    assert eventually(lambda: follower.of("animation"))
    kinds = [k for k, _ in follower.got]
    assert kinds.index("animation") > len(kinds) - 1 - kinds[::-1].index("state")
    assert follower.of("state")[-1] == {"y": [5]}


def test_a_slow_follower_skips_states_and_does_not_hold_up_the_others(reg):
    teacher, slow, quick = Tab(), Tab(slow=0.3), Tab()
    reg.start(1, "T", teacher)
    reg.follow(2, 1, slow)
    reg.follow(3, 1, quick)
    for k in range(20):
        reg.publish(1, "state", {"y": [k]})
        time.sleep(0.05)
    assert eventually(lambda: quick.of("state") and quick.of("state")[-1] == {"y": [19]})
    assert eventually(lambda: slow.of("state") and slow.of("state")[-1] == {"y": [19]})
    assert len(slow.of("state")) < len(quick.of("state"))


def test_the_presenter_token(reg):
    protected = PresenterRegistry(token="s3cret-token")
    try:
        with pytest.raises(PresenterError, match="needs the presenter token"):
            protected.start(1, "Student", Tab())
        with pytest.raises(PresenterError, match="wrong presenter token"):
            protected.start(1, "Student", Tab(), token="guess-guess")
        assert protected.presenters() == []
        protected.start(2, "Teacher", Tab(), token="s3cret-token")
        assert [p.name for p in protected.presenters()] == ["Teacher"]
    finally:
        protected.close()
    reg.start(1, "anyone", Tab())  # no token: open (loopback)
    assert reg.presenting(1)


def test_a_closed_presenter_releases_its_followers_with_a_message(reg):
    teacher, a, b = Tab(), Tab(), Tab()
    reg.watch(2, a)
    reg.start(1, "T", teacher)
    reg.follow(2, 1, a)
    reg.follow(3, 1, b)
    reg.forget(1)  # the presenter's tab closed
    assert eventually(lambda: a.releases and b.releases)
    assert "closed" in a.releases[0]
    assert reg.following(2) is None and reg.presenters() == []
    assert eventually(lambda: a.lists >= 2)  # told when the list changed (start, stop)
    with pytest.raises(PresenterError, match="no longer presenting"):
        reg.follow(2, 1, a)


def test_bounds_and_rules(reg):
    small = PresenterRegistry(max_presenters=1, max_followers=2)
    try:
        small.start(1, "T", Tab())
        with pytest.raises(PresenterError, match="present already"):
            small.start(2, "U", Tab())
        small.follow(2, 1, Tab())
        small.follow(3, 1, Tab())
        with pytest.raises(PresenterError, match="2 followers"):
            small.follow(4, 1, Tab())
        with pytest.raises(PresenterError, match="detach first"):
            small.start(2, "follower", Tab())
        with pytest.raises(PresenterError, match="cannot follow"):
            small.follow(1, 1, Tab())
    finally:
        small.close()
    reg.start(1, "  A   very long name " + "x" * 100, Tab())
    assert len(reg.presenters()[0].name) == 40 and reg.presenters()[0].name.startswith("A very long name")
    with pytest.raises(ValueError):
        reg.publish(1, "secrets", {})


def test_the_presenter_token_of_serve(monkeypatch):
    """--presenter-token (or $GRASP_EXPLORER_PRESENTER_TOKEN) reaches the explorer; beyond loopback a
    random one is made when none is given; on loopback presenting stays open."""
    from grasp_explorer.cli import _parser, serve_options

    def options(*argv):
        return serve_options(_parser().parse_args(["serve", *argv]))

    monkeypatch.delenv("GRASP_EXPLORER_PRESENTER_TOKEN", raising=False)
    assert options().with_token().presenter_token is None
    assert options("--presenter-token", "class-2026").explorer_settings().presenter_token == "class-2026"
    wide = options("--host", "0.0.0.0").with_token()
    assert wide.presenter_token and wide.presenter_token != wide.token
    assert wide.explorer_settings().presenter_token == wide.presenter_token
    monkeypatch.setenv("GRASP_EXPLORER_PRESENTER_TOKEN", "from-the-env")
    assert options("--host", "0.0.0.0").with_token().presenter_token == "from-the-env"
    with pytest.raises(ValueError, match="--presenter-token"):
        options("--presenter-token", "short")


@contextmanager
def teacher_and_student():
    """Two Tabs of one classroom (a presenter registry, a model store), each on a viser server no browser
    connects to (a scene each: the tabs' nodes have the same names); the student's client id is 2."""
    import viser

    from grasp_explorer.frontend.app import free_port
    from grasp_explorer.frontend.model_store import ModelStore
    from grasp_explorer.frontend.panels.teach import Classroom
    from grasp_explorer.frontend.tab import Tab
    from support import FakeClient

    servers = [viser.ViserServer(host="127.0.0.1", port=free_port(), verbose=False) for _ in range(2)]
    classroom = Classroom(PresenterRegistry(), ModelStore())
    a, b = FakeClient(servers[0]), FakeClient(servers[1])
    b.client_id = 2
    teacher, student = Tab(a, classroom=classroom), Tab(b, classroom=classroom)
    try:
        yield teacher, student, classroom
    finally:
        teacher.close()
        student.close()
        classroom.close()
        for server in servers:
            server.stop()


def test_two_tabs_in_one_process_follow_model_sliders_arrows_and_animations():
    """The Teach panels of two Tabs (each on a viser server no browser connects to) through one registry:
    the follower gets the presenter's preset, y, wrench and arrows, and plays its basis motion and
    transient; after Detach it gets nothing more."""
    with teacher_and_student() as (teacher, student, classroom):
        teacher.teach.toggle_presenting()
        assert classroom.presenters.presenting(1)
        assert eventually(lambda: student.teach.presenter_pick.value == "Presenter 1")
        student.teach.follow()
        teacher.do(lambda: teacher.session.load_preset("bicchi_7_3_three_joint_limb"), camera=True)
        teacher.set_y(np.array([0.25, -0.5]))
        teacher.session.wrench = np.array([0.0, -1.0, 0.0, 0.0, 0.0, 0.0])
        teacher.explore.show["E"].value = True  # an arrows choice (redraws, so the wrench goes too)
        assert eventually(lambda: student.session.preset == "bicchi_7_3_three_joint_limb"
                          and list(student.session.y) == [0.25, -0.5]
                          and student.session.wrench is not None and student.session.wrench[1] == -1.0
                          and student.explore.show["E"].value)
        # The label groups shown and the basis the sliders use go too (the physical state stays).
        teacher.view.boxes["links"].value = True
        teacher.explore.basis_in.value = "paper"
        assert eventually(lambda: student.view_state.labels["links"] and student.view.boxes["links"].value
                          and student.view_state.coordinates == "paper" and student.explore.basis("y") == "paper"
                          and student.explore.basis_in.value == "paper")
        assert list(student.session.y) == [0.25, -0.5]
        # Optimise with the comparison over ker G: the follower draws the same green arrows.
        teacher.optimize.compare.value = True
        teacher.optimize.solve()
        assert teacher.view_state.compare_t is not None
        assert eventually(lambda: student.view_state.compare_t is not None
                          and np.allclose(student.view_state.compare_t, teacher.view_state.compare_t)
                          and np.allclose(student.session.y, teacher.session.y))
        motion = teacher.session.dynamics().basis_motions()[0]
        teacher.dynamics.play_motion(motion)
        assert eventually(lambda: student.animator.frames_drawn > 0)
        teacher.animator.stop()
        assert eventually(lambda: not student.animator.busy and not teacher.animator.busy)
        before = student.animator.frames_drawn
        teacher.dynamics.play_transient()
        assert eventually(lambda: student.dynamics.run is not None and student.animator.frames_drawn > before)
        teacher.dynamics.playback.stop()
        assert eventually(lambda: not student.animator.busy and not teacher.dynamics.playing)
        # Scrubbing the transient's Time slider: the follower shows the same instant of its transient.
        times = teacher.dynamics.run.transient.time
        at = float(times[len(times) // 3])
        rest = {n: np.array(h.position) for n, h in student.scene.contact_handles.items()}
        teacher.dynamics.time_slider.value = at
        assert eventually(lambda: student.dynamics.time_slider.value == at and student.dynamics.at_sample)
        assert np.allclose(student.dynamics.run.transient.t, teacher.dynamics.run.transient.t)
        moved = {n: np.array(h.position) for n, h in student.scene.contact_handles.items()}
        assert moved.keys() == rest.keys() and any(not np.allclose(moved[n], rest[n]) for n in rest)
        for name, handle in teacher.scene.contact_handles.items():  # the same instant, drawn the same
            assert np.allclose(handle.position, moved[name])
        # A copy of an unchanged state or arrows choice (kinds are delivered apart) keeps that instant.
        s = student.session
        student.teach.receive("state", {"y": list(s.y), "z": list(s.z),
                                        "w": None if s.wrench is None else list(s.wrench)})
        assert student.dynamics.at_sample
        arrows = teacher.teach.publisher.published["arrows"]
        student.teach.receive("arrows", arrows)
        assert student.dynamics.at_sample and student.dynamics.time_slider.value == at
        student.teach.detach()
        kept = list(student.session.y)
        teacher.set_y(np.array([1.0, 1.0]))
        time.sleep(0.5)
        assert list(student.session.y) == kept != [1.0, 1.0]


def test_detach_and_release_stop_the_presenter_s_looping_animation_and_the_indicator_says_what_plays():
    """A follower that detaches while its presenter loops Δq/Δu stops that animation (no frame more), its
    scene goes back to the state its panel shows, its playing indicator goes; the presenter's goes on.
    Followed again, a presenter that stops presenting lets its follower go the same way."""
    with teacher_and_student() as (teacher, student, classroom):
        teacher.teach.toggle_presenting()
        assert eventually(lambda: student.teach.presenter_pick.value == "Presenter 1")
        student.teach.follow()
        teacher.set_y(np.array([1.0, -1.0, 0.5]))
        assert eventually(lambda: list(student.session.y) == [1.0, -1.0, 0.5])
        scale = float(student.scene.extent)
        rest = drawn(student)
        for round_ in ("detach", "release"):
            assert student.playing.shown is None and teacher.playing.shown is None
            teacher.animate.playback.loop.value = True
            teacher.animate.play()
            assert teacher.playing.shown == "▶ Playing: Δq/Δu swing (looping)"
            assert eventually(lambda: student.animator.busy and student.animator.frames_drawn > 2)
            # The follower's indicator is set by its animation thread: waited for, not read at once.
            assert eventually(lambda: student.playing.shown == "▶ Playing: the presenter's Δq/Δu swing (looping)")
            assert eventually(lambda: student.playing.md.visible and student.playing.stop_button.visible)
            assert eventually(lambda: not same_drawing(drawn(student), rest, scale))  # it moves
            if round_ == "detach":
                student.teach.detach()
                assert "the presenter's animation was stopped" in student.teach.follow_md.content
            else:
                teacher.teach.toggle_presenting()  # stops presenting: the follower is released
                assert eventually(lambda: classroom.presenters.following(2) is None)
            assert eventually(lambda: not student.animator.busy and student.playing.shown is None)
            frames = student.animator.frames_drawn
            assert same_drawing(drawn(student), rest, scale), "the follower's scene is not its panel's state"
            assert not student.playing.md.visible and not student.playing.stop_button.visible
            if round_ == "detach":
                assert teacher.animator.busy and teacher.playing.shown is not None  # the presenter goes on
            time.sleep(0.3)  # (frames that would still come have come by now)
            assert student.animator.frames_drawn == frames
            teacher.animator.stop()
            assert eventually(lambda: not teacher.animator.busy and teacher.playing.shown is None)
            if round_ == "detach":  # follow again for the second round
                student.teach.follow()
                assert eventually(lambda: classroom.presenters.following(2) == 1)
