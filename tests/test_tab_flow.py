"""The slider-to-arrows flow of one tab, and the follower through its protocol.

* One slider change asks the engine once (the response, Bicchi eq. 26, 31) and builds the force
  frame once (t, t_p = −G_K^R w, the contact rows): the scene, the table, the Animate panel and a
  presenter's publishing share them; the Explore panel's arrows are read from the tab's view state,
  not from its widgets.
* :class:`~grasp_explorer.frontend.follower.Follower` and
  :class:`~grasp_explorer.frontend.follower.Publisher` work with any object satisfying their
  protocols (here a small fake, no Tab, no viser).
"""

from __future__ import annotations

import threading
from collections import Counter

import numpy as np
import pytest
import viser

from grasp_explorer.frontend.app import free_port
from grasp_explorer.frontend.follower import Follower, Publisher, arrows_payload, followed_view, view_key
from grasp_explorer.frontend.presenter import PresenterRegistry
from grasp_explorer.frontend.scene import CameraView
from grasp_explorer.frontend.session import Session
from grasp_explorer.frontend.tab import Tab
from grasp_explorer.frontend.view_state import Arrows, ForceFrame, ViewState
from grasp_explorer.presets import read_preset
from support import FakeClient, wait_for

PRESET = "bicchi_7_3_three_joint_limb"


@pytest.fixture(scope="module")
def tab():
    server = viser.ViserServer(host="127.0.0.1", port=free_port(), verbose=False)
    tab = Tab(FakeClient(server))
    tab.do(lambda: tab.session.load_preset(PRESET), camera=True)
    tab.teach.toggle_presenting()  # the publishing after the drawing is part of the flow
    yield tab
    tab.close()
    server.stop()


def counting(monkeypatch, obj, names, calls: Counter) -> None:
    """Count the calls of ``obj``'s methods ``names`` (instance attributes wrapping them)."""
    for name in names:
        method = getattr(obj, name)

        def wrapped(*args, _method=method, _name=name, **kwargs):
            calls[_name] += 1
            return _method(*args, **kwargs)
        monkeypatch.setattr(obj, name, wrapped)


def slider_change(tab, monkeypatch, value: float) -> Counter:
    calls: Counter = Counter()
    counting(monkeypatch, tab.session, ("response", "force_frame", "load_share", "contact_rows"), calls)
    counting(monkeypatch, tab.explore, ("arrows", "show_table"), calls)
    counting(monkeypatch, tab.animate, ("show_response",), calls)
    counting(monkeypatch, tab.teach.publisher, ("changed",), calls)
    tab.guarded(lambda: tab.explore.set_slider("y", 0, value))()
    assert tab.error_md.visible is False
    monkeypatch.undo()
    return calls


def test_a_slider_change_asks_the_engine_once_and_builds_one_frame(tab, monkeypatch):
    before = tab.session.response().t
    calls = slider_change(tab, monkeypatch, 0.3)
    assert tab.session.y[0] == 0.3 and not np.allclose(tab.session.response().t, before)
    assert calls["response"] == 1  # the engine's command (eq. 26, 31), once
    assert calls["force_frame"] == 1 and calls["load_share"] == 1  # t_p = −G_K^R w, once (eq. 31)
    assert calls["show_table"] == 1 and calls["show_response"] == 1 and calls["changed"] == 1
    assert calls["arrows"] == 0  # the arrows come from the view state, not from the Explore panel's widgets
    published = tab.teach.publisher.published
    assert published["state"]["y"][0] == 0.3 and published["arrows"] == arrows_payload(tab.view_state)


def test_a_slider_change_computes_the_contact_rows_once(tab, monkeypatch):
    frames = []
    draw = tab.scene.draw_forces

    def recording(frame, *args, **kwargs):
        frames.append(frame)
        return draw(frame, *args, **kwargs)
    with monkeypatch.context() as m:
        m.setattr(tab.scene, "draw_forces", recording)
        calls = slider_change(tab, m, -0.2)
    assert calls["contact_rows"] == 1 and calls["force_frame"] == 1
    assert len(frames) == 1 and isinstance(frames[0], ForceFrame)


def test_the_table_shows_the_frame_the_scene_drew(tab, monkeypatch):
    shown = []
    table = tab.explore.show_table
    monkeypatch.setattr(tab.explore, "show_table", lambda rows, t=None: (shown.append((rows, t)), table(rows, t)))
    tab.guarded(lambda: tab.explore.set_slider("y", 1, 0.1))()
    (rows, t), = shown
    expected = tab.session.contact_rows(tab.session.response().t)
    assert np.allclose(t, tab.session.response().t)
    assert [(r.name, r.normal_force, r.inside) for r in rows] == [(r.name, r.normal_force, r.inside) for r in expected]


def test_the_arrows_choice_is_written_into_the_view_state(tab):
    tab.explore.show["E"].value = True
    tab.explore.basis_pick.value = "E1"
    assert tab.view_state.arrows.shown == frozenset({"t", "E"}) and tab.view_state.arrows.basis == "E1"
    tab.explore.show["E"].value = False
    tab.explore.basis_pick.value = "all"
    assert tab.view_state.arrows == Arrows(frozenset({"t"}), "all", 1.0)
    tab.view.boxes["links"].value = True
    assert tab.view_state.labels["links"] and tab.teach.publisher.published["arrows"]["labels"]["links"]
    tab.view.boxes["links"].value = False


# ------------------------------------------------------------- a non-Tab follower
class FakeAnimator:
    def __init__(self) -> None:
        self.calls: list[str] = []
        self.thread = None

    def stop(self) -> None:
        self.calls.append("stop")

    def pause(self) -> None:
        self.calls.append("pause")

    def resume(self) -> None:
        self.calls.append("resume")


class FakeScene:
    def __init__(self) -> None:
        self.views: list[CameraView] = []

    def set_camera(self, view: CameraView, reset: bool = False) -> None:
        self.views.append(view)


class FakeCamera:
    position, look_at, up_direction = (1.0, 2.0, 3.0), (0.0, 0.0, 0.0), (0.0, 0.0, 1.0)


class FakeClientHandle:
    camera = FakeCamera()


class Followed:
    """Satisfies FollowedTab (and PresentedTab) with a Session and records what it is asked."""

    def __init__(self, preset: str = "bicchi_7_2_two_joint_hand") -> None:
        self.session = Session.from_preset(preset)
        self.lock = threading.RLock()
        self.view_state = ViewState()
        self.closed = False
        self.animator = FakeAnimator()
        self.scene = FakeScene()
        self.client = FakeClientHandle()
        self.asked: list[tuple] = []

    def show_error(self, text, edit=True, sticky=False) -> None:
        self.asked.append(("error", text))

    def load_new_model(self, action) -> None:
        action()
        self.asked.append(("model", self.session.preset))

    def show_state(self, wrench: bool = False) -> None:
        self.asked.append(("state", wrench))

    def show_view(self, view: ViewState) -> None:
        self.view_state = view
        self.asked.append(("view", view_key(view)))

    def replay(self, what: str, settings: dict) -> None:
        self.asked.append(("replay", what, settings.get("speed")))

    def show_sample(self, time: float) -> None:
        self.asked.append(("sample", time))


def test_the_follower_applies_each_kind_to_an_object_that_is_no_tab():
    tab = Followed()
    f = Follower(tab)
    f.receive("model", {"preset": PRESET, "model": read_preset(PRESET)})
    assert tab.asked == [("model", PRESET)] and tab.session.preset == PRESET
    y = [0.25, -0.5]
    state = {"y": y, "z": [0.0] * tab.session.dims["p"], "w": [0.0, -1.0, 0.0, 0.0, 0.0, 0.0]}
    f.receive("state", state)
    f.receive("state", dict(state))  # a copy of an unchanged state: nothing to show again
    f.receive("state", {"y": [1.0], "z": [], "w": None})  # another model's state: ignored
    assert tab.asked[1:] == [("state", True)] and list(tab.session.y) == y and tab.session.wrench[1] == -1.0
    shown = ViewState(Arrows(frozenset({"t", "E"}), "E2", 2.0), compare_t=np.ones(tab.session.dims["t"]),
                      coordinates="paper")
    shown.labels["links"] = True
    payload = arrows_payload(shown)
    f.receive("arrows", payload)
    f.receive("arrows", dict(payload))  # unchanged: not shown again (a transient's sample stays)
    assert tab.asked[2:] == [("view", view_key(shown))] and tab.view_state.labels["links"]
    odd = followed_view({**payload, "basis": "E9", "compare": [1.0], "coordinates": "other"}, tab.view_state,
                        tab.session.dims)
    assert odd.arrows.basis == "E2" and odd.compare_t is None and odd.coordinates == "paper"
    f.receive("camera", {"position": [1, 2, 3], "target": [0, 0, 0], "up": [0, 0, 1]})
    assert tab.scene.views == [CameraView((1, 2, 3), (0, 0, 0), (0, 0, 1))]
    f.receive("animation", {"what": "pause", "paused": True})
    f.receive("animation", {"what": "play", "speed": 2.0})
    f.receive("sample", {"time": 0.5})
    assert tab.animator.calls == ["stop", "pause", "stop"]  # (a new model stops the animation too)
    assert tab.asked[3:] == [("replay", "play", 2.0), ("sample", 0.5)]
    f.receive("nonsense", {})
    assert tab.asked[-1][0] == "error" and "nonsense not applied" in tab.asked[-1][1]
    tab.closed = True
    f.receive("sample", {"time": 0.1})  # a closed tab applies nothing
    assert tab.asked[-1][0] == "error"


def test_a_publisher_on_a_non_tab_reaches_a_follower_on_another():
    registry = PresenterRegistry(intervals={kind: 0.0 for kind in ("model", "state", "arrows", "camera", "sample",
                                                                    "animation")})
    presenter, follower_tab = Followed(PRESET), Followed()

    class Listener:
        follower = Follower(follower_tab)

        def receive(self, kind, payload):
            self.follower.receive(kind, payload)

        def released(self, message): ...

        def presenters_changed(self): ...

    publisher = Publisher(registry, 1, presenter)
    try:
        publisher.start("teacher", "", Listener())
        presenter.session.y = np.array([0.1, 0.2])
        presenter.view_state.arrows = Arrows(frozenset({"t_p"}), "all", 1.5)
        registry.follow(2, 1, Listener())
        publisher.changed()
        assert wait_for(lambda: follower_tab.view_state.arrows == presenter.view_state.arrows, 10)
        assert wait_for(lambda: list(follower_tab.session.y) == [0.1, 0.2], 10)
        assert follower_tab.session.preset == PRESET
        assert follower_tab.scene.views and follower_tab.scene.views[-1].position == FakeCamera.position
    finally:
        publisher.stop()
        registry.close()


def test_the_playing_indicator_names_every_kind_of_animation_while_it_plays_and_goes_after(tab):
    """Animate's swing, a Dynamics motion and the transient, each looped: the panel's line, its Stop
    button (which ends it) and the title say what plays, paused or not; nothing once it has ended."""
    from grasp_explorer.frontend.text import md_text
    from support import wait_for

    ind = tab.playing
    assert ind.shown is None and not ind.md.visible and not ind.stop_button.visible
    motion = tab.session.dynamics().basis_motions()[0]
    kinds = [("Δq/Δu swing", tab.animate.playback, tab.animate.play),
             (f"motion {motion.label} ({motion.kind})", tab.dynamics.playback, lambda: tab.dynamics.play_motion(motion)),
             ("transient (step response)", tab.dynamics.playback, tab.dynamics.play_transient)]
    for label, playback, play in kinds:
        playback.loop.value = True
        play()
        assert ind.shown == f"▶ Playing: {label} (looping)"
        assert ind.md.visible and ind.stop_button.visible and md_text(label) in ind.md.content  # (escaped)
        playback.toggle_pause()
        assert ind.shown == f"⏸ Paused: {label} (paused, looping)"
        playback.toggle_pause()
        assert ind.shown == f"▶ Playing: {label} (looping)"
        ind.stop()  # the indicator's own Stop
        assert wait_for(lambda: not tab.animator.busy and ind.shown is None, 10), f"{label}: {ind.shown!r}"
        assert not ind.md.visible and not ind.stop_button.visible
        playback.loop.value = False
    # One played to its end (no loop, fast): the indicator goes by itself.
    tab.animate.playback.speed.value = 4.0
    tab.animate.play()
    assert ind.shown == "▶ Playing: Δq/Δu swing (×4 speed)"
    assert wait_for(lambda: not tab.animator.busy and ind.shown is None, 10)
    tab.animate.playback.speed.value = 1.0


def test_a_follower_that_has_let_go_applies_nothing_until_it_follows_again():
    """A change still on its way when the tab detaches (the registry's delivery thread had picked it up)
    is not applied; after attach() the presenter's changes apply again."""
    tab = Followed()
    f = Follower(tab)
    assert f.let_go() is False  # nothing of the presenter's was playing
    state = {"y": [0.5, 0.5], "z": [0.0] * tab.session.dims["p"], "w": None}
    f.receive("state", state)
    f.receive("animation", {"what": "play", "speed": 1.0})
    assert tab.asked == [] and tab.animator.calls == []
    f.attach()
    f.receive("state", state)
    assert tab.asked == [("state", False)] and list(tab.session.y) == [0.5, 0.5]


def test_the_page_scripts_are_filled_in():
    """The page's scripts with their arguments (a stray % in their CSS once broke presentation mode)."""
    import json

    from grasp_explorer.frontend.page_layout import FIT_JS, MARGIN_PX, PRESENT_FONT_PX, presentation_js

    on, off = presentation_js(True, ("Build", "Sweep")), presentation_js(False, ("Build",))
    assert on.rstrip().endswith(f'(true, ["Build", "Sweep"], {PRESENT_FONT_PX}, {MARGIN_PX});')
    assert off.rstrip().endswith(f'(false, ["Build"], {PRESENT_FONT_PX}, {MARGIN_PX});')
    assert "width:100% !important" in on and "%s" not in on
    fit = FIT_JS % json.dumps(MARGIN_PX)
    assert fit.rstrip().endswith(f"({MARGIN_PX});") and "%s" not in fit
