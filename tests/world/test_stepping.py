"""world.stepping without a bus: who is sent what, what is applied, held, stopped and framed."""

from __future__ import annotations

import dataclasses

import pytest

from swarm.protocol.faults import FaultPlan, plan_from_dict
from swarm.protocol.messages import Command, decode_observation, decode_world_state, first_seq
from swarm.protocol.scenario import BUILTIN, Scenario
from world.stepping import SILENT_PROBE_S, WorldRules, pace

ALL = {f"robot/{i}" for i in range(1, 9)}


def _scenario(plan: FaultPlan | None = None) -> Scenario:
    scenario = BUILTIN["fig7"]
    return dataclasses.replace(scenario, faults=plan) if plan is not None else scenario


def _rules(plan: FaultPlan | None = None, alive: set[str] = ALL) -> WorldRules:
    rules = WorldRules(_scenario(plan), realtime=False)
    rules.update_live(alive)
    return rules


def _command(seq: int, step: int, phi: float = 1.0) -> Command:
    return Command(seq=seq, step=step, t_s=step * 0.005, phi1_dot=phi, phi2_dot=-phi)


def _step(rules: WorldRules, received: list[tuple[int, Command]]) -> None:
    now = float(rules.sim.step)
    rules.send_observations(now)
    rules.apply_commands(now, received)
    rules.enforce_hold_limit()
    rules.step_frame(rules.ground_truth(), [])
    rules.sim.integrate()


def test_every_live_robot_is_sent_its_observation_and_awaited():
    rules = _rules(alive=ALL - {"robot/3"})
    sends = rules.send_observations(0.0)
    assert [robot for robot, _ in sends.observations] == [1, 2, 4, 5, 6, 7, 8]
    assert sends.answers == {i: {0} for i in (1, 2, 4, 5, 6, 7, 8)}
    assert decode_observation(sends.observations[0][1]).step == 0


def test_a_delayed_observation_is_sent_its_delay_in_steps_later_and_awaited_then():
    rules = _rules(plan_from_dict({"rules": [{"on": "robot/2/obs", "delay_ms": 20.0}]}, "t"))
    for step in range(4):  # 20 ms is 4 steps of 5 ms
        assert 2 not in rules.send_observations(float(step)).answers
        rules.sim.integrate()
    sends = rules.send_observations(4.0)
    assert sends.answers[2] == {0}
    assert [robot for robot, _ in sends.observations].count(2) == 1
    assert rules.fault_report() is not None


def test_an_older_observation_is_sent_but_not_awaited():
    rules = _rules()
    rules.last_sent_step[1] = 5
    sends = rules.send_observations(0.0)
    assert 1 in [robot for robot, _ in sends.observations]
    assert 1 not in sends.answers


def test_commands_set_the_wheels_and_a_repeated_seq_is_a_duplicate():
    rules = _rules()
    rules.apply_commands(0.0, [(1, _command(1, 0, 2.0)), (1, _command(1, 0, 9.0))])
    assert rules.sim.wheels[0].tolist() == [2.0, -2.0]
    assert rules.duplicates == 1
    assert rules.last_applied_seq[1] == 1


def test_a_command_of_a_robot_not_live_is_not_applied():
    rules = _rules(alive=ALL - {"robot/4"})
    rules.apply_commands(0.0, [(4, _command(1, 0))])
    assert rules.sim.wheels[3].tolist() == [0.0, 0.0]


def test_a_dropped_command_is_reported_and_not_applied():
    rules = _rules(plan_from_dict({"rules": [{"on": "robot/1/cmd", "drop": 1.0}]}, "t"))
    rules.apply_commands(0.0, [(1, _command(1, 0))])
    assert rules.sim.wheels[0].tolist() == [0.0, 0.0]
    report = rules.fault_report()
    assert report is not None and [(i.key, i.action) for i in report.items] == [
        ("robot/1/cmd", "drop")
    ]
    assert rules.fault_report() is None  # taken


def test_missing_answers_are_held_for_live_robots_only():
    rules = _rules(alive=ALL - {"robot/2"})
    happenings = rules.hold_missing({1, 2}, 1.0)
    assert [(h.kind, h.robot) for h in happenings] == [("held_command", 1)]
    assert rules.held_commands == 1
    assert rules.counts()["held_commands"] == 1


def test_a_robot_that_let_a_timeout_pass_is_not_waited_for_until_heard():
    """One cut-off robot costs the others one timeout, not one per step: its command is held
    (counted each step), it is sent an observation only every SILENT_PROBE_S, and once heard
    it is awaited again."""
    rules = _rules()
    rules.send_observations(0.0)
    rules.hold_missing({5}, 1.0)
    probe_steps = round(SILENT_PROBE_S / rules.sim.scenario.dt_s)
    sent = []
    for step in range(1, 2 * probe_steps + 1):
        rules.sim.integrate()
        sends = rules.send_observations(float(step))
        assert rules.hold_missing(set(), 1.0) == []
        if 5 in sends.answers:
            assert sends.unawaited == {5}
            sent.append(step)
    assert sent == [probe_steps, 2 * probe_steps]
    assert rules.held_commands == 1 + 2 * probe_steps
    rules.heard_from({5})
    rules.sim.integrate()
    sends = rules.send_observations(0.0)
    assert 5 in sends.answers and sends.unawaited == frozenset()


def test_a_fault_plan_partition_makes_no_robot_silent():
    plan = plan_from_dict({"partitions": [{"robots": [5], "from_s": 0.0, "until_s": 1.0}]}, "t")
    rules = _rules(plan)
    sends = rules.send_observations(0.0)
    assert 5 not in sends.answers and sends.unawaited == frozenset()
    assert rules.silent == set()


def test_a_robot_back_after_a_cut_is_reported_with_the_cut_s_length():
    rules = _rules()
    rules.hold_missing({3}, 1.0)
    rules.update_live(ALL - {"robot/3"})
    for _ in range(200):
        rules.sim.integrate()
    change = rules.update_live(ALL)
    (joined,) = change.happenings
    assert joined.kind == "robot_joined"
    assert "after 1.00 s simulated (lost at t = 0.00 s)" in joined.detail
    assert 3 not in rules.silent


def test_a_robot_without_commands_is_stopped_after_the_hold_limit():
    rules = _rules()
    rules.apply_commands(0.0, [(i, _command(1, 0)) for i in range(1, 9)])
    hold_steps = round(rules.sim.scenario.command_hold_s / rules.sim.scenario.dt_s)
    for step in range(1, hold_steps + 3):
        _step(rules, [(i, _command(step + 1, step)) for i in range(2, 9)])
    assert 1 in rules.stopped and 2 not in rules.stopped
    assert rules.sim.wheels[0].tolist() == [0.0, 0.0]
    assert rules.enforce_hold_limit() == []  # once


def test_a_robot_lost_is_stopped_and_one_back_counts_afresh():
    rules = _rules()
    rules.apply_commands(0.0, [(3, _command(7, 0))])
    rules.sim.integrate()
    change = rules.update_live(ALL - {"robot/3"})
    assert (change.lost, change.joined) == ([3], [])
    assert [(h.kind, h.robot) for h in change.happenings] == [("robot_lost", 3)]
    assert rules.sim.wheels[2].tolist() == [0.0, 0.0] and 3 in rules.stopped
    change = rules.update_live(ALL)
    assert (change.lost, change.joined) == ([], [3])
    assert [(h.kind, h.robot) for h in change.happenings] == [("robot_joined", 3)]
    assert rules.last_applied_seq[3] == 0 and rules.last_sent_step[3] == -1


def test_the_step_frame_carries_ground_truth_observations_sent_and_commands_heard():
    rules = _rules(alive=ALL - {"robot/8"})
    state = rules.ground_truth()
    rules.send_observations(0.0)
    frame = rules.step_frame(state, [(1, b"heard")])
    assert (frame.seq, frame.step) == (1, 0)
    assert [robot for robot, _ in frame.observations] == list(range(1, 8))
    assert frame.commands == [(1, b"heard")]
    truth = decode_world_state(frame.state)
    assert [r.live for r in truth.robots] == [True] * 7 + [False]
    assert rules.step_frame(state, []).observations == []  # taken


def test_events_carry_the_running_counts():
    rules = _rules()
    rules.hold_missing({1}, 1.0)
    event = rules.event(rules.started(), {"stale_commands": 2})
    assert event.seq == 1 and event.kind == "started"
    assert event.counts["held_commands"] == 1 and event.counts["stale_commands"] == 2
    finished = rules.event(rules.finished(1234, {}), {})
    assert finished.seq == 2 and finished.counts["stepping_us"] == 1234
    assert finished.detail == "completed 6000 steps"


def test_the_finished_event_names_who_sent_what_was_rejected():
    rules = _rules()
    rejected = {("seq_jump", "robot/3"): 5, ("bad_key", "robot/'03'"): 1}
    detail = rules.finished(1, rejected).detail
    assert detail.endswith("; rejected 5 seq_jump from robot/3, 1 bad_key from robot/'03'")
    many = {("bad_key", f"robot/'x{k}'"): 1 for k in range(12)}
    assert rules.finished(1, many).detail.endswith(" and 2 more kinds or senders")


@pytest.mark.parametrize(
    ("tick", "now", "expected"),
    [
        (0.0, 0.004, (0.01, pytest.approx(0.006), False)),  # on time: sleep to the next tick
        (0.0, 0.015, (0.01, 0.0, True)),  # late, less than a period: keep the beat
        (0.0, 0.05, (0.05, 0.0, True)),  # far behind: start again from now
    ],
)
def test_pace(tick, now, expected):
    assert pace(tick, now, 0.01) == expected


KILL_AND_RESTART = {
    "events": [
        {"action": "restart", "target": "robot/4", "at_s": 0.01},
        {"action": "kill", "target": "robot/4", "at_s": 0.01},
        {"action": "kill", "target": "robot/2", "at_s": 0.005},
        {"action": "kill", "target": "world", "at_s": 0.0},
        {"action": "kill", "target": "recorder", "at_s": 0.0},
        {"action": "restart", "target": "recorder", "at_s": 0.02},
    ]
}


def test_lockstep_holds_for_a_robots_events_in_step_then_plan_order():
    rules = WorldRules(_scenario(plan_from_dict(KILL_AND_RESTART, "t")), realtime=False)
    # the world's own events and the recorder's (not awaited here) are not held for
    assert [(h.index, h.step) for h in rules.holds] == [(2, 1), (0, 2), (1, 2)]
    assert rules.hold_now() is None  # step 0
    rules.sim.integrate()
    hold = rules.hold_now()
    assert hold is not None and hold.index == 2
    happening = rules.awaiting(hold)
    assert (happening.kind, happening.robot) == ("awaiting_fault", 2)
    assert happening.extra == {"process_event": 2}
    rules.carried_out(hold)
    assert rules.hold_now() is None
    rules.sim.integrate()
    assert [h.index for h in (rules.hold_now(),) if h] == [0]


def test_a_hold_is_settled_once_reported_and_the_tokens_show_it():
    rules = WorldRules(_scenario(plan_from_dict(KILL_AND_RESTART, "t")), realtime=False)
    kill, restart = rules.holds[0], rules.holds[1]
    assert (kill.event.action, restart.event.action) == ("kill", "restart")
    assert not kill.settled(False, ALL - {"robot/2"})  # gone on its own: not yet reported
    assert not kill.settled(True, ALL)  # reported, but its token not yet seen gone
    assert kill.settled(True, ALL - {"robot/2"})
    assert not restart.settled(True, ALL - {"robot/4"})  # its successor's token not up yet
    assert restart.settled(True, ALL)


def test_the_recorders_kill_is_held_for_when_awaited_and_nothing_in_real_time():
    plan = plan_from_dict(KILL_AND_RESTART, "t")
    awaited = WorldRules(_scenario(plan), realtime=False, recorder_awaited=True)
    assert [h.index for h in awaited.holds] == [4, 2, 0, 1]
    assert WorldRules(_scenario(plan), realtime=True, recorder_awaited=True).holds == []


def test_a_restarted_robots_next_incarnation_is_never_a_duplicate():
    rules = _rules()
    rules.apply_commands(0.0, [(3, _command(2000, 0))])
    rules.sim.integrate()
    # killed and restarted between two looks at the tokens: never seen to go
    rules.apply_commands(1.0, [(3, _command(first_seq(1) + 1, 1, phi=2.0))])
    assert rules.duplicates == 0 and rules.sim.wheels[2].tolist() == [2.0, -2.0]
    rules.update_live(ALL - {"robot/3"})
    rules.update_live(ALL)
    assert rules.last_applied_seq[3] == first_seq(1)  # a rejoin keeps the incarnation


def _carry_out_holds(rules: WorldRules) -> None:
    while (hold := rules.hold_now()) is not None:
        rules.carried_out(hold)


def test_a_robot_killed_and_restarted_within_a_step_keeps_moving_and_counts_afresh():
    plan = plan_from_dict(
        {
            "events": [
                {"action": "kill", "target": "robot/4", "at_s": 0.005},
                {"action": "restart", "target": "robot/4", "at_s": 0.005},
            ]
        },
        "t",
    )
    rules = _rules(plan)
    rules.apply_commands(0.0, [(4, _command(2000, 0))])
    rules.sim.integrate()
    _carry_out_holds(rules)
    change = rules.update_live(ALL)  # the tokens seen gone and back while held
    assert (change.lost, change.joined) == ([], [4])
    assert [(h.kind, h.robot) for h in change.happenings] == [("robot_joined", 4)]
    assert rules.sim.wheels[3].tolist() == [1.0, -1.0] and 4 not in rules.stopped
    assert rules.last_sent_step[4] == -1
    assert rules.update_live(ALL).joined == []  # taken once


def test_a_restart_of_a_robot_running_all_along_changes_nothing():
    plan = plan_from_dict(
        {"events": [{"action": "restart", "target": "robot/4", "at_s": 0.0}]}, "t"
    )
    rules = _rules(plan)
    _carry_out_holds(rules)
    assert rules.update_live(ALL).joined == []


def test_at_an_early_end_only_a_robot_the_world_was_not_hearing_is_lost():
    """Issue 23: the supervisor ends a run without restarts when a robot dies and stops every
    process at once; the last state names the dead robot (it owed a command) and not the ones
    whose tokens went with the run."""
    rules = _rules()
    rules.send_observations(0.0)
    rules.apply_commands(0.0, [(i, _command(1, 0)) for i in range(1, 9) if i != 3])
    rules.hold_missing({3}, 1.0)
    rules.sim.integrate()
    change = rules.update_live_at_end(set())
    assert (change.lost, change.joined) == ([3], [])
    assert [(h.kind, h.robot) for h in change.happenings] == [("robot_lost", 3)]
    state = decode_world_state(rules.ground_truth())
    assert [r.id for r in state.robots if not r.live] == [3]


def test_at_an_early_end_a_robot_quiet_for_a_probe_period_is_lost_in_real_time():
    rules = WorldRules(_scenario(), realtime=True)
    rules.update_live(ALL)
    probe_steps = round(SILENT_PROBE_S / rules.sim.scenario.dt_s)
    for step in range(probe_steps + 2):
        rules.apply_commands(0.0, [(i, _command(step + 1, step)) for i in range(2, 9)])
        rules.sim.integrate()
    assert rules.update_live_at_end({"robot/2"}).lost == [1]


def test_a_robot_whose_token_was_never_seen_is_never_lost():
    """In real time as in lockstep: robot_lost is for a robot the world had live."""
    for realtime in (False, True):
        rules = WorldRules(_scenario(), realtime=realtime)
        assert rules.update_live(ALL - {"robot/4"}).happenings == []
        rules.sim.integrate()
        change = rules.update_live(ALL - {"robot/4", "robot/5"})
        assert change.lost == [5]
        assert [(h.kind, h.robot) for h in change.happenings] == [("robot_lost", 5)]
        assert 4 not in rules.update_live_at_end(set()).lost


def test_a_watchdog_s_stop_command_is_counted_a_law_s_command_is_not():
    from tests.swarm.protocol.samples import TEL

    rules = _rules()
    law = dataclasses.replace(_command(1, 0), telemetry=TEL)
    rules.apply_commands(0.0, [(1, law), (2, _command(1, 0, 0.0)), (3, _command(1, 0, 0.0))])
    rules.apply_commands(1.0, [(2, _command(2, 0, 0.0)), (2, _command(2, 0, 0.0))])
    counts = rules.counts()
    assert counts["watchdog_stops"] == 3  # robot 2 twice (its repeat is a duplicate), robot 3
    assert counts["watchdog_robots"] == 2
