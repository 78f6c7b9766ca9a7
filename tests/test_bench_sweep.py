"""Smoke test of bench/bench_sweep.py: with --quick it runs and reports every mode on every sweep, the sweeps' answers
agreeing (timings are not asserted)."""

import pytest

from support.bench import run_bench

pytestmark = pytest.mark.slow  # a benchmark script in a subprocess


def test_smoke_bench_sweep_runs_and_reports_every_mode():
    out = run_bench("bench_sweep.py", timeout=240)
    assert out.returncode == 0, out.stderr
    text = out.stdout
    for sweep in ("gripper surface (t=12, q=1)", "power grasp surface (t=36, q=11)", "gripper surface + optimal"):
        assert sweep in text
    for mode in ("(a) serial, one at a time", "(b) serial, batched", "(c) Dask 1 worker (running)",
                 "(d) Dask 2 workers (running)", "(c') Dask 1 worker incl. start-up",
                 "(d') Dask 2 workers incl. start-up"):
        assert mode in text
    reference = [line for line in text.splitlines() if "(a) serial, one at a time" in line]
    assert len(reference) == 3 and all(line.endswith("1.00×") for line in reference)  # the ratios' reference
    assert "points/s" in text and "load average at start" in text and "distributed" in text
    assert "MISMATCH" not in text and text.count(": OK") == 3
    # (stderr is not checked: under load a closing worker may log a heartbeat traceback)
