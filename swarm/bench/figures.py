"""The bench's arithmetic on what it read: CPU per step by process, ratios, start and stop
times. Pure: the readings come in as numbers."""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any

ROBOT_PREFIX = "robot/"
"""CPU readings name each robot's process ``robot/<i>``; the others by role."""


def cpu_per_step_ms(
    before_s: Mapping[str, float], after_s: Mapping[str, float], steps: int
) -> dict[str, Any]:
    """CPU ms per step between two readings of ``{process: CPU seconds}`` taken ``steps``
    steps apart: by part (the robots summed as ``robots``), in all, and per robot (mean, max;
    None without robots)."""
    per_step = max(steps, 1)
    ms = {name: (after_s[name] - before_s.get(name, 0.0)) * 1e3 / per_step for name in after_s}
    robots = [v for name, v in ms.items() if name.startswith(ROBOT_PREFIX)]
    parts = {name: v for name, v in ms.items() if not name.startswith(ROBOT_PREFIX)}
    parts["robots"] = sum(robots)
    per_robot = (
        {"mean": round(sum(robots) / len(robots), 3), "max": round(max(robots), 3)}
        if robots
        else None
    )
    return {
        "cpu_ms_per_step": {name: round(v, 3) for name, v in parts.items()},
        "cpu_ms_per_step_total": round(sum(ms.values()), 3),
        "cpu_ms_per_step_robot": per_robot,
    }


def ratio(numerator: float | None, denominator: float | None, digits: int = 3) -> float | None:
    """``numerator / denominator``, None when either is missing or the denominator is not
    positive (a figure not measured is never shown as 0 or infinity)."""
    if numerator is None or denominator is None or denominator <= 0:
        return None
    return round(numerator / denominator, digits)


def start_stop_s(
    up_ns: int, returned_ns: int, world_events: Iterable[tuple[str, int]]
) -> dict[str, float | None]:
    """Start and stop times of one run from wall clocks (ns, one host): ``up_ns`` when
    run_swarm was called (swarm up's moment), ``returned_ns`` when it returned (every process
    gone), and the world's events as (kind, wall_ns): it says ``started`` just before its
    first step and ``finished`` just after its last. None where the event was not heard."""
    started = [t for kind, t in world_events if kind == "started"]
    finished = [t for kind, t in world_events if kind == "finished"]
    return {
        "start_to_first_step_s": round((started[0] - up_ns) / 1e9, 3) if started else None,
        "last_step_to_exit_s": round((returned_ns - finished[-1]) / 1e9, 3) if finished else None,
    }


def against_floor(runtime: Mapping[str, Any], floor: Mapping[str, Any]) -> dict[str, float | None]:
    """The runtime's lockstep row over the bare floor's at the same n: steps/s (1.0 is the
    floor's rate; below it, slower) and CPU per step of all processes (above 1, costlier)."""
    return {
        "steps_per_s": ratio(runtime.get("steps_per_s"), floor.get("steps_per_s")),
        "cpu_ms_per_step_total": ratio(
            runtime.get("cpu_ms_per_step_total"), floor.get("cpu_ms_per_step_total")
        ),
    }
