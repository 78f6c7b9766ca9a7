"""The classroom benchmark runs and reports (its figures are not asserted: timings are not tests)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_classroom_benchmark_runs_quick() -> None:
    proc = subprocess.run(
        [sys.executable, "bench/bench_classroom.py", "--quick"], cwd=ROOT, capture_output=True, text=True,
        encoding="utf-8", timeout=180,
        env={**os.environ, "PYTHONIOENCODING": "utf-8"},  # the report uses → and —
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    out = proc.stdout
    for line in ("POST /api/decompose, 32 concurrent clients:", "(a) no explorer session open",
                 "sessions animating", "ratio (b)/(a): throughput", "slider round trip of a probe session",
                 "ratio animating/idle: p50", "frames/s received per animating session",
                 "at start (after a REST warm-up)", "more opened and closed", "classroom: OK"):
        assert line in out, f"missing {line!r}:\n{out}"
    assert " 0 not 200)" in out and "req/s" in out and "p99" in out, out
