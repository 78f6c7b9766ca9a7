"""Smoke test of bench/bench_classroom.py: it runs and reports (its figures are not asserted: timings on a
shared machine are no test)."""

from __future__ import annotations

import pytest

from support.bench import check_animating_line, run_bench

pytestmark = pytest.mark.slow  # a benchmark script in a subprocess


def test_smoke_bench_classroom_runs_and_reports() -> None:
    proc = run_bench("bench_classroom.py", timeout=180)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    out = proc.stdout
    for line in ("POST /api/decompose, 32 concurrent clients:", "(a) no explorer session open",
                 "sessions animating", "ratio (b)/(a): throughput", "slider round trip of a probe session",
                 "ratio animating/idle: p50", "frames/s received per animating session",
                 "at start (after a REST warm-up)", "more opened and closed", "classroom: OK"):
        assert line in out, f"missing {line!r}:\n{out}"
    assert " 0 not 200)" in out and "req/s" in out and "p99" in out, out
    # The animation figures of this one run: frames/s per session, frame cost, bytes, the REST p99 ratio.
    for line in ("animation: 8 sessions, frame budget", "s animating, nothing else", "during REST (b)",
                 "ms server CPU per frame", "bytes per frame"):
        assert line in out, f"missing {line!r}:\n{out}"
    check_animating_line([line.strip() for line in out.splitlines()], tabs=8)
