"""Follow the presenter in a real browser: with two and then five tabs, followers track the presenter's
slider and preset within a second (and its camera and animations); a detached tab and a tab that
never followed are unaffected; a wrong token cannot present; a closed presenter releases its
followers (screenshots 61_presenter_*.png in tests/artifacts/); label groups, the paper's basis, the
green comparison and the transient's Time scrub reach a follower too (63_presenter_*.png)."""

from __future__ import annotations

import threading
import time

import numpy as np

from grasp_explorer.frontend.app import ExplorerSettings
from grasp_explorer.main import MAX_WS_FRAME
from grasp_explorer.presets import DEFAULT_MODEL
from support import wait_ms, wait_s
from support import choose, dims_text, drawn, open_tab, opened_tab, row_input, row_of, same_drawing, shot, wait_for

TOKEN = "teach-me-1234"
HAND = "bicchi_7_2_two_joint_hand"
GRIPPER = "bicchi_7_1_simple_gripper"
#: The issue's deadline: followers show the presenter's change within a second.
# A follower sees the presenter's change within a second on a quiet machine (0.1-0.5 s measured; the
# figure a teacher cares about, printed by every check); the bound scales with the wait factor like every
# other wait, so a busy machine makes the test slower, not red.
DEADLINE = wait_s(1.0)


#: The module's server (conftest's ``app_server``): a presenter token.
APP_SERVER = dict(explorer_settings=ExplorerSettings(max_frame_bytes=MAX_WS_FRAME, presenter_token=TOKEN))


#: The pages' size while the test times them (small: less software WebGL to draw on a busy machine);
#: screenshots are taken at 1920×1080 (:func:`projector_shot`).
SMALL = (720, 480)


def projector_shot(page, name: str) -> None:
    page.set_viewport_size({"width": 1920, "height": 1080})
    shot(page, name)


def open_page(browser, app, srv, size=SMALL):
    """A new tab, connected: (page, its server-side Tab)."""
    return opened_tab(app, lambda: open_tab(browser, srv.url, size))


def present(page, name: str, token: str) -> None:
    page.get_by_role("tab", name="Teach").click()
    for label, value in (("Presenter name", name), ("Presenter token", token)):
        box = row_of(page, label).locator("input").first
        box.fill(value)
        box.press("Enter")
    page.get_by_role("button", name="Start presenting").click()


def follow(page, tab, presenter_name: str) -> None:
    page.get_by_role("tab", name="Teach").click()
    assert wait_for(lambda: presenter_name in tab.teach.presenter_pick.options, 10)
    choose(page, "Presenter", presenter_name)
    page.get_by_role("button", name="Follow presenter").click()
    page.get_by_text(f"Following {presenter_name}").first.wait_for(timeout=wait_ms(10_000))
    page.get_by_role("tab", name="Explore").click()


class Stamp:
    """The wall-clock time at which ``predicate`` (about the server's state) first held, polled every 2 ms
    in a thread from now on."""

    def __init__(self, predicate) -> None:
        self.at = None

        def run() -> None:
            deadline = time.time() + wait_s(20)
            while time.time() < deadline:
                if predicate():
                    self.at = time.time()
                    return
                time.sleep(0.002)
        self.thread = threading.Thread(target=run, daemon=True)
        self.thread.start()

    def time(self) -> float:
        self.thread.join(wait_s(25))
        assert self.at is not None, "the presenter's change never reached its session"
        return self.at


# In a follower's page: the wall-clock time (Date.now()) at which the panel first shows ``needle``
# (with ``value``: the number field of the row labelled ``needle`` shows ``value``), polled every 10 ms.
_WATCH = """([needle, value]) => {
  window.__seenAt = null;
  const xpath = "//*[contains(text(), " + JSON.stringify(needle) + ")]";
  const check = () => {
    const r = document.evaluate(xpath, document, null, XPathResult.ORDERED_NODE_SNAPSHOT_TYPE, null);
    for (let i = 0; i < r.snapshotLength; i++) {
      if (value === null) return true;
      const row = r.snapshotItem(i).closest(".mantine-Flex-root");
      const input = row && row.querySelector("input.mantine-NumberInput-input");
      if (input && input.value === value) return true;
    }
    return false;
  };
  const id = setInterval(() => { if (check()) { window.__seenAt = Date.now(); clearInterval(id); } }, 10);
}"""


def watch(pages, needle: str, value=None) -> None:
    for page in pages:
        page.evaluate(_WATCH, [needle, value])


def seen_at(page) -> float:
    """When (wall clock, s) ``page`` showed what it watched."""
    assert wait_for(lambda: page.evaluate("window.__seenAt") is not None, 20), "a page never showed the change"
    return page.evaluate("window.__seenAt") / 1000.0


def tracked(teacher, followers, needle: str, value, act, holds) -> tuple[float, float]:
    """Do ``act()`` on the presenter's side (``teacher``: (page, Tab); ``followers``: a list of them).
    Returns (server lag, screen lag): from the moment the presenter's session has the change to the
    moment the last follower's session has it (``holds(tab)``), and to the moment the last
    follower's page shows it (``needle``, ``value``: see _WATCH)."""
    watch([page for page, _ in followers], needle, value)
    stamps = [Stamp(lambda tab=tab: holds(tab)) for tab in [teacher[1]] + [tab for _, tab in followers]]
    act()
    sessions = [stamp.time() for stamp in stamps]
    screens = [seen_at(page) for page, _ in followers]
    return max(sessions[1:]) - sessions[0], max(screens) - sessions[0]


def slider_to(page, label: str, value: float):
    def act() -> None:
        page.get_by_role("tab", name="Explore").click()
        box = row_input(page, label)
        box.fill(str(value))
        box.press("Enter")
    return act


def within_a_second(what: str, lags: tuple[float, float]) -> None:
    server, screen = lags
    print(f"{what}: after the presenter's session has it, the followers' sessions {server:.3f} s, their pages {screen:.3f} s")
    assert server < DEADLINE, f"{what}: the followers' sessions had it {server:.2f} s after the presenter's"
    assert screen < DEADLINE, f"{what}: the followers' pages showed it {screen:.2f} s after the presenter's session had it"


def test_followers_track_the_presenter_two_then_five_tabs(browser, app_server):
    app, srv = app_server
    teacher, t_tab = open_page(browser, app, srv)
    student, s_tab = open_page(browser, app, srv)
    # A wrong token cannot present.
    present(student, "Student", "guess-guess-guess")
    student.get_by_text("wrong presenter token").first.wait_for(timeout=wait_ms(10_000))
    assert app.state.explorer.classroom.presenters.presenters() == []
    projector_shot(student, "61_presenter_wrong_token")
    student.set_viewport_size({"width": SMALL[0], "height": SMALL[1]})
    # The teacher presents with the right one.
    present(teacher, "Teacher", TOKEN)
    teacher.get_by_text("Presenting to 0 following tabs").first.wait_for(timeout=wait_ms(10_000))
    follow(student, s_tab, "Teacher")
    teacher.get_by_text("Presenting to 1 following tab:").first.wait_for(timeout=wait_ms(10_000))
    # Two tabs: the slider and the preset within a second.
    pair = [(student, s_tab)]
    within_a_second("slider, 2 tabs", tracked((teacher, t_tab), pair, "y1 (", "0.4", slider_to(teacher, "y1 (", 0.4),
                                              lambda tab: tab.session.y[0] == 0.4))
    within_a_second("preset, 2 tabs", tracked((teacher, t_tab), pair, dims_text(HAND), None,
                                              lambda: choose(teacher, "Preset", HAND),
                                              lambda tab: tab.session.preset == HAND))
    # The camera follows (a view button on the presenter's side).
    teacher.get_by_role("button", name="Top").click()
    target = np.asarray(t_tab.scene.named_view("top").position)
    assert wait_for(lambda: np.linalg.norm(np.asarray(s_tab.client.camera.position) - target) < 1e-3 * np.linalg.norm(target), 10)
    projector_shot(teacher, "61_presenter_teacher")
    projector_shot(student, "61_presenter_follower")

    # Five tabs: two more followers (one of which detaches) and one that never follows.
    for page in (teacher, student):
        page.set_viewport_size({"width": SMALL[0], "height": SMALL[1]})
    second, f2 = open_page(browser, app, srv)
    leaver, d_tab = open_page(browser, app, srv)
    bystander, n_tab = open_page(browser, app, srv)
    follow(second, f2, "Teacher")
    follow(leaver, d_tab, "Teacher")
    assert wait_for(lambda: f2.session.preset == HAND and d_tab.session.preset == HAND, 10)
    leaver.get_by_role("tab", name="Teach").click()
    leaver.get_by_role("button", name="Detach").click()
    leaver.get_by_text("Not following anyone (detached").first.wait_for(timeout=wait_ms(10_000))
    d_state = (d_tab.session.preset, d_tab.session.y.copy())
    n_state = (n_tab.session.preset, n_tab.session.y.copy(), n_tab.session.model)
    assert n_state[0] == DEFAULT_MODEL
    followers = [(student, s_tab), (second, f2)]
    within_a_second("slider, 5 tabs", tracked((teacher, t_tab), followers, "y2 (", "-0.3",
                                              slider_to(teacher, "y2 (", -0.3),
                                              lambda tab: tab.session.y.size > 1 and tab.session.y[1] == -0.3))
    within_a_second("preset, 5 tabs", tracked((teacher, t_tab), followers, dims_text(GRIPPER), None,
                                              lambda: choose(teacher, "Preset", GRIPPER),
                                              lambda tab: tab.session.preset == GRIPPER))
    # An animation: followers play it too.
    teacher.get_by_role("tab", name="Animate").click()
    teacher.get_by_role("button", name="Play Δq/Δu").click()
    assert wait_for(lambda: s_tab.animator.frames_drawn > 0 and f2.animator.frames_drawn > 0, 10)
    time.sleep(0.5)  # what would have reached the others has by now
    assert (d_tab.session.preset, list(d_tab.session.y)) == (d_state[0], list(d_state[1]))
    assert (n_tab.session.preset, list(n_tab.session.y), n_tab.session.model) == (n_state[0], list(n_state[1]), n_state[2])
    assert d_tab.animator.frames_drawn == 0 and n_tab.animator.frames_drawn == 0
    assert bystander.get_by_text(dims_text(DEFAULT_MODEL)).count() > 0
    projector_shot(second, "61_presenter_five_tabs_follower")
    # The presenter's tab closes: its followers are released with a message.
    teacher.close()
    student.get_by_text("the presenter's tab has closed").first.wait_for(timeout=wait_ms(10_000))
    assert app.state.explorer.classroom.presenters.following(s_tab.client.client_id) is None
    projector_shot(student, "61_presenter_released")
    for page in (student, second, leaver, bystander):
        page.close()


def test_a_follower_gets_the_labels_the_paper_s_basis_the_comparison_and_the_transient_scrub(browser, app_server):
    """What a teacher does beyond the sliders reaches a follower's page: a label group turned on, the
    sliders switched to the paper's basis, Optimise's green comparison over ker G, and the transient's
    Time slider scrubbed after it played (screenshots 63_presenter_* at 1920×1080)."""
    app, srv = app_server
    teacher, t_tab = open_page(browser, app, srv, (1920, 1080))
    student, s_tab = open_page(browser, app, srv, (1920, 1080))
    present(teacher, "Lecturer", TOKEN)
    teacher.get_by_text("Presenting to 0 following tabs").first.wait_for(timeout=wait_ms(10_000))
    follow(student, s_tab, "Lecturer")
    choose(teacher, "Preset", HAND)
    assert wait_for(lambda: s_tab.session.preset == HAND, 10)
    slider_to(teacher, "y1 (", 0.5)()
    assert wait_for(lambda: s_tab.session.y.size and s_tab.session.y[0] == 0.5, 10)
    # A label group and the paper's basis.
    teacher.get_by_text("Labels", exact=True).first.click()
    teacher.get_by_label("Label moving links").check()
    choose(teacher, "Basis", "paper")
    assert wait_for(lambda: s_tab.view_state.labels["links"] and s_tab.view_state.coordinates == "paper", 10)
    student.get_by_text("Labels", exact=True).first.click()
    assert wait_for(lambda: student.get_by_label("Label moving links").is_checked(), 10)
    assert wait_for(lambda: student.get_by_label("Basis", exact=True).first.input_value() == "paper", 10)
    student.get_by_text("y in the paper's basis").first.wait_for(timeout=wait_ms(10_000))
    assert np.allclose(s_tab.session.y, t_tab.session.y) and np.allclose(s_tab.session.response().t,
                                                                         t_tab.session.response().t)
    # Optimise with the comparison: the follower draws the green arrows too.
    teacher.get_by_role("tab", name="Optimise").click()
    teacher.get_by_label("Compare with the optimum over ker G (A)").check()
    teacher.get_by_role("button", name="Optimise y").click()
    assert wait_for(lambda: t_tab.view_state.compare_t is not None and s_tab.view_state.compare_t is not None
                    and np.allclose(s_tab.view_state.compare_t, t_tab.view_state.compare_t), 10)
    projector_shot(student, "63_presenter_follower_paper_basis_labels")
    # The transient, then a scrub of its Time slider.
    teacher.get_by_role("tab", name="Dynamics").click()
    student.get_by_role("tab", name="Dynamics").click()
    teacher.get_by_role("button", name="Play transient").click()
    assert wait_for(lambda: s_tab.dynamics.run is not None and t_tab.dynamics.run is not None, 15)
    assert wait_for(lambda: not t_tab.dynamics.playing and not s_tab.dynamics.playing, 30)
    end = float(t_tab.dynamics.run.transient.time[-1])
    at = round(end / 10, 2)
    step = float(t_tab.dynamics.time_slider.step)
    box = row_input(teacher, "Time (s)")
    # The page has the end of the play (the last update of the Time slider) before the user types: a
    # value typed while that update is still on its way is overwritten by it (the clean-clone CI's failure).
    assert wait_for(lambda: abs(float(t_tab.dynamics.time_slider.value) - end) <= step
                    and abs(float(box.input_value() or "nan") - end) <= step, 10), \
        f"the presenter's page shows Time {box.input_value()!r}, its slider {t_tab.dynamics.time_slider.value!r}, end {end!r}"
    box.fill(str(at))
    box.press("Enter")
    # The presenter's slider takes the typed time (as the browser's number input gives it back, within
    # a step of the slider), and the follower shows that same instant.
    assert wait_for(lambda: abs(float(t_tab.dynamics.time_slider.value) - at) <= step, 10), \
        f"presenter: Time {t_tab.dynamics.time_slider.value!r}; asked {at!r} of {end!r}"
    assert wait_for(lambda: s_tab.dynamics.time_slider.value == t_tab.dynamics.time_slider.value
                    and s_tab.dynamics.at_sample, 10), (
        f"follower: Time {s_tab.dynamics.time_slider.value!r}, at_sample {s_tab.dynamics.at_sample}, playing "
        f"{s_tab.dynamics.playing}; presenter: Time {t_tab.dynamics.time_slider.value!r}; asked {at!r} of {end!r}")
    shown = float(t_tab.dynamics.time_slider.value)
    assert wait_for(lambda: abs(float(row_input(student, "Time (s)").input_value()) - shown) <= step, 10)
    for name, handle in t_tab.scene.contact_handles.items():  # the same instant of the same transient
        assert np.allclose(s_tab.scene.contact_handles[name].position, handle.position)
    shot(teacher, "63_presenter_teacher_scrubbed")
    shot(student, "63_presenter_follower_scrubbed")
    teacher.close()
    student.close()


def indicator_shown(page) -> bool:
    """The page shows "▶ Playing" somewhere (the panel's line or the notification over the scene)."""
    return any(item.is_visible() for item in page.get_by_text("▶ Playing").all())


def test_detach_during_the_presenter_s_looping_animation_stops_it_and_the_playing_indicator(browser, app_server):
    """The presenter loops Play Δq/Δu; both pages say "▶ Playing" (the follower: "the presenter's"); the
    follower detaches: its animation stops (no frame more), its scene is the state its panel shows (the
    table as before the animation), its indicator goes while the presenter's stays; the presenter's
    *■ Stop animation* ends it there too (screenshots 65_playing_*.png at 1920×1080)."""
    app, srv = app_server
    teacher, t_tab = open_page(browser, app, srv, (1920, 1080))
    student, s_tab = open_page(browser, app, srv, (1920, 1080))
    present(teacher, "Professor", TOKEN)
    teacher.get_by_text("Presenting to 0 following tabs").first.wait_for(timeout=wait_ms(10_000))
    follow(student, s_tab, "Professor")
    slider_to(teacher, "y1 (", 1.5)()
    assert wait_for(lambda: s_tab.session.y.size and s_tab.session.y[0] == 1.5, 10)
    table = student.get_by_role("table").first
    assert wait_for(lambda: "c1" in table.inner_text(), 10)
    before_table = table.inner_text()
    scale = float(s_tab.scene.extent)
    rest = drawn(s_tab)
    assert not indicator_shown(teacher) and not indicator_shown(student)
    teacher.get_by_role("tab", name="Animate").click()
    t_tab.animate.playback.loop.value = True
    assert wait_for(lambda: teacher.get_by_label("Loop").first.is_checked(), 10)
    teacher.get_by_role("button", name="Play Δq/Δu").click()
    assert wait_for(lambda: s_tab.animator.busy and s_tab.animator.frames_drawn > 3, 10)
    teacher.get_by_text("▶ Playing: Δq/Δu swing (looping)").first.wait_for(timeout=wait_ms(10_000))
    student.get_by_text("▶ Playing: the presenter's Δq/Δu swing (looping)").first.wait_for(timeout=wait_ms(10_000))
    note = student.locator(".mantine-Notification-root").filter(has_text="▶ Playing")
    assert note.count() == 1
    assert wait_for(lambda: (note.first.bounding_box() or {"x": -1})["x"] >= 0, 10)  # (it slides in)
    assert wait_for(lambda: not same_drawing(drawn(s_tab), rest, scale), 10)  # it moves
    shot(teacher, "65_playing_indicator_presenter", moving=True)
    shot(student, "65_playing_indicator_follower", moving=True)
    # The follower detaches.
    student.get_by_role("tab", name="Teach").click()
    student.get_by_role("button", name="Detach").click()
    student.get_by_text("the presenter's animation was stopped").first.wait_for(timeout=wait_ms(10_000))
    assert wait_for(lambda: not s_tab.animator.busy, 10)
    frames = s_tab.animator.frames_drawn
    assert same_drawing(drawn(s_tab), rest, scale), "the detached follower's scene is not its panel's state"
    assert wait_for(lambda: not indicator_shown(student), 10)
    student.get_by_role("tab", name="Explore").click()
    assert wait_for(lambda: table.inner_text() == before_table, 10), "the follower's table changed"
    assert t_tab.animator.busy and indicator_shown(teacher)  # the presenter's goes on
    time.sleep(0.5)  # frames that would still come to the follower have come by now
    assert s_tab.animator.frames_drawn == frames, "the detached follower still draws frames"
    assert same_drawing(drawn(s_tab), rest, scale)
    shot(student, "65_playing_detached_follower")
    # The presenter's indicator stops its animation.
    teacher.get_by_role("button", name="■ Stop animation").click()
    assert wait_for(lambda: not t_tab.animator.busy, 10)
    assert wait_for(lambda: not indicator_shown(teacher), 10)
    shot(teacher, "65_playing_stopped_presenter")
    teacher.close()
    student.close()
