"""``swarm bench --scale``: how each part's cost grows with the troop, on this machine.

The world's pure step at each n (a child ``python -m world.steptime``: swarm never imports the
world), full lockstep runs with the recorder at each n (steps/s, CPU per step per process and
per robot, robot RSS, start to the first step), and ``swarm analyze`` over each run's recording
(robot-states per CPU second). Growth is given per robot, from the smallest measured n to the
largest, so a part that grows faster than the troop shows as a ratio above 1.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from swarm.bench.cli_cost import SWARM_CLI, child_cpu_s
from swarm.bench.figures import ratio
from swarm.bench.measure import lockstep_run

Report = Callable[[str], None]

WORLD_SIZES = (8, 64, 256, 1024)
RUN_SIZES = (8, 128, 256)


def measure_world_step(sizes: Sequence[int], python: str = sys.executable) -> list[dict[str, Any]]:
    """The world's step without I/O at each n, from a child process."""
    done = subprocess.run(
        [python, "-m", "world.steptime", *map(str, sizes)],
        capture_output=True,
        text=True,
        check=True,
        timeout=600,
    )
    rows: list[dict[str, Any]] = json.loads(done.stdout)
    return rows


def measure_analysis(
    recording: Path, n: int, steps: int, python: str = sys.executable
) -> dict[str, Any]:
    """CPU of ``swarm analyze --json`` over one recording, and robot-states per CPU second."""
    cpu_s = child_cpu_s([python, "-c", SWARM_CLI, "analyze", "--json", str(recording)], repeats=1)
    robot_states = n * (steps + 1)
    return {
        "n": n,
        "robot_states": robot_states,
        "mcap_mb": round(recording.stat().st_size / 1e6, 2),
        "cpu_s": cpu_s,
        "robot_states_per_cpu_s": round(robot_states / cpu_s) if cpu_s > 0 else None,
    }


def growth_per_robot(
    rows: Sequence[dict[str, Any]], figure: Callable[[dict[str, Any]], Any]
) -> float | None:
    """``figure`` per robot at the largest n over the same at the smallest (1: linear)."""
    measured = [(row["n"], figure(row)) for row in rows if figure(row) is not None]
    if len(measured) < 2:
        return None
    (n_small, small), (n_large, large) = min(measured), max(measured)
    return ratio(large / n_large, small / n_small)


def _robot_cpu_ms(row: dict[str, Any]) -> float | None:
    per_robot = row.get("cpu_ms_per_step_robot")
    return None if per_robot is None else float(per_robot["mean"])


def run_scale_bench(
    world_sizes: Sequence[int] = WORLD_SIZES,
    run_sizes: Sequence[int] = RUN_SIZES,
    sim_s: float = 1.0,
    secure: bool = True,
    report: Report | None = None,
) -> dict[str, Any]:
    """Every scale figure from one pass; ``secure``: the runs take swarm up's default
    secured bus (False: --insecure's)."""
    say = report or (lambda _line: None)
    out: dict[str, Any] = {
        "cpu_count": os.cpu_count(),
        "python": sys.version.split()[0],
        "load_average_1m": {"start": round(os.getloadavg()[0], 2)},
        "sim_s": sim_s,
        "secure": secure,
    }
    say(f"the world's step without I/O at n = {', '.join(map(str, world_sizes))}")
    out["world_step"] = measure_world_step(world_sizes)
    out["world_step_growth_per_robot"] = {
        "from_n": min(n for n in world_sizes if n >= 64) if max(world_sizes) >= 64 else None,
        "ratio": growth_per_robot(
            [r for r in out["world_step"] if r["n"] >= 64], lambda r: r["cpu_ms_per_step"]
        ),
    }
    runs, analyses = [], []
    with tempfile.TemporaryDirectory(prefix="swarm-scale-") as scratch:
        for n in run_sizes:
            say(f"lockstep n={n}, recorder on, {sim_s:g} s simulated")
            row, result = lockstep_run(n, True, sim_s, Path(scratch), secure=secure)
            runs.append(row)
            say(f"swarm analyze of the n={n} recording")
            analyses.append(measure_analysis(result.record_path, n, row["steps"]))
    out["lockstep"] = runs
    smallest, largest = min(runs, key=lambda r: r["n"]), max(runs, key=lambda r: r["n"])
    out["robot_cpu_per_step_largest_over_smallest_n"] = ratio(
        _robot_cpu_ms(largest), _robot_cpu_ms(smallest)
    )
    out["analysis"] = analyses
    out["load_average_1m"]["end"] = round(os.getloadavg()[0], 2)
    return out
