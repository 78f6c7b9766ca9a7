"""Throughput of parameter sweeps (points per second): one point at a time, batched, and on Dask.

Run as ``python bench/bench_sweep.py [--quick]``.  Everything is measured in one
run, on one machine, on the same sweeps, and printed as one table:

* sweeps: a ``contact_surface`` sweep of one contact over the object of
  ``bicchi_7_1_simple_gripper`` (3 soft fingers, 1 joint, t = 12) and of
  ``three_finger_power_grasp`` (10 contacts, 11 joints, t = 36), outputs
  ``dims properties t_p``; and the gripper's sweep with ``optimal`` too (the §6
  QP, solved one point at a time on every path, dominates);
* modes:

  (a) serial, one point at a time: ``evaluate(plan, batched=False)``
      (``load_model`` + ``decompose`` per point, the reference path);
  (b) serial, batched: ``evaluate(plan, batched=True)`` (the vectorised path);
  (c) Dask, 1 worker, and (d) Dask, 2 workers: ``run_sweep`` (batched chunks,
      default chunk size), each twice: on a ``LocalCluster`` that is already
      running (``scheduler=`` its address, warmed up by one untimed run, so the
      workers have imported the engine and planned the sweep), and as a user runs
      it, ``run_sweep(workers=N)``, which starts and closes its own cluster
      ("incl. start-up"; with ``--quick`` on the first sweep only);

  (a) and (b) time ``evaluate`` only (the plan is built once, untimed); the
  Dask modes time the whole ``run_sweep`` call (resolving the preset, planning,
  client, tasks, gathering the rows);
* medians over repeated runs (after a warm-up; the garbage collector paused),
  with the fastest and slowest run, points per second from the median, and the
  ratio to (a);
* a check that the modes give the same table: (b), (c) and (d) the same rows
  exactly, (a) the same up to rounding (``t_p`` relative 1e-7);
* the environment (as printed by ``bench_decompose.py``), the Dask versions and
  the start-up time of the local clusters.

The machine is shared (2 cores): the load average is printed at the start and at
the end; with other processes running, the Dask figures (several processes)
suffer more than the serial ones.  Workers inherit ``OPENBLAS_NUM_THREADS=1``.
"""

from __future__ import annotations

import argparse
import logging
import math
import os
import sys
import time
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Optional

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # before numpy is imported, inherited by the workers

ROOT = Path(__file__).resolve().parent.parent
for _path in (ROOT, ROOT / "bench"):
    if str(_path) not in sys.path:
        sys.path.insert(0, str(_path))


from bench_decompose import Budget, Stats, environment, fmt_time, measure  # noqa: E402
from grasp_explorer.engine.sweep import evaluate  # noqa: E402
from grasp_explorer.sweeps import _plan_of, resolve_base, run_sweep  # noqa: E402

DIMS = ["dims", "properties", "t_p"]


def sweeps(quick: bool) -> list[tuple[str, dict]]:
    """The benchmarked sweeps (fewer points with ``--quick``)."""
    n = (lambda full, q: q if quick else full)  # noqa: E731
    return [
        ("gripper surface (t=12, q=1)", {
            "base": {"preset": "bicchi_7_1_simple_gripper"},
            "parameters": [{"kind": "contact_surface", "contact": "c1"}],
            "sampling": {"points": n(3000, 400)}, "outputs": DIMS}),
        ("power grasp surface (t=36, q=11)", {
            "base": {"preset": "three_finger_power_grasp"},
            "parameters": [{"kind": "contact_surface", "contact": "index_tip"}],
            "sampling": {"points": n(1500, 200)}, "outputs": DIMS}),
        ("gripper surface + optimal", {
            "base": {"preset": "bicchi_7_1_simple_gripper"},
            "parameters": [{"kind": "contact_surface", "contact": "c1"}],
            "sampling": {"points": n(300, 40)}, "outputs": DIMS + ["optimal"]}),
    ]


@dataclass(frozen=True)
class Budgets:
    serial: Budget  # (a), (b)
    warm: Budget  # Dask on a running cluster
    cold: Budget  # Dask with its own cluster


FULL = Budgets(serial=Budget(seconds=3.0, max_runs=9, min_runs=3, warmup=0),
               warm=Budget(seconds=3.0, max_runs=9, min_runs=3, warmup=1),
               cold=Budget(seconds=0.0, max_runs=3, min_runs=3, warmup=0))
QUICK = Budgets(serial=Budget(seconds=0.0, max_runs=1, min_runs=1, warmup=0),
                warm=Budget(seconds=0.0, max_runs=1, min_runs=1, warmup=1),
                cold=Budget(seconds=0.0, max_runs=1, min_runs=1, warmup=0))

MODES = (
    ("a", "serial, one at a time"),
    ("b", "serial, batched"),
    ("c", "Dask 1 worker (running)"),
    ("d", "Dask 2 workers (running)"),
    ("c'", "Dask 1 worker incl. start-up"),
    ("d'", "Dask 2 workers incl. start-up"),
)


@dataclass
class Result:
    stats: Stats
    rows: list[dict]


def timed(fn: Callable[[], list[dict]], budget: Budget) -> Result:
    """``measure`` that also keeps the rows of the last run (for the agreement check)."""
    box: list = []

    def call():
        box[:] = [fn()]

    return Result(measure(call, budget), box[0])


def local_cluster(n_workers: int):
    """A cluster like run_sweep's own (processes, one thread each, no dashboard)."""
    from dask.distributed import LocalCluster

    return LocalCluster(n_workers=n_workers, threads_per_worker=1, processes=True, dashboard_address=None,
                        silence_logs=40)


def same_rows(a: list[dict], b: list[dict], rtol: float = 0.0) -> Optional[str]:
    """None when the tables agree, else the first difference."""
    if len(a) != len(b):
        return f"{len(a)} rows vs {len(b)}"
    for x, y in zip(a, b):
        if list(x) != list(y):
            return f"point {x.get('point')}: columns differ"
        tp = max([abs(v) for k, v in x.items() if k.startswith("t_p.") and isinstance(v, float)] + [0.0])
        for k, u in x.items():
            v = y[k]
            if isinstance(u, float) and isinstance(v, float):
                if math.isnan(u) and math.isnan(v):
                    continue
                ok = u == v if not rtol else math.isclose(u, v, rel_tol=rtol,
                                                          abs_tol=rtol * tp if k.startswith("t_p.") else 1e-10)
            else:
                ok = u == v
            if not ok:
                return f"point {x['point']}, {k}: {u!r} vs {v!r}"
    return None


def cell(stats: Stats) -> str:
    lo, hi = fmt_time(float(stats.samples.min())), fmt_time(float(stats.samples.max()))
    return f"{fmt_time(stats.median):>9} [{lo} – {hi}]"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="few points and one run per mode (a smoke test)")
    args = ap.parse_args()
    budgets = QUICK if args.quick else FULL
    t_start = time.perf_counter()

    import dask
    import distributed

    # Quiet Dask: overlapping clusters restore each other's log levels on close (INFO lines), and a
    # scheduler whose HTTP port 8787 is taken (by the running clusters) warns and picks another.
    logging.getLogger("distributed").setLevel(logging.ERROR)
    warnings.filterwarnings("ignore", message="Port 8787 is already in use", category=UserWarning)
    print("Grasp Explorer — sweep throughput (points per second; medians [fastest – slowest run])")
    for line in environment():
        print(f"  {line}")
    print(f"  dask {dask.__version__}, distributed {distributed.__version__}")
    startup = {}
    clusters = {}
    for n in (1, 2):
        t0 = time.perf_counter()
        clusters[n] = local_cluster(n)
        startup[n] = time.perf_counter() - t0
    print("  LocalCluster start-up (untimed below for the 'running' modes): "
          + ", ".join(f"{n} worker{'s' if n > 1 else ''} {startup[n]:.2f} s" for n in (1, 2)))
    print()
    head = (f"{'sweep':<34}{'points':>7}  {'mode':<34}{'runs':>5}  {'median [min – max]':<30}"
            f"{'points/s':>10}{'× (a)':>8}")
    print(head)
    print("-" * len(head))
    checks = []
    try:
        for label, spec in sweeps(args.quick):
            p = _plan_of(resolve_base(spec))
            n = p.n_points
            warm = min(n, 40)  # warm-up: lazy imports, the QP solvers' first calls (also infeasible ones)
            evaluate(p, 0, warm, batched=False)
            evaluate(p, 0, warm, batched=True)
            res: dict[str, Result] = {
                "a": timed(lambda: evaluate(p, batched=False), budgets.serial),
                "b": timed(lambda: evaluate(p, batched=True), budgets.serial),
            }
            for key, workers in (("c", 1), ("d", 2)):
                addr = clusters[workers].scheduler_address
                res[key] = timed(lambda: run_sweep(spec, scheduler=addr, progress=False).rows, budgets.warm)
            for key, workers in (("c'", 1), ("d'", 2)):
                if args.quick and checks:  # --quick: the start-up is measured on the first sweep only
                    continue
                res[key] = timed(lambda: run_sweep(spec, workers=workers, progress=False).rows, budgets.cold)
            base = n / (res["a"].stats.median / 1e9)
            for i, (key, name) in enumerate(MODES):
                if key not in res:
                    print(f"{'':<34}{'':>7}  ({key}) {name:<29}{'':>5}  (not run with --quick)")
                    continue
                s = res[key].stats
                rate = n / (s.median / 1e9)
                print(f"{label if i == 0 else '':<34}{n if i == 0 else '':>7}  ({key}) {name:<29}{s.runs:>5}  "
                      f"{cell(s):<30}{rate:>10.0f}{rate / base:>7.2f}×")
            problems = [f"(a) vs (b): {d}" for d in [same_rows(res["a"].rows, res["b"].rows, rtol=1e-7)] if d]
            problems += [f"(b) vs ({k}): {d}" for k in ("c", "d", "c'", "d'")
                         if k in res for d in [same_rows(res["b"].rows, res[k].rows)] if d]
            checks.append((label, problems))
            print()
    finally:
        for c in clusters.values():
            c.close()
    print("Agreement of the tables ((b)-(d') exactly, (a) up to rounding):")
    for label, problems in checks:
        print(f"  {label}: " + ("OK" if not problems else "MISMATCH " + "; ".join(problems)))
    if hasattr(os, "getloadavg"):
        print("load average at the end (1/5/15 min): " + " ".join(f"{x:.2f}" for x in os.getloadavg()))
    print(f"total run time {time.perf_counter() - t_start:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
