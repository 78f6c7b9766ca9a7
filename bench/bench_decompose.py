"""Benchmark of ``decompose`` against a naive baseline built from the paper's formulas.

Run as ``python bench/bench_decompose.py [--quick]``.  Everything is measured in
one run, on one machine, and printed as one table:

1. the wall time of :func:`grasp_explorer.engine.decompose` on every preset in
   ``models/*.json`` (each model is loaded once; only ``decompose`` is timed);
2. the same on seeded random systems of growing size
   (:func:`grasp_explorer.engine.random_systems.random_model`, a few seeds per size);
3. the same systems solved by :func:`naive_decompose`, a direct transcription
   of Bicchi's formulas with generic numpy/scipy calls (``inv``,
   ``scipy.linalg.null_space``, ``scipy.linalg.orth``), the time ratio
   baseline/engine, and whether both agree on ``dim E``, ``dim P`` and on the
   spans of ``E`` and ``P`` (all principal angles below :data:`SPAN_ATOL`);
4. the numerical environment (numpy/scipy, BLAS, CPUs, threading variables),
   since the figures depend on it as much as on the code.

Why medians: the wall time of a sub-millisecond call is a positive, right-skewed
quantity (interrupts, page faults, frequency changes, the scheduler), so the
mean is dominated by a few slow outliers.  The median of many repetitions,
taken after a warm-up (caches, lazy imports, LAPACK workspace queries) and with
the garbage collector paused, is stable from run to run; p10 and p90 show the
spread.  Each measurement repeats the call until a time budget or a maximum
count is reached (whichever comes first), with a minimum count for slow calls.

The script always exits 0 when it could run; the targets at the end are
reported as PASS/FAIL, not enforced.

BLAS threads: numpy and scipy wheels each carry an OpenBLAS with its own thread
pool; on a 2-core machine the two pools oversubscribe the cores and small
factorisations stall for whole scheduler ticks (4 ms) whenever another process
runs.  Like the ``grasp-explorer`` processes (see ``server/__init__.py``), the
script therefore runs single-threaded BLAS unless ``OPENBLAS_NUM_THREADS`` is set
(``OPENBLAS_NUM_THREADS=2 python bench/bench_decompose.py`` to compare).
"""

from __future__ import annotations

import argparse
import ctypes
import gc
import os
import platform
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Optional, Sequence

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # before numpy is imported (see the docstring)

import numpy as np  # noqa: E402
import scipy  # noqa: E402
import scipy.linalg as sla  # noqa: E402

from grasp_explorer.engine import decompose, load_model  # noqa: E402
from grasp_explorer.engine.random_systems import random_model  # noqa: E402
from grasp_explorer.engine.system import System  # noqa: E402

#: Preset models (every ``*.json`` there is benchmarked).
MODELS_DIR = Path(__file__).resolve().parent.parent / "models"
#: The presets of §7 of the paper, the subject of the first two targets.
SECTION7_GLOB = "bicchi_7_*.json"
#: ``(n_contacts, n_joints)`` of the random systems.
RANDOM_SIZES: tuple[tuple[int, int], ...] = ((3, 4), (5, 8), (10, 12), (20, 24), (30, 36), (50, 60))
#: Two subspaces "agree" when all their principal angles (radians) are below this.
SPAN_ATOL = 1e-6
#: A mismatch on a system whose ``G K G^T`` has a larger condition number is flagged as such.
BAD_CONDITION = 1e8

#: Targets.
PRESET_TARGET_NS = 150_000
RATIO_TARGET = 3.0
LARGE_SIZE = (50, 60)
LARGE_TARGET_NS = 20_000_000


@dataclass(frozen=True)
class Budget:
    """How long to repeat one measurement."""

    seconds: float  # stop once this much time has been spent timing ...
    max_runs: int  # ... or after this many runs ...
    min_runs: int  # ... but never before this many
    warmup: int  # untimed calls first


FULL = Budget(seconds=0.5, max_runs=2000, min_runs=5, warmup=3)
QUICK = Budget(seconds=0.03, max_runs=200, min_runs=2, warmup=1)
FULL_SEEDS: tuple[int, ...] = (0, 1, 2)
QUICK_SEEDS: tuple[int, ...] = (0,)


@dataclass(frozen=True)
class Stats:
    """Wall-time statistics of one measurement, in nanoseconds."""

    samples: np.ndarray

    @property
    def median(self) -> float:
        return float(np.median(self.samples))

    @property
    def p10(self) -> float:
        return float(np.percentile(self.samples, 10))

    @property
    def p90(self) -> float:
        return float(np.percentile(self.samples, 90))

    @property
    def runs(self) -> int:
        return int(self.samples.size)


@dataclass(frozen=True)
class Naive:
    """What the naive baseline computes (named as in the paper)."""

    GKR: np.ndarray
    A: np.ndarray
    E: np.ndarray
    P: np.ndarray
    t_p: np.ndarray


@dataclass(frozen=True)
class Row:
    """One line of the table."""

    label: str
    dims: dict[str, int]
    engine: Stats
    baseline: Optional[Stats]
    check: str  # "OK", "MISMATCH (...)" or "baseline failed: ..."
    cond: float  # condition number of G K G^T, context for mismatches

    @property
    def ratio(self) -> Optional[float]:
        return None if self.baseline is None else self.baseline.median / self.engine.median


def measure(fn: Callable[[], object], budget: Budget) -> Stats:
    """Time ``fn()`` repeatedly with ``time.perf_counter_ns`` (see the module docstring)."""
    for _ in range(budget.warmup):
        fn()
    samples: list[int] = []
    gc_was_enabled = gc.isenabled()
    gc.disable()
    try:
        deadline = time.perf_counter_ns() + int(budget.seconds * 1e9)
        while len(samples) < budget.max_runs and (
            len(samples) < budget.min_runs or time.perf_counter_ns() < deadline
        ):
            start = time.perf_counter_ns()
            fn()
            samples.append(time.perf_counter_ns() - start)
    finally:
        if gc_was_enabled:
            gc.enable()
    return Stats(np.asarray(samples, dtype=float))


def _orth(m: np.ndarray) -> np.ndarray:
    """``scipy.linalg.orth``, also for a matrix without rows or columns."""
    return sla.orth(m) if m.size else np.zeros((m.shape[0], 0))


def _null_space(m: np.ndarray) -> np.ndarray:
    """``scipy.linalg.null_space``, also for a matrix without rows or columns."""
    return sla.null_space(m) if m.size else np.eye(m.shape[1])


def naive_decompose(G: np.ndarray, J: np.ndarray, K: np.ndarray, w: np.ndarray) -> Naive:
    """The decomposition by the paper's direct formulas, with generic calls and default tolerances.

    ``G_K^R = K G^T (G K G^T)^-1`` (eq. 15-18, ``numpy.linalg.inv``), ``A = ker G``
    (eq. 2), ``E = R((I - G_K^R G) K J)`` (eq. 23), ``P = R(A B_o1)`` with
    ``B_o = ker [A, -ker J^T]`` (eq. 27), ``t_p = -G_K^R w``.
    """
    t = G.shape[1]
    GKR = K @ G.T @ np.linalg.inv(G @ K @ G.T)
    A = _null_space(G)
    E = _orth((np.eye(t) - GKR @ G) @ K @ J)
    C = _null_space(J.T)
    B_o = _null_space(np.hstack([A, -C]))
    P = _orth(A @ B_o[: A.shape[1]])
    return Naive(GKR=GKR, A=A, E=E, P=P, t_p=-GKR @ w)


def _max_angle(a: np.ndarray, b: np.ndarray) -> float:
    """Largest principal angle between ``range(a)`` and ``range(b)`` (same, non-zero dimension)."""
    return float(np.max(sla.subspace_angles(a, b)))


def compare(engine_E: np.ndarray, engine_P: np.ndarray, G: np.ndarray, naive: Naive) -> str:
    """``"OK"`` when the baseline agrees with the engine on ``e``, ``p`` and the spans of ``E``, ``P``.

    On a mismatch, also says which side breaks ``e + p = h`` and whether the
    baseline's ``E`` or ``P`` leaves ``ker G`` (then it is not a set of internal forces).
    """
    h = naive.A.shape[1]
    problems: list[str] = []
    for name, ours, theirs in (("E", engine_E, naive.E), ("P", engine_P, naive.P)):
        if ours.shape[1] != theirs.shape[1]:
            problems.append(f"dim {name} {ours.shape[1]} vs baseline {theirs.shape[1]}")
        elif ours.shape[1]:
            angle = _max_angle(ours, theirs)
            if not angle < SPAN_ATOL:  # also catches NaN
                problems.append(f"span {name} angle {angle:.1e}")
    if not problems:
        return "OK"
    for side, E, P in (("baseline", naive.E, naive.P), ("engine", engine_E, engine_P)):
        if E.shape[1] + P.shape[1] != h:
            problems.append(f"{side} e+p={E.shape[1] + P.shape[1]}≠h={h}")
    g_norm = max(float(np.linalg.norm(G, 2)), np.finfo(float).tiny)
    for name, basis in (("E", naive.E), ("P", naive.P)):
        leak = float(np.linalg.norm(G @ basis, 2)) / g_norm if basis.size else 0.0
        if leak > SPAN_ATOL:
            problems.append(f"baseline {name} ⊄ ker G (‖G {name}‖/‖G‖={leak:.1e})")
    return "MISMATCH (" + "; ".join(problems) + ")"


def bench_system(label: str, system: System, budget: Budget) -> Row:
    """Time the engine and the baseline on one system and compare their results."""
    G, J, K, w = system.G, system.J, system.K, system.wrench
    dec = decompose(system)
    engine = measure(lambda: decompose(system), budget)
    cond = float(np.linalg.cond(G @ K @ G.T))
    try:
        naive = naive_decompose(G, J, K, w)
    except (np.linalg.LinAlgError, ValueError) as exc:
        return Row(label, dec.dims, engine, None, f"baseline failed: {exc}", cond)
    baseline = measure(lambda: naive_decompose(G, J, K, w), budget)
    check = compare(dec.E, dec.P, G, naive)
    if check != "OK" and cond > BAD_CONDITION:
        check += f" — badly conditioned G K G^T (cond {cond:.1e})"
    return Row(label, dec.dims, engine, baseline, check, cond)


def fmt_time(ns: float) -> str:
    """A duration with a unit that keeps 3-4 significant figures."""
    if ns < 1e6:
        return f"{ns / 1e3:.1f} µs"
    if ns < 1e9:
        return f"{ns / 1e6:.2f} ms"
    return f"{ns / 1e9:.2f} s"


HEADER = (
    f"{'system':<34} {'t':>4} {'q':>3} {'h':>4} {'e':>3} {'p':>4} {'runs':>5}  "
    f"{'engine median':>13} {'[p10 – p90]':>23}  {'baseline':>10} {'[p10 – p90]':>23} "
    f"{'ratio':>6} {'κ(GKGᵀ)':>8}  check"
)


def fmt_row(row: Row) -> str:
    d = row.dims
    e = row.engine
    head = (
        f"{row.label:<34} {d['t']:>4} {d['q']:>3} {d['h']:>4} {d['e']:>3} {d['p']:>4} {e.runs:>5}  "
        f"{fmt_time(e.median):>13} {'[' + fmt_time(e.p10) + ' – ' + fmt_time(e.p90) + ']':>23}  "
    )
    b = row.baseline
    if b is None:
        return head + f"{'—':>10} {'':>23} {'—':>6} {row.cond:>8.1e}  {row.check}"
    return head + (
        f"{fmt_time(b.median):>10} {'[' + fmt_time(b.p10) + ' – ' + fmt_time(b.p90) + ']':>23} "
        f"{row.ratio:>5.1f}× {row.cond:>8.1e}  {row.check}"
    )


def blas_summary() -> list[str]:
    """The BLAS/LAPACK numpy uses: threadpoolctl if available, else ``numpy.show_config``."""
    try:
        from threadpoolctl import threadpool_info  # type: ignore[import-not-found]
    except ImportError:
        pass
    else:
        return [
            f"{p.get('internal_api')} {p.get('version')} ({p.get('threading_layer', '?')}, "
            f"{p.get('num_threads')} threads, {p.get('architecture', '?')}) {p.get('filepath')}"
            for p in threadpool_info()
        ] or ["threadpoolctl found no BLAS"]
    try:
        deps = np.show_config(mode="dicts")["Build Dependencies"]  # type: ignore[call-arg,index]
    except (TypeError, KeyError):
        return ["numpy build: unknown (numpy.show_config(mode='dicts') unavailable)"]
    return [
        f"numpy build {kind}: {info.get('name')} {info.get('version')} "
        f"[{info.get('openblas configuration', '').strip() or 'no OpenBLAS configuration'}]"
        for kind, info in deps.items() if kind in ("blas", "lapack")
    ]


def _openblas_symbol(lib: ctypes.CDLL, name: str) -> Optional[Callable[..., object]]:
    """``openblas_<name>`` under the prefixes and suffixes the numpy and scipy wheels use."""
    for prefix in ("scipy_openblas_", "openblas_"):
        for suffix in ("64_", ""):
            fn = getattr(lib, f"{prefix}{name}{suffix}", None)
            if fn is not None:
                return fn
    return None


def openblas_runtime() -> list[tuple[str, Optional[int], str]]:
    """``(package, threads, core)`` of each OpenBLAS bundled in the numpy and scipy wheels.

    Best effort, for when threadpoolctl is not installed: the wheels ship one
    OpenBLAS each (numpy's ILP64, scipy's LP64), i.e. two separate thread pools,
    and ``numpy.show_config`` only describes numpy's at build time.
    """
    site = Path(np.__file__).resolve().parent.parent
    found: list[tuple[str, Optional[int], str]] = []
    for pkg in ("numpy", "scipy"):
        for path in sorted((site / f"{pkg}.libs").glob("*openblas*")):
            try:
                lib = ctypes.CDLL(str(path))  # already loaded by the import: the same handle
            except OSError:
                continue
            get_threads = _openblas_symbol(lib, "get_num_threads")
            get_core = _openblas_symbol(lib, "get_corename")
            threads = int(get_threads()) if get_threads is not None else None  # type: ignore[call-overload]
            core = "?"
            if get_core is not None:
                get_core.restype = ctypes.c_char_p  # type: ignore[attr-defined]
                core = (get_core() or b"?").decode()  # type: ignore[union-attr]
            found.append((f"{pkg} ({path.name})", threads, core))
    return found


def environment() -> list[str]:
    affinity = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else None
    cpus = affinity or os.cpu_count() or 1
    lines = [
        f"python {platform.python_version()} on {platform.platform()} ({platform.processor() or platform.machine()})",
        f"numpy {np.__version__}, scipy {scipy.__version__}",
        f"CPUs: os.cpu_count()={os.cpu_count()}, usable by this process={affinity if affinity is not None else '?'}",
    ]
    if hasattr(os, "getloadavg"):
        lines.append("load average at start (1/5/15 min): " + " ".join(f"{x:.2f}" for x in os.getloadavg()))
    lines += [f"BLAS {line}" for line in blas_summary()]
    pools = openblas_runtime()
    lines += [f"OpenBLAS runtime, {name}: {threads if threads is not None else '?'} thread(s), core {core}"
              for name, threads, core in pools]
    total = sum(t for _, t, _ in pools if t is not None)
    if len(pools) > 1 and total > cpus:
        lines.append(f"note: {len(pools)} OpenBLAS thread pools with {total} threads in all on {cpus} CPU(s) "
                     "can oversubscribe them; compare with OPENBLAS_NUM_THREADS=1")
    coretype = os.environ.get("OPENBLAS_CORETYPE")
    lines.append(f"OPENBLAS_CORETYPE: {'set to ' + repr(coretype) if coretype is not None else 'not set'}")
    threads = {k: os.environ[k] for k in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS") if k in os.environ}
    lines.append("thread variables: " + (", ".join(f"{k}={v}" for k, v in threads.items()) or "none set"))
    return lines


def summary(presets: Sequence[Row], large: Sequence[Row]) -> list[str]:
    """The three target lines."""
    def verdict(ok: bool) -> str:
        return "PASS" if ok else "FAIL"

    lines: list[str] = []
    if presets:
        worst = max(r.engine.median for r in presets)
        lines.append(f"§7 presets median < {PRESET_TARGET_NS / 1e3:.0f} µs: {verdict(worst < PRESET_TARGET_NS)} "
                     f"(worst {worst / 1e3:.1f} µs)")
        ratios = [r.ratio for r in presets]
        if any(x is None for x in ratios):
            lines.append(f"baseline/engine ratio ≥ {RATIO_TARGET:g} on §7 presets: FAIL (baseline failed on a preset)")
        else:
            low = min(x for x in ratios if x is not None)
            lines.append(f"baseline/engine ratio ≥ {RATIO_TARGET:g} on §7 presets: {verdict(low >= RATIO_TARGET)} "
                         f"(min ratio {low:.2f})")
    else:
        lines.append(f"§7 presets median < {PRESET_TARGET_NS / 1e3:.0f} µs: FAIL (no {SECTION7_GLOB} found)")
        lines.append(f"baseline/engine ratio ≥ {RATIO_TARGET:g} on §7 presets: FAIL (no {SECTION7_GLOB} found)")
    n, q = LARGE_SIZE
    label = f"{n} contacts / {q} joints < {LARGE_TARGET_NS / 1e6:.0f} ms"
    if large:
        pooled = float(np.median(np.concatenate([r.engine.samples for r in large])))
        worst = max(r.engine.median for r in large)
        lines.append(f"{label}: {verdict(pooled < LARGE_TARGET_NS)} ({pooled / 1e6:.2f} ms, median over "
                     f"{len(large)} seed(s); worst seed {worst / 1e6:.2f} ms)")
    else:
        lines.append(f"{label}: FAIL (no system of that size could be built)")
    return lines


def main(argv: Optional[Sequence[str]] = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="few repetitions and one seed (a smoke test, ~seconds)")
    args = parser.parse_args(argv)
    budget, seeds = (QUICK, QUICK_SEEDS) if args.quick else (FULL, FULL_SEEDS)
    started = time.perf_counter()

    print("Grasp Explorer — decompose() benchmark" + (" (--quick: timings are indicative only)" if args.quick else ""))
    print(f"budget per measurement: {budget.seconds:g} s or {budget.max_runs} runs (at least {budget.min_runs}), "
          f"after {budget.warmup} warm-up call(s); GC paused while timing")
    print("baseline = naive_decompose (inv, scipy null_space/orth, eq. 23 and 27); ratio = baseline median / engine median;")
    print(f"check = baseline vs engine on dim E, dim P and spans (principal angles < {SPAN_ATOL:g} rad); "
          "κ(GKGᵀ) = 2-norm condition number of the matrix the baseline inverts")
    print()
    print("Environment")
    for line in environment():
        print("  " + line)
    print()
    print(HEADER)
    print("-" * len(HEADER))

    section7: list[Row] = []
    for path in sorted(MODELS_DIR.glob("*.json")):
        system = load_model(path)
        row = bench_system(path.stem, system, budget)
        print(fmt_row(row), flush=True)
        if path.match(SECTION7_GLOB):
            section7.append(row)
    print()

    large: list[Row] = []
    for n_contacts, n_joints in RANDOM_SIZES:
        for seed in seeds:
            label = f"random n={n_contacts} q={n_joints} seed={seed}"
            try:
                system = load_model(random_model(seed, n_contacts, n_joints))
            except Exception as exc:  # a random model may be physically impossible: report, go on
                print(f"{label:<34} could not be built: {exc}")
                continue
            row = bench_system(label, system, budget)
            print(fmt_row(row), flush=True)
            if (n_contacts, n_joints) == LARGE_SIZE:
                large.append(row)
    print()
    print("Targets")
    for line in summary(section7, large):
        print("  " + line)
    print(f"\n(total benchmark time {time.perf_counter() - started:.1f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
