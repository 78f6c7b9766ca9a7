"""Server-side latency of the Viser explorer: from a user action to the updated scene.

Run as ``python bench/bench_explorer.py [--quick] [--profile]``.  No browser is
involved: a :class:`grasp_explorer.frontend.tab.Tab` is built on a ``FakeClient`` whose
``scene`` and ``gui`` are those of a real :class:`viser.ViserServer` with no
client connected, so every handle, message and buffer push is the real one.
What is timed is the Python callback a user action triggers, until all its
messages are queued to viser (msgpack serialisation and the websocket send
happen later, in viser's event-loop thread, and are *not* included).

For every preset in ``models/*.json`` (via :func:`grasp_explorer.presets.preset_ids`):

(a) ``slider``: a y-slider move, ``tab.explore.set_slider("y", 0, value)`` with
    varying values (skipped when ``e = 0``: the preset has no y-slider);
(b) ``edit``: an edit that re-decomposes and redraws everything,
    ``tab.do(lambda: tab.session.update_contact(first, position=...))``,
    alternating between the contact's position and one moved by 0.1 % of the
    scene size; a breakdown of its median into the session edit (deep copy,
    ``load_model``, ``decompose``), the panel refresh, the static scene
    (``scene.reset`` and the object, contacts, mechanism) and the force
    arrows / cones / table is printed in a second table;
(c) ``load``: loading the preset, ``tab.do(lambda: tab.session.load_preset(id), camera=True)``;
(d) ``decompose``: ``decompose(system)`` alone, for comparison;
(e) ``frame``: one frame of *Play Δq/Δu* at y = 0.5 (``tab.animate.prepare()``'s ``frame(phase)``
    inside the client's ``atomic()``): the server time an animating tab pays per frame (target
    ≤ 1 ms, reported on its own line), wall time and the thread's CPU time;
(f) ``animating tabs``: 30 tabs (``--quick``: 8) animate at once in this process, each on a viser
    server of its own (the default preset at y = 0.5, *Play Δq/Δu* looping, played by the tabs' real
    :class:`~grasp_explorer.frontend.animation.Animator` under the frame budget), while 8 clients post
    the default preset to ``POST /api/decompose`` of the API served in this process (uvicorn in a
    thread; the clients run in a child process): the frames/s each tab draws (median and min over the
    tabs, alone and during the REST batch), the server CPU time per frame (the budget's count) and the
    REST p99 while they animate over the p99 before they opened, measured in the same run. No client is
    connected, so a frame's messages are queued but not serialised nor sent: ``bench_classroom.py``
    measures that part, through the relay.

Median and p90 of ``time.perf_counter_ns`` over 200 repetitions for sliders
and ``decompose``, 50 for edits and loads (``--quick``: 10 of each, timings
indicative only), after a few untimed warm-up calls.  Unlike
``bench_decompose.py`` the garbage collector is *not* paused: a user's action
pays for it too (it is collected once before each measurement).

Then two Tabs on two FakeClients sharing one server: a y change on one must
leave the other's ``y`` (and its preset after a preset load) unchanged -- OK/FAIL.
(The FakeClients share the server's scene and panel, so only the sessions are
checked here; a real ``ClientHandle`` has its own scene and gui.)

Target: the p90 of every user action (slider, edit, load) is below 30 ms for
every preset; reported as PASS/FAIL on the last line, not enforced (exit code
0 whenever the script ran and the functional checks passed; 1 if the two-tab
check failed or an edit was refused).

``--profile`` adds a cProfile of edits on the default preset (top functions by
cumulative time).  BLAS runs single-threaded unless ``OPENBLAS_NUM_THREADS`` is
set (see ``bench_decompose.py``).
"""

from __future__ import annotations

import argparse
import gc
import os
import sys
import time
from pathlib import Path
from typing import Callable, Optional, Sequence

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # before numpy is imported (see the docstring)

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

import json  # noqa: E402

import numpy as np  # noqa: E402
import viser  # noqa: E402

from grasp_explorer.frontend.app import free_port  # noqa: E402
from grasp_explorer.frontend.tab import Tab  # noqa: E402
from grasp_explorer.engine import decompose, load_model  # noqa: E402
from grasp_explorer.presets import DEFAULT_MODEL, preset_ids  # noqa: E402

sys.path.insert(0, str(ROOT / "bench"))
from bench_classroom import summary_line  # noqa: E402

TARGET_MS = 30.0
FULL_RUNS = {"slider": 200, "edit": 50, "load": 50, "decompose": 200, "frame": 200}
QUICK_RUNS = {"slider": 10, "edit": 10, "load": 10, "decompose": 10, "frame": 20}
FRAME_TARGET_MS = 1.0
FRAME_SUMMARY = "animation frame ≤ 1 ms of server time for every preset"
WARMUP = {"full": 3, "quick": 1}
ANIMATING_TABS = {"full": 30, "quick": 8}
ANIMATE_SECONDS = {"full": 6.0, "quick": 1.5}  # the animating tabs alone, before the REST batch
REST_THREADS = 8
REST_PER_CLIENT = {"full": 60, "quick": 10}
SUMMARY = "server-side edit → scene < 30 ms for every preset"
TWO_TABS = "two tabs keep their own sessions"


class FakeClient:
    """What :class:`~grasp_explorer.frontend.tab.Tab` uses of a ``viser.ClientHandle``, on the server's scene and gui."""

    def __init__(self, server: viser.ViserServer, client_id: int) -> None:
        self._server = server
        self.scene = server.scene
        self.gui = server.gui
        self.camera = type("FakeCamera", (), {})()
        self.client_id = client_id

    def atomic(self):
        return self._server.atomic()

    def send_file_download(self, *args, **kwargs) -> None:
        pass


class Stats:
    """Wall times of one measurement, in milliseconds."""

    def __init__(self, samples_ns: Sequence[int]) -> None:
        self.ms = np.asarray(samples_ns, dtype=float) / 1e6

    @property
    def median(self) -> float:
        return float(np.median(self.ms))

    @property
    def p90(self) -> float:
        return float(np.percentile(self.ms, 90))


def measure(fn: Callable[[int], object], runs: int, warmup: int) -> Stats:
    """Time ``fn(i)`` for ``i = 0 .. runs-1`` after ``warmup`` untimed calls (GC left on)."""
    for i in range(warmup):
        fn(i)
    gc.collect()
    samples = []
    for i in range(runs):
        start = time.perf_counter_ns()
        fn(i)
        samples.append(time.perf_counter_ns() - start)
    return Stats(samples)


class Breakdown:
    """Accumulates time spent in some of a Tab's (and its scene's) methods (wrapped on the instances)."""

    PARTS = ("session", "panel", "static", "forces")

    def __init__(self, tab: Tab) -> None:
        self.current = dict.fromkeys(self.PARTS, 0)
        self.samples: dict[str, list[int]] = {p: [] for p in self.PARTS}
        self._wrapped: list[tuple[object, str]] = []
        for part, owner, name in (("panel", tab, "refresh_panels"), ("static", tab.scene, "draw_static"),
                                  ("forces", tab, "redraw_forces")):
            self._wrap(part, owner, name)

    def _wrap(self, part: str, owner: object, name: str) -> None:
        original = getattr(owner, name)  # bound method
        self._wrapped.append((owner, name))

        def timed(*args, **kwargs):
            start = time.perf_counter_ns()
            try:
                return original(*args, **kwargs)
            finally:
                self.current[part] += time.perf_counter_ns() - start
        setattr(owner, name, timed)

    def session(self, action: Callable[[], object]) -> Callable[[], object]:
        def timed():
            start = time.perf_counter_ns()
            try:
                return action()
            finally:
                self.current["session"] += time.perf_counter_ns() - start
        return timed

    def commit(self) -> None:
        for part in self.PARTS:
            self.samples[part].append(self.current[part])
        self.current = dict.fromkeys(self.PARTS, 0)

    def medians_ms(self) -> dict[str, float]:
        return {p: float(np.median(v)) / 1e6 if v else float("nan") for p, v in self.samples.items()}

    def unwrap(self) -> None:
        for owner, name in self._wrapped:
            delattr(owner, name)  # back to the class's method


def bench_preset(tab: Tab, preset: str, runs: dict[str, int], warmup: int) -> dict:
    """All measurements of one preset (the tab ends with the preset loaded)."""
    out: dict = {"preset": preset, "refused": 0}

    # (c) load: the first call also switches the tab to this preset.
    out["load"] = measure(lambda i: tab.do(lambda: tab.session.load_preset(preset), camera=True),
                          runs["load"], warmup)
    tab.session.history.clear()
    s = tab.session
    out["dims"] = dict(s.dims)

    # (a) y-slider, over the slider's own range (as ExplorePanel.rebuild_sliders sets it).
    if s.dims["e"] > 0:
        span = max(5.0 * float(np.abs(s.decomposition.t_p).max(initial=0.0)), 1.0)
        values = span * np.sin(np.linspace(0.0, 2 * np.pi, 37))[:-1]
        out["slider"] = measure(lambda i: tab.explore.set_slider("y", 0, float(values[i % values.size])),
                                runs["slider"], warmup)
        tab.explore.set_slider("y", 0, 0.0)
    else:
        out["slider"] = None

    # (b) edit: move the first contact back and forth by 0.1 % of the scene size.
    contact = s.model["contacts"][0]
    name = contact["name"]
    p0 = np.asarray(contact["position"], dtype=float)
    step = 1e-3 * (2.0 / tab.scene.k)  # tab.scene.k display units per model length unit; the scene is ~2 units across
    direction = np.array([1.0, 0.7, 0.0 if s.model.get("planar") else 0.4])  # a planar model stays in z = 0
    positions = [list(p0 + step * direction / np.linalg.norm(direction)), list(p0)]

    breakdown = Breakdown(tab)  # wraps the redraw parts for the edits only

    def edit(i: int) -> None:
        before = tab.session.decomposition
        tab.do(breakdown.session(lambda: tab.session.update_contact(name, position=positions[i % 2])))
        breakdown.commit()
        if tab.session.decomposition is before:
            out["refused"] += 1

    out["edit"] = measure(edit, runs["edit"], warmup)
    out["breakdown"] = _breakdown_tail(breakdown, runs["edit"])
    breakdown.unwrap()
    tab.session.history.clear()

    # (e) one frame of Play Δq/Δu (actual motion, automatic magnification) at y = 0.5: the server time
    # of frame(phase) inside the client's atomic() — what the Animator's thread pays per frame.
    if s.dims["e"] > 0:
        tab.set_y(np.full(s.dims["e"], 0.5))
    frame, _done, _options = tab.animate.prepare()
    phases = np.linspace(0.0, 1.0, 48)
    cpu: list[int] = []

    def one_frame(i: int) -> None:
        c0 = time.thread_time_ns()
        with tab.lock, tab.client.atomic():
            frame(float(phases[i % phases.size]))
        cpu.append(time.thread_time_ns() - c0)
    out["frame"] = measure(one_frame, runs["frame"], warmup)
    out["frame_cpu"] = Stats(cpu[-runs["frame"]:])
    tab.set_y(np.zeros(s.dims["e"]))

    # (d) decompose alone, on the system as loaded.
    system = load_model(s.model)
    out["decompose"] = measure(lambda i: decompose(system), runs["decompose"], warmup)
    return out


def _breakdown_tail(breakdown: Breakdown, runs: int) -> dict[str, float]:
    """Medians of the timed runs only (the warm-up calls were committed first)."""
    for part in breakdown.PARTS:
        breakdown.samples[part] = breakdown.samples[part][-runs:]
    return breakdown.medians_ms()


def two_tab_check(server: viser.ViserServer) -> tuple[bool, str]:
    """Two Tabs on one server: each keeps its own session."""
    # Each tab on a server of its own, as a real ClientHandle has its own scene and gui (one scene
    # shared by two tabs would have each tab's reset remove the other's nodes).
    other_server = viser.ViserServer(host="127.0.0.1", port=free_port(), verbose=False)
    try:
        return _two_tab_check(server, other_server)
    finally:
        other_server.stop()


def _two_tab_check(server: viser.ViserServer, other_server: viser.ViserServer) -> tuple[bool, str]:
    a, b = Tab(FakeClient(server, 101)), Tab(FakeClient(other_server, 102))
    problems = []
    if a.session is b.session or a.session.y is b.session.y:
        problems.append("the two tabs share a Session / y vector")
    if a.session.dims["e"] == 0:
        return False, f"default preset {DEFAULT_MODEL} has e = 0, cannot move a y-slider"
    b_y = b.session.y.copy()
    a.explore.set_slider("y", 0, 1.2345)
    if a.session.y[0] != 1.2345:
        problems.append(f"tab A's y[0] is {a.session.y[0]} after setting 1.2345")
    if not np.array_equal(b.session.y, b_y):
        problems.append(f"tab B's y changed to {b.session.y} when tab A's slider moved")
    b.explore.set_slider("y", 0, -0.5)
    if a.session.y[0] != 1.2345:
        problems.append(f"tab A's y[0] changed to {a.session.y[0]} when tab B's slider moved")
    other = next(p for p in preset_ids() if p != a.session.preset)
    preset_b = b.session.preset
    a.do(lambda: a.session.load_preset(other), camera=True)
    if b.session.preset != preset_b or b.session.y[0] != -0.5:
        problems.append(f"tab B changed (preset {b.session.preset}, y {b.session.y}) when tab A loaded {other}")
    a.close()
    b.close()
    return not problems, "; ".join(problems) or f"A y[0]=1.2345, B y[0]=-0.5, A loaded {other}, B kept {preset_b}"


#: A REST batch from a child process (so that the load generator does not share this process's interpreter).
REST_CHILD = """
import json, sys
sys.path.insert(0, {bench!r})
from bench_classroom import rest_batch
url, per_client, clients, dims = {url!r}, {per_client}, {clients}, {dims!r}
body = json.dumps({{"model": json.load(open({model!r}))}}).encode()
lats, _, bad = rest_batch(url, body, per_client, dims, clients=clients)
print(json.dumps({{"lats": lats.tolist(), "bad": bad}}))
"""


def rest_from_child(url: str, per_client: int, dims: dict) -> tuple[np.ndarray, int]:
    """``REST_THREADS`` clients x ``per_client`` ``POST /api/decompose`` from a child process: latencies (ms),
    and the replies that were not 200."""
    import subprocess

    from grasp_explorer.presets import preset_path

    code = REST_CHILD.format(bench=str(ROOT / "bench"), url=url, per_client=per_client, clients=REST_THREADS,
                             dims=dims, model=str(preset_path(DEFAULT_MODEL)))
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300,
                          env={**os.environ, "OPENBLAS_NUM_THREADS": "1"})
    if proc.returncode != 0:
        raise RuntimeError(f"the REST clients failed: {proc.stderr[-2000:]}")
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    return np.asarray(out["lats"], float), int(out["bad"])


def animating_tabs(n: int, seconds: float, per_client: int) -> dict:
    """(f): ``n`` tabs animating at once in this process next to the REST API it serves (see the docstring)."""
    import threading

    import uvicorn

    from grasp_explorer.frontend.animation import FRAME_BUDGET, FRAME_DT, FRAMES
    from grasp_explorer.main import build_app
    from grasp_explorer.presets import preset_path

    dims = decompose(load_model(preset_path(DEFAULT_MODEL))).dims
    api = uvicorn.Server(uvicorn.Config(build_app(explorer=False), host="127.0.0.1", port=free_port(),
                                        log_level="warning"))
    api_thread = threading.Thread(target=api.run, daemon=True, name="bench-api")
    api_thread.start()
    servers = [viser.ViserServer(host="127.0.0.1", port=free_port(), verbose=False) for _ in range(n)]
    tabs: list[Tab] = []
    try:
        deadline = time.monotonic() + 30
        while not api.started and time.monotonic() < deadline:
            time.sleep(0.02)
        url = f"http://127.0.0.1:{api.config.port}"
        rest_from_child(url, per_client // 2, dims)  # warm up (the API's worker processes start)
        idle, bad_idle = rest_from_child(url, per_client, dims)  # no tab open yet, as bench_classroom's (a)
        for k, server in enumerate(servers):
            tab = Tab(FakeClient(server, 1000 + k))
            tab.set_y(np.full(tab.session.dims["e"], 0.5))
            tabs.append(tab)
        gc.collect()

        def counts() -> tuple[np.ndarray, int, float]:
            return np.array([t.animator.frames_drawn for t in tabs], float), FRAME_BUDGET.drawn, FRAME_BUDGET.seconds

        for k, tab in enumerate(tabs):
            frame, done, _options = tab.animate.prepare()
            tab.animator.start(FRAMES * FRAME_DT, frame, done, loop=True, speed=1.0)
            time.sleep(0.5 / n)  # not all in the same instant
        time.sleep(0.5)
        out: dict = {"tabs": n, "rate": FRAME_BUDGET.rate, "per_tab_max": 1 / FRAME_DT}
        for phase in ("alone", "rest"):
            (f0, d0, s0), t0 = counts(), time.perf_counter()
            if phase == "alone":
                time.sleep(seconds)
            else:
                busy, bad_busy = rest_from_child(url, per_client, dims)
            (f1, d1, s1), dt = counts(), time.perf_counter() - t0
            out[phase] = {"fps": (f1 - f0) / dt, "drawn_per_s": (d1 - d0) / dt,
                          "frame_ms": 1e3 * (s1 - s0) / (d1 - d0) if d1 > d0 else float("nan")}
        out.update(idle=idle, busy=busy, bad=bad_idle + bad_busy)
        return out
    finally:
        for tab in tabs:
            tab.animator.stop()
        for tab in tabs:
            if tab.animator.thread is not None:
                tab.animator.thread.join(timeout=5)
            tab.close()
        for server in servers:
            server.stop()
        api.should_exit = True
        api_thread.join(timeout=10)


def profile_edit(tab: Tab, edits: int, top: int = 12) -> None:
    import cProfile
    import io
    import pstats

    tab.do(lambda: tab.session.load_preset(DEFAULT_MODEL), camera=True)
    c = tab.session.model["contacts"][0]
    p0 = np.asarray(c["position"], dtype=float)
    positions = [list(p0 + 1e-3), list(p0)]
    prof = cProfile.Profile()
    prof.enable()
    for i in range(edits):
        tab.do(lambda: tab.session.update_contact(c["name"], position=positions[i % 2]))
    prof.disable()
    buf = io.StringIO()
    pstats.Stats(prof, stream=buf).sort_stats("cumulative").print_stats(top)
    print(f"cProfile of {edits} edits on {DEFAULT_MODEL} (sorted by cumulative time)")
    text = buf.getvalue()
    start = text.find("   ncalls")
    print(text[start:] if start >= 0 else text)


def _loadavg() -> str:
    """The 1-minute load average at start (other processes on the CPUs inflate the p90s)."""
    try:
        return f"{os.getloadavg()[0]:.2f}"
    except (AttributeError, OSError):
        return "n/a"


def fmt(stats: Optional[Stats]) -> str:
    return f"{'—':>8} {'—':>8}" if stats is None else f"{stats.median:8.2f} {stats.p90:8.2f}"


def main(argv: Optional[Sequence[str]] = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="~10 repetitions each (a smoke run, < 20 s)")
    parser.add_argument("--profile", action="store_true", help="also cProfile edits on the default preset")
    args = parser.parse_args(argv)
    runs = QUICK_RUNS if args.quick else FULL_RUNS
    warmup = WARMUP["quick" if args.quick else "full"]
    started = time.perf_counter()

    server = viser.ViserServer(host="127.0.0.1", port=free_port(), verbose=False)
    ok_functional = True
    try:
        print("Grasp Explorer — explorer server-side latency (action → scene messages queued to viser)"
              + (" (--quick: timings are indicative only)" if args.quick else ""))
        print(f"runs: slider {runs['slider']}, edit {runs['edit']}, load {runs['load']}, "
              f"decompose {runs['decompose']} (+{warmup} warm-up); GC on; "
              f"OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS')}; "
              f"viser {viser.__version__}, numpy {np.__version__}, Python {sys.version.split()[0]}, "
              f"{os.cpu_count()} CPUs, load average {_loadavg()}")
        t0 = time.perf_counter_ns()
        tab = Tab(FakeClient(server, 1))
        print(f"Tab() construction (panel + first draw): {(time.perf_counter_ns() - t0) / 1e6:.1f} ms")
        print()

        head = (f"{'preset':<34} {'t':>3} {'q':>3} {'e':>2} {'p':>2} | {'slider y (ms)':>17} | {'edit (ms)':>17} | "
                f"{'load (ms)':>17} | {'decompose (ms)':>17}")
        sub = f"{'':<34} {'':>3} {'':>3} {'':>2} {'':>2} | " + " | ".join([f"{'median':>8} {'p90':>8}"] * 4)
        print(head)
        print(sub)
        print("-" * len(head))
        results = []
        for preset in preset_ids():
            r = bench_preset(tab, preset, runs, warmup)
            results.append(r)
            d = r["dims"]
            print(f"{preset:<34} {d['t']:>3} {d['q']:>3} {d['e']:>2} {d['p']:>2} | {fmt(r['slider'])} | "
                  f"{fmt(r['edit'])} | {fmt(r['load'])} | {fmt(r['decompose'])}", flush=True)

        print()
        print("edit breakdown, median ms (session = deepcopy + load_model + decompose; panel = Tab.refresh_panels "
              "incl. slider rebuild; static = Scene.draw_static; forces = Tab.redraw_forces)")
        bhead = f"{'preset':<34} " + " ".join(f"{p:>8}" for p in Breakdown.PARTS) + f" {'sum':>8} {'edit':>8}"
        print(bhead)
        print("-" * len(bhead))
        for r in results:
            b = r["breakdown"]
            print(f"{r['preset']:<34} " + " ".join(f"{b[p]:8.2f}" for p in Breakdown.PARTS)
                  + f" {sum(b.values()):8.2f} {r['edit'].median:8.2f}")
        print()
        print("animation frame (Play Δq/Δu at y = 0.5, actual motion, automatic magnification), server ms "
              "(→ frames/s one core could draw)")
        fhead = f"{'preset':<34} {'median':>8} {'p90':>8} {'frames/s':>9} {'CPU med':>8}"
        print(fhead)
        print("-" * len(fhead))
        for r in results:
            st = r["frame"]
            print(f"{r['preset']:<34} {st.median:8.3f} {st.p90:8.3f} {1e3 / st.median:9.0f} {r['frame_cpu'].median:8.3f}")
        worst_frame = max(results, key=lambda r: r["frame"].median)
        print(f"{FRAME_SUMMARY}: {'PASS' if worst_frame['frame'].median <= FRAME_TARGET_MS else 'FAIL'} "
              f"(worst median {worst_frame['frame'].median:.3f} ms on {worst_frame['preset']})")
        refused = [r["preset"] for r in results if r["refused"]]
        if refused:
            ok_functional = False
            print(f"\nWARNING: the contact move was refused on {', '.join(refused)} (nothing was redrawn there)")

        print()
        mode = "quick" if args.quick else "full"
        n = ANIMATING_TABS[mode]
        anim = animating_tabs(n, ANIMATE_SECONDS[mode], REST_PER_CLIENT[mode])
        if anim["bad"]:
            ok_functional = False
        p99_idle, p99_busy = (float(np.percentile(anim[k], 99)) for k in ("idle", "busy"))
        print(f"(f) {n} tabs animating at once in this process (default preset {DEFAULT_MODEL}, y = 0.5, Play Δq/Δu "
              f"looping; frame budget {anim['rate']:.0f} frames/s in all, at most {anim['per_tab_max']:.0f} per tab; "
              f"no client connected: frames queued, not sent)")
        for phase, label in (("alone", f"{ANIMATE_SECONDS[mode]:.1f} s, nothing else"), ("rest", "during the REST batch")):
            a = anim[phase]
            print(f"  {label:<26} frames/s per tab median {np.median(a['fps']):5.1f} min {a['fps'].min():5.1f}; "
                  f"{a['drawn_per_s']:4.0f} frames/s drawn in all; {a['frame_ms']:.3f} ms server CPU per frame")
        print(f"  POST /api/decompose from {REST_THREADS} clients: p50 {np.median(anim['idle']):.1f} ms, p99 "
              f"{p99_idle:.1f} ms with no tab open; p50 {np.median(anim['busy']):.1f} ms, p99 {p99_busy:.1f} ms "
              f"while they animate ({anim['idle'].size} + {anim['busy'].size} requests, {anim['bad']} not 200)")
        print(summary_line(n, anim["alone"]["fps"], anim["rest"]["fps"], anim["alone"]["frame_ms"], p99_busy, p99_idle))

        if args.profile:
            print()
            profile_edit(tab, runs["edit"])

        print()
        ok, detail = two_tab_check(server)
        ok_functional &= ok
        print(f"{TWO_TABS}: {'OK' if ok else 'FAIL'} ({detail})")

        worst, where = 0.0, ""
        for r in results:
            for kind in ("slider", "edit", "load"):
                st = r[kind]
                if st is not None and st.p90 > worst:
                    worst, where = st.p90, f"{kind} on {r['preset']}"
        print(f"(total benchmark time {time.perf_counter() - started:.1f} s; criterion: p90 of slider, edit "
              f"and load; worst is {where})")
        print(f"{SUMMARY}: {'PASS' if worst < TARGET_MS else 'FAIL'} (worst {worst:.1f} ms)")
    finally:
        server.stop()
    return 0 if ok_functional else 1


if __name__ == "__main__":
    sys.exit(main())
