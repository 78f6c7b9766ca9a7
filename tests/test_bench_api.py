"""The API benchmark runs and reports (its figures are not asserted: timings are not tests)."""

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_api_benchmark_runs_quick():
    out = subprocess.run([sys.executable, "bench/bench_api.py", "--quick"], cwd=ROOT, capture_output=True,
                         text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert "bicchi_7_1_simple_gripper" in out.stdout
    assert "§7 presets sequential p50 < 3.0 ms:" in out.stdout
