"""Latency of ``POST /api/decompose`` over real HTTP, next to the in-process engine, in one run.

Run as ``python bench/bench_api.py [--quick]``.  The script starts
``grasp-explorer serve`` in a subprocess on a free loopback port (so the
client's Python does not share the server's GIL), then for every preset in
``models/`` measures, with the model posted in full (``{"model": …}``):

* sequential: one keep-alive client, one request at a time — median and p99;
* concurrent: 16 clients (threads, one keep-alive connection each) — median,
  p99 and requests per second over the whole batch;
* in-process, in this process: ``decompose`` alone, and the whole server-side
  pipeline without HTTP (validate the body, build the system, decompose,
  ``to_dict``, orjson) — medians;

and prints the ratio HTTP / in-process, which is the cost of HTTP, uvicorn and
FastAPI.  Medians and p99 because latencies are right-skewed; everything is
measured in the same run on the same machine.

Then the bounds on engine work (deadlines, worker processes, admission control), on two
more servers (``build_app(explorer=False)`` in subprocesses, default settings):

* the worker hop: small requests (a §7 preset: decompose, command, optimize) as served
  (in the server process) next to the same requests through a worker process (a server
  with ``in_process_components=0``): medians and their ratio, the cost of the hop;
* 45 clients posting the issue's heavy request (a 200-contact / 200-joint model,
  ``space: "A"``, 64 facets, ``compare``) for a few seconds, honouring Retry-After:
  how many were admitted and refused, and the p50 / p99 of ``GET /api/health`` and of a
  small decompose meanwhile;
* resident memory (RSS, and PSS, which counts shared pages once) of the server and its
  workers at idle before the load and after it.
"""

from __future__ import annotations

import argparse
import json
import os
import socket
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import httpx  # noqa: E402
import numpy as np  # noqa: E402
import orjson  # noqa: E402

from grasp_explorer.api.schemas import DecomposeRequest  # noqa: E402
from grasp_explorer.engine import decompose, load_model  # noqa: E402
from grasp_explorer.engine.random_systems import random_model  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
MODELS = sorted((ROOT / "models").glob("*.json"))
SECTION7 = "bicchi_7_"
P50_TARGET_MS = 3.0
CONCURRENCY = 16
HEAVY_CLIENTS = 45
#: A server of the API alone with the given ApiSettings fields (JSON in argv[2]) on port argv[1].
SERVE_API = """
import json, os, sys
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
import uvicorn
from grasp_explorer.api import ApiSettings
from grasp_explorer.main import build_app
app = build_app(ApiSettings(**json.loads(sys.argv[2])), explorer=False)
uvicorn.run(app, host="127.0.0.1", port=int(sys.argv[1]), log_level="warning")
"""
#: Heavy clients in a process of their own (see its docstring).
HEAVY_LOAD = ROOT / "bench" / "heavy_clients.py"


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def start_server(port: int, settings: dict | None = None) -> subprocess.Popen:
    """``grasp-explorer serve`` (or, with ``settings``, the API alone with those ApiSettings fields)."""
    cmd = ([sys.executable, "-m", "grasp_explorer.cli", "serve", "--port", str(port)] if settings is None
           else [sys.executable, "-c", SERVE_API, str(port), json.dumps(settings)])
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            env={**os.environ, "OPENBLAS_NUM_THREADS": "1"})
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline:
        try:
            if httpx.get(f"http://127.0.0.1:{port}/api/health", timeout=1).status_code == 200:
                return proc
        except httpx.HTTPError:
            time.sleep(0.1)
    proc.kill()
    raise RuntimeError("the server did not start")


def timed(fn, n: int) -> np.ndarray:
    for _ in range(min(20, n)):
        fn()
    out = np.empty(n)
    for i in range(n):
        t0 = time.perf_counter_ns()
        fn()
        out[i] = time.perf_counter_ns() - t0
    return out / 1e6  # ms


def in_process(raw: dict, n: int) -> tuple[float, float]:
    system = load_model(raw)

    def pipeline():
        body = DecomposeRequest.model_validate_json(json.dumps({"model": raw}))
        orjson.dumps(decompose(load_model(body.model)).to_dict())  # as the server serialises

    return float(np.median(timed(lambda: decompose(system), n))), float(np.median(timed(pipeline, n)))


def sequential(url: str, body: bytes, n: int) -> np.ndarray:
    with httpx.Client(base_url=url, headers={"content-type": "application/json"}) as c:
        def one():
            r = c.post("/api/decompose", content=body)
            assert r.status_code == 200, r.text
        return timed(one, n)


def concurrent(url: str, body: bytes, per_client: int) -> tuple[np.ndarray, float]:
    def client(_):
        lat = []
        with httpx.Client(base_url=url, headers={"content-type": "application/json"}) as c:
            c.post("/api/decompose", content=body)  # connect and warm up
            for _ in range(per_client):
                t0 = time.perf_counter_ns()
                r = c.post("/api/decompose", content=body)
                lat.append((time.perf_counter_ns() - t0) / 1e6)
                assert r.status_code == 200
        return lat

    t0 = time.perf_counter()
    with ThreadPoolExecutor(max_workers=CONCURRENCY) as pool:
        lats = [x for part in pool.map(client, range(CONCURRENCY)) for x in part]
    wall = time.perf_counter() - t0
    return np.asarray(lats), len(lats) / wall


# -- the bounds on engine work --

def _tree(root: int) -> list[int]:
    """``root`` and its descendants (the server, the fork server, the workers), from /proc."""
    parents = {}
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                with open(f"/proc/{entry}/stat") as f:
                    parents[int(entry)] = int(f.read().rsplit(")", 1)[1].split()[1])
            except OSError:
                pass
    found, frontier = [root], [root]
    while frontier:
        frontier = [pid for pid, ppid in parents.items() if ppid in frontier]
        found += frontier
    return found


def memory(root: int) -> tuple[float, float, int]:
    """RSS and PSS (MiB) of a server and its workers, and how many processes."""
    rss = pss = 0.0
    pids = _tree(root)
    for pid in pids:
        try:
            with open(f"/proc/{pid}/statm") as f:
                rss += int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20
            with open(f"/proc/{pid}/smaps_rollup") as f:
                pss += next(int(line.split()[1]) for line in f if line.startswith("Pss:")) / 1024
        except (OSError, StopIteration):
            pass
    return rss, pss, len(pids)


def hop(n: int) -> None:
    """Small requests served in the server process next to the same through a worker (the two servers
    in turn, so that both see the same machine)."""
    ports = free_port(), free_port()
    servers = [start_server(ports[0], {}), start_server(ports[1], {"in_process_components": 0})]
    pid = "bicchi_7_3_three_joint_limb"
    model = json.loads((ROOT / "models" / f"{pid}.json").read_text())
    cases = (("/api/decompose", {"preset": pid}), ("/api/command", {"preset": pid, "y": [1.0, 0.0]}),
             ("/api/optimize", {"preset": pid}), ("/api/decompose", {"model": model}))
    clients = [httpx.Client(base_url=f"http://127.0.0.1:{p}", headers={"content-type": "application/json"})
               for p in ports]
    try:
        print(f"{'small requests (' + pid + ')':<48} | {'in-process':>10} {'via worker':>10} {'ratio':>6}")
        for path, body in cases:
            data = json.dumps(body).encode()
            times = np.empty((n, 2))
            for i in range(-min(20, n), n):  # warm-up first
                for k, c in enumerate(clients):
                    t0 = time.perf_counter_ns()
                    r = c.post(path, content=data)
                    if i >= 0:
                        times[i, k] = (time.perf_counter_ns() - t0) / 1e6
                    assert r.status_code == 200, r.text
            here, there = np.median(times, axis=0)
            label = f"POST {path} ({'preset' if 'preset' in body else 'model'})"
            print(f"{label:<48} | {here:>9.2f}m {there:>9.2f}m {there / here:>5.2f}x")
    finally:
        for c in clients:
            c.close()
        for proc in servers:
            proc.terminate()
            proc.wait(timeout=20)


#: The heavy loads: (what, route, body).
HEAVY_BODIES = {
    "optimize": ("the heavy request", "/api/optimize",
                 {"model": random_model(1, 200, 200), "space": "A", "facets": 64, "compare": True}),
    "export": ("an export of a 100-contact model with a 2000-sample transient", "/api/export/html",
               {"model": random_model(4, 100, 30), "options": {"transient": True, "samples": 2000}}),
}


def export_times(n: int) -> None:
    """``POST /api/export/html`` of a preset on a fresh server: the first export (the pool starts, its
    worker imports Viser and starts its private server) and the next ones (that worker again)."""
    port = free_port()
    proc = start_server(port, {})
    try:
        with httpx.Client(base_url=f"http://127.0.0.1:{port}", timeout=60) as c:
            times = []
            for _ in range(n + 1):
                t0 = time.perf_counter()
                r = c.post("/api/export/html", json={"preset": "bicchi_7_2_two_joint_hand"})
                times.append((time.perf_counter() - t0) * 1e3)
                assert r.status_code == 200, r.text
        print(f"POST /api/export/html (bicchi_7_2_two_joint_hand, {len(r.content) / 1e6:.2f} MB, in a worker): "
              f"first {times[0]:.0f} ms, then median {np.median(times[1:]):.0f} ms of {n} "
              f"(ratio {times[0] / np.median(times[1:]):.1f}x)")
    finally:
        proc.terminate()
        proc.wait(timeout=20)


def heavy_load(seconds: float, kind: str = "optimize") -> None:
    """45 clients posting a heavy request (``kind``: the issue's optimisation, or an export); /api/health
    and a small decompose timed meanwhile, on the loaded server and, in turn, on an idle one (what the
    machine itself allows)."""
    import http.client

    port, ref_port = free_port(), free_port()
    proc, ref = start_server(port, {}), start_server(ref_port, {})
    small = json.dumps({"preset": "bicchi_7_3_three_joint_limb"}).encode()
    what, route, body = HEAVY_BODIES[kind]
    heavy = json.dumps(body).encode()
    try:
        time.sleep(1.0)
        before = memory(proc.pid)
        clients = subprocess.Popen([sys.executable, str(HEAVY_LOAD), str(port), str(HEAVY_CLIENTS), str(seconds),
                                    "--leave", "--path", route], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                   cwd=ROOT)
        clients.stdin.write(heavy)
        clients.stdin.close()
        clients.stdout.readline()
        conns = {name: http.client.HTTPConnection("127.0.0.1", p, timeout=30)
                 for name, p in (("loaded", port), ("idle", ref_port))}
        lat: dict[tuple[str, str], list[float]] = {}
        peak = 0.0
        stop = time.monotonic() + seconds
        while time.monotonic() < stop:
            for server, conn in conns.items():
                for name, method, path, body in (("GET /api/health", "GET", "/api/health", None),
                                                 ("POST /api/decompose (preset)", "POST", "/api/decompose", small)):
                    t0 = time.perf_counter()
                    conn.request(method, path, body, {"content-type": "application/json"})
                    r = conn.getresponse()
                    r.read()
                    lat.setdefault((name, server), []).append((time.perf_counter() - t0) * 1e3)
                    assert r.status == 200, r.status
            if len(lat[("GET /api/health", "loaded")]) % 25 == 0:
                peak = max(peak, memory(proc.pid)[0])
            time.sleep(0.01)
        statuses = [a[0] for a in json.loads(clients.stdout.readline())]
        clients.wait(30)
        time.sleep(1.5)  # the cancelled computations' workers replaced, the load over
        after = memory(proc.pid)
        counts = {s: statuses.count(s) for s in sorted(set(statuses), key=str)}
        print(f"{HEAVY_CLIENTS} clients x {seconds:g} s of {what} ({route}, {len(heavy) // 1000} kB; 10 s deadline, "
              f"max_heavy 2, 2 workers): answers {counts}")
        print(f"  {'':<30} {'under the load':>24}   {'idle server, same time':>24}")
        for name in ("GET /api/health", "POST /api/decompose (preset)"):
            cells = [f"p50 {np.median(v):6.2f}  p99 {np.percentile(v, 99):6.2f} ms"
                     for v in (lat[(name, "loaded")], lat[(name, "idle")])]
            print(f"  {name:<30} {cells[0]:>24}   {cells[1]:>24}")
        ratios = [np.percentile(lat[(name, "loaded")], 99) / np.percentile(lat[(name, "idle")], 99)
                  for name in ("GET /api/health", "POST /api/decompose (preset)")]
        print(f"  ({len(lat[('GET /api/health', 'loaded')])} requests of each; p99 under the load / on the idle "
              f"server: health {ratios[0]:.1f}x, decompose {ratios[1]:.1f}x)")
        print(f"  memory at idle before the load: RSS {before[0]:.0f} MiB, PSS {before[1]:.0f} MiB ({before[2]} "
              f"process{'es' if before[2] > 1 else ''}); peak RSS during it {peak:.0f} MiB; at idle after it: "
              f"RSS {after[0]:.0f} MiB, PSS {after[1]:.0f} MiB ({after[2]} processes)")
    finally:
        for p in (proc, ref):
            p.terminate()
            p.wait(timeout=20)


def presets_table(n_seq: int, n_conc: int, n_local: int) -> None:
    """Every preset's decompose over HTTP next to the engine in this process."""
    port = free_port()
    proc = start_server(port)
    url = f"http://127.0.0.1:{port}"
    print(f"server: grasp-explorer serve on {url} (subprocess); client: httpx, keep-alive; "
          f"OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS')}; CPUs {os.cpu_count()}")
    print(f"sequential: {n_seq} requests; concurrent: {CONCURRENCY} clients x {n_conc}; in-process: {n_local} runs")
    print()
    head = (f"{'preset':<28}{'bytes':>7} | {'engine':>8} {'pipeline':>9} | {'seq p50':>8} {'seq p99':>8} "
            f"{'HTTP/pipe':>9} {'HTTP/eng':>9} | {'16c p50':>8} {'16c p99':>8} {'req/s':>7}")
    print(head)
    print("-" * len(head))
    worst = 0.0
    try:
        for path in MODELS:
            raw = json.loads(path.read_text())
            body = json.dumps({"model": raw}).encode()
            eng, pipe = in_process(raw, n_local)
            seq = sequential(url, body, n_seq)
            conc, rps = concurrent(url, body, n_conc)
            p50 = float(np.median(seq))
            if path.stem.startswith(SECTION7):
                worst = max(worst, p50)
            print(f"{path.stem:<28}{len(body):>7} | {eng:>7.3f}m {pipe:>8.3f}m | {p50:>7.2f}m "
                  f"{np.percentile(seq, 99):>7.2f}m {p50 / pipe:>8.1f}x {p50 / eng:>8.1f}x | "
                  f"{np.median(conc):>7.2f}m {np.percentile(conc, 99):>7.2f}m {rps:>7.0f}")
    finally:
        proc.terminate()
        proc.wait(timeout=10)
    print()
    print("(m = milliseconds; engine = decompose() alone; pipeline = validate + build + decompose + to_dict + JSON)")
    print(f"§7 presets sequential p50 < {P50_TARGET_MS} ms: {'PASS' if worst < P50_TARGET_MS else 'FAIL'} "
          f"(worst {worst:.2f} ms)")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="few requests (a smoke test)")
    ap.add_argument("--bounds", action="store_true", help="only the bounds on engine work (hop, load, memory)")
    args = ap.parse_args()
    n_seq, n_conc, n_local = (30, 5, 50) if args.quick else (400, 40, 2000)
    n_hop, load_seconds = (30, 3.0) if args.quick else (300, 8.0)
    if not args.bounds:
        presets_table(n_seq, n_conc, n_local)
        print()
    print("Bounds on engine work (API-only servers, default settings)")
    hop(n_hop)
    print()
    heavy_load(load_seconds)
    print()
    heavy_load(load_seconds, "export")
    print()
    export_times(3 if args.quick else 10)
    return 0


if __name__ == "__main__":
    sys.exit(main())
