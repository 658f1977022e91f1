"""Check a recorded run against the paper: final formation, eq. (20), collisions, convergence."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from swarm.analysis.averaging import (
    constant_heading_robots,
    det_m_hat_series,
    heading_period_s,
)
from swarm.analysis.theory import (
    best_rotation,
    max_coordinate_error,
    predicted_relative_positions,
    rotate,
)
from swarm.logs.runlog import FloatArray, RunLog
from swarm.protocol.scenario import (
    BUILTIN,
    PAPER_FIG7_RELATIVE_X,
    PAPER_FIG7_RELATIVE_Y,
)

SETTLE_M = 0.02
"""Converged: the troop's shape stays this close (m) to its final values."""


RESIDUAL_MPS = 0.1
"""Converged also means the law is at rest: every robot's |v~| (averaged over the last heading
period) under this, plus what chasing a moving TARGET needs. A stalled robot — heading
constant, v~ perpendicular to it — sits still with a large |v~| (0.4 to 5.6 m/s in the
fixed-heading scenario); the paper's runs end under 0.01 m/s, except osc_decay (fig10), whose
shrinking oscillation slows the last approach (about 0.06 m/s at 30 s)."""


def residual_speed_mps(log: RunLog, period_s: float) -> float:
    """The largest mean |v~| of any robot over the run's last ``period_s`` (by the world's
    clock, so that no telemetry stamped with a later time can narrow the window)."""
    worst = 0.0
    since_s = float(log.t_s[-1]) - period_s
    for series in log.telemetry.values():
        last = [t for t in series if since_s <= t.t_s <= log.t_s[-1]]
        if last:
            speeds = [math.hypot(*t.v_desired) for t in last]
            worst = max(worst, sum(speeds) / len(speeds))
    return worst


def moving_average(series: FloatArray, window: int) -> FloatArray:
    """Trailing means over ``window`` samples along axis 0 (first window-1 samples dropped)."""
    window = max(1, min(window, series.shape[0]))
    c = np.cumsum(np.concatenate([np.zeros((1, *series.shape[1:])), series]), axis=0)
    return np.asarray((c[window:] - c[:-window]) / window, dtype=np.float64)


def shape_of(relative: FloatArray) -> FloatArray:
    """Rotation-invariant shape per sample (steps x (2n-1)): every robot's distance to TARGET
    and every chain link's length."""
    to_target = np.hypot(relative[..., 0], relative[..., 1]).T
    links = relative[1:] - relative[:-1]
    return np.concatenate([to_target, np.hypot(links[..., 0], links[..., 1]).T], axis=1)


def settle_time_s(t_s: FloatArray, deviation: FloatArray) -> float | None:
    """Earliest time from which ``deviation`` stays within SETTLE_M; None if it never does."""
    outside = np.flatnonzero(deviation > SETTLE_M)
    if outside.size == 0:
        return float(t_s[0])
    last_out = int(outside[-1])
    return None if last_out + 1 >= len(t_s) else float(t_s[last_out + 1])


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


def rotation_drift_deg_per_s(averaged: FloatArray, t_s: FloatArray, span_s: float = 5.0) -> float:
    """How fast the (period-averaged) arc still turns about TARGET over the last ``span_s``:
    the law is rotation invariant, so a chasing troop's arc may keep drifting."""
    k = int(np.searchsorted(t_s, t_s[-1] - span_s))
    if k >= len(t_s) - 1:
        return 0.0
    angle = best_rotation(averaged[-1], averaged[k])
    return math.degrees(angle) / float(t_s[-1] - t_s[k])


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
    period_s = heading_period_s(log)
    window = max(1, round(period_s / s.dt_s))
    averaged_t = log.t_s[window - 1 :] if len(log.t_s) >= window else log.t_s[-1:]
    averaged = moving_average(relative.transpose(1, 0, 2), window)  # steps x n x 2
    final = averaged[-1]
    shape = moving_average(shape_of(relative), window)
    t_conv = settle_time_s(averaged_t, np.max(np.abs(shape - shape[-1]), axis=1))
    t_still = settle_time_s(
        averaged_t, np.max(np.hypot(*(averaged - final).transpose(2, 0, 1)), axis=1)
    )
    formation = final_formation_vectors(log)
    predicted = predicted_relative_positions(formation, s.control.tau_chain, s.control.tau_target)
    pair_m, pair_t, pair = min_pair_distance(log)
    end_s = float(log.t_s[-1])
    residual = residual_speed_mps(log, period_s)
    target_speed = math.hypot(s.target.vx_mps, s.target.vy_mps)
    # A robot keeping pace with TARGET needs |v~| of about 2 |v_T| (averaged M = I/2).
    residual_ok = residual <= RESIDUAL_MPS + 2.5 * target_speed
    det_series = det_m_hat_series(log)
    stalled = constant_heading_robots(det_series) if det_series.size else []
    shape_settled = t_conv is not None and t_conv <= end_s - period_s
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
        "converged": shape_settled and residual_ok and not stalled,
        "shape_settled": shape_settled,
        "residual_speed_mps": round(residual, 4),
        "det_m_hat": {
            f"R{i + 1}": round(float(np.mean(row)), 4) if row.size else None
            for i, row in enumerate(det_series)
        },
        "cannot_converge": [f"R{i}" for i in stalled],
        "convergence_time_s": None if t_conv is None else round(t_conv, 3),
        "settled_time_s": None if t_still is None else round(t_still, 3),
        "rotation_drift_deg_per_s": round(rotation_drift_deg_per_s(averaged, averaged_t), 4),
        "averaging_period_s": round(period_s, 4),
        "min_pair_distance_m": round(pair_m, 4),
        "min_pair": {"robots": list(pair), "t_s": round(pair_t, 3)},
        "messages": log.message_counts(),
        "missed_commands": log.held_commands,
        "malformed_in_log": log.malformed,
        "skipped_states": log.skipped_states,
        "ignored_telemetry": log.ignored_telemetry,
        "ignored_events": log.ignored_events,
        "unverified": log.unverified_counts(),
        "latency_ms": _latencies(log),
        "faults_injected": faults_injected(log),
        "world_counts": world_counts(log),
    }
    if target_speed > 0:
        # Section 5: a troop chasing TARGET trails it by an offset proportional to its velocity
        centroid = final.mean(axis=0)
        report["moving_target"] = {
            "velocity_mps": [s.target.vx_mps, s.target.vy_mps],
            "troop_offset_m": [round(float(c), 4) for c in centroid],
            "offset_along_velocity_m": round(
                float(np.dot(centroid, (s.target.vx_mps, s.target.vy_mps)) / target_speed), 4
            ),
            "offset_per_speed_s": round(float(np.hypot(*centroid)) / target_speed, 3),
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


def faults_injected(log: RunLog) -> dict[str, dict[str, int]]:
    """What the fault plan did, per action and per kind of key (``obs``, ``cmd``, a process)."""
    out: dict[str, dict[str, int]] = {}
    for report in log.faults:
        for item in report.items:
            where = (
                item.key.rsplit("/", 1)[-1]
                if item.key.startswith("robot/") and item.key.count("/") == 2
                else item.key
            )
            per = out.setdefault(item.action, {})
            per[where] = per.get(where, 0) + 1
    return out


def world_counts(log: RunLog) -> dict[str, int]:
    """The world's own running totals: held, stale, duplicate and malformed commands, missed
    real-time periods — what went wrong without being injected. From its ``finished`` event
    (its final counts), else from its last event in the log."""
    finished = [e for e in log.events if e.kind == "finished"]
    last = finished[-1] if finished else (log.events[-1] if log.events else None)
    return dict(last.counts) if last is not None else {}


def _latencies(log: RunLog) -> dict[str, dict[str, float]]:
    """Send-to-record latency percentiles per kind of topic (obs, cmd, state, event...)."""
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
