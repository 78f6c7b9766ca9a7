"""The explorer latency benchmark runs and reports (its timings are not asserted: timings are not tests)."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SUMMARY_PREFIX = "server-side edit → scene < 30 ms for every preset: "
TWO_TABS_PREFIX = "two tabs keep their own sessions: "
FRAME_PREFIX = "animation frame ≤ 1 ms of server time for every preset: "
#: The line both explorer benchmarks end their animation figures with (bench_classroom.summary_line).
ANIMATING = re.compile(r"animating tabs: (\d+), frames/s per tab median ([\d.]+) min ([\d.]+) \(during the REST batch "
                       r"median ([\d.]+) min ([\d.]+)\); frame cost ([\d.]+) ms per frame \(server CPU\); REST p99 "
                       r"animating/idle ([\d.]+)x \(([\d.]+) ms / ([\d.]+) ms\); budget (\d+) frames/s in all, at most "
                       r"(\d+) per tab")


def check_animating_line(lines: list[str], tabs: int) -> None:
    """The summary of animating tabs is there once, with figures of this run: every tab drew frames, a frame
    cost something, and the ratio is the two p99s'."""
    found = [m for m in map(ANIMATING.fullmatch, lines) if m]
    assert len(found) == 1, "no (or more than one) 'animating tabs:' line:\n" + "\n".join(lines)
    n, median, low, median_rest, low_rest, cost, ratio, busy, idle, rate, per_tab = (float(g) for g in found[0].groups())
    assert n == tabs
    assert median >= low > 0, "a tab drew no frame"
    assert median_rest >= low_rest >= 0
    assert cost > 0 and busy > 0 and idle > 0 and rate > 0 and per_tab > 0
    assert abs(ratio - busy / idle) <= 0.01 + 0.01 * ratio, (ratio, busy, idle)


def test_explorer_benchmark_runs_quick() -> None:
    proc = subprocess.run(
        [sys.executable, "bench/bench_explorer.py", "--quick"], cwd=ROOT, capture_output=True, text=True,
        encoding="utf-8", timeout=120,
        env={**os.environ, "PYTHONIOENCODING": "utf-8"},  # the report uses → and —
    )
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
