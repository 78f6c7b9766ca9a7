"""Smoke test of bench/bench_robots.py: with --quick it runs, measures every robot preset in every column and
gives each aim a verdict line (PASS or FAIL; which one is not asserted: timings on a shared machine are no test)."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from support.bench import run_bench

pytestmark = pytest.mark.slow  # a benchmark script in a subprocess (and fresh processes of its own)

MODELS = Path(__file__).resolve().parents[1] / "models"
SUMMARY_PREFIXES = (
    "allegro presets, cached pose + load_model + decompose < 2 ms: ",
    "human presets, cached pose + load_model + decompose < 5 ms: ",
    "robot presets, edit (repose + load_model + decompose) < 30 ms: ",
)
TIME = r"[\d.]+ (?:µs|ms|s)"


def test_smoke_bench_robots_runs_and_gives_every_aim_a_verdict() -> None:
    proc = run_bench("bench_robots.py", timeout=300)
    assert proc.returncode == 0, proc.stderr
    lines = [line.strip() for line in proc.stdout.splitlines()]
    robots = sorted(p.stem for p in MODELS.glob("*.json") if "robot" in json.loads(p.read_text(encoding="utf-8")))
    assert len(robots) >= 3
    for name in robots:
        main = [line for line in lines if line.startswith(name + " ") and "proc.)" in line]
        assert len(main) == 1, f"no figures for {name}:\n{proc.stdout}"
        # cached [p10 – p90] (CPU), cold [p10 – p90], first call, v1 same size (CPU), ratio (CPU)
        assert re.search(rf"{TIME} \[{TIME} – {TIME}\] +{TIME} +{TIME} \[{TIME} – {TIME}\] +{TIME} \(1 proc\.\) +"
                         rf"{TIME} +{TIME} +[\d.]+× +[\d.]+×$", main[0]), main[0]
        parts = [line for line in lines if line.startswith(name + " ") and line.endswith(")") and "proc.)" not in line]
        assert len(parts) == 1 and len(re.findall(TIME, parts[0])) == 7, parts  # 4 parts, the edit's median, p10, p90
    for prefix in SUMMARY_PREFIXES:
        matching = [line for line in lines if line.startswith(prefix)]
        assert len(matching) == 1, f"missing summary line {prefix!r}:\n{proc.stdout}"
        assert matching[0][len(prefix):].split()[0] in ("PASS", "FAIL"), matching[0]
