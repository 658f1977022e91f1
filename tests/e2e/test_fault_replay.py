"""Issue 15, faults replay: a plan's kills and restarts happen at a simulated-time step in
lockstep, so the same plan gives the same run bit for bit, and a restarted robot's commands
count from its first step back."""

from __future__ import annotations

import contextlib
import dataclasses
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from swarm.bus.session import BusConfig, open_session
from swarm.launch.run import RunResult, run_swarm
from swarm.launch.spec import free_tcp_port, make_spec
from swarm.logs.runlog import RunLog, read_run
from swarm.protocol import keys
from swarm.protocol.faults import load_plan
from swarm.protocol.messages import WorldStep, decode_world_event, first_seq
from swarm.protocol.scenario import load_scenario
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


def test_forged_step_frames_do_not_bring_the_plans_events_forward(
    tmp_path: Path, run_id: str
) -> None:
    """On an open bus (the default one refuses the stranger), step frames claiming t = 100 s
    make the supervisor carry out nothing: the world asks for each event at its step."""
    scenario = dataclasses.replace(
        load_scenario("fig7").with_duration(12.0), faults=load_plan(_plan(tmp_path, 5.0, 8.0))
    )
    spec = make_spec(scenario, tmp_path / "run.mcap", tmp_path / "runs", run_id, secure=False)
    results: list[RunResult] = []
    runner = threading.Thread(target=lambda: results.append(run_swarm(spec)), daemon=True)
    runner.start()
    attacker = open_session(BusConfig(connect=(spec.listen_endpoint,)))
    try:
        started = threading.Event()
        events = attacker.declare_subscriber(
            keys.world_event(spec.run),
            lambda sample: (
                started.set()
                if decode_world_event(sample.payload.to_bytes()).kind == "started"
                else None
            ),
        )
        assert started.wait(120), "the world never started"
        events.undeclare()
        forged = WorldStep(
            seq=20001, step=20000, t_s=100.0, state=b"", observations=[], commands=[]
        ).encode()
        until = time.monotonic() + 2.0
        while time.monotonic() < until:
            attacker.put(keys.world_step(spec.run), forged)
            time.sleep(0.01)
        runner.join(timeout=300)
    finally:
        attacker.close()
    assert results and results[0].completed, results
    log = read_run(results[0].record_path)
    assert log.unverified_counts(), "the forged frames were heard"
    _assert_robot_4_back_from_its_first_step(log, 5.0, 8.0)


def _held_world(tmp_path: Path, run_id: str, *args: str) -> tuple[subprocess.Popen[str], str]:
    """A world alone (no supervisor) whose plan kills robot 4 at step 10."""
    plan = tmp_path / "kill.toml"
    plan.write_text('[[events]]\naction = "kill"\ntarget = "robot/4"\nat_s = 0.05\n')
    scenario_file = tmp_path / "scenario.toml"
    scenario = dataclasses.replace(load_scenario("fig7"), faults=load_plan(plan))
    scenario_file.write_text(scenario.to_toml())
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    world = subprocess.Popen(
        [
            *(sys.executable, "-m", "world", "--run", run_id, "--scenario", str(scenario_file)),
            *("--listen", endpoint, *args),
        ],
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    return world, endpoint


@contextlib.contextmanager
def _robots_standing_in(endpoint: str, run_id: str) -> Iterator[threading.Event]:
    """Robots' tokens (they never answer) on the world's bus; yields "the world asked for a
    process event"."""
    session = open_session(BusConfig(connect=(endpoint,)))
    asked = threading.Event()
    try:
        session.declare_subscriber(
            keys.world_event(run_id),
            lambda sample: (
                asked.set()
                if decode_world_event(sample.payload.to_bytes()).kind == "awaiting_fault"
                else None
            ),
        )
        tokens = [
            session.liveliness().declare_token(keys.alive(run_id, keys.alive_robot(i)))
            for i in range(1, 9)
        ]
        yield asked
        for token in tokens:
            token.undeclare()
    finally:
        session.close()


def test_a_world_held_for_a_process_event_honours_its_stop_signal(
    tmp_path: Path, run_id: str
) -> None:
    world, endpoint = _held_world(tmp_path, run_id, "--start-timeout", "600")
    try:
        with _robots_standing_in(endpoint, run_id) as asked:
            assert asked.wait(120), "the world never asked for the kill"
            world.send_signal(signal.SIGTERM)
            assert world.wait(timeout=60) == 1  # stopped, not given up after 600 s, nor killed
    finally:
        _kill_group(world)


def test_a_world_held_for_a_process_event_gives_up_clearly(tmp_path: Path, run_id: str) -> None:
    world, endpoint = _held_world(tmp_path, run_id, "--start-timeout", "2")
    try:
        with _robots_standing_in(endpoint, run_id) as asked:
            assert asked.wait(120), "the world never asked for the kill"
            assert world.wait(timeout=60) == 1  # no supervisor ever carries it out
        assert world.stderr is not None
        assert "gave up after 2 s waiting for the supervisor to kill robot/4" in world.stderr.read()
    finally:
        _kill_group(world)


def _kill_group(process: subprocess.Popen[str]) -> None:
    if process.poll() is None:
        os.killpg(process.pid, signal.SIGKILL)
        process.wait()


def test_in_real_time_a_robot_restarted_at_once_is_never_taken_for_its_predecessor(
    tmp_path: Path, run_id: str
) -> None:
    """On the wall clock nothing waits: the world may never see robot 4's token go, yet its
    new incarnation's commands are applied, none dropped as a duplicate or an old seq."""
    plan = _plan(tmp_path, 3.0, 3.0)
    code, output, record = swarm_up(
        tmp_path, run_id, "--realtime", "--faults", str(plan), "--duration", "8"
    )
    assert code == 0, output
    log = read_run(record)
    first = min(t.step for t in log.telemetry[4] if t.seq >= first_seq(1))
    counts = log.events[-1].counts
    assert counts["duplicate_commands"] == counts["old_seq_commands"] == 0, log.events[-1].detail
    # from its first command on, applied as often as a robot never restarted
    k = int(np.searchsorted(log.steps, first))
    changes = np.any(np.diff(log.wheels[:, k:], axis=1) != 0.0, axis=2).sum(axis=1)
    assert changes[3] > 0.8 * changes[1], changes
