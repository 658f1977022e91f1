"""Ground truth comes only from the world: what the recorder accepts, and what it keeps aside."""

from __future__ import annotations

import logging
from dataclasses import replace
from pathlib import Path

import pytest

from recorder.recording import UNVERIFIED_METADATA, Recording
from recorder.verify import EVENT_AHEAD, HELD_STEPS, TOO_FAR, WorldGate
from swarm.logs.writer import McapLog
from swarm.protocol import keys
from swarm.protocol.messages import WorldEvent, WorldState, WorldStep
from swarm.protocol.scenario import BUILTIN
from tests.recorder.recorder_testlib import read_finished, simulated_states

RUN = "gate-run"
SCENARIO = BUILTIN["fig7"]
DT_S = SCENARIO.dt_s
N = SCENARIO.n


STATES = simulated_states(SCENARIO, 6)


def state_of(step: int, n: int = N, t_s: float | None = None, dx_m: float = 0.0) -> WorldState:
    """The world's state of ``step`` (a forgery of it if any other argument is given)."""
    state = STATES[step] if step < len(STATES) else replace(STATES[0], step=step, t_s=step * DT_S)
    robots = [replace(r, x=r.x + dx_m) for r in state.robots[:n]]
    return replace(state, robots=robots, t_s=state.t_s if t_s is None else t_s)


def frame(step: int, n: int = N, t_s: float | None = None, dx_m: float = 0.0) -> WorldStep:
    state = state_of(step, n, t_s, dx_m)
    return WorldStep(
        seq=step + 1,
        step=step,
        t_s=state.t_s,
        state=state.encode(),
        observations=[],
        commands=[(1, b"cmd-%d" % step)],
    )


HELD = "held"


def judge(gate: WorldGate[object], step_frame: WorldStep, state: WorldState) -> str | None:
    """The gate's decision on this frame now: None (accepted), a reason, or HELD."""
    token = object()
    decided = {id(item): reason for item, reason in gate.frame(step_frame, state, token)}
    return decided.get(id(token), HELD)


def event(seq: int, step: int, kind: str = "held_command") -> WorldEvent:
    return WorldEvent(seq=seq, step=step, t_s=step * DT_S, kind=kind, robot=1)


def test_gate_accepts_a_world_that_steps_forward() -> None:
    gate = WorldGate(SCENARIO)
    for step in range(5):
        assert judge(gate, frame(step), state_of(step)) is None
    assert gate.event(event(1, 4)) is None
    assert gate.event(event(2, 5)) is None


@pytest.mark.parametrize(
    ("step", "n", "t_s", "dx_m", "reason"),
    [
        (3, 7, None, 0.0, "step frame with 7 robots, not 8"),
        (2, N, None, 0.0, "step frame repeating a step"),
        (1, N, None, 0.0, "step frame going back"),
        (3, N, 100.0, 0.0, "step frame whose t is not step x dt"),
        (3, N, None, 0.01, "step frame moving a robot further than its wheels can"),
        (10**9, N, None, 0.0, "step frame outside the run's steps"),
    ],
)
def test_gate_rejects_frames_that_do_not_fit(
    step: int, n: int, t_s: float | None, dx_m: float, reason: str
) -> None:
    gate = WorldGate(SCENARIO)
    for k in range(3):
        assert judge(gate, frame(k), state_of(k)) is None
    assert judge(gate, frame(step, n, t_s, dx_m), state_of(step, n, t_s, dx_m)) == reason
    assert judge(gate, frame(3), state_of(3)) is None  # the real one still is


def test_gate_checks_turning_and_target() -> None:
    gate = WorldGate(SCENARIO)
    assert judge(gate, frame(0), state_of(0)) is None
    turned = replace(STATES[1], robots=[replace(r, theta=r.theta + 0.01) for r in STATES[1].robots])
    assert judge(gate, frame(1), turned) == "step frame turning a robot other than its wheels do"
    moved_target = replace(STATES[1], target=(9.0, 9.0))
    assert (
        judge(gate, frame(1), moved_target)
        == "step frame whose TARGET is not where the scenario puts it"
    )
    assert judge(gate, frame(1), state_of(1)) is None


def test_a_frame_skipping_a_step_waits_for_it_and_is_checked_against_it() -> None:
    gate: WorldGate[object] = WorldGate(SCENARIO)
    assert judge(gate, frame(0), state_of(0)) is None
    # a forger's frame of step 2 overtakes the world's step 1 on another link
    forged = state_of(2, dx_m=5.0)
    held = gate.frame(frame(2, dx_m=5.0), forged, "forged")
    assert held == []
    assert gate.frame(frame(1), state_of(1), "real 1") == [
        ("real 1", None),
        ("forged", "step frame moving a robot further than its wheels can"),
    ]
    assert judge(gate, frame(2), state_of(2)) is None


def test_frames_lost_for_good_are_given_up_after_held_steps() -> None:
    gate: WorldGate[object] = WorldGate(SCENARIO)
    states = simulated_states(SCENARIO, HELD_STEPS + 3)
    assert gate.frame(frame(0), states[0], 0) == [(0, None)]
    decided = []
    for k in range(2, HELD_STEPS + 2):  # step 1 never comes
        decided += gate.frame(frame(k), states[k], k)
    assert decided == [(k, None) for k in range(2, HELD_STEPS + 2)]
    assert gate.finish() == []


def test_a_frame_far_ahead_waits_for_a_run_of_steps_after_it() -> None:
    """One frame far ahead (a forger's) is put aside and hides nothing; the world's frames
    going on past a gap the bus lost for good are taken once HELD_STEPS consecutive came."""
    gate: WorldGate[object] = WorldGate(SCENARIO)
    far = gate.step_gap + 10
    states = simulated_states(SCENARIO, far + 100 + HELD_STEPS)
    for k in range(3):
        assert gate.frame(frame(k), states[k], k) == [(k, None)]
    assert gate.frame(frame(far), states[far], "forged") == []
    assert gate.frame(frame(3), states[3], 3) == [(3, None)]  # the real one still is
    decided = []
    after_gap = range(far + 100, far + 100 + HELD_STEPS)
    for k in after_gap:
        decided += gate.frame(frame(k), states[k], k)
    assert decided == [("forged", TOO_FAR)] + [(k, None) for k in after_gap]
    assert gate.frame(frame(4), states[4], 4) == [(4, "step frame going back")]
    assert gate.frame(frame(far * 10), state_of(far * 10), "far") == []
    assert gate.finish() == [("far", TOO_FAR)]


def test_gate_rejects_events_out_of_sequence_or_time() -> None:
    gate = WorldGate(SCENARIO)
    assert judge(gate, frame(0), state_of(0)) is None
    assert gate.event(event(1, 0, "started")) is None
    assert gate.event(event(10**9, 1)) == "event out of sequence"
    assert gate.event(event(1, 1)) == "event out of sequence"
    assert gate.event(replace(event(2, 1), t_s=100.0)) == "event whose t is not step x dt"
    assert gate.event(event(2, 5000)) == EVENT_AHEAD  # not yet: held by the recording
    assert gate.event(event(2, 1)) is None
    assert gate.event(event(3, 0)) == "event going back in steps"


def test_forged_samples_go_to_unverified_and_are_counted(tmp_path: Path) -> None:
    path = tmp_path / "g.mcap"
    recording = Recording(
        McapLog(str(path), library="test"), RUN, SCENARIO, logging.getLogger("t"), 1
    )
    step_key = keys.world_step(RUN)
    state_key = keys.world_state(RUN)
    real = [frame(k) for k in range(4)]
    recording.add(step_key, real[0].encode(), 10)
    recording.add(state_key, STATES[0].encode(), 11)  # the world never does
    recording.add(step_key, frame(1, n=7).encode(), 12)
    recording.add(step_key, real[1].encode(), 13)
    recording.add(step_key, real[1].encode(), 14)  # a repeat
    recording.add(step_key, frame(2, t_s=50.0).encode(), 15)
    recording.add(step_key, b"\xc1 not a frame", 16)
    recording.add(keys.robot_cmd(RUN, 3), b"direct", 17)
    recording.add(step_key, real[2].encode(), 18)
    recording.add(keys.world_event(RUN), event(1, 2).encode(), 19)
    recording.add(keys.world_event(RUN), event(10**6, 2).encode(), 20)
    recording.finish()

    rec = read_finished(path)
    assert [m.data for m in rec.on(state_key)] == [f.state for f in real[:3]]
    assert [m.data for m in rec.on(keys.robot_cmd(RUN, 1))] == [b"cmd-0", b"cmd-1", b"cmd-2"]
    assert [m.data for m in rec.on(keys.world_event(RUN))] == [event(1, 2).encode()]
    assert [m.log_time for m in rec.on(keys.unverified(RUN, step_key))] == [12, 14, 15, 16]
    assert [m.log_time for m in rec.on(keys.unverified(RUN, state_key))] == [11]
    assert keys.unverified(RUN, state_key) == f"swarm/{RUN}/unverified/world/state"
    assert rec.metadata[UNVERIFIED_METADATA] == {
        "not a key the world publishes on": "2",
        "step frame with 7 robots, not 8": "1",
        "step frame repeating a step": "1",
        "step frame whose t is not step x dt": "1",
        "undecodable step frame": "1",
        "event out of sequence": "1",
    }
    assert "7 unverified" in recording.summary()


def test_the_first_frame_of_a_run_has_the_robots_at_their_start() -> None:
    gate: WorldGate[object] = WorldGate(SCENARIO)
    # a forger's step 0 that reaches the recorder before the world's own
    assert judge(gate, frame(0, dx_m=5.0), state_of(0, dx_m=5.0)) == (
        "step frame of step 0 with robots off their start"
    )
    assert judge(gate, frame(0), state_of(0)) is None
