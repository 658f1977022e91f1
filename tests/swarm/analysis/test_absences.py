"""Absences from synthetic event streams: which robots were away, when, and for how much of
the run; what does not fit the run is left out and counted."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from swarm.analysis.absences import (
    IGNORED_AFTER_END,
    IGNORED_JOINED_NOT_LOST,
    IGNORED_LOST_TWICE,
    IGNORED_UNKNOWN_ROBOT,
    Absence,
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

    def section(self, n: int = 8) -> dict[str, Any]:
        return absences_section(self.events, n, END_T_S, END_STEP)


def test_no_events_means_none_absent() -> None:
    section = _Events().add("started", 0, 0).add("held_command", 3, 10).section()
    assert section == {"robots": {}, "ignored_events": {}}
    assert absence_lines(section) == ["absent: none (no robot was lost)"]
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
    assert absence_lines(section) == ["absent: none (no robot was lost)"]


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
        "tolerance 0.008 m/s over 2.5 s; but judged with R5, R6 absent (lost, bodies stopped))"
    )
    unsettled = judged_with_absences(
        _judgement(converged=False, shape_settled=False, convergence_time_s=None),
        section,
        END_T_S,
        2.5,
    )
    assert convergence_line(unsettled).endswith("judged with R5, R6 absent (lost, bodies stopped))")


def test_a_robot_back_before_the_judged_stretch_leaves_the_judgement_alone() -> None:
    # the last period's averages rest on the last two periods: from 55 s on
    back_early = _Events().lost(2, 1000).joined(2, 5450).section()
    judged = judged_with_absences(_judgement(), back_early, END_T_S, 2.5)
    assert judged["converged"] and judged["absent_while_judged"] == []
    back_late = _Events().lost(2, 1000).joined(2, 5550).section()
    assert judged_with_absences(_judgement(), back_late, END_T_S, 2.5)["absent_while_judged"] == [
        "R2"
    ]


def test_analyze_reports_the_absences_of_a_recorded_run(tmp_path: Path) -> None:
    """Through the log: events on the world's channel, past the recorder's checks."""
    raw = [
        (keys.world_event(RUN_ID), WorldEvent(10, 100, 0.5, "robot_lost", 8).encode()),
        (keys.world_event(RUN_ID), WorldEvent(11, 100, 0.5, "robot_lost", 42).encode()),
    ]
    path = write_run_log(tmp_path / "lost.mcap", steps=600, raw=raw).path
    report = analyze(read_run(path))
    r8 = report["absences"]["robots"]["R8"]
    assert list(report["absences"]["robots"]) == ["R8"]
    assert r8["intervals"] == [
        {"from_t_s": 0.5, "from_step": 100, "to_t_s": 3.0, "to_step": 600, "back": False}
    ]
    assert report["absences"]["ignored_events"] == {IGNORED_UNKNOWN_ROBOT: 1}
    assert report["absent_while_judged"] == ["R8"] and not report["converged"]
    assert "ignored for the absences: 1 robot_lost/joined of a robot the run does not have" in (
        surprise_lines(report)
    )
