"""Issue 14 item 1's acceptance: a control law from a plug-in, run as separate robot processes
from a scenario file and from --controller; a broken plug-in is reported in one line naming the
robot and the plug-in, its robot holds still, and the run still ends."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from swarm.logs.runlog import read_run
from swarm.protocol.scenario import BUILTIN, BUILTIN_LAW, with_overrides
from tests.e2e.broken_laws import RAISES_AT_STEP
from tests.e2e.helpers import swarm_up

GO_TO_TARGET = "robot_agent.examples.go_to_target:GoToTarget"
BROKEN = "tests.e2e.broken_laws"


def _distances_to_target_m(record: Path) -> tuple[np.ndarray, np.ndarray]:
    """Each robot's distance to TARGET at the first and the last recorded step."""
    run = read_run(record)
    gap = run.poses[:, :, :2] - run.target[np.newaxis, :, :2]
    distance = np.hypot(gap[..., 0], gap[..., 1])
    return distance[:, 0], distance[:, -1]


def test_the_example_law_runs_from_a_scenario_file(tmp_path: Path, run_id: str) -> None:
    scenario = with_overrides(
        BUILTIN["fig7"],
        {
            "n": 3,
            "duration_s": 6.0,
            "controller.class": GO_TO_TARGET,
            "controller.params": {"speed_mps": 0.6, "stop_distance_m": 0.5},
        },
    )
    path = tmp_path / "greedy.toml"
    path.write_text(scenario.to_toml(), encoding="utf-8")
    code, out, record = swarm_up(tmp_path, run_id, "--scenario", str(path))
    assert code == 0, out
    first, last = _distances_to_target_m(record)
    # fig7's line is 3 m from TARGET or more; 6 s at 0.6 m/s bring each robot to its stop
    # distance, where it stays
    assert np.all(first > 2.9), first
    assert np.all((last > 0.45) & (last < 0.55)), last
    assert read_run(record).scenario.controller.law.class_path == GO_TO_TARGET


def test_the_example_law_runs_from_the_command_line_for_one_robot(
    tmp_path: Path, run_id: str
) -> None:
    code, out, record = swarm_up(
        tmp_path,
        run_id,
        "-n",
        "3",
        "--duration",
        "4",
        "--controller",
        f"2={GO_TO_TARGET}",
    )
    assert code == 0, out
    run = read_run(record)
    assert run.scenario.controller.for_robot(2).class_path == GO_TO_TARGET
    assert run.scenario.controller.for_robot(1).class_path == BUILTIN_LAW
    first, last = _distances_to_target_m(record)
    # robot 2 starts right above TARGET, facing it: 4 s at the default 0.3 m/s straight down
    assert first[1] - last[1] > 1.1, (first, last)
    assert np.ptp(run.poses[1, :, 0]) < 1e-6  # never turned off the line to TARGET


def test_broken_laws_are_reported_in_one_line_and_their_robots_hold_still(
    tmp_path: Path, run_id: str
) -> None:
    broken = {
        1: f"{BROKEN}_not_there:Law",
        2: f"{BROKEN}:Raises",
        3: f"{BROKEN}:ReturnsNaN",
        4: f"{BROKEN}:WrongShape",
    }
    flags = [arg for i, law in broken.items() for arg in ("--controller", f"{i}={law}")]
    code, out, record = swarm_up(tmp_path, run_id, "-n", "5", "--duration", "2", *flags)
    assert code == 1, out  # the run ended, and says it did not run the laws it was given
    reports = [line for line in out.splitlines() if " failed: " in line]
    assert len(reports) == 4, out
    for i, law in broken.items():
        (line,) = [r for r in reports if f"robot {i}: controller {law} failed: " in r]
        assert line.endswith("the robot holds still"), line
    assert "cannot import: ModuleNotFoundError" in reports[0]
    assert f"raised at step {RAISES_AT_STEP}: ZeroDivisionError" in reports[1]
    assert "phi1_dot_rad_s = nan" in reports[2]
    assert "returned a tuple" in reports[3]

    run = read_run(record)
    assert run.t_s[-1] == 2.0  # the run went on to its end
    still = run.poses[:, RAISES_AT_STEP + 2 :, :]
    for i in broken:
        assert np.ptp(still[i - 1], axis=0).max() == 0.0, f"robot {i} moved"
    assert np.ptp(run.poses[0, :, :], axis=0).max() == 0.0  # it never had a law
    assert math.hypot(*np.ptp(run.poses[4, :, :2], axis=0)) > 0.1  # robot 5's law is fine
