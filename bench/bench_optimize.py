"""Benchmark of ``optimize`` (§6 optimal active internal forces) across its QP/SOCP solvers.

Run as ``python bench/bench_optimize.py [--quick] [--profile]``.  Everything is
measured in one run, on one machine, and printed as one table:

1. for every preset in ``models/*.json`` and for seeded random systems with
   3, 5, 10, 20 and 30 contacts (:func:`grasp_explorer.engine.random_systems.random_model`
   with hard and soft fingers only, so that every contact has a friction cone,
   and ``n_joints = round(1.2 n_contacts)``; a few seeds per size), the wall time
   of the whole call ``optimize(system, dec, objective="torque", ...)`` and,
   separately, the solver time it reports (``result.solve_time``: the solver
   call(s) including the qpsolvers/clarabel set-up; an infeasible grasp adds a
   second, phase-one solve for the least-violating force), with

   * the linearised (inscribed pyramid, 8 facets) cone and each of the solvers
     ``daqp``, ``quadprog`` and ``clarabel``;
   * the exact second-order cone with ``clarabel``;

   only ``optimize`` is timed (the model is loaded and decomposed once);
2. ``e`` (the number of variables ``y``), the number of linear constraints (and
   of second-order cones for the exact cone), whether the result is feasible,
   and the agreement of the pyramid solvers: the largest relative difference of
   their costs, ``|V_a - V_b| / max(|V_a|, |V_b|, V(y=0))`` (``V(y=0)``, the
   torque cost without active internal force, is the scale of what the
   optimisation can save; it keeps a zero optimum from turning solver
   tolerances into infinite relative errors), "OK" below :data:`COST_RTOL`;
   and, when the pyramid is feasible, that the exact cone costs no more
   (the pyramid is inscribed in the cone, so its feasible set is smaller);
3. where the time of one call goes, on a 10-contact system: solver, constraint
   building, grasp quality (its Ferrari–Canny epsilon is a 6-D convex hull by
   qhull), ``command``, and the rest; ``--profile`` adds a cProfile of the same
   calls (top functions by cumulative time);
4. the numerical environment (as printed by ``bench_decompose.py``).

Timing as in ``bench_decompose.py``: ``time.perf_counter_ns`` around each call,
after warm-up calls (lazy imports, daqp's first call), with the garbage
collector paused, repeated until a time budget or a maximum count is reached (at
least a minimum count); medians and p90 are printed (sub-millisecond wall times
are right-skewed, so means are not).  qpsolvers' warnings (the dense-to-sparse
conversion for clarabel, clarabel's "PrimalInfeasible" on infeasible grasps)
are silenced while timing.

Targets, reported as PASS/FAIL and not enforced (the script exits 0 whenever it
ran): the default solver (:data:`server.engine.optimize.DEFAULT_SOLVER`) takes
less than 1 ms per whole call (median) on every preset (all have at most 10
contacts) and every random system with at most 10 contacts.  BLAS runs single-threaded unless
``OPENBLAS_NUM_THREADS`` is set (see ``bench_decompose.py``).
"""

from __future__ import annotations

import argparse
import cProfile
import gc
import io
import os
import pstats
import sys
import time
import warnings
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Iterator, Optional, Sequence

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # before numpy is imported (see the docstring)

ROOT = Path(__file__).resolve().parent.parent
for _path in (ROOT, ROOT / "bench"):
    if str(_path) not in sys.path:
        sys.path.insert(0, str(_path))

import numpy as np  # noqa: E402

from bench_decompose import Budget, Stats, environment, fmt_time  # noqa: E402
from grasp_explorer.engine import command, decompose, load_model  # noqa: E402
from grasp_explorer.engine.decomposition import Decomposition  # noqa: E402
from grasp_explorer.engine.optimize import (  # noqa: E402
    DEFAULT_SOLVER,
    OptimizationResult,
    _constraints,
    _contact_operators,
    _ferrari_canny,
    contact_operators,
    friction_margins,
    optimize,
)
from grasp_explorer.engine.random_systems import random_model  # noqa: E402
from grasp_explorer.engine.system import System  # noqa: E402

MODELS_DIR = ROOT / "models"
#: ``(n_contacts, n_joints)`` of the random systems (n_joints ≈ 1.2 n_contacts).
RANDOM_SIZES: tuple[tuple[int, int], ...] = tuple((n, round(1.2 * n)) for n in (3, 5, 10, 20, 30))
#: Contact models of the random systems: both have a friction cone (soft fingers also torsion).
RANDOM_MODELS = ("hard_finger", "soft_finger")
FULL_SEEDS: tuple[int, ...] = (0, 1, 2)
QUICK_SEEDS: tuple[int, ...] = (0,)
PYRAMID_SOLVERS: tuple[str, ...] = ("daqp", "quadprog", "clarabel")
#: ``(label, cone, solver)`` of each measured configuration, in table order.
CONFIGS: tuple[tuple[str, str, str], ...] = tuple(
    (f"{s} pyramid", "pyramid", s) for s in PYRAMID_SOLVERS) + (("clarabel exact", "exact", "clarabel"),)
FACETS = 8
OBJECTIVE = "torque"
#: Pyramid solvers "agree" when their costs differ by less than this (relative, see the docstring).
COST_RTOL = 1e-5
#: Target: the default solver's whole call on systems with at most this many contacts.
TARGET_CONTACTS = 10
TARGET_NS = 1_000_000
#: The system of the time breakdown (and of --profile).
BREAKDOWN_SIZE = (10, 12)
BREAKDOWN_SEED = 0


FULL = Budget(seconds=0.5, max_runs=200, min_runs=5, warmup=2)
QUICK = Budget(seconds=0.03, max_runs=10, min_runs=3, warmup=1)


@dataclass
class Measurement:
    """One configuration (cone, solver) on one system."""

    label: str
    cone: str
    solver: str
    whole: Optional[Stats] = None
    solve: Optional[Stats] = None
    result: Optional[OptimizationResult] = None
    error: Optional[str] = None


@dataclass
class Case:
    """One system and its measurements."""

    label: str
    n_contacts: int
    system: System
    dec: Decomposition
    rows: dict[str, tuple[int, int]] = field(default_factory=dict)  # cone -> (linear rows, SOC count)
    runs: list[Measurement] = field(default_factory=list)

    def get(self, cone: str, solver: str) -> Optional[Measurement]:
        return next((m for m in self.runs if m.cone == cone and m.solver == solver), None)


@contextmanager
def quiet_solvers() -> Iterator[None]:
    """Silence qpsolvers' warnings (sparse conversion for clarabel, infeasibility notices)."""
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", module="qpsolvers")
        warnings.filterwarnings("ignore", message=".*Clarabel.*")
        yield


def measure(fn: Callable[[], OptimizationResult], budget: Budget) -> tuple[Stats, Stats, OptimizationResult]:
    """Time ``fn()`` (an ``optimize`` call): whole-call and reported solver times, and the last result."""
    result = None
    for _ in range(budget.warmup):
        result = fn()
    whole: list[int] = []
    solve: list[float] = []
    gc_was_enabled = gc.isenabled()
    gc.disable()
    try:
        deadline = time.perf_counter_ns() + int(budget.seconds * 1e9)
        while len(whole) < budget.max_runs and (len(whole) < budget.min_runs or time.perf_counter_ns() < deadline):
            start = time.perf_counter_ns()
            result = fn()
            whole.append(time.perf_counter_ns() - start)
            solve.append(result.solve_time * 1e9)
    finally:
        if gc_was_enabled:
            gc.enable()
    assert result is not None
    return Stats(np.asarray(whole, float)), Stats(np.asarray(solve, float)), result


def constraint_counts(system: System, cone: str) -> tuple[int, int]:
    """``(linear rows, second-order cones)`` of the problem ``optimize`` builds (f_min = 0, no f_max)."""
    cons = _constraints(contact_operators(system), cone, FACETS, 0.0, None)
    return int(cons.C.shape[0]), len(cons.cones)


def bench_case(label: str, n_contacts: int, system: System, budget: Budget) -> Case:
    dec = decompose(system)
    case = Case(label, n_contacts, system, dec)
    for cone in ("pyramid", "exact"):
        case.rows[cone] = constraint_counts(system, cone)
    for name, cone, solver in CONFIGS:
        m = Measurement(name, cone, solver)
        try:
            with quiet_solvers():
                m.whole, m.solve, m.result = measure(
                    lambda: optimize(system, dec, objective=OBJECTIVE, cone=cone, facets=FACETS, solver=solver), budget)
        except Exception as exc:  # report and go on: one solver failing must not hide the others
            m.error = f"{type(exc).__name__}: {exc}"
        case.runs.append(m)
    return case


def zero_cost(case: Case) -> float:
    """``V(y=0) = tau0' tau0`` with ``tau0 = J' t0``, ``t0 = -G_K^R w`` (W = I, z = 0): the cost scale."""
    tau0 = case.dec.J.T @ (-case.dec.GKR @ case.system.wrench)
    return float(tau0 @ tau0)


def cost_check(case: Case) -> tuple[Optional[float], str, bool]:
    """``(max relative cost difference of the pyramid solvers, text, ok)``."""
    results = [(m.solver, m.result) for m in case.runs if m.cone == "pyramid" and m.result is not None]
    failed = [m.solver for m in case.runs if m.cone == "pyramid" and m.result is None]
    if len(results) < 2:
        return None, "fewer than two pyramid solvers ran" + (f" ({', '.join(failed)} failed)" if failed else ""), False
    v0 = zero_cost(case)
    worst = 0.0
    for i, (_, a) in enumerate(results):
        for _, b in results[i + 1:]:
            scale = max(abs(a.cost), abs(b.cost), v0)
            worst = max(worst, abs(a.cost - b.cost) / scale if scale > 0 else 0.0)
    feas = {s: r.feasible for s, r in results}
    problems = []
    if not worst < COST_RTOL:
        problems.append(f"cost differs by {worst:.1e} ≥ {COST_RTOL:g}")
    if len(set(feas.values())) > 1:
        problems.append("feasibility differs: " + ", ".join(f"{s} {'yes' if f else 'no'}" for s, f in feas.items()))
    if failed:
        problems.append(f"{', '.join(failed)} failed")
    text = f"max rel. difference {worst:.1e} " + ("OK" if not problems else "MISMATCH (" + "; ".join(problems) + ")")
    return worst, text, not problems


def exact_check(case: Case) -> str:
    """The exact cone contains the inscribed pyramid: when the pyramid is feasible, its cost is no lower."""
    exact = case.get("exact", "clarabel")
    pyr = [m.result for m in case.runs if m.cone == "pyramid" and m.result is not None and m.result.feasible]
    if exact is None or exact.result is None:
        return "exact cone: failed"
    if not pyr:
        return f"exact cone: {'feasible' if exact.result.feasible else 'infeasible'} (pyramid infeasible: not compared)"
    best = min(r.cost for r in pyr)
    if not exact.result.feasible:
        return "exact cone: MISMATCH (infeasible although the inscribed pyramid is feasible)"
    scale = max(abs(best), zero_cost(case))
    ok = exact.result.cost <= best + COST_RTOL * scale
    change = (exact.result.cost - best) / scale if scale > 0 else 0.0
    return f"exact cone ≤ pyramid: {'OK' if ok else 'MISMATCH'} ({change:+.2%} of max(V_pyr, V(y=0)))"


HEADER = (
    f"{'system':<30} {'t':>4} {'q':>3} {'e':>3} {'rows':>5} {'SOC':>3}  {'configuration':<17} {'feasible':<8} "
    f"{'runs':>4}  {'call median':>11} {'p90':>9}  {'solver median':>13} {'p90':>9}  {'cost':>12}"
)


def fmt_case(case: Case) -> list[str]:
    d = case.dec.dims
    lines = []
    for k, m in enumerate(case.runs):
        rows, socs = case.rows[m.cone]
        head = (f"{case.label if k == 0 else '':<30} {d['t']:>4} {d['q']:>3} {d['e']:>3} {rows:>5} {socs:>3}  "
                f"{m.label:<17} ")
        if m.result is None or m.whole is None or m.solve is None:
            lines.append(head + f"failed: {m.error}")
            continue
        lines.append(head + (
            f"{'yes' if m.result.feasible else 'no':<8} {m.whole.runs:>4}  {fmt_time(m.whole.median):>11} "
            f"{fmt_time(m.whole.p90):>9}  {fmt_time(m.solve.median):>13} {fmt_time(m.solve.p90):>9}  "
            f"{m.result.cost:>12.6g}"))
    lines.append(f"{'':<30} ↳ pyramid solvers' costs: {cost_check(case)[1]}; {exact_check(case)}")
    return lines


def median_over(cases: Sequence[Case], cone: str, solver: str, which: str) -> Optional[float]:
    values = []
    for case in cases:
        m = case.get(cone, solver)
        if m is None or m.result is None:
            return None
        values.append((m.whole if which == "whole" else m.solve).median)  # type: ignore[union-attr]
    return float(np.median(values)) if values else None


def summary(presets: Sequence[Case], randoms: Sequence[Case]) -> list[str]:
    lines: list[str] = []
    for which, text in (("solve", "solver time"), ("whole", "whole call")):
        medians = {s: median_over(presets, "pyramid", s, which) for s in PYRAMID_SOLVERS}
        ok = {s: v for s, v in medians.items() if v is not None}
        if not ok:
            lines.append("fastest pyramid solver by median over presets: FAIL (no solver ran on every preset)")
            continue
        best = min(ok, key=ok.__getitem__)
        ratios = ", ".join(f"{s} {ok[s] / ok[best]:.2f}×" if s in ok else f"{s} failed" for s in PYRAMID_SOLVERS)
        if which == "solve":
            lines.append(f"fastest pyramid solver by median over presets: {best} (ratios: {ratios}; "
                         f"{text}, median over presets of each preset's median)")
            if best != DEFAULT_SOLVER:
                lines.append(f"  note: DEFAULT_SOLVER is {DEFAULT_SOLVER!r}, but {best!r} measured fastest here")
        else:
            lines.append(f"  same by {text}: {best} (ratios: {ratios}; "
                         + ", ".join(f"{s} {fmt_time(v)}" for s, v in ok.items()) + ")")

    checks = [(c.label, cost_check(c)) for c in (*presets, *randoms)]
    bad = [label for label, (_, _, ok) in checks if not ok]
    worst = max((w for _, (w, _, _) in checks if w is not None), default=float("nan"))
    lines.append(f"pyramid solvers agree on cost (rel. difference < {COST_RTOL:g}) and feasibility: "
                 + ("OK" if not bad else f"MISMATCH on {len(bad)} of {len(checks)}: {', '.join(bad)}")
                 + f" (largest difference {worst:.1e})")

    targeted = [*presets, *(c for c in randoms if c.n_contacts <= TARGET_CONTACTS)]  # every preset counts
    label = f"≤ {TARGET_CONTACTS} contacts under {TARGET_NS / 1e6:g} ms (default solver, whole call)"
    timed = [(c, c.get("pyramid", DEFAULT_SOLVER)) for c in targeted]
    missing = [c.label for c, m in timed if m is None or m.whole is None]
    if not timed or missing:
        lines.append(f"{label}: FAIL (default solver {DEFAULT_SOLVER!r} did not run on "
                     f"{', '.join(missing) or 'any system'})")
    else:
        worst_case, worst_m = max(timed, key=lambda cm: cm[1].whole.median)  # type: ignore[union-attr]
        worst_ns = worst_m.whole.median  # type: ignore[union-attr]
        lines.append(f"{label}: {'PASS' if worst_ns < TARGET_NS else 'FAIL'} (worst {worst_ns / 1e6:.2f} ms)")
        solver_worst = max(m.solve.median for _, m in timed)  # type: ignore[union-attr]
        under = sum(m.whole.median < TARGET_NS for _, m in timed)  # type: ignore[union-attr]
        lines.append(f"  {DEFAULT_SOLVER} on {len(timed)} systems (all presets, random ≤ {TARGET_CONTACTS} contacts): worst median "
                     f"{fmt_time(worst_ns)} on {worst_case.label}; {under} of {len(timed)} under "
                     f"{TARGET_NS / 1e6:g} ms; the solver alone at most {fmt_time(solver_worst)}")
    return lines


def median_ns(fn: Callable[[], object], runs: int) -> float:
    fn()
    samples = []
    for _ in range(runs):
        start = time.perf_counter_ns()
        fn()
        samples.append(time.perf_counter_ns() - start)
    return float(np.median(samples))


def breakdown(system: System, label: str, runs: int) -> list[str]:
    """Median time of one ``optimize`` call (default solver, pyramid): the first call on a new system, which
    builds and caches the geometry-only parts (contact operators, constraint rows, Ferrari–Canny), and the
    following ones, next to those parts timed on their own."""
    dec = decompose(system)
    cold = []
    for _ in range(max(3, runs // 5)):
        fresh = load_model(system.model)
        fresh_dec = decompose(fresh)
        start = time.perf_counter_ns()
        with quiet_solvers():
            optimize(fresh, fresh_dec, solver=DEFAULT_SOLVER)
        cold.append(time.perf_counter_ns() - start)
    ops = contact_operators(system)
    with quiet_solvers():
        whole, solve, result = measure(lambda: optimize(system, dec, solver=DEFAULT_SOLVER),
                                       Budget(seconds=0.0, max_runs=runs, min_runs=runs, warmup=2))
    z = np.zeros(dec.P.shape[1])
    cached_parts = [
        ("contact_operators (per-contact selectors of t)", lambda: _contact_operators(system)),
        ("_constraints (pyramid rows C t <= b)", lambda: _constraints(ops, "pyramid", FACETS, 0.0, None)),
        ("Ferrari–Canny epsilon (qhull, 6-D)", lambda: _ferrari_canny(system, ops)),
    ]
    per_call = [
        ("solver (" + DEFAULT_SOLVER + ", result.solve_time" + (", incl. phase one" if not result.feasible else "")
         + ")", lambda: None),
        ("friction_margins", lambda: friction_margins(ops, result.t)),
        ("command (dq, du of the optimum)", lambda: command(system, dec, result.y, z, system.wrench)),
    ]
    lines = [f"where the time goes: {DEFAULT_SOLVER}, pyramid, {label} (feasible: "
             f"{'yes' if result.feasible else 'no'}); medians",
             f"  {'first call on a new system (builds the caches)':<58} {fmt_time(float(np.median(cold))):>10}",
             f"  {'later calls (whole optimize())':<58} {fmt_time(whole.median):>10}  100.0 %"]
    for name, fn in per_call:
        ns = solve.median if name.startswith("solver") else median_ns(fn, runs)
        lines.append(f"    {name:<56} {fmt_time(ns):>10}  {100 * ns / whole.median:5.1f} %")
    lines.append("  built once per system and cached (timed on their own):")
    for name, fn in cached_parts:
        lines.append(f"    {name:<56} {fmt_time(median_ns(fn, max(3, runs // 5))):>10}")
    return lines


def profile(system: System, label: str, calls: int = 20, top: int = 25) -> list[str]:
    dec = decompose(system)
    with quiet_solvers():
        for _ in range(2):
            optimize(system, dec, solver=DEFAULT_SOLVER)
        prof = cProfile.Profile()
        prof.enable()
        for _ in range(calls):
            optimize(system, dec, solver=DEFAULT_SOLVER)
        prof.disable()
    out = io.StringIO()
    pstats.Stats(prof, stream=out).strip_dirs().sort_stats("cumulative").print_stats(top)
    return [f"cProfile of {calls} optimize() calls ({DEFAULT_SOLVER}, pyramid) on {label}, top {top} by cumulative "
            "time (qhull runs in scipy's Cython ConvexHull, which cProfile does not see: it is ferrari_canny's tottime)",
            *out.getvalue().rstrip().splitlines()]


def build_random(seed: int, n_contacts: int, n_joints: int) -> System:
    return load_model(random_model(seed, n_contacts, n_joints, models=list(RANDOM_MODELS)))


def main(argv: Optional[Sequence[str]] = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="few repetitions and one seed (a smoke test, seconds)")
    parser.add_argument("--profile", action="store_true", help="add a cProfile of optimize() on a 10-contact system")
    args = parser.parse_args(argv)
    budget, seeds = (QUICK, QUICK_SEEDS) if args.quick else (FULL, FULL_SEEDS)
    started = time.perf_counter()

    print("Grasp Explorer — optimize() benchmark" + (" (--quick: timings are indicative only)" if args.quick else ""))
    print(f"objective {OBJECTIVE!r}, f_min = 0, no f_max, z = 0; pyramid = inscribed {FACETS}-facet pyramid; "
          f"DEFAULT_SOLVER = {DEFAULT_SOLVER!r}")
    print(f"budget per measurement: {budget.seconds:g} s or {budget.max_runs} runs (at least {budget.min_runs}), "
          f"after {budget.warmup} warm-up call(s); GC paused while timing")
    print("call = whole optimize() call; solver = result.solve_time (solver call(s), incl. phase one when infeasible);")
    print("e = number of variables y; rows = linear constraints; SOC = second-order cones (exact cone only);")
    print(f"cost check: |V_a - V_b| / max(|V_a|, |V_b|, V(y=0)) over the pyramid solvers, OK < {COST_RTOL:g}")
    print()
    print("Environment")
    for line in environment():
        print("  " + line)
    print()
    print(HEADER)
    print("-" * len(HEADER))

    presets: list[Case] = []
    for path in sorted(MODELS_DIR.glob("*.json")):
        system = load_model(path)
        n_contacts = len(system.model.contacts or []) if system.model is not None else 0
        case = bench_case(path.stem, n_contacts, system, budget)
        print("\n".join(fmt_case(case)), flush=True)
        presets.append(case)
    print()

    randoms: list[Case] = []
    for n_contacts, n_joints in RANDOM_SIZES:
        for seed in seeds:
            label = f"random n={n_contacts} q={n_joints} seed={seed}"
            try:
                system = build_random(seed, n_contacts, n_joints)
            except Exception as exc:  # a random model may be physically impossible: report, go on
                print(f"{label:<30} could not be built: {exc}")
                continue
            case = bench_case(label, n_contacts, system, budget)
            print("\n".join(fmt_case(case)), flush=True)
            randoms.append(case)
    print()

    print("Summary")
    for line in summary(presets, randoms):
        print("  " + line)
    print()

    n, q = BREAKDOWN_SIZE
    label = f"random n={n} q={q} seed={BREAKDOWN_SEED}"
    try:
        system = build_random(BREAKDOWN_SEED, n, q)
    except Exception as exc:
        print(f"breakdown: {label} could not be built: {exc}")
    else:
        for line in breakdown(system, label, runs=5 if args.quick else 50):
            print(line)
        if args.profile:
            print()
            for line in profile(system, label):
                print(line)
    print(f"\n(total benchmark time {time.perf_counter() - started:.1f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
