"""Benchmark of the robot presets: pose + ``load_model`` + ``decompose``, and a configuration edit.

Run as ``python bench/bench_robots.py [--quick]``.  For each robot preset (``models/*.json`` with a
``robot`` section), in one run on one machine:

1. **cached**: ``decompose(load_model(document))`` with the URDF already parsed (what every request
   after the first costs), and its parts: validating the document, ``pose_robot`` (the URDF posed and
   expanded into a version-1 model), ``load_model``, ``decompose``;
2. **cold**: the same with the engine's URDF cache cleared before every call (the URDF parsed again
   by lxml and yourdfpy: the first request for a robot in a running server);
3. **first call in a fresh process**: a subprocess imports the engine, then times its first
   ``decompose(load_model(path))`` (lazy imports of yourdfpy and lxml included), a few processes;
4. **version 1 of the same size**: the expanded model (the same links, joints and contacts, no
   ``robot``) loaded and decomposed, and the ratio robot / version 1: what the robot section costs;
5. **edit**: ``repose`` (a joint slider moved: the contacts carried with their links) + ``load_model`` +
   ``decompose``, the joint moved back and forth by 0.01 rad.

Medians of many runs (GC paused, after warm-up: see ``bench_decompose.py``, whose ``measure`` this
uses), p10 and p90.  The aims (issue 25): under 2 ms for the Allegro presets and 5 ms for the human
(cached, pose + load + decompose), an edit under 30 ms; reported as PASS/FAIL, not enforced.
"""

from __future__ import annotations

import argparse
import gc
import json
import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Callable, Optional, Sequence

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # before numpy (see bench_decompose.py)

import numpy as np  # noqa: E402

from bench_decompose import FULL, QUICK, Budget, Stats, environment, fmt_time, measure  # noqa: E402
from grasp_explorer.engine import decompose, load_model  # noqa: E402
from grasp_explorer.engine import urdf as urdf_module  # noqa: E402
from grasp_explorer.engine.model import Model  # noqa: E402
from grasp_explorer.engine.robot import pose_robot, repose  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
MODELS_DIR = ROOT / "models"
#: Aims (ms, cached pose + load_model + decompose) by preset name prefix; an edit's aim.
AIMS_MS = {"allegro_": 2.0, "human_": 5.0}
EDIT_AIM_MS = 30.0
FULL_PROCESSES, QUICK_PROCESSES = 5, 1
#: Cold runs re-parse the URDF each time (milliseconds each): a smaller budget.
FULL_COLD = Budget(seconds=1.0, max_runs=200, min_runs=5, warmup=1)
QUICK_COLD = Budget(seconds=0.05, max_runs=20, min_runs=2, warmup=1)

FIRST_CALL = """
import os, sys, time
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
from grasp_explorer.engine import decompose, load_model
start = time.perf_counter_ns()
decompose(load_model(sys.argv[1]))
print(time.perf_counter_ns() - start)
"""


def measure_pair(a: Callable[[], object], b: Callable[[], object], budget: Budget) -> dict[str, Stats]:
    """``a`` and ``b`` timed in turn (a, b, a, b, ...), wall clock and this thread's CPU time, GC paused:
    both see the same load from other processes, so their ratio holds on a busy machine (the CPU time
    leaves out the time other processes held the core)."""
    for _ in range(budget.warmup):
        a()
        b()
    wall: dict[str, list[int]] = {"a": [], "b": []}
    cpu: dict[str, list[int]] = {"a": [], "b": []}
    enabled = gc.isenabled()
    gc.disable()
    try:
        deadline = time.perf_counter_ns() + int(budget.seconds * 1e9)
        while len(wall["a"]) < budget.max_runs and (len(wall["a"]) < budget.min_runs or time.perf_counter_ns() < deadline):
            for key, fn in (("a", a), ("b", b)):
                c0, w0 = time.thread_time_ns(), time.perf_counter_ns()
                fn()
                wall[key].append(time.perf_counter_ns() - w0)
                cpu[key].append(time.thread_time_ns() - c0)
    finally:
        if enabled:
            gc.enable()
    return {f"{k}_{kind}": Stats(np.asarray(v[k], dtype=float)) for kind, v in (("wall", wall), ("cpu", cpu)) for k in v}


def robot_presets() -> list[Path]:
    out = []
    for path in sorted(MODELS_DIR.glob("*.json")):
        if "robot" in json.loads(path.read_text(encoding="utf-8")):
            out.append(path)
    return out


def clear_urdf_cache() -> None:
    with urdf_module._CACHE_LOCK:
        urdf_module._CACHE.clear()


def first_calls(path: Path, processes: int) -> Stats:
    samples = []
    for _ in range(processes):
        out = subprocess.run([sys.executable, "-c", FIRST_CALL, str(path)], cwd=ROOT, capture_output=True, text=True,
                             check=True, env={**os.environ, "OPENBLAS_NUM_THREADS": "1"})
        samples.append(int(out.stdout.split()[-1]))
    return Stats(np.asarray(samples, dtype=float))


def edit_joint(model: Model) -> str:
    """The joint a slider moves: the first actuated joint that moves a contact (the most visible edit)."""
    system = load_model(model)
    moving = [n for k, n in enumerate(system.joint_names) if np.any(system.J[:, k])]
    return moving[0] if moving else system.joint_names[0]


def span(s: Stats) -> str:
    return f"{fmt_time(s.median):>9} [{fmt_time(s.p10)} – {fmt_time(s.p90)}]"


def bench_preset(path: Path, budget: Budget, cold_budget: Budget, processes: int) -> dict:
    document = json.loads(path.read_text(encoding="utf-8"))
    model = Model.model_validate(document)
    posed = pose_robot(model)
    v1 = posed.expanded.model_dump(exclude_none=True)
    system = load_model(document)
    dims = decompose(system).dims
    out = {"name": path.stem, "dims": dims}
    pair = measure_pair(lambda: decompose(load_model(document)), lambda: decompose(load_model(v1)), budget)
    out["cached"], out["v1"] = pair["a_wall"], pair["b_wall"]
    out["cached_cpu"], out["v1_cpu"] = pair["a_cpu"], pair["b_cpu"]
    out["validate"] = measure(lambda: Model.model_validate(document), budget)
    out["pose"] = measure(lambda: pose_robot(model), budget)
    out["load"] = measure(lambda: load_model(document), budget)
    out["decompose"] = measure(lambda: decompose(system), budget)

    def cold() -> None:
        clear_urdf_cache()
        decompose(load_model(document))

    out["cold"] = measure(cold, cold_budget)
    out["first"] = first_calls(path, processes)
    joint = edit_joint(model)
    value = float(model.robot.configuration.get(joint, 0.0))
    state = {"sign": 1.0, "model": model}

    def edit() -> None:  # the slider moved by 0.01 rad one way, then back
        state["sign"] = -state["sign"]
        moved = repose(state["model"], {joint: value + 0.005 + 0.005 * state["sign"]})
        decompose(load_model(moved))
        state["model"] = moved

    out["edit"] = measure(edit, budget)
    out["edit_joint"] = joint
    return out


def report(rows: Sequence[dict]) -> list[str]:
    lines = []
    head = (f"{'preset':<26} {'t':>3} {'q':>3} {'e':>3} {'p':>3}  {'cached: pose+load+decompose':>33} {'(CPU)':>9}  "
            f"{'cold (URDF parsed)':>33}  {'first call, fresh process':>27}  {'v1 same size':>12} {'(CPU)':>9}  "
            f"{'ratio':>5} {'(CPU)':>6}")
    lines += [head, "-" * len(head)]
    for r in rows:
        d = r["dims"]
        lines.append(f"{r['name']:<26} {d['t']:>3} {d['q']:>3} {d['e']:>3} {d['p']:>3}  {span(r['cached']):>33} "
                     f"{fmt_time(r['cached_cpu'].median):>9}  {span(r['cold']):>33}  "
                     f"{fmt_time(r['first'].median):>13} ({r['first'].runs} proc.)  {fmt_time(r['v1'].median):>12} "
                     f"{fmt_time(r['v1_cpu'].median):>9}  {r['cached'].median / r['v1'].median:>4.2f}× "
                     f"{r['cached_cpu'].median / r['v1_cpu'].median:>4.2f}×")
    lines.append("")
    lines.append(f"{'parts (cached medians)':<26} {'validate':>10} {'pose_robot':>11} {'load_model':>11} {'decompose':>10}"
                 f"   {'edit: repose+load+decompose':>30} (joint)")
    for r in rows:
        lines.append(f"{r['name']:<26} {fmt_time(r['validate'].median):>10} {fmt_time(r['pose'].median):>11} "
                     f"{fmt_time(r['load'].median):>11} {fmt_time(r['decompose'].median):>10}   {span(r['edit']):>30} "
                     f"({r['edit_joint']})")
    return lines


def summary(rows: Sequence[dict]) -> list[str]:
    lines = []
    for prefix, aim in AIMS_MS.items():
        mine = [r for r in rows if r["name"].startswith(prefix)]
        label = f"{prefix.rstrip('_')} presets, cached pose + load_model + decompose < {aim:g} ms: "
        if not mine:
            lines.append(label + "FAIL (no such preset)")
            continue
        worst = max(r["cached"].median for r in mine)
        cpu = max(r["cached_cpu"].median for r in mine)
        lines.append(label + ("PASS" if worst < aim * 1e6 else "FAIL") + f" (worst {fmt_time(worst)}; CPU time "
                     f"{fmt_time(cpu)})")
    worst_edit = max((r["edit"].median for r in rows), default=float("inf"))
    lines.append(f"robot presets, edit (repose + load_model + decompose) < {EDIT_AIM_MS:g} ms: "
                 + ("PASS" if worst_edit < EDIT_AIM_MS * 1e6 else "FAIL") + f" (worst {fmt_time(worst_edit)})")
    return lines


def main(argv: Optional[Sequence[str]] = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="few repetitions, one fresh process (a smoke test)")
    args = parser.parse_args(argv)
    budget, cold_budget, processes = ((QUICK, QUICK_COLD, QUICK_PROCESSES) if args.quick
                                      else (FULL, FULL_COLD, FULL_PROCESSES))
    started = time.perf_counter()
    print("Grasp Explorer — robot presets benchmark" + (" (--quick: timings are indicative only)" if args.quick else ""))
    print("cached = the URDF parsed once (every request after the first); cold = the URDF cache cleared before "
          "each call; first call = a fresh process's first decompose(load_model(path)), imports of the engine done;")
    print("v1 same size = the expanded model (same links, joints, contacts; no robot section) loaded and decomposed, "
          "timed in turn with the cached call; ratio = cached / v1; (CPU) = this thread's CPU time (medians)")
    print()
    print("Environment")
    for line in environment():
        print("  " + line)
    print()
    rows = []
    for path in robot_presets():
        rows.append(bench_preset(path, budget, cold_budget, processes))
        print(f"  measured {path.stem}", flush=True)
    print()
    for line in report(rows):
        print(line)
    print()
    print("Targets")
    for line in summary(rows):
        print("  " + line)
    print(f"\n(total benchmark time {time.perf_counter() - started:.1f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
