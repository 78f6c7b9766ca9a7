"""Smoke test of bench/bench_dynamics.py: it runs and reports a row per preset (timings are not asserted)."""

import pytest

from support.bench import run_bench

from grasp_explorer.presets import preset_ids

pytestmark = pytest.mark.slow  # a benchmark script in a subprocess


def test_smoke_bench_dynamics_runs_and_reports_every_preset():
    out = run_bench("bench_dynamics.py", timeout=180)
    assert out.returncode == 0, out.stderr
    for pid in preset_ids():
        assert pid in out.stdout
    assert "500-sample transient" in out.stdout
