"""Ground truth comes only from the world: forged states, frames, events and commands heard on a
real run change neither the recorded ground truth nor its analysis (issue 15, holes 4 and 6).

The runs are on an open bus (``--insecure``), so the forger's session gets in and the
recorder's own checks are what stand in its way; the default bus lets no stranger in at all
(test_default_bus.py)."""

from __future__ import annotations

import math
import threading
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import zenoh

from swarm.bus.session import BusConfig, LivelinessWatch, open_session
from swarm.launch.run import RunResult, run_swarm
from swarm.launch.spec import make_spec
from swarm.logs.runlog import read_run
from swarm.protocol import keys
from swarm.protocol.messages import (
    Command,
    Telemetry,
    WorldEvent,
    WorldState,
    WorldStep,
    decode_world_state,
    decode_world_step,
)
from swarm.protocol.scenario import Scenario, load_scenario
from tests.e2e.helpers import analyze_json

DURATION_S = 3.0
SAME_IN_BOTH = (
    "final",
    "predicted",
    "converged",
    "shape_settled",
    "residual_speed_mps",
    "det_m_hat",
    "cannot_converge",
    "convergence_time_s",
    "settled_time_s",
    "drift",
    "averaging_period_s",
    "min_pair_distance_m",
    "min_pair",
    "missed_commands",
    "duration_s",
    "steps",
    "paper",
)


def _run(scenario: Scenario, tmp_path: Path, run: str, attack: bool) -> Path:
    record = tmp_path / f"{run}.mcap"
    spec = make_spec(scenario, record, tmp_path / "runs", run, secure=False)
    results: list[RunResult] = []
    runner = threading.Thread(target=lambda: results.append(run_swarm(spec)), daemon=True)
    runner.start()
    if attack:
        session = open_session(BusConfig(connect=(spec.listen_endpoint,)))
        try:
            assert not LivelinessWatch(session, run).wait_for({"world", "recorder"}, 30.0)
            _attack(session, run, scenario)
            runner.join(timeout=120)
        finally:
            session.close()
    runner.join(timeout=120)
    assert results and results[0].completed, results
    return record


def _forgeries(frame: WorldStep, run: str, n: int) -> list[tuple[str, bytes]]:
    """Forged samples built from a real frame the attacker just heard."""
    state = decode_world_state(frame.state)
    far = [replace(r, x=r.x + 10.0) for r in state.robots]
    moved = replace(state, robots=far)
    seven = replace(state, robots=state.robots[:7])
    earlier = replace(moved, step=state.step - 1, t_s=(state.step - 1) * 0.005)

    def as_frame(s: WorldState, t_s: float | None = None) -> bytes:
        return replace(
            frame, step=s.step, t_s=s.t_s if t_s is None else t_s, state=s.encode()
        ).encode()

    telemetry = Telemetry(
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
    stale = Command(seq=1, step=0, t_s=0.0, phi1_dot=40.0, phi2_dot=-40.0, telemetry=telemetry)
    event = WorldEvent(
        seq=10**9,
        step=state.step,
        t_s=state.t_s,
        kind="finished",
        robot=0,
        counts={"held_commands": 999, "stale_commands": 999},
    )
    return [
        (keys.world_state(run), moved.encode()),
        (keys.world_step(run), as_frame(seven)),
        (keys.world_step(run), as_frame(moved)),  # repeats the step just heard
        (keys.world_step(run), as_frame(earlier)),  # goes back
        (keys.world_step(run), as_frame(moved, t_s=100.0)),
        (keys.world_event(run), event.encode()),
        (keys.robot_cmd(run, 99), stale.encode()),  # a robot the run does not have
        (keys.robot_cmd(run, 2), stale.encode()),  # a stale command of a real robot
        (keys.robot_cmd(run, n), replace(stale, step=10**6).encode()),
    ]


def _attack(session: zenoh.Session, run: str, scenario: Scenario) -> None:
    heard: list[WorldStep] = []
    lock = threading.Condition()

    def on_step(sample: zenoh.Sample) -> None:
        with lock:
            heard.append(decode_world_step(sample.payload.to_bytes()))
            lock.notify()

    subscriber = session.declare_subscriber(keys.world_step(run), on_step)
    try:
        for _ in range(20):
            with lock:
                lock.wait_for(lambda: bool(heard), timeout=30.0)
                frame = heard[-1]
                heard.clear()
            if frame.step >= scenario.steps - 10:
                break
            for key, payload in _forgeries(frame, run, scenario.n):
                session.put(key, payload)
            time.sleep(0.05)
    finally:
        subscriber.undeclare()


def _same(report: dict[str, Any]) -> dict[str, Any]:
    return {k: report.get(k) for k in SAME_IN_BOTH}


def test_forged_ground_truth_changes_neither_the_record_nor_the_analysis(
    tmp_path: Path, run_id: str
) -> None:
    scenario = load_scenario("fig7").with_duration(DURATION_S)
    clean = _run(scenario, tmp_path, f"{run_id}-clean", attack=False)
    attacked = _run(scenario, tmp_path, run_id, attack=True)

    clean_log, attacked_log = read_run(clean), read_run(attacked)
    assert attacked_log.steps.tolist() == clean_log.steps.tolist()
    assert (attacked_log.poses == clean_log.poses).all()
    assert attacked_log.unverified_counts(), "the forgeries were heard and kept aside"
    assert all(not math.isnan(v) for v in attacked_log.t_s)

    clean_report, attacked_report = analyze_json(clean), analyze_json(attacked)
    assert _same(attacked_report) == _same(clean_report)
    assert attacked_report["world_counts"]["held_commands"] == 0
    assert attacked_report["unverified"], attacked_report
    assert attacked_report["ignored_telemetry"] > 0
    assert attacked_report["messages"]["world/state"] == clean_report["messages"]["world/state"]
