"""Issue 15, faults replay: a plan's kills and restarts happen at a simulated-time step in
lockstep, so the same plan gives the same run bit for bit, and a restarted robot's commands
count from its first step back."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from swarm.logs.runlog import RunLog, read_run
from swarm.protocol.messages import first_seq
from tests.e2e.helpers import swarm_up


def _plan(tmp_path: Path, kill_s: float, restart_s: float) -> Path:
    plan = tmp_path / "plan.toml"
    plan.write_text(
        f'[[events]]\naction = "kill"\ntarget = "robot/4"\nat_s = {kill_s}\n'
        f'[[events]]\naction = "restart"\ntarget = "robot/4"\nat_s = {restart_s}\n'
    )
    return plan


def _assert_robot_4_back_from_its_first_step(log: RunLog, kill_s: float, restart_s: float) -> None:
    dt_s = log.scenario.dt_s
    kill_step, back_step = round(kill_s / dt_s), round(restart_s / dt_s)
    assert np.array_equal(log.steps, np.arange(log.scenario.steps + 1))  # every step recorded
    lost = [e.step for e in log.events if (e.kind, e.robot) == ("robot_lost", 4)]
    joined = [e.step for e in log.events if (e.kind, e.robot) == ("robot_joined", 4)]
    # killed and back within one step, its body never stops
    assert (lost, joined) == ([kill_step] if kill_step < back_step else [], [back_step])
    done = {(item.action, f.step) for f in log.faults for item in f.items if item.key == "robot/4"}
    assert done == {("kill", kill_step), ("restart", back_step)}
    # its new incarnation's first command answers the step it came back at ...
    first = {t.step: t.seq for t in log.telemetry[4]}[back_step]
    assert first == first_seq(1) + 1
    # ... and moves its wheels at the next state (a state is taken before its step's commands)
    wheels = log.wheels[3]
    assert np.all(wheels[kill_step + 1 : back_step + 1] == 0.0)
    assert np.all(wheels[back_step + 1] != wheels[back_step])
    finished = log.events[-1]
    assert finished.kind == "finished" and "steps" in finished.counts
    for count in ("duplicate_commands", "old_seq_commands", "seq_jump_commands", "held_commands"):
        assert finished.counts[count] == 0, (count, finished.detail)


@pytest.mark.parametrize(
    ("kill_s", "restart_s"), [(5.0, 8.0), (10.0, 10.0)], ids=["kill5-restart8", "both-at-10"]
)
def test_a_kill_and_restart_replay_bit_for_bit(
    tmp_path: Path, run_id: str, kill_s: float, restart_s: float
) -> None:
    plan = _plan(tmp_path, kill_s, restart_s)
    logs = []
    for attempt in ("a", "b"):
        code, output, record = swarm_up(
            tmp_path, f"{run_id}{attempt}", "--faults", str(plan), "--duration", "12"
        )
        assert code == 0, output
        log = read_run(record)
        _assert_robot_4_back_from_its_first_step(log, kill_s, restart_s)
        logs.append(log)
    first, second = logs
    assert np.array_equal(first.steps, second.steps)
    assert np.array_equal(first.poses, second.poses)  # bit for bit
    assert np.array_equal(first.wheels, second.wheels)
    assert np.array_equal(first.target, second.target)
