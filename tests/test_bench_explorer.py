"""Smoke test of bench/bench_explorer.py: it runs and reports, its targets with a verdict (PASS or FAIL, which
is not asserted: timings on a shared machine are no test)."""

from __future__ import annotations

from pathlib import Path

import pytest

from support.bench import check_animating_line, run_bench

pytestmark = pytest.mark.slow  # a benchmark script in a subprocess

ROOT = Path(__file__).resolve().parents[1]
SUMMARY_PREFIX = "server-side edit → scene < 30 ms for every preset: "
TWO_TABS_PREFIX = "two tabs keep their own sessions: "
FRAME_PREFIX = "animation frame ≤ 1 ms of server time for every preset: "


def test_smoke_bench_explorer_runs_and_reports() -> None:
    proc = run_bench("bench_explorer.py", timeout=120)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    lines = [line.strip() for line in proc.stdout.splitlines()]

    summary = [line for line in lines if line.startswith(SUMMARY_PREFIX)]
    assert len(summary) == 1, f"missing summary line:\n{proc.stdout}"
    assert summary[0][len(SUMMARY_PREFIX):].split()[0] in ("PASS", "FAIL"), summary[0]
    assert "(worst " in summary[0] and summary[0].endswith(" ms)"), summary[0]

    two_tabs = [line for line in lines if line.startswith(TWO_TABS_PREFIX)]
    assert len(two_tabs) == 1, f"missing two-tab line:\n{proc.stdout}"
    assert two_tabs[0][len(TWO_TABS_PREFIX):].split()[0] == "OK", two_tabs[0]

    for preset in sorted(p.stem for p in (ROOT / "models").glob("*.json")):
        assert any(line.startswith(preset) for line in lines), f"no row for {preset}:\n{proc.stdout}"

    frame = [line for line in lines if line.startswith(FRAME_PREFIX)]
    assert len(frame) == 1 and frame[0][len(FRAME_PREFIX):].split()[0] in ("PASS", "FAIL"), proc.stdout
    assert "(f) 8 tabs animating at once" in proc.stdout, proc.stdout
    check_animating_line(lines, tabs=8)
