"""``analyze`` on run logs that hold surprises: it says what it found and never raises."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Any

import pytest

from swarm.analysis.check import analyze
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
