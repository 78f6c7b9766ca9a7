"""Smoke test of bench/bench_optimize.py: it runs and reports its summary lines, its target with a verdict
(PASS or FAIL, which is not asserted: timings on a shared machine are no test)."""

from __future__ import annotations

from pathlib import Path

import pytest

from support.bench import run_bench

pytestmark = pytest.mark.slow  # a benchmark script in a subprocess

ROOT = Path(__file__).resolve().parents[1]
FASTEST_PREFIX = "fastest pyramid solver by median over presets: "
TARGET_PREFIX = "≤ 10 contacts under 1 ms (default solver, whole call): "
SOLVERS = ("daqp", "quadprog", "clarabel")


def test_smoke_bench_optimize_runs_and_reports() -> None:
    proc = run_bench("bench_optimize.py", timeout=180)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    lines = [line.strip() for line in proc.stdout.splitlines()]

    fastest = [line for line in lines if line.startswith(FASTEST_PREFIX)]
    assert len(fastest) == 1, f"missing summary line {FASTEST_PREFIX!r}:\n{proc.stdout}"
    assert fastest[0][len(FASTEST_PREFIX):].split()[0] in SOLVERS, fastest[0]
    assert "(ratios: " in fastest[0], fastest[0]

    target = [line for line in lines if line.startswith(TARGET_PREFIX)]
    assert len(target) == 1, f"missing summary line {TARGET_PREFIX!r}:\n{proc.stdout}"
    assert target[0][len(TARGET_PREFIX):].split()[0] in ("PASS", "FAIL"), target[0]
    assert "(worst " in target[0] and target[0].endswith(" ms)"), target[0]

    for preset in sorted(p.stem for p in (ROOT / "models").glob("*.json")):
        assert any(line.startswith(preset) for line in lines), f"no row for {preset}:\n{proc.stdout}"
