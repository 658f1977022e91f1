"""Absences from the world's per-step record (live flags and commands heard, built in memory)
and from synthetic event streams where the record has no states: which robots were away, when,
and for how much of the run; what does not fit the run is left out and counted."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from swarm.analysis.absences import (
    IGNORED_AFTER_END,
    IGNORED_JOINED_NOT_LOST,
    IGNORED_LOST_TWICE,
    IGNORED_UNKNOWN_ROBOT,
    Absence,
    StepRecord,
    absence_intervals,
    absence_lines,
    absences_section,
    absent_between,
    ignored_absence_lines,
)
from swarm.analysis.check import analyze, convergence_line, judged_with_absences, surprise_lines
from swarm.logs.runlog import read_run
from swarm.protocol import keys
from swarm.protocol.messages import WorldEvent
from tests.swarm.runlog_fixture import RUN_ID, write_run_log

DT_S = 0.01
END_T_S = 60.0
END_STEP = 6000
GRACE_STEPS = 50  # command_hold_s 0.5 s at 0.01 s a step


class _Record:
    """A world's per-step record at 0.01 s a step: every step recorded, every robot live and
    heard (ordinary lockstep) until told otherwise."""

    def __init__(self, n: int = 8, end_step: int = END_STEP) -> None:
        self.steps = np.arange(end_step + 1, dtype=np.int64)
        self.live = np.ones((n, end_step + 1), dtype=np.bool_)
        self.heard = np.ones((n, end_step + 1), dtype=np.bool_)
        self.heard[:, -1] = False  # the last state, after the last step, carries no command

    def silent(self, robot: int, steps: range) -> _Record:
        self.heard[robot - 1, steps.start : steps.stop] = False
        return self

    def gone(self, robot: int, steps: range) -> _Record:
        self.live[robot - 1, steps.start : steps.stop] = False
        self.heard[robot - 1, steps.start : steps.stop] = False
        return self

    def only(self, kept: np.ndarray) -> _Record:
        """Keep the states of these steps alone (a recording with gaps)."""
        self.steps, self.live, self.heard = (
            self.steps[kept],
            self.live[:, kept],
            self.heard[:, kept],
        )
        return self

    def of(self) -> StepRecord:
        return StepRecord(self.steps, self.steps * DT_S, self.live, self.heard, GRACE_STEPS, DT_S)

    def section(self, events: _Events | None = None) -> dict[str, Any]:
        return absences_section(self.of(), [] if events is None else events.events)


class _Events:
    """A world's event stream, seq numbered in the order written, at 0.01 s a step."""

    def __init__(self) -> None:
        self.events: list[WorldEvent] = []

    def add(self, kind: str, robot: int, step: int) -> _Events:
        seq = len(self.events) + 1
        self.events.append(WorldEvent(seq, step, step * DT_S, kind, robot))
        return self

    def lost(self, robot: int, step: int) -> _Events:
        return self.add("robot_lost", robot, step)

    def joined(self, robot: int, step: int) -> _Events:
        return self.add("robot_joined", robot, step)

    def held(self, robot: int, step: int) -> _Events:
        return self.add("held_command", robot, step)

    def section(self, n: int = 8) -> dict[str, Any]:
        """Only the first and the last state recorded: the events speak for the steps
        between."""
        return _Record(n).only(np.array([0, END_STEP])).section(self)


def test_no_events_means_none_absent() -> None:
    section = _Events().add("started", 0, 0).add("held_command", 3, 10).section()
    assert section == {"robots": {}, "grace_s": 0.5, "ignored_events": {}}
    assert absence_lines(section) == [
        "absent: none (every robot live and heard every step, bar silences of at most 0.50 s)"
    ]
    assert ignored_absence_lines(section) == []


def test_a_robot_lost_and_rejoined_is_away_between_the_two() -> None:
    section = _Events().lost(3, 1240).joined(3, 1852).section()
    assert section["robots"] == {
        "R3": {
            "intervals": [
                {
                    "from_t_s": 12.4,
                    "from_step": 1240,
                    "to_t_s": 18.52,
                    "to_step": 1852,
                    "back": True,
                }
            ],
            "back_by_end": True,
            "absent_s": 6.12,
            "share_of_run": 0.102,
        }
    }
    assert absence_lines(section) == [
        "absent: R3 at t = 12.40-18.52 s (steps 1240-1852), back by the end: "
        "6.12 s in all, 10.2 % of the run"
    ]


def test_a_robot_lost_and_never_back_is_away_to_the_end_of_the_run() -> None:
    away, ignored = absence_intervals(
        _Events().lost(5, 2520).events, n=8, end_t_s=END_T_S, end_step=END_STEP
    )
    assert away == {5: [Absence(25.2, 2520, END_T_S, END_STEP, back=False)]}
    assert ignored == {}
    section = _Events().lost(5, 2520).section()
    assert not section["robots"]["R5"]["back_by_end"]
    assert absence_lines(section) == [
        "absent: R5 at t = 25.20-60.00 s (steps 2520-6000), to the end of the run: "
        "34.80 s in all, 58.0 % of the run"
    ]


def test_a_robot_lost_twice_has_two_intervals_and_their_sum() -> None:
    events = _Events().lost(2, 200).joined(2, 350).lost(6, 400).lost(2, 1000).joined(6, 700)
    section = events.section()
    r2 = section["robots"]["R2"]
    assert [(i["from_step"], i["to_step"], i["back"]) for i in r2["intervals"]] == [
        (200, 350, True),
        (1000, END_STEP, False),
    ]
    assert r2["absent_s"] == 51.5 and not r2["back_by_end"]
    assert section["robots"]["R6"]["back_by_end"]
    assert list(section["robots"]) == ["R2", "R6"]  # by robot id
    assert absence_lines(section)[0] == (
        "absent: R2 at t = 2.00-3.50 s (steps 200-350) and 10.00-60.00 s (steps 1000-6000), "
        "to the end of the run: 51.50 s in all, 85.8 % of the run"
    )


def test_events_are_taken_in_the_worlds_order_not_the_recorded_one() -> None:
    events = _Events().lost(4, 100).joined(4, 300).events
    assert absence_intervals(events[::-1], 8, END_T_S, END_STEP)[0] == {
        4: [Absence(1.0, 100, 3.0, 300, back=True)]
    }


def test_joined_without_lost_and_lost_while_lost_are_ignored_and_counted() -> None:
    # a restart within one step: robot_joined with no robot_lost, its body never stopped
    events = _Events().joined(1, 50).lost(7, 100).lost(7, 150).joined(7, 300)
    section = events.section()
    assert list(section["robots"]) == ["R7"]
    assert section["robots"]["R7"]["intervals"][0]["from_step"] == 100  # the first loss
    assert section["ignored_events"] == {IGNORED_JOINED_NOT_LOST: 1, IGNORED_LOST_TWICE: 1}
    assert ignored_absence_lines(section) == [
        "ignored for the absences: 1 robot_joined of a robot not lost, "
        "1 robot_lost of a robot already lost"
    ]


def test_events_of_robots_the_run_lacks_or_past_its_end_are_ignored_and_counted() -> None:
    events = _Events().lost(9, 100).lost(0, 100).joined(99, 200).lost(3, END_STEP + 1)
    section = events.section(n=8)
    assert section["robots"] == {}
    assert section["ignored_events"] == {IGNORED_UNKNOWN_ROBOT: 3, IGNORED_AFTER_END: 1}
    assert absence_lines(section)[0].startswith("absent: none")


def test_absent_between_names_robots_away_at_some_time_in_the_window() -> None:
    section = _Events().lost(1, 100).joined(1, 200).lost(5, 5000).section()
    assert absent_between(section, 55.0, 60.0) == ["R5"]
    assert absent_between(section, 1.5, 60.0) == ["R1", "R5"]
    assert absent_between(section, 2.5, 40.0) == []


def _judgement(**changes: Any) -> dict[str, Any]:
    judgement: dict[str, Any] = {
        "converged": True,
        "shape_settled": True,
        "convergence_time_s": 40.0,
        "drift": {"distance": "R1-R8", "max_mps": 0.0018, "tolerance_mps": 0.008, "over_s": 2.5},
        "residual_speed_mps": 0.0042,
        "residual_limit_mps": 0.1,
        "cannot_converge": [],
    }
    return judgement | changes


def test_a_troop_judged_with_robots_absent_is_not_called_converged() -> None:
    section = _Events().lost(5, 4500).lost(6, 4500).section()
    judged = judged_with_absences(_judgement(), section, END_T_S, 2.5)
    assert judged["absent_while_judged"] == ["R5", "R6"]
    assert not judged["converged"] and judged["shape_settled"]
    assert convergence_line(judged) == (
        "converged: False (settled at 40.0 s, at most R1-R8 changing 0.0018 m/s, "
        "tolerance 0.008 m/s over 2.5 s; but judged with R5, R6 absent (lost or silent))"
    )
    unsettled = judged_with_absences(
        _judgement(converged=False, shape_settled=False, convergence_time_s=None),
        section,
        END_T_S,
        2.5,
    )
    assert convergence_line(unsettled).endswith("judged with R5, R6 absent (lost or silent))")


def test_a_robot_back_before_the_judged_stretch_leaves_the_judgement_alone() -> None:
    # the last period's averages rest on the last two periods: from 55 s on
    back_early = _Events().lost(2, 1000).joined(2, 5450).section()
    judged = judged_with_absences(_judgement(), back_early, END_T_S, 2.5)
    assert judged["converged"] and judged["absent_while_judged"] == []
    back_late = _Events().lost(2, 1000).joined(2, 5550).section()
    assert judged_with_absences(_judgement(), back_late, END_T_S, 2.5)["absent_while_judged"] == [
        "R2"
    ]


def test_ordinary_lockstep_shows_no_absence_and_a_short_silence_none_either() -> None:
    assert _Record().section()["robots"] == {}
    # real time: the first answers come a step or two in, one command late, a token flap
    record = _Record().silent(1, range(0, 2)).silent(4, range(3000, 3001)).gone(6, range(1, 3))
    assert record.silent(7, range(100, 100 + GRACE_STEPS)).section()["robots"] == {}


def test_a_stopped_robot_is_absent_for_the_steps_it_sent_nothing_whatever_its_token_did() -> None:
    """The finding: a 10 s SIGSTOP, 300 steps without a command of its, was 'lost 0.06 s'
    (its lease ran out at the stop's end); the record says 3.00 s."""
    record = _Record().silent(2, range(201, 501)).gone(2, range(489, 501))
    events = _Events().held(2, 201).lost(2, 489).joined(2, 501)
    section = record.section(events)
    assert section["robots"]["R2"]["intervals"] == [
        {"from_t_s": 2.01, "from_step": 201, "to_t_s": 5.01, "to_step": 501, "back": True}
    ]
    assert section["robots"]["R2"]["absent_s"] == 3.0


def test_a_killed_robot_is_absent_to_the_end_and_a_rejoined_one_is_back() -> None:
    """The finding: robot 3 killed was never named. Gone from step 4802 on: its last command
    was heard at 4800, the world held it at 4801 and its token was gone by 4802."""
    record = _Record().silent(3, range(4801, 4802)).gone(3, range(4802, END_STEP + 1))
    record.gone(5, range(1000, 1400))
    section = record.section(_Events().held(3, 4801).lost(3, 4802).lost(5, 1000).joined(5, 1400))
    r3, r5 = section["robots"]["R3"], section["robots"]["R5"]
    assert r3["intervals"] == [
        {"from_t_s": 48.01, "from_step": 4801, "to_t_s": 60.0, "to_step": END_STEP, "back": False}
    ]
    assert not r3["back_by_end"] and r5["back_by_end"]
    assert r5["intervals"][0]["from_step"] == 1000 and r5["intervals"][0]["to_step"] == 1400
    judged = judged_with_absences(_judgement(), section, END_T_S, 2.5)
    assert judged["absent_while_judged"] == ["R3"] and not judged["converged"]


def test_a_silence_at_the_end_counts_when_gone_or_given_up_on() -> None:
    """A killed robot whose run ends a step later: its token gone at the last state, or (an
    older recording, the last state taken before the world looked) the world's held_command."""
    gone = _Record().silent(3, range(END_STEP - 2, END_STEP)).gone(3, range(END_STEP, END_STEP + 1))
    assert gone.section()["robots"]["R3"]["intervals"][0]["from_step"] == END_STEP - 2
    silent = _Record().silent(3, range(END_STEP - 2, END_STEP))
    assert silent.section()["robots"] == {}
    given_up = silent.section(_Events().held(3, END_STEP - 2))["robots"]["R3"]
    assert given_up["intervals"][0] == {
        "from_t_s": 59.98,
        "from_step": END_STEP - 2,
        "to_t_s": 60.0,
        "to_step": END_STEP,
        "back": False,
    }


def test_events_speak_only_for_steps_the_recording_lacks() -> None:
    kept = np.r_[0:1000, 2000 : END_STEP + 1]
    record = _Record().only(kept)
    events = _Events().lost(4, 1200).joined(4, 1500).lost(6, 300).joined(6, 400)
    section = record.section(events)
    assert list(section["robots"]) == ["R4"]  # R6 was live and heard at every recorded step
    assert section["robots"]["R4"]["intervals"][0]["from_step"] == 1200


def test_analyze_takes_the_worlds_record_over_its_events(tmp_path: Path) -> None:
    """Through the log: a robot the world did not hear for 1 s is absent, one a robot_lost
    event names but that every state has live and heard is not."""
    raw = [
        (keys.world_event(RUN_ID), WorldEvent(10, 100, 0.5, "robot_lost", 8).encode()),
        (keys.world_event(RUN_ID), WorldEvent(11, 100, 0.5, "robot_lost", 42).encode()),
    ]
    run = write_run_log(tmp_path / "silent.mcap", steps=600, raw=raw, silent={2: range(100, 300)})
    report = analyze(read_run(run.path))
    assert list(report["absences"]["robots"]) == ["R2"]
    assert report["absences"]["robots"]["R2"]["intervals"] == [
        {"from_t_s": 0.5, "from_step": 100, "to_t_s": 1.5, "to_step": 300, "back": True}
    ]
    assert report["absent_while_judged"] == ["R2"] and not report["converged"]
    assert report["absences"]["ignored_events"] == {IGNORED_UNKNOWN_ROBOT: 1}
    assert "ignored for the absences: 1 robot_lost/joined of a robot the run does not have" in (
        surprise_lines(report)
    )
