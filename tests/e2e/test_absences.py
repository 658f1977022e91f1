"""Issue 23, absences from the world's own record: a robot stopped (SIGSTOP) and continued is
absent for what it did not send and back by the end; one SIGKILLed is absent to the end; the
rest are never named. The tester's run named robot 2 (lost for 0.06 s at the end of a 10 s
stop, by its lease) and never robot 3 (killed, its run ended before the world looked at the
tokens again, so its last state had it live)."""

from __future__ import annotations

import contextlib
import os
import signal
import threading
from pathlib import Path

from swarm.launch.run import RunResult, run_swarm
from swarm.launch.spec import make_spec
from swarm.logs.runlog import read_run
from swarm.protocol import keys
from swarm.protocol.messages import decode_world_clock
from swarm.protocol.scenario import load_scenario
from tests.e2e.helpers import analyze_json, join_run
from tests.e2e.test_resilience import _pid_of

STOP_AT_S = 1.0
CONTINUE_AT_S = 2.5
"""Simulated: the stop lasts 1.5 s of the world's time, well past the scenario's hold limit."""
KILL_AT_S = 3.5
DURATION_S = 5.0


def test_a_stopped_robot_is_absent_for_what_it_did_not_send_and_a_killed_one_to_the_end(
    tmp_path: Path, run_id: str
) -> None:
    scenario = load_scenario("fig7").with_duration(DURATION_S)
    spec = make_spec(scenario, tmp_path / "run.mcap", tmp_path / "runs", run_id)
    results: list[RunResult] = []
    runner = threading.Thread(target=lambda: results.append(run_swarm(spec)), daemon=True)
    runner.start()
    session = join_run(spec)
    world_t_s = [0.0]
    ticked = threading.Condition()

    def on_clock(payload: bytes) -> None:
        with ticked:
            world_t_s[0] = decode_world_clock(payload).t_s
            ticked.notify_all()

    clock = session.declare_subscriber(
        keys.world_clock(run_id), lambda sample: on_clock(sample.payload.to_bytes())
    )

    def wait_for_world(t_s: float) -> None:
        with ticked:
            assert ticked.wait_for(lambda: world_t_s[0] >= t_s, timeout=120), world_t_s

    stopped = _pid_of(run_id, "--id 2 ")
    killed = _pid_of(run_id, "--id 3 ")
    try:
        wait_for_world(STOP_AT_S)
        os.kill(stopped, signal.SIGSTOP)
        try:
            wait_for_world(CONTINUE_AT_S)
        finally:
            os.kill(stopped, signal.SIGCONT)
        wait_for_world(KILL_AT_S)
        os.kill(killed, signal.SIGKILL)
        runner.join(timeout=180)
    finally:
        clock.undeclare()
        session.close()
        with contextlib.suppress(ProcessLookupError):
            os.kill(stopped, signal.SIGCONT)
    # without restarts, the supervisor ends the run once robot 3 is dead
    assert results and not results[0].completed, results
    assert any("robot 3" in failure for failure in results[0].failures), results[0].failures
    log = read_run(tmp_path / "run.mcap")
    report = analyze_json(tmp_path / "run.mcap")
    absences = report["absences"]["robots"]
    assert sorted(absences) == ["R2", "R3"], absences
    assert "R3" in report["absent_while_judged"]
    assert report["converged"] is False
    r3 = absences["R3"]
    assert r3["back_by_end"] is False and len(r3["intervals"]) == 1, r3
    assert r3["intervals"][-1]["to_step"] == log.steps[-1]
    assert KILL_AT_S - 0.2 <= r3["intervals"][0]["from_t_s"] <= KILL_AT_S + 0.2, r3
    r2 = absences["R2"]
    assert r2["back_by_end"] is True and len(r2["intervals"]) == 1, r2
    (stretch,) = r2["intervals"]
    assert STOP_AT_S - 0.1 <= stretch["from_t_s"] <= STOP_AT_S + 0.1, r2
    assert CONTINUE_AT_S - 0.1 <= stretch["to_t_s"] <= CONTINUE_AT_S + 0.3, r2
    assert r2["absent_s"] >= CONTINUE_AT_S - STOP_AT_S - 0.2, r2
    # the world held robot 2's last command at every step it is said absent
    assert log.held_commands >= round(r2["absent_s"] / scenario.dt_s)
    # the last state the world recorded has robot 3 gone and the others live
    assert log.live[:, -1].tolist() == [True, True, False, True, True, True, True, True]
