"""Which robots were absent from a run, and when: from the world's ``robot_lost`` and
``robot_joined`` events (simulated time and step), each robot's intervals away, whether it was
back by the end, and how much of the run it missed.

The events are the world's own (the recorder keeps anything else aside), but what does not fit
the run is left out and counted, as for the rest of the ground truth: an event of a robot the
run does not have, one of a step past the last recorded state, a ``robot_joined`` of a robot
not lost (the world's restart within one step: its body never stopped) and a second
``robot_lost`` of a robot already away.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any

from swarm.protocol.messages import EventKind, WorldEvent


@dataclass(frozen=True)
class Absence:
    """One stretch of a robot's absence: from its ``robot_lost`` to its ``robot_joined``, or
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


def absences_section(
    events: Iterable[WorldEvent], n: int, end_t_s: float, end_step: int
) -> dict[str, Any]:
    """The report's ``absences``: per robot ever lost (``"R5"``) its intervals (simulated s and
    steps), whether it was back by the end, its time away in all and that as a share of the
    run (0-1, of ``end_t_s``); and the events left out, per reason."""
    away, ignored = absence_intervals(events, n, end_t_s, end_step)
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
    return {"robots": robots, "ignored_events": ignored}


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
    """One line per robot ever lost, saying when and whether it came back; one saying none
    was when none was."""
    if not section["robots"]:
        return ["absent: none (no robot was lost)"]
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
