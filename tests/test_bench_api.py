"""Smoke test of bench/bench_api.py: it runs and reports (its figures and target are not asserted: timings
on a shared machine are no test)."""

import pytest

from support.bench import run_bench

pytestmark = pytest.mark.slow  # a benchmark script in a subprocess


def test_smoke_bench_api_runs_and_reports():
    out = run_bench("bench_api.py", timeout=300)
    assert out.returncode == 0, out.stderr
    assert "bicchi_7_1_simple_gripper" in out.stdout
    assert "§7 presets sequential p50 < 3.0 ms:" in out.stdout
