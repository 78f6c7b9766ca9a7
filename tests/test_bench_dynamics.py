"""Smoke test of bench/bench_dynamics.py: it runs and reports a row per preset (timings are not asserted)."""

import subprocess
import sys
from pathlib import Path

import pytest

from grasp_explorer.presets import preset_ids

pytestmark = pytest.mark.slow  # a benchmark script in a subprocess

ROOT = Path(__file__).resolve().parents[1]


def test_smoke_bench_dynamics_runs_and_reports_every_preset():
    out = subprocess.run([sys.executable, "bench/bench_dynamics.py", "--quick"], cwd=ROOT, capture_output=True,
                         text=True, timeout=180)
    assert out.returncode == 0, out.stderr
    for pid in preset_ids():
        assert pid in out.stdout
    assert "500-sample transient" in out.stdout
