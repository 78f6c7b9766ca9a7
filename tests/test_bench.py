"""Smoke test of bench/bench_decompose.py: it runs and gives each of its targets a verdict line (PASS or
FAIL).  Which verdict is not asserted: it passes whether a target is met or not, since timings on a
shared two-core machine are no test (`make bench` measures them; README, "Tests and benchmark")."""

from __future__ import annotations

import pytest

from support.bench import run_bench

pytestmark = pytest.mark.slow  # a benchmark script in a subprocess

SUMMARY_PREFIXES = (
    "§7 presets median < 150 µs: ",
    "baseline/engine ratio ≥ 3 on §7 presets: ",
    "50 contacts / 60 joints < 20 ms: ",
)


def test_smoke_bench_decompose_runs_and_gives_every_target_a_verdict() -> None:
    proc = run_bench("bench_decompose.py", timeout=120)
    assert proc.returncode == 0, proc.stderr
    lines = [line.strip() for line in proc.stdout.splitlines()]
    for prefix in SUMMARY_PREFIXES:
        matching = [line for line in lines if line.startswith(prefix)]
        assert len(matching) == 1, f"missing summary line {prefix!r}:\n{proc.stdout}"
        assert matching[0][len(prefix):].split()[0] in ("PASS", "FAIL"), matching[0]
