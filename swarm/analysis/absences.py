"""Which robots were absent from a run, and when: from the world's own per-step record, each
robot's stretches away, whether it was back by the end, and how much of the run it missed.

The record: every recorded ``world/state`` says per robot whether its liveliness token was up
(``live``), and every step frame carries the commands the world heard in that step (recorded on
``/robot/<i>/cmd`` after the frame's state). A robot is **absent from step a to step b** when
at every recorded step from a to b - 1 it was not live, or no fresh command of its was heard in
that step's frame (the world held its last one): b is the first step it is live and heard
again (``back``), or the last recorded step if it never is. A stretch counts when it is longer
than :func:`grace_steps` (the scenario's ``command_hold_s``), or when it runs to the end of the
run with the robot gone (not live at the last state) or given up on (a ``held_command`` event
of the world in it: lockstep stopped waiting for it). So a killed robot is absent to the end, a
stopped one for the steps it sent nothing, and one rejoined is back.

The world's ``robot_lost`` / ``robot_joined`` events are a second source: they are folded into
intervals too, and one that covers no recorded state (a gap in the recording) is added, but
where the states were recorded the record wins. What of them does not fit the run is left out
and counted: an event of a robot the run does not have, one of a step past the last recorded
state, a ``robot_joined`` of a robot not lost (the world's restart within one step: its body
never stopped) and a second ``robot_lost`` of a robot already away.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

from swarm.protocol.messages import EventKind, WorldEvent
from swarm.protocol.scenario import Scenario

BoolArray = npt.NDArray[np.bool_]


def grace_steps(scenario: Scenario) -> int:
    """The longest stretch without a fresh command that is not an absence, in steps.

    ``command_hold_s`` is the scenario's own word on how long a robot's last command may stand
    in for it: the world drives the body on it that long and stops it after. A silence within
    it is a late robot, not an absent one, in both modes: in real time a command a period or a
    few late (the robot acts on the newest observation and may skip one under load); in
    lockstep one that missed ``command_timeout_s`` of wall time and is heard again at the
    world's next probe of a silent robot (every 0.1 s simulated), a loaded machine's hiccup
    that would otherwise make a run judged with a robot absent. A longer silence counts from
    its first held step, so a stop is measured by all the world did not hear."""
    return max(1, round(scenario.command_hold_s / scenario.dt_s))


@dataclass(frozen=True)
class StepRecord:
    """The world's record of a run per recorded step: ``steps`` and their ``t_s``; per robot
    (row i for robot i+1) whether it was ``live`` and whether a fresh command of its was
    ``heard`` in that step's frame."""

    steps: npt.NDArray[np.int64]
    t_s: npt.NDArray[np.float64]
    live: BoolArray
    heard: BoolArray
    grace_steps: int
    dt_s: float

    @classmethod
    def of(
        cls,
        steps: npt.NDArray[np.int64],
        t_s: npt.NDArray[np.float64],
        live: BoolArray,
        heard_steps: dict[int, npt.NDArray[np.int64]],
        scenario: Scenario,
    ) -> StepRecord:
        """From the steps each robot was heard at (as the run log keeps them)."""
        heard = np.zeros_like(live)
        for robot, at in heard_steps.items():
            if 1 <= robot <= len(live):
                heard[robot - 1] = np.isin(steps, at)
        return cls(steps, t_s, live, heard, grace_steps(scenario), scenario.dt_s)

    @property
    def n(self) -> int:
        return len(self.live)

    @property
    def end_step(self) -> int:
        return int(self.steps[-1])

    @property
    def end_t_s(self) -> float:
        return float(self.t_s[-1])

    def recorded_within(self, from_step: int, to_step: int) -> bool:
        """Some state of a step in [from, to) was recorded."""
        lo, hi = np.searchsorted(self.steps, [from_step, to_step])
        return bool(hi > lo)


@dataclass(frozen=True)
class Absence:
    """One stretch of a robot's absence: from its first step away to the step it is back, or
    to the end of the run (``back`` False)."""

    from_t_s: float
    from_step: int
    to_t_s: float
    to_step: int
    back: bool

    @property
    def length_s(self) -> float:
        return max(0.0, self.to_t_s - self.from_t_s)


IGNORED_UNKNOWN_ROBOT = "robot_lost/joined of a robot the run does not have"
IGNORED_AFTER_END = "robot_lost/joined past the last recorded state"
IGNORED_JOINED_NOT_LOST = "robot_joined of a robot not lost"
IGNORED_LOST_TWICE = "robot_lost of a robot already lost"


@dataclass
class _Tracker:
    """Folds the events in the world's order into intervals per robot."""

    n: int
    end_step: int
    away: dict[int, list[Absence]] = field(default_factory=dict)
    lost_at: dict[int, tuple[float, int]] = field(default_factory=dict)
    """Robots away now: since when (t_s, step)."""
    ignored: dict[str, int] = field(default_factory=dict)

    def ignore(self, why: str) -> None:
        self.ignored[why] = self.ignored.get(why, 0) + 1

    def fold(self, event: WorldEvent) -> None:
        if not 1 <= event.robot <= self.n:
            self.ignore(IGNORED_UNKNOWN_ROBOT)
        elif event.step > self.end_step:
            self.ignore(IGNORED_AFTER_END)
        elif event.kind == EventKind.ROBOT_LOST:
            if event.robot in self.lost_at:
                self.ignore(IGNORED_LOST_TWICE)
            else:
                self.lost_at[event.robot] = (event.t_s, event.step)
        else:
            since = self.lost_at.pop(event.robot, None)
            if since is None:
                self.ignore(IGNORED_JOINED_NOT_LOST)
            else:
                self.close(event.robot, since, event.t_s, event.step, back=True)

    def close(
        self, robot: int, since: tuple[float, int], t_s: float, step: int, *, back: bool
    ) -> None:
        self.away.setdefault(robot, []).append(Absence(since[0], since[1], t_s, step, back))


def absence_intervals(
    events: Iterable[WorldEvent], n: int, end_t_s: float, end_step: int
) -> tuple[dict[int, list[Absence]], dict[str, int]]:
    """Every absence of robots 1..n, by robot id, in time order (a robot still away at the end
    gets an interval to ``end_t_s`` / ``end_step``), and the events left out, per reason."""
    membership = [e for e in events if e.kind in (EventKind.ROBOT_LOST, EventKind.ROBOT_JOINED)]
    tracker = _Tracker(n, end_step)
    for event in sorted(membership, key=lambda e: e.seq):
        tracker.fold(event)
    for robot, since in tracker.lost_at.items():
        tracker.close(robot, since, end_t_s, end_step, back=False)
    return dict(sorted(tracker.away.items())), tracker.ignored


def _stretches(away: BoolArray) -> list[tuple[int, int]]:
    """(first, last) index of each run of True in ``away``."""
    edges = np.flatnonzero(np.diff(np.concatenate(([False], away, [False])).astype(np.int8)))
    return [(int(a), int(b) - 1) for a, b in zip(edges[::2], edges[1::2], strict=True)]


def record_intervals(
    record: StepRecord, given_up: Mapping[int, Sequence[int]]
) -> dict[int, list[Absence]]:
    """Every absence of robots 1..n by the per-step record (the module's rule); ``given_up``
    are the steps of the world's ``held_command`` events per robot."""
    last = len(record.steps) - 1
    away: dict[int, list[Absence]] = {}
    for row in range(record.n):
        robot = row + 1
        for first, final in _stretches(~record.live[row] | ~record.heard[row]):
            back = final < last
            to = final + 1 if back else last
            from_step, to_step = int(record.steps[first]), int(record.steps[to])
            counts = to_step - from_step > record.grace_steps or (
                not back
                and (
                    not record.live[row, last]
                    or any(from_step <= k <= to_step for k in given_up.get(robot, ()))
                )
            )
            if counts:
                interval = Absence(
                    float(record.t_s[first]), from_step, float(record.t_s[to]), to_step, back
                )
                away.setdefault(robot, []).append(interval)
    return away


def _unrecorded(record: StepRecord, interval: Absence) -> bool:
    """An interval of the events the record cannot judge: no state of its steps recorded,
    and long enough (or to the end) to count by the record's own rule."""
    long_enough = interval.to_step - interval.from_step > record.grace_steps or not interval.back
    # a step lost at is the record's to judge even when the interval ends there
    to_step = max(interval.to_step, interval.from_step + 1)
    return long_enough and not record.recorded_within(interval.from_step, to_step)


def all_intervals(
    record: StepRecord, events: Sequence[WorldEvent]
) -> tuple[dict[int, list[Absence]], dict[str, int]]:
    """The record's absences, with the events' where no state was recorded; and the events
    left out, per reason."""
    given_up: dict[int, list[int]] = {}
    for event in events:
        if event.kind == EventKind.HELD_COMMAND:
            given_up.setdefault(event.robot, []).append(event.step)
    away = record_intervals(record, given_up)
    by_events, ignored = absence_intervals(events, record.n, record.end_t_s, record.end_step)
    for robot, intervals in by_events.items():
        extra = [i for i in intervals if _unrecorded(record, i)]
        if extra:
            away[robot] = sorted(away.get(robot, []) + extra, key=lambda a: a.from_step)
    return dict(sorted(away.items())), ignored


def absences_section(record: StepRecord, events: Sequence[WorldEvent]) -> dict[str, Any]:
    """The report's ``absences``: per robot ever absent (``"R5"``) its intervals (simulated s
    and steps), whether it was back by the end, its time away in all and that as a share of
    the run (0-1, of its last recorded time); the grace (s) a silence had to pass to count;
    and the lost/joined events left out, per reason."""
    away, ignored = all_intervals(record, events)
    end_t_s = record.end_t_s
    robots = {}
    for robot, intervals in away.items():
        absent_s = sum(a.length_s for a in intervals)
        robots[f"R{robot}"] = {
            "intervals": [
                {
                    "from_t_s": round(a.from_t_s, 4),
                    "from_step": a.from_step,
                    "to_t_s": round(a.to_t_s, 4),
                    "to_step": a.to_step,
                    "back": a.back,
                }
                for a in intervals
            ],
            "back_by_end": intervals[-1].back,
            "absent_s": round(absent_s, 4),
            "share_of_run": round(absent_s / end_t_s, 4) if end_t_s > 0 else 0.0,
        }
    grace_s = round(record.grace_steps * record.dt_s, 4)
    return {"robots": robots, "grace_s": grace_s, "ignored_events": ignored}


def absent_between(section: dict[str, Any], from_t_s: float, to_t_s: float) -> list[str]:
    """The robots (``"R5"``) of an ``absences`` section away at some time in [from, to] s."""
    return [
        name
        for name, robot in section["robots"].items()
        if any(i["from_t_s"] <= to_t_s and i["to_t_s"] >= from_t_s for i in robot["intervals"])
    ]


def _interval_text(interval: dict[str, Any]) -> str:
    return (
        f"{interval['from_t_s']:.2f}-{interval['to_t_s']:.2f} s "
        f"(steps {interval['from_step']}-{interval['to_step']})"
    )


def absence_lines(section: dict[str, Any]) -> list[str]:
    """One line per robot ever absent, saying when and whether it came back; one saying none
    was when none was."""
    if not section["robots"]:
        return [
            f"absent: none (every robot live and heard every step, bar silences of at most "
            f"{section['grace_s']:.2f} s)"
        ]
    lines = []
    for name, robot in section["robots"].items():
        spans = " and ".join(_interval_text(i) for i in robot["intervals"])
        end = "back by the end" if robot["back_by_end"] else "to the end of the run"
        lines.append(
            f"absent: {name} at t = {spans}, {end}: {robot['absent_s']:.2f} s in all, "
            f"{100 * robot['share_of_run']:.1f} % of the run"
        )
    return lines


def ignored_absence_lines(section: dict[str, Any]) -> list[str]:
    """The lost/joined events left out, one line (none when none were)."""
    ignored = sorted(section["ignored_events"].items())
    if not ignored:
        return []
    listed = ", ".join(f"{count} {why}" for why, count in ignored)
    return [f"ignored for the absences: {listed}"]
