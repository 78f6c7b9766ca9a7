"""The benchmark script runs and reports its targets (timings themselves are not tested)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

BENCH = Path(__file__).resolve().parent.parent / "bench" / "bench_decompose.py"
SUMMARY_PREFIXES = (
    "§7 presets median < 150 µs: ",
    "baseline/engine ratio ≥ 3 on §7 presets: ",
    "50 contacts / 60 joints < 20 ms: ",
)


def test_bench_quick_runs_and_reports_targets() -> None:
    proc = subprocess.run(
        [sys.executable, str(BENCH), "--quick"],
        capture_output=True, text=True, encoding="utf-8", timeout=120, cwd=BENCH.parent.parent,
        env={**os.environ, "PYTHONIOENCODING": "utf-8"},  # the report uses µ, §, ≥
    )
    assert proc.returncode == 0, proc.stderr
    lines = [line.strip() for line in proc.stdout.splitlines()]
    for prefix in SUMMARY_PREFIXES:
        matching = [line for line in lines if line.startswith(prefix)]
        assert len(matching) == 1, f"missing summary line {prefix!r}:\n{proc.stdout}"
        assert matching[0][len(prefix):].split()[0] in ("PASS", "FAIL"), matching[0]
