"""Median time of the dynamic analysis and of a 500-sample transient per preset, next to ``decompose``.

Run as ``python bench/bench_dynamics.py [--quick]``.  For every preset in
``models/``, in one run: ``decompose`` (the quasi-static analysis), the dynamic
analysis (``dynamic_model`` + ``stability`` + ``rigid_body_motions`` +
``reproducible``: what ``POST /api/dynamics`` computes) and a 500-sample step
response of the closed loop (``step_response``, exact discretisation).
Medians and p90 over repeated calls (after a warm-up), single-threaded BLAS.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_decompose import FULL, QUICK, environment, fmt_time, measure  # noqa: E402

from grasp_explorer.engine import decompose, load_model  # noqa: E402
from grasp_explorer.engine.dynamics import (  # noqa: E402
    dynamic_model, reproducible, rigid_body_motions, stability, step_response,
)

ROOT = Path(__file__).resolve().parent.parent
SAMPLES = 500


def analysis(system):
    dm = dynamic_model(system)
    return stability(dm), rigid_body_motions(system), reproducible(dm)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="few repetitions (a smoke test)")
    args = ap.parse_args()
    budget = QUICK if args.quick else FULL
    print("Grasp Explorer — dynamics benchmark (medians [p90])")
    for line in environment():
        print(f"  {line}")
    print()
    head = f"{'preset':<30}{'n':>4}{'decompose':>20}{'dynamic analysis':>24}{f'{SAMPLES}-sample transient':>26}"
    print(head)
    print("-" * len(head))
    for path in sorted((ROOT / "models").glob("*.json")):
        system = load_model(path)
        dm = dynamic_model(system)
        dq = np.full(system.J.shape[1], 0.01)
        dec = measure(lambda: decompose(system), budget)
        dyn = measure(lambda: analysis(system), budget)
        tr = measure(lambda: step_response(dm, dq, horizon=5.0, samples=SAMPLES), budget)
        cell = lambda s: f"{fmt_time(s.median)} [{fmt_time(s.p90)}]"  # noqa: E731
        print(f"{path.stem:<30}{dm.n:>4}{cell(dec):>20}{cell(dyn):>24}{cell(tr):>26}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
