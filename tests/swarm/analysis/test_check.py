"""``analyze`` on run logs that hold surprises: it says what it found and never raises."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from swarm.analysis.check import (
    analyze,
    convergence_line,
    distance_names,
    drift_rates_mps,
    drift_tolerance_mps,
    surprise_lines,
    troop_distances,
)
from swarm.logs.runlog import read_run
from swarm.protocol import keys
from swarm.protocol.messages import Command, RobotPose, Telemetry, WorldEvent, WorldState
from tests.swarm.runlog_fixture import RUN_ID, write_run_log

STEPS = 600

FORGED_TELEMETRY = Telemetry(
    seq=1,
    step=0,
    t_s=0.0,
    v_desired=(50.0, 50.0),
    formation=(9.0, 9.0),
    role="end",
    target_seen=True,
    theta_odom_rad=0.0,
    theta_dot_rad_s=0.0,
)
FORGED = Command(seq=1, step=0, t_s=0.0, phi1_dot=40.0, phi2_dot=-40.0, telemetry=FORGED_TELEMETRY)


def _seven_robots(step: int) -> bytes:
    robots = [RobotPose(i, 0.0, 0.0, 0.0, 0.0, 0.0, True) for i in range(1, 8)]
    return WorldState(step + 1, step, step * 0.005, robots, (0.0, 0.0), (0.0, 0.0), 0).encode()


@pytest.fixture(scope="module")
def clean(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    path = write_run_log(tmp_path_factory.mktemp("clean") / "clean.mcap", steps=STEPS).path
    return analyze(read_run(path))


def _without_counts(report: dict[str, Any]) -> dict[str, Any]:
    left_out = {"messages", "latency_ms", "skipped_states", "ignored_telemetry", "world_counts"}
    return {k: v for k, v in report.items() if k not in left_out}


def test_states_of_another_robot_count_are_reported_not_raised(
    tmp_path: Path, clean: dict[str, Any]
) -> None:
    raw = [(keys.world_state(RUN_ID), _seven_robots(k)) for k in (5, 6, 10**6)]
    path = write_run_log(tmp_path / "seven.mcap", steps=STEPS, raw=raw).path
    report = analyze(read_run(path))
    assert report["skipped_states"] == {"7 robots": 3}
    assert _without_counts(report) == _without_counts(clean)


def test_telemetry_of_stale_commands_and_of_robots_the_run_lacks_is_ignored(
    tmp_path: Path, clean: dict[str, Any]
) -> None:
    raw = [
        (keys.robot_cmd(RUN_ID, 99), FORGED.encode()),
        (keys.robot_cmd(RUN_ID, 2), FORGED.encode()),  # step 0 was heard long ago
        (keys.robot_cmd(RUN_ID, 3), replace(FORGED, step=STEPS - 1).encode()),  # ahead
        (keys.robot_cmd(RUN_ID, 4), replace(FORGED, step=10**9, t_s=1e6).encode()),
    ]
    path = write_run_log(tmp_path / "stale.mcap", steps=STEPS, raw=raw).path
    log = read_run(path)
    assert sorted(log.telemetry) == list(range(1, 9))
    report = analyze(log)
    assert report["ignored_telemetry"] == 4
    assert report["residual_speed_mps"] == clean["residual_speed_mps"]
    assert _without_counts(report) == _without_counts(clean)


def test_world_counts_come_from_the_worlds_finished_event(tmp_path: Path) -> None:
    forged = WorldEvent(
        seq=10**9, step=3, t_s=0.015, kind="held_command", robot=1, counts={"held_commands": 999}
    )
    raw = [(keys.world_event(RUN_ID), forged.encode())]
    path = write_run_log(tmp_path / "events.mcap", steps=STEPS, raw=raw).path
    report = analyze(read_run(path))
    assert report["world_counts"] == {}  # the fixture's finished event counts nothing


# -- the convergence judgement ---------------------------------------------------------------


def test_troop_distances_are_every_pair_then_every_robot_to_target() -> None:
    averaged = np.array([[[0.0, 1.0], [1.0, 1.0], [1.0, 0.0]]])  # one sample, 3 robots
    assert distance_names(3) == ["R1-R2", "R1-R3", "R2-R3", "R1-TARGET", "R2-TARGET", "R3-TARGET"]
    np.testing.assert_allclose(
        troop_distances(averaged), [[1.0, math.sqrt(2), 1.0, 1.0, math.sqrt(2), 1.0]]
    )


def test_drift_is_the_slope_over_the_last_span_only() -> None:
    t = np.arange(0.0, 10.0, 0.05)
    shrinking_late = np.where(t < 7.0, 1.0, 1.0 - 0.01 * (t - 7.0))
    distances = np.column_stack((np.full_like(t, 2.0), shrinking_late))
    np.testing.assert_allclose(drift_rates_mps(t, distances, 2.5), [0.0, -0.01], atol=1e-12)
    assert drift_rates_mps(t[:1], distances[:1], 2.5).tolist() == [0.0, 0.0]


def test_drift_tolerance_is_the_settle_band_per_heading_period() -> None:
    assert drift_tolerance_mps(2.5) == pytest.approx(0.008)


def _report(**changes: Any) -> dict[str, Any]:
    report: dict[str, Any] = {
        "converged": True,
        "shape_settled": True,
        "convergence_time_s": 22.6,
        "drift": {"distance": "R1-R8", "max_mps": 0.0018, "tolerance_mps": 0.008, "over_s": 2.5},
        "residual_speed_mps": 0.0042,
        "residual_limit_mps": 0.1,
        "cannot_converge": [],
    }
    return report | changes


def test_convergence_line_gives_a_settle_time_only_when_settled() -> None:
    assert convergence_line(_report()) == (
        "converged: True (settled at 22.6 s, at most R1-R8 changing 0.0018 m/s, "
        "tolerance 0.008 m/s over 2.5 s; residual |v~| 0.0042 m/s)"
    )
    unsettled = convergence_line(
        _report(converged=False, shape_settled=False, convergence_time_s=None)
    )
    assert unsettled.startswith("converged: False (not settled: R1-R8 changing 0.0018 m/s")
    assert "settled at" not in unsettled
    stalled = convergence_line(_report(converged=False, cannot_converge=["R1", "R2"]))
    assert stalled.endswith("but det M^ near zero for R1, R2)")
    restless = convergence_line(_report(converged=False, residual_speed_mps=0.5))
    assert restless.endswith("but residual |v~| 0.5 m/s over 0.1 m/s)")


def test_an_unsettled_fixture_run_reports_its_drift(clean: dict[str, Any]) -> None:
    drift = clean["drift"]
    assert set(drift) == {"max_mps", "distance", "signed_mps", "tolerance_mps", "over_s"}
    assert drift["over_s"] == clean["averaging_period_s"]
    # 3 s of fig7 is far from settled: no settle time, and the text says by how much per second
    assert not clean["shape_settled"] and clean["convergence_time_s"] is None
    assert drift["max_mps"] > drift["tolerance_mps"]


def test_surprises_are_one_line_each() -> None:
    report = {
        "n": 8,
        "skipped_states": {"7 robots": 3},
        "ignored_telemetry": 4,
        "ignored_events": 0,
        "unverified": {"step frame going back": 2},
    }
    assert surprise_lines(report) == [
        "skipped: 3 states with 7 robots (not this run's 8 robots)",
        "ignored: 4 telemetry of robots the run does not have, of steps the world had not "
        "reached, or repeating a step",
        "not the world's, kept aside on unverified/ by the recorder: 2 step frame going back",
    ]
    assert surprise_lines({"n": 8}) == []
