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

ROOT = Path(__file__).resolve().parent.parent
MODELS = sorted((ROOT / "models").glob("*.json"))
SECTION7 = "bicchi_7_"
P50_TARGET_MS = 3.0
CONCURRENCY = 16


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def start_server(port: int) -> subprocess.Popen:
    proc = subprocess.Popen(
        [sys.executable, "-m", "grasp_explorer.cli", "serve", "--port", str(port)], cwd=ROOT,
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env={**os.environ, "OPENBLAS_NUM_THREADS": "1"},
    )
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


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="few requests (a smoke test)")
    args = ap.parse_args()
    n_seq, n_conc, n_local = (30, 5, 50) if args.quick else (400, 40, 2000)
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
    return 0


if __name__ == "__main__":
    sys.exit(main())
