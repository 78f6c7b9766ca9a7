"""A classroom on one server: REST throughput and latency next to animating explorer sessions, and memory.

Run as ``python bench/bench_classroom.py [--quick]``.  The script starts
``grasp-explorer serve`` in a subprocess on a free loopback port (as
``bench_api.py`` does) and, in one run, against that one process:

1. ``POST /api/decompose`` (the default preset's model posted in full) from
   32 concurrent clients (threads, one keep-alive connection each), with no
   explorer session open: requests per second over the batch, p50 and p99;
2. opens 30 scripted explorer sessions plus one *probe* session
   (``tests/support/viser_wire.py``: the browser's wire protocol through the same
   websocket relay a browser uses) and reads the server's RSS;
3. the 30 sessions animate (each plays Play Δq/Δu, or Play transient, again
   as soon as it ends): for a few seconds with nothing else going on, the frames
   per second each animating session receives (median and min over the
   sessions), the frames the server draws per second, the server CPU time a
   frame costs (its ``frame(phase)`` alone, from ``GET /api/sessions``, and
   all-in: the server's CPU over the frames drawn, with the clicks that restart
   the animations, the serialisation and the relay), and a frame's bytes on the
   wire; then the probe's slider round trip (send a y1 value, until the new
   contact table arrives), idle and while they animate: median and p99;
4. the same REST batch as (1) while the 30 sessions animate, with the frames
   per second each session receives meanwhile;
5. closes every session, then opens and closes 1,000 more in waves of 50
   (each waits for its panel, moves its y1 slider and sees the new table),
   reading the RSS after every 250 and the number of open sessions the
   server reports once they have closed (``GET /api/sessions``, when the
   server has it).

The summary line ``animating tabs: …`` gives, from this one run, the frames/s per
animating session (median and min over the sessions, animating with nothing else
going on and during the REST batch (b)), the frame cost (server CPU ms per frame
drawn) and the REST p99 ratio (b)/(a), next to the frame budget in force
(:data:`grasp_explorer.frontend.animation.FRAME_BUDGET`).

Ratios (animating / idle) are of figures measured in the same run; absolute
times depend on the machine and are given as medians and p99 (latencies are
right-skewed).  The load generators run in this process, kept light so that
they measure the server and not themselves: the REST clients are raw
keep-alive HTTP/1.1 sockets posting a prepared request (tens of µs of Python
per request), and the animating sessions count their frames without decoding
them (``WireClient.track = False``).  Each figure is followed by the cores the
server and this process used meanwhile (``/proc/<pid>/stat``): the server is
one Python process, so about 1.0 core means it is bound by its GIL.  A REST
batch and the animated round trips stop after 12 s (``--quick``: 4 s) if their
count is not reached.  ``--quick``: 8 sessions, 100 churned in waves of 25,
32 x 5 requests (a smoke test).
"""

from __future__ import annotations

import argparse
import json
import os
import re
import socket
import sys
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

ROOT = Path(__file__).resolve().parent.parent
for _path in (ROOT, ROOT / "bench", ROOT / "tests"):
    if str(_path) not in sys.path:
        sys.path.insert(0, str(_path))

import httpx  # noqa: E402
import numpy as np  # noqa: E402

from bench_api import free_port, start_server  # noqa: E402
from bench_decompose import environment  # noqa: E402
from grasp_explorer.engine import decompose, load_model  # noqa: E402
from grasp_explorer.frontend.animation import FRAME_BUDGET, FRAME_DT  # noqa: E402
from grasp_explorer.presets import DEFAULT_MODEL, preset_path  # noqa: E402
from support.viser_wire import WireClient, close_all, rss_kib  # noqa: E402

REST_CLIENTS = 32


class Plan:
    """How much of everything (full run or ``--quick``)."""

    def __init__(self, quick: bool) -> None:
        self.sessions = 8 if quick else 30
        self.per_client = 5 if quick else 40  # requests per REST client and batch
        self.round_trips = 10 if quick else 40
        self.idle_round_trips = 10 if quick else 30
        self.churn = 100 if quick else 1000
        self.wave = 25 if quick else 50
        self.rss_every = 50 if quick else 250
        self.seconds = 4.0 if quick else 12.0  # time limit of a REST batch and of the animated round trips
        self.window = 2.0 if quick else 6.0  # seconds the sessions animate with nothing else going on


# ============================================================================= REST
class RawClient:
    """One keep-alive HTTP/1.1 connection posting the same prepared request: a load generator far lighter
    than httpx (a few tens of µs of Python per request), so that 32 of them measure the server, not this process."""

    def __init__(self, url: str, path: str, body: bytes) -> None:
        host, port = url.removeprefix("http://").split(":")
        self.sock = socket.create_connection((host, int(port)), timeout=120)
        self.sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self.request = (f"POST {path} HTTP/1.1\r\nHost: {host}:{port}\r\ncontent-type: application/json\r\n"
                        f"content-length: {len(body)}\r\n\r\n").encode() + body
        self.buf = b""

    def post(self) -> tuple[int, bytes]:
        self.sock.sendall(self.request)
        while b"\r\n\r\n" not in self.buf:
            self._recv()
        head, _, rest = self.buf.partition(b"\r\n\r\n")
        m = re.search(rb"(?im)^content-length:\s*(\d+)", head)
        if m is None:
            raise RuntimeError(f"no content-length in {head[:200]!r}")
        n = int(m.group(1))
        self.buf = rest
        while len(self.buf) < n:
            self._recv()
        body, self.buf = self.buf[:n], self.buf[n:]
        return int(head[9:12]), body

    def _recv(self) -> None:
        chunk = self.sock.recv(1 << 16)
        if not chunk:
            raise ConnectionError("the server closed the connection")
        self.buf += chunk

    def close(self) -> None:
        self.sock.close()


def rest_batch(url: str, body: bytes, per_client: int, dims: dict,
               seconds: float = float("inf"), clients: int = REST_CLIENTS) -> tuple[np.ndarray, float, int]:
    """``clients`` threads x ``per_client`` requests (each client stops early after ``seconds``):
    latencies (ms), requests/s over the batch, and how many replies were not 200 with the engine's dims
    (every reply's status is checked, its JSON every 8th)."""
    barrier = threading.Barrier(clients + 1, timeout=120)
    deadline = [float("inf")]

    def client(_):
        lat, bad = [], 0
        c = RawClient(url, "/api/decompose", body)
        try:
            c.post()  # connect and warm up
            barrier.wait()
            for k in range(per_client):
                if time.perf_counter() > deadline[0]:
                    break
                t0 = time.perf_counter_ns()
                status, reply = c.post()
                lat.append((time.perf_counter_ns() - t0) / 1e6)
                bad += status != 200 or (k % 8 == 0 and json.loads(reply).get("dims") != dims)
        finally:
            c.close()
        return lat, bad

    with ThreadPoolExecutor(max_workers=clients) as pool:
        futures = [pool.submit(client, k) for k in range(clients)]
        barrier.wait()  # every client connected and warmed up
        t0 = time.perf_counter()
        deadline[0] = t0 + seconds
        parts = [f.result() for f in futures]
        wall = time.perf_counter() - t0
    lats = np.asarray([x for lat, _ in parts for x in lat])
    return lats, lats.size / wall, sum(b for _, b in parts)


def rest_line(name: str, lats: np.ndarray, rps: float, bad: int) -> str:
    return (f"  {name:<34} {rps:>8.0f} req/s   p50 {np.median(lats):>7.1f} ms   p99 {np.percentile(lats, 99):>7.1f} ms"
            f"   ({lats.size} requests, {bad} not 200)")


# ============================================================================= sessions
def open_sessions(url: str, n: int, prefix: str) -> list[WireClient]:
    with ThreadPoolExecutor(max_workers=min(n, 16)) as pool:
        return list(pool.map(lambda i: WireClient.connect(url, name=f"{prefix}{i}", ready_timeout=60), range(n)))


def round_trip(c: WireClient, value: float) -> float:
    """Milliseconds from sending y1 = value until the client holds a new contact table."""
    old = c.markdown("| contact |")
    t0 = time.perf_counter()
    c.set_value("y1 (", value)
    c.wait_for_change("| contact |", old, timeout=60)
    return (time.perf_counter() - t0) * 1e3


def move_sliders(clients: list[WireClient]) -> None:
    """Every client moves its y1 slider to a value of its own, then waits for its new contact table."""
    old = [c.markdown("| contact |") for c in clients]
    for k, c in enumerate(clients):
        c.set_value("y1 (", round(0.011 * (k + 1), 6))
    for c, table in zip(clients, old):
        c.wait_for_change("| contact |", table, timeout=60)


def round_trips(c: WireClient, n: int, offset: float, seconds: float = float("inf")) -> np.ndarray:
    """``n`` slider round trips (fewer if ``seconds`` pass first), each to a value no other session has."""
    out, t_end = [], time.perf_counter() + seconds
    for k in range(n):
        if out and time.perf_counter() > t_end:
            break
        out.append(round_trip(c, -round(offset + 0.001 * (k + 1), 6)))
    return np.asarray(out)


class Animators:
    """Each session plays its animation again and again, as a student pressing Play whenever it ends:
    odd ones Play Δq/Δu, even ones Play transient, each clicked again once its duration has passed."""

    def __init__(self, clients: list[WireClient]) -> None:
        from grasp_explorer.frontend.animation import FRAME_DT, FRAMES, TRANSIENT_FRAMES

        self.clients = clients
        self.stop = threading.Event()
        self.errors: list[str] = []
        self.plan = [("Play Δq/Δu", FRAMES * FRAME_DT) if i % 2 else ("Play transient", TRANSIENT_FRAMES * FRAME_DT)
                     for i in range(len(clients))]
        self.threads = [threading.Thread(target=self._run, args=(i,), daemon=True) for i in range(len(clients))]

    def _run(self, i: int) -> None:
        c, (label, duration) = self.clients[i], self.plan[i]
        try:
            c.wait_for_element(label, kind="button")
            self.stop.wait(0.05 * i)  # not all in the same instant
            while not self.stop.is_set():
                c.click(label, exact=True)
                self.stop.wait(duration + 0.1)
        except Exception as exc:  # noqa: BLE001 - reported at the end
            self.errors.append(f"{c.name}: {exc!r}")

    def __enter__(self) -> "Animators":
        for c in self.clients:
            c.track = False  # count frames only (the registries keep the buttons found so far)
        self.t0 = time.perf_counter()
        self.f0 = [c.frames for c in self.clients]
        for t in self.threads:
            t.start()
        return self

    def fps(self) -> np.ndarray:
        dt = time.perf_counter() - self.t0
        return np.asarray([(c.frames - f) / dt for c, f in zip(self.clients, self.f0)])

    def __exit__(self, *exc) -> None:
        self.stop.set()
        for t in self.threads:
            t.join(timeout=10)


def frame_stats(url: str) -> tuple[float, float]:
    """(frames the server has drawn, CPU seconds they took) so far, from ``GET /api/sessions`` (nan: not reported)."""
    try:
        r = httpx.get(f"{url}/api/sessions", timeout=5)
        body = r.json() if r.status_code == 200 else {}
    except (httpx.HTTPError, ValueError):
        body = {}
    return float(body.get("frames_drawn", "nan")), float(body.get("frame_seconds", "nan"))


class Window:
    """What the animating sessions and the server do over a ``with`` block: the frames per second each
    session receives (``fps``, one per session) and their bytes, the frames the server draws, their CPU
    time (``frame_ms`` per frame: ``frame(phase)`` alone) and the server's CPU per frame (``all_in_ms``)."""

    def __init__(self, pid: int, url: str, clients: list[WireClient]) -> None:
        self.pid, self.url, self.clients = pid, url, clients

    def __enter__(self) -> "Window":
        self.f0 = [c.frames for c in self.clients]
        self.b0 = [c.bytes for c in self.clients]
        self.s0 = frame_stats(self.url)
        self.t0, self.c0 = time.perf_counter(), cpu_s(self.pid)
        return self

    def __exit__(self, *exc) -> None:
        dt, cpu = time.perf_counter() - self.t0, cpu_s(self.pid) - self.c0
        frames = np.asarray([c.frames - f for c, f in zip(self.clients, self.f0)], float)
        sent = sum(c.bytes - b for c, b in zip(self.clients, self.b0))
        drawn, seconds = (a - b for a, b in zip(frame_stats(self.url), self.s0))
        self.fps = frames / dt
        self.bytes_per_frame = sent / max(frames.sum(), 1.0)
        self.drawn_per_s = drawn / dt
        self.frame_ms = 1e3 * seconds / drawn if drawn > 0 else float("nan")
        self.all_in_ms = 1e3 * cpu / drawn if drawn > 0 else float("nan")
        self.cores = cpu / dt


def sessions_open(url: str) -> str:
    try:
        r = httpx.get(f"{url}/api/sessions", timeout=5)
    except httpx.HTTPError as exc:
        return f"n/a ({exc!r})"
    if r.status_code != 200:
        return f"n/a (GET /api/sessions: HTTP {r.status_code})"
    return str(r.json().get("open"))


def wait_closed(url: str, timeout: float = 15.0) -> tuple[str, float]:
    """(the server's open-session count once it is 0 or the timeout passed, seconds waited)."""
    t0 = time.perf_counter()
    while True:
        n = sessions_open(url)
        if n == "0" or not n.isdigit() or time.perf_counter() - t0 > timeout:
            return n, time.perf_counter() - t0
        time.sleep(0.05)


def cpu_s(pid: int) -> float:
    """CPU seconds (user + system) a process has used so far (``/proc/<pid>/stat``)."""
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


class Cpu:
    """Cores used by the server and by this process over a ``with`` block."""

    def __init__(self, pid: int) -> None:
        self.pid = pid

    def __enter__(self) -> "Cpu":
        self.t0, self.s0, self.c0 = time.perf_counter(), cpu_s(self.pid), sum(os.times()[:2])
        return self

    def __exit__(self, *exc) -> None:
        dt = time.perf_counter() - self.t0
        self.server = (cpu_s(self.pid) - self.s0) / dt
        self.clients = (sum(os.times()[:2]) - self.c0) / dt

    def __str__(self) -> str:
        return f"server {self.server:.2f} cores, clients {self.clients:.2f} cores"


def hwm_kib(pid: int) -> int:
    """The peak resident set size of a process so far (``VmHWM``), in KiB."""
    with open(f"/proc/{pid}/status") as f:
        for line in f:
            if line.startswith("VmHWM:"):
                return int(line.split()[1])
    return 0


def mib(kib: int) -> str:
    return f"{kib / 1024:.1f} MiB"


def summary_line(tabs: int, fps: np.ndarray, fps_rest: np.ndarray, frame_ms: float, p99_animating: float,
                 p99_idle: float) -> str:
    """The one-line summary both explorer benchmarks print (tests/test_bench_*.py parse it): frames/s per
    animating tab with nothing else going on and during the REST batch, the frame cost, the REST p99 ratio."""
    return (f"animating tabs: {tabs}, frames/s per tab median {np.median(fps):.1f} min {np.min(fps):.1f} "
            f"(during the REST batch median {np.median(fps_rest):.1f} min {np.min(fps_rest):.1f}); "
            f"frame cost {frame_ms:.3f} ms per frame (server CPU); REST p99 animating/idle "
            f"{p99_animating / p99_idle:.2f}x ({p99_animating:.1f} ms / {p99_idle:.1f} ms); "
            f"budget {FRAME_BUDGET.rate:.0f} frames/s in all, at most {1 / FRAME_DT:.0f} per tab")


# ============================================================================= main
def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer sessions and requests (a smoke test)")
    args = ap.parse_args(argv)
    plan = Plan(args.quick)
    body = json.dumps({"model": json.loads(preset_path(DEFAULT_MODEL).read_text())}).encode()
    dims = decompose(load_model(preset_path(DEFAULT_MODEL))).dims
    t_run = time.perf_counter()
    port = free_port()
    proc = start_server(port)
    url = f"http://127.0.0.1:{port}"
    pid = proc.pid
    print(f"server: grasp-explorer serve on {url} (subprocess, pid {pid}); clients in this process")
    for line in environment():
        print(f"  {line}")
    print(f"plan: {REST_CLIENTS} REST clients x {plan.per_client} POST /api/decompose ({DEFAULT_MODEL}, "
          f"{len(body)} bytes) per batch, at most {plan.seconds:.0f} s; {plan.sessions} animating sessions + 1 probe; "
          f"{plan.churn} sessions churned in waves of {plan.wave}")
    print()
    failures = []
    clients: list[WireClient] = []
    try:
        rest_batch(url, body, 2, dims)  # warm the server up (imports, caches)
        rss_start = rss_kib(pid)

        # ---- (a) REST alone
        with Cpu(pid) as cpu_a:
            lat_a, rps_a, bad_a = rest_batch(url, body, plan.per_client, dims, plan.seconds)

        # ---- sessions open
        t0 = time.perf_counter()
        clients = open_sessions(url, plan.sessions + 1, "s")
        t_open = time.perf_counter() - t0
        probe, animating = clients[0], clients[1:]
        move_sliders(animating)  # each session its own y1, so that its animations move something
        time.sleep(0.5)
        rss_open = rss_kib(pid)
        n_open = sessions_open(url)

        # ---- probe: idle, then while the others animate; (b) REST while they animate
        rt_idle = round_trips(probe, plan.idle_round_trips, 0.5)
        with Animators(animating) as anim:
            time.sleep(1.0)  # every animation started
            with Window(pid, url, animating) as alone:
                time.sleep(plan.window)
            with Cpu(pid) as cpu_probe:
                rt_anim = round_trips(probe, plan.round_trips, 0.7, plan.seconds)
            fps_probe_phase = anim.fps()
            rss_anim = rss_kib(pid)
            with Window(pid, url, animating) as during_b, Cpu(pid) as cpu_b:
                lat_b, rps_b, bad_b = rest_batch(url, body, plan.per_client, dims, plan.seconds)
            fps_all = anim.fps()
        failures += anim.errors
        close_all(clients)
        n_after, t_freed = wait_closed(url)
        clients = []

        # ---- churn
        churn_rows = []
        t0 = time.perf_counter()
        done = 0
        wave_times = []
        while done < plan.churn:
            tw = time.perf_counter()
            wave = open_sessions(url, plan.wave, f"c{done}-")
            move_sliders(wave)
            close_all(wave)
            n_left, _ = wait_closed(url)
            wave_times.append(time.perf_counter() - tw)
            hwm = hwm_kib(pid)
            done += plan.wave
            if done % plan.rss_every == 0 or done >= plan.churn:
                churn_rows.append((done, rss_kib(pid), hwm, n_left))
        t_churn = time.perf_counter() - t0
        time.sleep(2.0)
        rss_end = rss_kib(pid)
        n_end = sessions_open(url)
    finally:
        close_all(clients)
        proc.terminate()
        proc.wait(timeout=15)

    # ---- report
    def pct(a: np.ndarray, q: float) -> float:
        return float(np.percentile(a, q))

    n_s = plan.sessions
    print(f"POST /api/decompose, {REST_CLIENTS} concurrent clients:")
    print(rest_line("(a) no explorer session open", lat_a, rps_a, bad_a) + f"   [{cpu_a}]")
    print(rest_line(f"(b) {n_s} sessions animating", lat_b, rps_b, bad_b) + f"   [{cpu_b}]")
    print(f"  ratio (b)/(a): throughput {rps_b / rps_a:.2f}x, p50 {np.median(lat_b) / np.median(lat_a):.2f}x, "
          f"p99 {pct(lat_b, 99) / pct(lat_a, 99):.2f}x")
    print()
    print("slider round trip of a probe session (y1 sent → new contact table received):")
    print(f"  {'idle (nothing else running)':<34} p50 {np.median(rt_idle):>7.1f} ms   p99 {pct(rt_idle, 99):>7.1f} ms"
          f"   ({rt_idle.size} round trips)")
    print(f"  {f'while {n_s} sessions animate':<34} p50 {np.median(rt_anim):>7.1f} ms   p99 {pct(rt_anim, 99):>7.1f} ms"
          f"   ({rt_anim.size} round trips)   [{cpu_probe}]")
    print(f"  ratio animating/idle: p50 {np.median(rt_anim) / np.median(rt_idle):.1f}x, "
          f"p99 {pct(rt_anim, 99) / pct(rt_idle, 99):.1f}x")
    print(f"  frames/s received per animating session (animations are drawn at up to 30): median "
          f"{np.median(fps_probe_phase):.1f} "
          f"during the probe, {np.median(fps_all):.1f} over the probe and REST (b) (min {fps_all.min():.1f})")
    print()
    print(f"animation: {n_s} sessions, frame budget {FRAME_BUDGET.rate:.0f} frames/s in all, at most "
          f"{1 / FRAME_DT:.0f} per session:")
    for label, w in ((f"{plan.window:.0f} s animating, nothing else", alone), ("during REST (b)", during_b)):
        print(f"  {label:<34} frames/s per session median {np.median(w.fps):5.1f} min {w.fps.min():5.1f}; "
              f"{w.drawn_per_s:4.0f} frames/s drawn; {w.frame_ms:.2f} ms server CPU per frame, "
              f"{w.all_in_ms:.2f} ms all-in; {w.bytes_per_frame:.0f} bytes per frame   [server {w.cores:.2f} cores]")
    print("  (per frame: frame(phase) alone, and all-in: the server's CPU over the frames drawn, with the clicks "
          "that restart the animations, the serialising and the relay)")
    print()
    print(f"memory (server RSS, VmRSS of pid {pid}):")

    def mem(label: str, text: str) -> None:
        print(f"  {label:<36} {text}")

    mem("at start (after a REST warm-up)", mib(rss_start))
    mem(f"{n_s + 1} sessions open (idle)", f"{mib(rss_open)}  (+{(rss_open - rss_start) / (n_s + 1):.0f} KiB per "
        f"session; the server reports {n_open} open)")
    mem(f"{n_s} sessions animating", mib(rss_anim))
    mem("all closed", f"the server reports {n_after} open sessions {t_freed:.2f} s after the last close")
    for done, rss, hwm, n_left in churn_rows:
        mem(f"after {done} more opened and closed", f"{mib(rss)}  (+{mib(rss - rss_start)} over the start; peak so "
            f"far {mib(hwm)}; {n_left} open once the wave closed)")
    mem("2 s after the last wave", f"{mib(rss_end)}  ({n_end} open sessions reported)")
    (d0, r0, _, _), (d1, r1, _, _) = churn_rows[0], churn_rows[-1]
    per = (r1 - r0) / (d1 - d0) if d1 > d0 else float("nan")
    print(f"  growth from the first to the last reading: {per:.1f} KiB per session; {plan.churn} sessions in "
          f"{t_churn:.1f} s ({plan.churn / t_churn:.1f} sessions/s; median wave of {plan.wave}: "
          f"{np.median(wave_times):.2f} s)")
    if failures:
        print(f"errors: {failures[:5]}")
    print()
    print(f"{n_s + 1} sessions opened at once in {t_open:.2f} s; whole run {time.perf_counter() - t_run:.0f} s")
    print(summary_line(n_s, alone.fps, during_b.fps, alone.frame_ms, pct(lat_b, 99), pct(lat_a, 99)))
    freed = n_after.startswith("n/a") or (n_after == "0" and n_end == "0")
    ok = not failures and bad_a == 0 and bad_b == 0 and freed
    print(f"classroom: {'OK' if ok else 'FAIL'} (every REST reply 200, every session freed, no client error)")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
