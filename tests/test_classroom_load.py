"""A classroom on one server: thirty sessions editing and animating at once, REST clients alongside.

Issue 7.  One :class:`~conftest.LiveServer` serving ``build_app()`` (explorer and
API on one loopback port).  Thirty sessions are open together: a few real
Chromium pages (driven as in ``test_gui.py``) and scripted websocket clients
(:mod:`support.viser_wire`, which speak the browser's wire protocol through the same
relay).  Every session moves its own y1 slider to a value no other session uses,
some change the preset, and most of them animate (Play Δq/Δu on the Animate tab,
Play transient on the Dynamics tab) while threads post models to
``/api/decompose``.  Checked:

* no cross-talk: every server-side session ends at its own client's y, and no
  scripted client ever receives another session's panel content (its Δq line,
  which depends on y only, its preset's dims line, its slider value) or a scene
  node of another session;
* every REST reply is 200 with the dims the engine computes in this process;
* no stall: while the others animate, a quiet session's slider change reaches
  the server-side session and comes back as a new contact table quickly
  (bounds at :data:`ROUND_TRIP_MAX_S` and :data:`ROUND_TRIP_MEDIAN_S`, justified there);
* bounded memory: closing every client empties ``explorer.tabs``, no ``Tab``
  nor viser ``ClientHandle`` survives a ``gc.collect()`` (weak references and a
  scan of the collector's objects), and opening and closing
  :data:`CHURN_SESSIONS` more sessions grows the process RSS by less than
  :data:`RSS_GROWTH_MAX_KIB`;
* faults: a client that stops reading mid-animation, then drops its TCP
  connection without a close frame, leaves another session undisturbed, and
  its Tab is freed.

Everything runs on loopback, with bounded counts and deadlines.  The server,
the scripted clients and the test share one process (and its GIL), Chromium
runs beside it: the figures printed (``-s``) are of that whole load.  About
55–60 s on the 2-core development machine, a third of it Chromium starting its pages.
"""

from __future__ import annotations

import functools
import gc
import os
import statistics
import threading
import time
import weakref
from concurrent.futures import ThreadPoolExecutor

import httpx
import numpy as np
import pytest

from grasp_explorer.engine import decompose, load_model
from grasp_explorer.presets import DEFAULT_MODEL, preset_path
from support import wait_connected, wait_for, wait_ms, wait_s
from support.viser_wire import WireClient, WireError, camera_message, close_all, rss_kib, shown_text

pytestmark = pytest.mark.slow  # thirty sessions, hundreds opened and closed

#: Sessions open at once: real Chromium pages + scripted clients.  Three pages: with software WebGL
#: each page costs seconds of CPU to start, more with every page already open (on the 2-core
#: development machine: ≈ 2 s for the first, 5–9 s for each further one), so a fourth page would
#: add ≈ 7 s to the file and a sixth ≈ 25 s.  $GRASP_CLASSROOM_PAGES sets another number.
SESSIONS = 30
PAGES = int(os.environ.get("GRASP_CLASSROOM_PAGES", "3"))
#: Every third scripted session switches to this preset (the others keep the default).
OTHER_PRESET = "bicchi_7_1_simple_gripper"
#: Scripted sessions that never animate: they measure the round trip while the others do.
QUIET = 2
#: Threads posting to /api/decompose for the whole of the edit/animate phase.
REST_THREADS = 3
REST_PRESETS = ("bicchi_7_1_simple_gripper", "kerr_roth_7_5", "two_arm_hug", "prattichizzo_1996_case_4")
#: Slider round trips each quiet session makes, idle and under load.
ROUND_TRIPS = 6
#: How long the animating sessions keep (re)starting their animations while the quiet ones measure.
ANIMATE_S = 5.0
#: Bounds on a quiet session's slider round trip (client sends → server-side ``session.y`` is the
#: value and the client holds the new contact table) while 20+ sessions animate.  Measured on the
#: 2-core development machine, with the server, its 30 sessions, the Chromium pages and the
#: scripted clients sharing the two cores: median ≈ 0.1–0.25 s, worst ≈ 0.4–0.7 s (idle: ≈ 20 ms).
#: A quiet session that had to wait for another session's animation would wait for at least one
#: whole animation (Play Δq/Δu lasts 48/30 = 1.6 s, a transient 3 s) — and, as the animating
#: sessions restart theirs continuously, for ever.  So the median must stay under 1 s (below one
#: Δq/Δu animation) and every round trip under 3 s (6x the worst seen, room for a CI machine a few
#: times slower, still below one transient).
ROUND_TRIP_MEDIAN_S = 1.0
ROUND_TRIP_MAX_S = 3.0
#: Closing every client must empty ``explorer.tabs`` within this (viser runs the disconnect
#: callbacks on its thread pool; measured: well under 1 s).
FREED_WITHIN_S = 5.0
#: Memory: sessions opened and closed (in waves) after a warm-up, and the RSS growth allowed.
CHURN_SESSIONS = 200
CHURN_WAVE = 25
WARMUP_SESSIONS = CHURN_WAVE
#: An open session holds ≈ 450 KiB of Python heap on the server side (tracemalloc, default preset
#: after a slider move) and ≈ 0.9 MiB of RSS (bench/bench_classroom.py: +28 MiB for 31 sessions), so
#: 200 leaked sessions would be ≥ 88 MiB.  Measured on the development machine: the churn grows RSS
#: by ≈ 2–4 MiB (allocator high-water marks and fragmentation; no Python container grows), and the
#: number of gc-tracked objects stays flat.  16 MiB is 4x that noise and fails if a fifth of every
#: session's heap leaked.
RSS_GROWTH_MAX_KIB = 16 * 1024


# ============================================================================= helpers
def _dims_line(pid: str) -> str:
    d = decompose(load_model(preset_path(pid))).dims
    return f"dims: t={d['t']} q={d['q']} h={d['h']} e={d['e']} p={d['p']}"


@functools.lru_cache(maxsize=None)
def _dq_head(pid: str, y1: float) -> str:
    """The start of the Animate tab's "Δq (set-point) = (…)" line for this preset and y1, up to the first
    component's delimiter (as the Tab formats it), so that no session's line starts with another's."""
    from grasp_explorer.frontend.session import Session

    s = Session.from_preset(pid)
    y = np.zeros(s.dims["e"])
    y[0] = y1
    s.y = y
    dq = s.response().dq
    return f"Δq (set-point) = ({dq[0]:.3g}" + ("," if dq.size > 1 else ")")


def _anim_alive(tab) -> bool:
    return tab.animator.busy


def _connect_many(url: str, n: int, prefix: str) -> list[WireClient]:
    with ThreadPoolExecutor(max_workers=min(n, 16)) as pool:
        return list(pool.map(lambda i: WireClient.connect(url, name=f"{prefix}{i}"), range(n)))


class RestLoad:
    """Threads posting models to /api/decompose until stopped; every reply is checked."""

    def __init__(self, url: str, threads: int = REST_THREADS) -> None:
        import json

        self.url = url
        self.bodies = {pid: json.dumps({"model": json.loads(preset_path(pid).read_text())}).encode()
                       for pid in REST_PRESETS}
        self.dims = {pid: decompose(load_model(preset_path(pid))).dims for pid in REST_PRESETS}
        self.stop = threading.Event()
        self.ok = 0
        self.failures: list[str] = []
        self.latencies: list[float] = []
        self._lock = threading.Lock()
        self.threads = [threading.Thread(target=self._run, args=(k,), daemon=True) for k in range(threads)]

    def _run(self, k: int) -> None:
        pids = REST_PRESETS[k % len(REST_PRESETS):] + REST_PRESETS[:k % len(REST_PRESETS)]
        with httpx.Client(base_url=self.url, headers={"content-type": "application/json"}, timeout=30) as c:
            i = 0
            while not self.stop.is_set():
                pid = pids[i % len(pids)]
                i += 1
                t0 = time.perf_counter()
                try:
                    r = c.post("/api/decompose", content=self.bodies[pid])
                    dt = time.perf_counter() - t0
                    bad = None if r.status_code == 200 else f"{pid}: HTTP {r.status_code} {r.text[:200]}"
                    if bad is None and r.json()["dims"] != self.dims[pid]:
                        bad = f"{pid}: dims {r.json()['dims']} != {self.dims[pid]}"
                except httpx.HTTPError as exc:
                    dt, bad = time.perf_counter() - t0, f"{pid}: {exc!r}"
                with self._lock:
                    self.latencies.append(dt)
                    if bad is None:
                        self.ok += 1
                    else:
                        self.failures.append(bad)
                time.sleep(0.005)

    def __enter__(self) -> "RestLoad":
        for t in self.threads:
            t.start()
        return self

    def __exit__(self, *exc) -> None:
        self.stop.set()
        for t in self.threads:
            t.join(timeout=30)


def _probe(j: int, r: int) -> float:
    """The y1 value of quiet session ``j``'s ``r``-th round trip: negative, so never another session's value."""
    return -round(0.5 + 0.25 * j + 0.001 * (r + 1), 6)


def _round_trip(c: WireClient, tab, value: float, timeout: float = 30.0) -> float:
    """Seconds from sending y1 = value until the server-side session has it and the client holds a new table."""
    old = c.markdown("| contact |")
    t0 = time.perf_counter()
    c.set_value("y1 (", value)
    c.wait_for_change("| contact |", old, timeout=timeout)
    if not wait_for(lambda: tab.session.y[0] == value, timeout):
        raise AssertionError(f"{c.name}: server-side y1 = {tab.session.y[0]}, sent {value}")
    return time.perf_counter() - t0


def _tabs(app) -> dict:
    return app.state.explorer.tabs


# ============================================================================= tests
def test_the_wire_client_speaks_viser_s_format():
    """The scripted client's codec against viser's own: what it sends, viser's ``Message.deserialize`` reads;
    a frame laid out as viser's ``_message_producer`` lays it out (viser's ``_append_aligned_buffers``, zstd,
    msgpack) decodes to the messages, arrays included."""
    import msgspec
    import zstandard
    from viser import _messages as M
    from viser.infra._infra import _append_aligned_buffers

    from support.viser_wire import decode_frame, encode_message

    click = M.GuiUpdateMessage("a-button", {"value": True})
    back = M.Message.deserialize(encode_message(click))
    assert type(back) is M.GuiUpdateMessage and back.uuid == "a-button" and back.updates == {"value": True}
    cam = M.Message.deserialize(encode_message(camera_message()))
    assert type(cam) is M.ViewerCameraMessage and cam.image_width == 1400

    points = np.arange(2 * 2 * 3, dtype=np.float32).reshape(2, 2, 3)
    colors = np.full((2, 2, 3), 7, dtype=np.uint8)
    sent = [M.GuiUpdateMessage("md", {"_markdown": "| contact |"}),
            M.LineSegmentsMessage("/world/links", M.LineSegmentsProps(points, 0.1, colors, 1.0, "world"))]
    buffers: list = []
    inner = msgspec.msgpack.encode({"messages": tuple(m.as_serializable_dict(buffers) for m in sent),
                                    "timestampSec": 0.0, "binaryBufferLengths": tuple(b.nbytes for b in buffers)})
    compressed = zstandard.ZstdCompressor(level=1).compress(inner)
    parts = [len(inner).to_bytes(8, "little"), len(compressed).to_bytes(8, "little"), compressed]
    _append_aligned_buffers(parts, buffers, 16 + len(compressed))
    got = decode_frame(b"".join(parts))
    assert [m["type"] for m in got] == ["GuiUpdateMessage", "LineSegmentsMessage"]
    assert got[0]["updates"] == {"_markdown": "| contact |"}
    np.testing.assert_array_equal(got[1]["props"]["points"].reshape(2, 2, 3), points)
    np.testing.assert_array_equal(got[1]["props"]["colors"].reshape(2, 2, 3), colors)


def test_thirty_sessions_edit_and_animate_without_cross_talk_or_stalls(browser, app_server):
    app, srv = app_server
    tabs = _tabs(app)
    refs = _classroom(browser, app, srv)  # a function of its own, so that none of its locals holds a Tab
    # ---- bounded memory: every session freed once its client has gone.
    assert wait_for(lambda: not tabs, FREED_WITHIN_S), f"{len(tabs)} sessions left after every client closed"
    _assert_all_freed(app, refs)


def _open_pages(browser, url: str, n: int) -> list:
    """``n`` Chromium tabs loading at once (a class arriving), each ready once its panel shows the dims.

    800 x 600 rather than test_gui's 1400 x 900: software WebGL makes a page's start-up cost seconds of
    CPU, more with every page already open, and fewer pixels make it cheaper (the panel is the same)."""
    pages = []
    for _ in range(n):
        page = browser.new_page(viewport={"width": 800, "height": 600})
        page.goto(url, wait_until="commit")
        pages.append(page)
    for page in pages:
        wait_connected(page, 60, wait_until="commit")
        page.get_by_text("dims: t=").first.wait_for(timeout=wait_ms(60_000))
    return pages


def _classroom(browser, app, srv) -> list[weakref.ref]:
    """Thirty sessions edit and animate (the checks of the first test); returns weak references to their Tabs."""
    from support import row_input

    tabs = _tabs(app)
    assert not tabs, "the module's server must start empty"
    n_wire = SESSIONS - PAGES
    other_dims = _dims_line(OTHER_PRESET)
    pages, clients = [], []
    t_start = time.monotonic()
    phases: list[str] = []

    def phase(name: str) -> None:
        phases.append(f"{name} {time.monotonic() - t_start:.1f}s")
    try:
        # ---- 30 sessions open at once: the Chromium pages, then the scripted clients all together.
        pages = _open_pages(browser, srv.url, PAGES)
        phase("pages")
        clients = _connect_many(srv.url, n_wire, "wire")
        phase("clients")
        ids = [c.server_id() for c in clients]
        assert len(set(ids)) == n_wire
        assert wait_for(lambda: len(tabs) == SESSIONS, 10), f"{len(tabs)} sessions, expected {SESSIONS}"
        page_ids = sorted(set(tabs) - set(ids))
        assert len(page_ids) == PAGES
        refs = [weakref.ref(o) for t in tabs.values() for o in (t, t.client)]

        # ---- the plan: a unique y1 per session, the other preset on every third scripted one.
        quiet = list(range(QUIET))  # scripted clients 0 and 1 never animate
        preset_of = [OTHER_PRESET if i % 3 == 2 else DEFAULT_MODEL for i in range(n_wire)]
        y_of = [round(0.011 * (i + 1), 6) for i in range(n_wire)]
        page_y = [round(0.5 + 0.05 * k, 6) for k in range(PAGES)]  # typed into Chromium
        heads = [_dq_head(p, y) for p, y in zip(preset_of, y_of)]
        assert len(set(heads)) == len(heads), "the y values must give distinct Δq lines"

        with RestLoad(srv.url) as rest:
            # ---- edits, all sessions at once: preset (some), then the unique y1.
            def edit(i: int) -> None:
                c = clients[i]
                if preset_of[i] != DEFAULT_MODEL:
                    c.set_value("Preset", preset_of[i])
                    c.wait_for_markdown(other_dims, timeout=30)
                    c.wait(lambda: c._find("y2 (", "slider", False) is None and c._find("y1 (", "slider", False),
                           30, "the new preset's sliders")
                c.set_value("y1 (", y_of[i])
                c.wait_for_markdown(_dq_head(preset_of[i], y_of[i]), timeout=30)

            with ThreadPoolExecutor(max_workers=n_wire) as pool:
                list(pool.map(edit, range(n_wire)))
            phase("wire edits")
            for k, page in enumerate(pages):
                box = row_input(page, "y1 (")
                box.fill(str(page_y[k]))
                box.press("Enter")
            # each page's value lands in exactly one server-side session, one of the pages'
            page_tab_ids = []
            for y in page_y:
                assert wait_for(lambda: sum(tabs[cid].session.y[0] == y for cid in page_ids) == 1, 15), \
                    (y, [tabs[cid].session.y[0] for cid in page_ids])
                page_tab_ids.append(next(cid for cid in page_ids if tabs[cid].session.y[0] == y))
            assert sorted(page_tab_ids) == page_ids
            phase("page edits")

            # ---- idle round trips of the quiet sessions (nothing animates yet).
            quiet_tabs = [tabs[ids[i]] for i in quiet]
            idle = [_round_trip(clients[i], quiet_tabs[j], _probe(j, r))
                    for r in range(ROUND_TRIPS // 2) for j, i in enumerate(quiet)]

            # ---- everybody else animates, continuously, while the quiet ones measure.
            for page in pages:
                page.get_by_role("tab", name="Animate").click()
                page.get_by_role("button", name="Play Δq/Δu").click()
            animators = [i for i in range(n_wire) if i not in quiet]
            stop = threading.Event()
            anim_errors: list[str] = []

            def keep_animating(i: int) -> None:
                c, tab = clients[i], tabs[ids[i]]
                button = "Play Δq/Δu" if i % 2 else "Play transient"
                try:
                    while not stop.is_set():
                        if not _anim_alive(tab):
                            c.click(button)
                        stop.wait(0.25)
                except WireError as exc:
                    anim_errors.append(str(exc))

            threads = [threading.Thread(target=keep_animating, args=(i,), daemon=True) for i in animators]
            for t in threads:
                t.start()
            animating_tabs = [tabs[cid] for cid in [ids[i] for i in animators] + page_tab_ids]
            assert wait_for(lambda: sum(map(_anim_alive, animating_tabs)) >= len(animators) // 2, 15), \
                f"only {sum(map(_anim_alive, animating_tabs))} of {len(animating_tabs)} sessions animate"
            phase("animations started")
            t_end = time.monotonic() + ANIMATE_S
            loaded, animating_seen = [], []
            r = 0
            while time.monotonic() < t_end or len(loaded) < ROUND_TRIPS:
                for j, i in enumerate(quiet):
                    animating_seen.append(sum(map(_anim_alive, animating_tabs)))
                    loaded.append(_round_trip(clients[i], quiet_tabs[j], _probe(j, 100 + r)))
                k = r % max(PAGES, 1)  # the pages keep animating too, one (re)start per round
                if pages and not _anim_alive(tabs[page_tab_ids[k]]):
                    pages[k].get_by_role("button", name="Play Δq/Δu").click()
                r += 1
            stop.set()
            for t in threads:
                t.join(timeout=10)
            phase("measured")
            # the quiet sessions end at their own y1
            for i in quiet:
                clients[i].set_value("y1 (", y_of[i])
                clients[i].wait_for_markdown(_dq_head(preset_of[i], y_of[i]), timeout=30)
            assert wait_for(lambda: not any(_anim_alive(t) for t in tabs.values()), 30), "animations did not end"
        assert not anim_errors, anim_errors[:3]

        # ---- REST: every reply 200 with the right dims, none failed under the load.
        assert rest.ok > 0 and not rest.failures, (rest.ok, rest.failures[:5])

        # ---- no stall.
        med = statistics.median(loaded)
        report = (f"slider round trip of a quiet session: idle median {statistics.median(idle) * 1e3:.0f} ms; "
                  f"while {min(animating_seen)}–{max(animating_seen)} sessions animate: median {med * 1e3:.0f} ms, "
                  f"max {max(loaded) * 1e3:.0f} ms over {len(loaded)}; REST: {rest.ok} replies, median "
                  f"{statistics.median(rest.latencies) * 1e3:.0f} ms; phases: {', '.join(phases)}")
        print(report)
        assert max(animating_seen) >= len(animators) // 2, report
        assert med < ROUND_TRIP_MEDIAN_S and max(loaded) < ROUND_TRIP_MAX_S, report

        # ---- no cross-talk, server side: each session holds its own client's y1 and preset.
        for i, cid in enumerate(ids):
            s = tabs[cid].session
            assert s.y[0] == y_of[i], (i, cid, s.y, y_of[i])
            assert s.preset == preset_of[i], (i, cid, s.preset)
        for cid, y in zip(page_tab_ids, page_y):
            assert tabs[cid].session.y[0] == y and tabs[cid].session.preset == DEFAULT_MODEL

        # ---- no cross-talk, client side: what each scripted client received is its own.
        for i, c in enumerate(clients):
            with c.cond:
                history = list(c.markdown_history)
                values = [v for label, v in c.value_history if label and label.startswith("y1 (")]
                owners = {n.owner for n in c.scene.values()} - {""}
            assert owners == {str(ids[i])}, f"client {i} holds scene nodes of sessions {owners - {str(ids[i])}}"
            assert shown_text(c.markdown("Δq (set-point)")).startswith(heads[i]), (i, c.markdown("Δq (set-point)"))
            leaked = [h for k, h in enumerate(heads) if k != i and any(m.startswith(h) for m in history)]
            assert not leaked, f"client {i} received other sessions' Δq lines: {leaked[:3]}"
            foreign_y = {y_of[k] for k in range(n_wire) if k != i} | set(page_y)
            assert not [v for v in values if v in foreign_y], f"client {i} received another session's y1: {values}"
            if preset_of[i] == DEFAULT_MODEL:
                assert not any(other_dims in m for m in history), f"client {i} received {OTHER_PRESET}'s panel"
            assert c.error is None and not c.closed, (i, c.error, c.close_reason)
        # ... and each Chromium page shows its own Δq line.
        for k, page in enumerate(pages):
            page.get_by_text(_dq_head(DEFAULT_MODEL, page_y[k])).first.wait_for(timeout=wait_ms(10_000))
    finally:
        close_all(clients)
        for page in pages:
            page.close()
    return refs


def _assert_all_freed(app, refs: list[weakref.ref], timeout: float = 5.0) -> None:
    """No explorer ``Tab`` and no viser ``ClientHandle`` of ``app``'s explorer survives ``gc.collect()``:
    neither those ``refs`` point to nor any other (found among the collector's objects).  Animation
    threads end within a frame of ``Tab.close``, hence the short retry."""
    from grasp_explorer.frontend.tab import Tab
    from viser import ClientHandle

    server = app.state.explorer.server

    def ours(o) -> bool:
        handle = o.__dict__.get("client") if type(o) is Tab else o
        return type(handle) is ClientHandle and handle.__dict__.get("_viser_server") is server

    deadline = time.monotonic() + wait_s(timeout)
    while True:
        gc.collect()
        alive = [r() for r in refs if r() is not None]
        alive += [o for o in gc.get_objects()
                  if issubclass(type(o), (Tab, ClientHandle)) and ours(o) and not any(o is a for a in alive)]
        if not alive or time.monotonic() > deadline:
            break
        del alive
        time.sleep(0.2)
    if alive:
        what = sorted({type(o).__name__ for o in alive})
        holders = [type(h).__name__ for h in gc.get_referrers(alive[0]) if h is not alive]
        n = len(alive)
        del alive
        raise AssertionError(f"{n} objects ({', '.join(what)}) survive gc.collect() after their clients closed "
                             f"(the first is referred to by: {holders[:8]})")


def test_stalled_then_dropped_client_mid_animation_spares_the_others_and_frees_its_tab(app_server):
    """Two faults of one client while its transient plays: it stops reading (a frozen tab, a sleeping
    laptop: TCP flow control pushes back through the relay into viser, which coalesces what it cannot
    send), then its TCP connection drops without a close frame.  Another session animates meanwhile."""
    app, srv = app_server
    tabs = _tabs(app)
    assert wait_for(lambda: not tabs, FREED_WITHIN_S)
    victim, witness = _connect_many(srv.url, 2, "fault")
    try:
        vid, wid = victim.server_id(), witness.server_id()
        wtab = tabs[wid]
        refs = [weakref.ref(tabs[vid]), weakref.ref(tabs[vid].client)]
        victim.set_value("y1 (", 0.3)
        victim.wait_for_markdown(_dq_head(DEFAULT_MODEL, 0.3))
        witness.set_value("y1 (", 0.2)
        witness.wait_for_markdown(_dq_head(DEFAULT_MODEL, 0.2))
        victim.click("Play transient")
        witness.click("Play Δq/Δu")
        assert wait_for(lambda: _anim_alive(tabs[vid]) and tabs[vid].dynamics.run is not None, 10)
        # ---- stalled: the victim reads nothing for 3 s while its session keeps animating.
        victim.pause_reading()
        stall = []
        t_end = time.monotonic() + 3.0
        k = 0
        while time.monotonic() < t_end:
            victim.click("Play transient")  # the server still hears it; its replies pile up, then block
            witness.click("Play Δq/Δu")
            stall.append(_round_trip(witness, wtab, round(0.21 + 0.001 * k, 6)))
            k += 1
            time.sleep(0.1)
        assert max(stall) < ROUND_TRIP_MAX_S, stall
        assert vid in tabs  # a slow client is not a gone one
        # ---- dropped: TCP gone, no close frame, while the session animates.
        victim.click("Play transient")
        assert wait_for(lambda: _anim_alive(tabs[vid]), 10)
        victim.abort()
        assert wait_for(lambda: vid not in tabs, FREED_WITHIN_S), "the dropped client's session was not freed"
        # ... and the witness keeps answering and animating.
        assert _round_trip(witness, wtab, 0.25) < ROUND_TRIP_MAX_S
        assert wait_for(lambda: not _anim_alive(tabs[wid]), 10)  # (a Play while one runs is ignored)
        frames_before = witness.frames
        witness.click("Play Δq/Δu")
        assert wait_for(lambda: witness.frames > frames_before + 10, 10), "the witness stopped receiving frames"
        assert wid in tabs and wtab.session.y[0] == 0.25
        assert witness.error is None and not witness.closed
        del wtab
    finally:
        close_all([witness])
    assert wait_for(lambda: not tabs, FREED_WITHIN_S)
    _assert_all_freed(app, refs)


def test_memory_is_bounded_after_many_sessions_open_and_close(app_server):
    app, srv = app_server
    tabs = _tabs(app)
    assert wait_for(lambda: not tabs, FREED_WITHIN_S)
    refs: list[weakref.ref] = []

    def wave(n: int) -> int:
        """Open ``n`` sessions at once, move a slider on each, close them all: the RSS once they are freed."""
        cs = _connect_many(srv.url, n, "churn")
        assert wait_for(lambda: len(tabs) == n, 10), len(tabs)
        refs.extend(weakref.ref(o) for t in list(tabs.values()) for o in (t, t.client))
        # each session does something before it goes: a slider move (a redraw) on every one
        for k, c in enumerate(cs):
            c.set_value("y1 (", 0.01 * (k + 1))
        for k, c in enumerate(cs):
            c.wait_for_markdown(_dq_head(DEFAULT_MODEL, 0.01 * (k + 1)), timeout=30)
        close_all(cs)
        assert wait_for(lambda: not tabs, FREED_WITHIN_S), f"{len(tabs)} sessions left after a wave closed"
        gc.collect()
        return rss_kib()

    for _ in range(WARMUP_SESSIONS // CHURN_WAVE):
        wave(CHURN_WAVE)
    start = rss_kib()
    closed = []
    for _ in range(CHURN_SESSIONS // CHURN_WAVE):
        closed.append(wave(CHURN_WAVE))
    growth = closed[-1] - start
    half = len(closed) // 2
    slope = (closed[-1] - closed[half - 1]) / ((len(closed) - half) * CHURN_WAVE)
    report = (f"RSS {start / 1024:.1f} MiB after a {WARMUP_SESSIONS}-session warm-up; {growth / 1024:+.1f} MiB "
              f"after {CHURN_SESSIONS} more sessions opened and closed in waves of {CHURN_WAVE} (after each "
              f"wave: {', '.join(f'{(c - start) / 1024:+.1f}' for c in closed)} MiB; {slope:.1f} KiB per session "
              f"over the second half)")
    print(report)
    assert growth < RSS_GROWTH_MAX_KIB, report
    _assert_all_freed(app, refs)
