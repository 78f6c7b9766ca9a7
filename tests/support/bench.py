"""What the benchmarks' smoke tests read in the scripts' reports."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]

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


def run_bench(script: str, timeout: float) -> subprocess.CompletedProcess:
    """``bench/<script> --quick`` in a subprocess from the repository root, its report read as UTF-8
    (the reports use µ, §, ≥, →)."""
    return subprocess.run([sys.executable, f"bench/{script}", "--quick"], cwd=ROOT, capture_output=True, text=True,
                          encoding="utf-8", timeout=timeout, env={**os.environ, "PYTHONIOENCODING": "utf-8"})
