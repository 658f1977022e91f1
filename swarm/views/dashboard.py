"""The live view of a run for ``swarm up``: one row per robot, a header with the run's pace.

``DashboardFeed`` follows the bus cheaply: the newest ``world/step`` (ground truth and the
commands, which carry the robots' telemetry) is kept by Zenoh (a ring channel of one) and read
a few times a second; only the world's rare events go through a Python callback. ``render``
turns a snapshot into a rich table and ``plain_line`` into one line for logs, so both are
testable without a terminal.
"""

from __future__ import annotations

import contextlib
import math
import threading
import time
from dataclasses import dataclass, field

import zenoh
from rich import box
from rich.console import Group
from rich.table import Table
from rich.text import Text

from swarm.bus.session import LivelinessWatch
from swarm.errors import MessageError
from swarm.protocol import keys
from swarm.protocol.messages import (
    EventKind,
    Telemetry,
    WorldState,
    decode_command,
    decode_world_event,
    decode_world_state,
    decode_world_step,
)


@dataclass
class RobotRow:
    robot_id: int
    alive: bool = False
    role: str = "-"
    sees_target: bool | None = None
    distance_m: float | None = None
    speed_demand_mps: float | None = None
    messages_per_s: float = 0.0
    missed_commands: int = 0


@dataclass
class Snapshot:
    run: str
    sim_s: float
    duration_s: float
    real_time_factor: float
    steps_per_s: float
    robots: list[RobotRow] = field(default_factory=list)


class PaceMeter:
    """The run's pace as this view has seen it: simulated seconds per wall second and steps
    per second over the last ``window_s`` or more, from the first step it saw. A view attached
    mid-run so reports 0 until it has two steps of its own to compare, never the run's whole
    simulated time over the few wall seconds it has watched."""

    def __init__(self, window_s: float = 0.5) -> None:
        self.window_s = window_s
        self._mark: tuple[float, int, float] | None = None
        """Wall time (s), step and simulated time (s) of the step the rates are measured from."""
        self.steps_per_s = 0.0
        self.real_time_factor = 0.0

    def observe(self, wall_s: float, step: int, sim_s: float) -> None:
        if self._mark is None:
            self._mark = (wall_s, step, sim_s)
            return
        mark_wall_s, mark_step, mark_sim_s = self._mark
        elapsed_s = wall_s - mark_wall_s
        if elapsed_s < self.window_s:
            return
        self.steps_per_s = (step - mark_step) / elapsed_s
        self.real_time_factor = (sim_s - mark_sim_s) / elapsed_s
        self._mark = (wall_s, step, sim_s)


class DashboardFeed:
    def __init__(
        self, session: zenoh.Session, run: str, n: int, duration_s: float, watch: LivelinessWatch
    ) -> None:
        self.run = run
        self.n = n
        self.duration_s = duration_s
        self.watch = watch
        self._steps = session.declare_subscriber(
            keys.world_step(run), zenoh.handlers.RingChannel(1)
        )
        self._events = session.declare_subscriber(keys.world_event(run), self._on_event)
        self._lock = threading.Lock()
        self._missed: dict[int, int] = {}
        self._last_state: WorldState | None = None
        self._last_telemetry: dict[int, Telemetry] = {}
        self._rate_mark: dict[int, tuple[float, int]] = {}
        self._rates: dict[int, float] = {}
        self.finished = False
        """The world has said ``finished``."""
        self._pace = PaceMeter()

    def _on_event(self, sample: zenoh.Sample) -> None:
        try:
            event = decode_world_event(sample.payload.to_bytes())
        except MessageError:
            return
        if event.kind == EventKind.HELD_COMMAND:
            with self._lock:
                self._missed[event.robot] = self._missed.get(event.robot, 0) + 1
        elif event.kind == EventKind.FINISHED:
            self.finished = True

    @property
    def latest_state(self) -> WorldState | None:
        return self._last_state

    @property
    def latest_telemetry(self) -> dict[int, Telemetry]:
        return self._last_telemetry

    def refresh(self) -> None:
        """Take the newest world step Zenoh kept since the last call: its state, and the
        telemetry in its commands (a robot without a command there keeps its last)."""
        sample = self._steps.try_recv()
        if sample is None:
            return
        try:
            frame = decode_world_step(sample.payload.to_bytes())
            self._last_state = decode_world_state(frame.state)
        except MessageError:
            return
        for robot_id, payload in frame.commands:
            with contextlib.suppress(MessageError):
                telemetry = decode_command(payload).telemetry
                if telemetry is not None and robot_id <= self.n:
                    self._last_telemetry[robot_id] = telemetry

    def snapshot(self) -> Snapshot:
        now = time.monotonic()
        self.refresh()
        state = self._last_state
        if state is not None:
            self._pace.observe(now, state.step, state.t_s)
        alive = self.watch.alive()
        rows = []
        for robot_id in range(1, self.n + 1):
            row = RobotRow(robot_id, alive=keys.alive_robot(robot_id) in alive)
            telemetry = self._last_telemetry.get(robot_id)
            if telemetry is not None:
                row.role = telemetry.role
                row.sees_target = telemetry.target_seen
                row.speed_demand_mps = math.hypot(*telemetry.v_desired)
                mark = self._rate_mark.get(robot_id)
                if mark is None or now - mark[0] >= 0.5:
                    if mark is not None:  # one command per seq step
                        self._rates[robot_id] = (telemetry.seq - mark[1]) / (now - mark[0])
                    self._rate_mark[robot_id] = (now, telemetry.seq)
                row.messages_per_s = self._rates.get(robot_id, 0.0)
            if state is not None and robot_id <= len(state.robots):
                pose = state.robots[robot_id - 1]
                row.distance_m = math.hypot(pose.x - state.target[0], pose.y - state.target[1])
            with self._lock:
                row.missed_commands = self._missed.get(robot_id, 0)
            rows.append(row)
        return Snapshot(
            run=self.run,
            sim_s=state.t_s if state else 0.0,
            duration_s=self.duration_s,
            real_time_factor=self._pace.real_time_factor,
            steps_per_s=self._pace.steps_per_s,
            robots=rows,
        )


def _number(value: float | None, digits: int = 2) -> str:
    return "-" if value is None else f"{value:.{digits}f}"


_COLUMNS = ("robot", "alive", "role", "TARGET", "dist (m)", "|v~| (m/s)", "msg/s", "missed")


TABLE_ROWS = 16
"""Up to this many robots the dashboard lists every one; a larger troop is summarised."""
ATTENTION_ROWS = 8
"""Robots a summarised troop still lists: the ones most in need of attention."""


def render(snap: Snapshot, rows: int = TABLE_ROWS) -> Group:
    """The dashboard: the pace, then one row per robot, or for more than ``rows`` robots a
    summary of the troop and the ATTENTION_ROWS robots most in need of attention (down first,
    then those whose commands were missed most, then the farthest from TARGET): 18 lines of
    80 columns however large the troop."""
    header = Text.assemble(
        ("t ", "bold"),
        f"{snap.sim_s:5.1f} / {snap.duration_s:g} s   ",
        f"{snap.real_time_factor:4.2f}x real time   ",
        f"{snap.steps_per_s:5.0f} steps/s",
    )
    if len(snap.robots) <= rows:
        return Group(header, _table(snap.robots))
    worst = sorted(
        snap.robots,
        key=lambda r: (r.alive, -r.missed_commands, -(r.distance_m or 0.0), r.robot_id),
    )[:ATTENTION_ROWS]
    left = len(snap.robots) - len(worst)
    return Group(
        header,
        *_summary(snap.robots),
        Text(f"the {len(worst)} down, missing commands or farthest from TARGET:"),
        _table(worst),
        Text(f"... and {left} more robots"),
    )


def _table(robots: list[RobotRow]) -> Table:
    # Borderless, headers that never wrap: about 60 columns for any run, so it fits in 80.
    table = Table(box=box.SIMPLE_HEAD, pad_edge=False, show_edge=False, collapse_padding=True)
    for column in _COLUMNS:
        table.add_column(column, no_wrap=True)
    for row in robots:
        seen = "-" if row.sees_target is None else ("seen" if row.sees_target else "hidden")
        table.add_row(
            f"R{row.robot_id}",
            Text("up", style="green") if row.alive else Text("down", style="bold red"),
            row.role,
            seen,
            _number(row.distance_m),
            _number(row.speed_demand_mps, 3),
            f"{row.messages_per_s:.0f}",
            Text(str(row.missed_commands), style="bold red" if row.missed_commands else ""),
        )
    return table


def _spread(values: list[float], digits: int) -> str:
    """min-median-max of ``values``, or - for none."""
    if not values:
        return "-"
    ordered = sorted(values)
    median = ordered[len(ordered) // 2]
    low, high = _number(ordered[0], digits), _number(ordered[-1], digits)
    return f"min {low}, median {_number(median, digits)}, max {high}"


def _summary(robots: list[RobotRow]) -> list[Text]:
    """The troop in four lines: who is up, the roles, and the spread of each number."""
    up = sum(r.alive for r in robots)
    roles: dict[str, int] = {}
    for r in robots:
        roles[r.role] = roles.get(r.role, 0) + 1
    seen = sum(bool(r.sees_target) for r in robots)
    missed = sum(r.missed_commands for r in robots)
    distances = [r.distance_m for r in robots if r.distance_m is not None]
    speeds = [r.speed_demand_mps for r in robots if r.speed_demand_mps is not None]
    return [
        Text.assemble(
            f"{len(robots)} robots: ",
            (f"{up} up", "green"),
            ", ",
            (f"{len(robots) - up} down", "bold red" if up < len(robots) else ""),
            f"; TARGET seen by {seen}; missed commands ",
            (str(missed), "bold red" if missed else ""),
        ),
        Text(
            "roles: "
            + ", ".join(f"{c} {role}" for role, c in sorted(roles.items()))
            + f"; msg/s {_spread([r.messages_per_s for r in robots], 0)}"
        ),
        Text(f"dist to TARGET (m): {_spread(distances, 2)}"),
        Text(f"|v~| (m/s): {_spread(speeds, 3)}"),
    ]


def plain_line(snap: Snapshot) -> str:
    up = sum(row.alive for row in snap.robots)
    missed = sum(row.missed_commands for row in snap.robots)
    seen = sum(bool(row.sees_target) for row in snap.robots)
    return (
        f"t={snap.sim_s:.1f}/{snap.duration_s:g}s {snap.real_time_factor:.2f}x "
        f"{snap.steps_per_s:.0f} steps/s robots up {up}/{len(snap.robots)} "
        f"seeing TARGET {seen} missed {missed}"
    )
