"""Check a recorded run against the paper: final formation, eq. (20), collisions, convergence."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from swarm.runlog import FloatArray, RunLog
from swarm.scenario import (
    BUILTIN,
    PAPER_FIG7_RELATIVE_X,
    PAPER_FIG7_RELATIVE_Y,
)
from swarm.theory import best_rotation, max_coordinate_error, predicted_relative_positions, rotate

SETTLE_M = 0.02
"""Converged: positions relative to TARGET stay this close (m) to their final values."""

FINAL_WINDOW_S = 1.0
"""The final formation is the mean over this last stretch of the run (robots keep turning)."""


def _labelled(points: FloatArray) -> dict[str, list[float]]:
    return {
        f"R{i + 1}": [round(float(x), 4), round(float(y), 4)] for i, (x, y) in enumerate(points)
    }


def relative_to_target(log: RunLog) -> FloatArray:
    """n x steps x 2: every robot's position relative to TARGET, static frame."""
    return np.asarray(log.poses[:, :, :2] - log.target[None, :, :], dtype=np.float64)


def final_formation_vectors(log: RunLog) -> FloatArray:
    """Each robot's last reported formation vector, turned into the static frame with the true
    heading at the step it was computed for."""
    out = np.full((log.n, 2), np.nan)
    index = {int(s): k for k, s in enumerate(log.steps)}
    for robot_id, series in log.telemetry.items():
        if not series or not 1 <= robot_id <= log.n:
            continue
        last = series[-1]
        k = index.get(last.step, len(log.steps) - 1)
        theta = log.poses[robot_id - 1, k, 2]
        c, s = math.cos(theta), math.sin(theta)
        fx, fy = last.formation
        out[robot_id - 1] = (c * fx - s * fy, s * fx + c * fy)
    return out


def convergence_time_s(log: RunLog, relative: FloatArray, final: FloatArray) -> float | None:
    """Earliest time from which every robot stays within SETTLE_M of its final position."""
    deviation = np.max(np.hypot(*(relative - final[:, None, :]).transpose(2, 0, 1)), axis=0)
    outside = np.flatnonzero(deviation > SETTLE_M)
    if outside.size == 0:
        return float(log.t_s[0])
    last_out = int(outside[-1])
    if last_out + 1 >= len(log.t_s):
        return None
    return float(log.t_s[last_out + 1])


def min_pair_distance(log: RunLog) -> tuple[float, float, tuple[int, int]]:
    """Smallest centre-to-centre distance between two robots over the run: (m, t_s, (i, j))."""
    p = log.poses[:, :, :2]
    n = log.n
    best = (math.inf, 0.0, (0, 0))
    for i in range(n - 1):
        d = np.hypot(*(p[i + 1 :] - p[i][None]).transpose(2, 0, 1))
        k = np.unravel_index(int(np.argmin(d)), d.shape)
        if d[k] < best[0]:
            best = (float(d[k]), float(log.t_s[k[1]]), (i + 1, i + 2 + int(k[0])))
    return best


def min_obstacle_distance(log: RunLog) -> tuple[float, float] | None:
    """Smallest robot-centre to obstacle-surface distance: (m, t_s); None without obstacles."""
    if not log.scenario.obstacles:
        return None
    p = log.poses[:, :, :2]
    best = (math.inf, 0.0)
    for o in log.scenario.obstacles:
        d = np.hypot(p[..., 0] - o.x, p[..., 1] - o.y) - o.radius_m
        k = np.unravel_index(int(np.argmin(d)), d.shape)
        if d[k] < best[0]:
            best = (float(d[k]), float(log.t_s[k[1]]))
    return best


def _percentiles_ms(values: list[int]) -> dict[str, float] | None:
    if not values:
        return None
    arr = np.asarray(values, dtype=np.float64) / 1e6
    return {
        "p50": round(float(np.percentile(arr, 50)), 3),
        "p99": round(float(np.percentile(arr, 99)), 3),
    }


def paper_reference(log: RunLog) -> FloatArray | None:
    """The paper's reported final arc (eq. 27) where it applies: the reactive built-in scenarios
    with a static TARGET and the paper's 8 robots."""
    s = log.scenario
    builtin = BUILTIN.get(s.name)
    if (
        builtin is None
        or s.n != 8
        or s.control.formation != "reactive"
        or s.target.vx_mps
        or s.target.vy_mps
    ):
        return None
    return np.column_stack((PAPER_FIG7_RELATIVE_X, PAPER_FIG7_RELATIVE_Y))


def analyze(log: RunLog) -> dict[str, Any]:
    """The report behind ``swarm analyze --json``."""
    s = log.scenario
    relative = relative_to_target(log)
    window = log.t_s >= log.t_s[-1] - FINAL_WINDOW_S
    final = relative[:, window].mean(axis=1)
    formation = final_formation_vectors(log)
    predicted = predicted_relative_positions(formation, s.control.tau_chain, s.control.tau_target)
    t_conv = convergence_time_s(log, relative, final)
    pair_m, pair_t, pair = min_pair_distance(log)
    report: dict[str, Any] = {
        "scenario": s.name,
        "run": log.run,
        "n": s.n,
        "duration_s": round(float(log.t_s[-1]), 4),
        "steps": int(log.steps[-1]),
        "truncated": log.truncated,
        "final": {
            "relative_positions": _labelled(final),
            "formation_vectors": _labelled(formation),
        },
        "predicted": {
            "relative_positions": _labelled(predicted),
            "max_error_m": round(max_coordinate_error(final, predicted), 4),
        },
        "converged": t_conv is not None and t_conv <= float(log.t_s[-1]) - FINAL_WINDOW_S,
        "convergence_time_s": None if t_conv is None else round(t_conv, 3),
        "min_pair_distance_m": round(pair_m, 4),
        "min_pair": {"robots": list(pair), "t_s": round(pair_t, 3)},
        "messages": log.message_counts(),
        "missed_commands": log.held_commands,
        "malformed_in_log": log.malformed,
        "latency_ms": _latencies(log),
    }
    obstacle = min_obstacle_distance(log)
    if obstacle is not None:
        report["min_obstacle_distance_m"] = round(obstacle[0], 4)
        report["min_obstacle_t_s"] = round(obstacle[1], 3)
    reference = paper_reference(log)
    if reference is not None:
        angle = best_rotation(final, reference)
        report["paper"] = {
            "relative_positions": _labelled(reference),
            "max_error_m": round(max_coordinate_error(final, reference), 4),
            "rotation_deg": round(math.degrees(angle), 2),
            "max_error_rotated_m": round(max_coordinate_error(final, rotate(reference, angle)), 4),
        }
    return report


def _latencies(log: RunLog) -> dict[str, dict[str, float]]:
    """Send-to-record latency percentiles per kind of topic (obs, cmd, telemetry, state)."""
    grouped: dict[str, list[int]] = {}
    for topic, stats in log.topics.items():
        kind = topic.rsplit("/", 1)[-1]
        grouped.setdefault(kind, []).extend(stats.latencies_ns)
    out = {}
    for kind, values in sorted(grouped.items()):
        pct = _percentiles_ms(values)
        if pct is not None:
            out[kind] = pct
    return out
