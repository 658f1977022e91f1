"""``python -m world.steptime``: one JSON row per n, a usage line for anything else."""

from __future__ import annotations

import json
import subprocess
import sys


def _steptime(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "world.steptime", *args], capture_output=True, text=True, timeout=120
    )


def test_it_prints_the_step_cost_at_each_n() -> None:
    done = _steptime("2", "300")
    assert done.returncode == 0, done.stderr
    rows = json.loads(done.stdout)
    assert [row["n"] for row in rows] == [2, 300]
    for row in rows:
        assert row["cpu_ms_per_step"] > 0
        assert (
            abs(row["cpu_us_per_robot"] * row["n"] - row["cpu_ms_per_step"] * 1e3) < 0.1 * row["n"]
        )


def test_anything_but_robot_counts_gets_the_usage_line() -> None:
    for args in ((), ("8", "x"), ("1",), ("-3",)):
        done = _steptime(*args)
        assert done.returncode == 2
        assert done.stdout == ""
        assert done.stderr.startswith("usage: python -m world.steptime N")
