"""Read a run's MCAP log into numpy arrays, also a file whose writer was killed (no summary).

One streaming pass over the records: world states become arrays, the telemetry in each robot's
commands is kept per robot, everything else is counted per topic with its send-to-receive
latency. Only the run's own channels are read (``unverified/...`` is counted, never decoded),
and what does not fit the run (a state with another robot count, telemetry of robot 99) is left
out and counted, never raised.
"""

from __future__ import annotations

import json
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import numpy.typing as npt
from mcap.records import Channel, Message, Metadata

from swarm.errors import LogError, MessageError, ScenarioError
from swarm.logs.mcapfile import McapRecords, checked_run_files
from swarm.logs.names import in_run, robot_id_of_topic, run_relative, stable_topic
from swarm.protocol.messages import (
    FaultReport,
    Telemetry,
    WorldEvent,
    WorldState,
    decode_command,
    decode_fault_report,
    decode_world_event,
    decode_world_state,
)
from swarm.protocol.scenario import Scenario, scenario_from_dict

FloatArray = npt.NDArray[np.float64]


@dataclass
class TopicStats:
    count: int = 0
    latencies_ns: list[int] = field(default_factory=list)


@dataclass
class RunLog:
    """A run as arrays. ``poses[i, k]`` = (x, y, theta) of robot i+1 at ``t_s[k]``."""

    paths: list[Path]
    scenario: Scenario
    run: str
    t_s: FloatArray
    steps: npt.NDArray[np.int64]
    poses: FloatArray
    wheels: FloatArray
    target: FloatArray
    held_commands: int
    telemetry: dict[int, list[Telemetry]]
    live: npt.NDArray[np.bool_]
    """``live[i, k]``: robot i+1's liveliness token was up at ``t_s[k]`` (the world's word)."""
    heard_steps: dict[int, npt.NDArray[np.int64]]
    """Per robot, the steps whose frame carried a fresh command of its (its telemetry, a seq
    newer than any before): where it is missing, the world held the robot's last command."""
    events: list[WorldEvent]
    faults: list[FaultReport]
    topics: dict[str, TopicStats]
    """Per recorded topic, by its stable name (``/robot/3/cmd``, also for an older file)."""
    metadata: dict[str, dict[str, str]]
    malformed: int
    truncated: bool
    skipped_states: dict[str, int] = field(default_factory=dict)
    """World states left out, per reason (``"7 robots"``): not states of this run's troop."""
    ignored_telemetry: int = 0
    """Telemetry left out: of robots the run does not have, of steps the world had not reached,
    or a second one for a step already heard (a stale or repeated command)."""
    ignored_events: int = 0
    """World events left out: a seq already heard."""
    skipped_chunks: list[tuple[int, str]] = field(default_factory=list)
    """Damaged chunks left out: (byte offset in its file, one line naming file and offset)."""

    @property
    def n(self) -> int:
        return self.scenario.n

    def unverified_counts(self) -> dict[str, int]:
        """Samples the recorder kept aside, per reason (metadata of a finished file), else per
        channel (``unverified/world/state``) for a file whose recorder was killed."""
        recorded = self.metadata.get("unverified")
        if recorded:
            return {why: int(c) for why, c in recorded.items() if c.isdigit()}
        return {
            name: c for name, c in self.message_counts().items() if name.startswith("unverified/")
        }

    def message_counts(self) -> dict[str, int]:
        """Messages per topic, named relative to the run (``robot/3/cmd``, ``scene``)."""
        return {run_relative(topic): s.count for topic, s in sorted(self.topics.items())}


State = tuple[
    float,
    list[tuple[float, float, float]],
    list[tuple[float, float]],
    tuple[float, float],
    int,
    list[bool],
]
"""(t_s, poses, wheels, target, held_commands, live) of one world state."""


def topic_kind(topic: str) -> str | None:
    """What a recorded channel holds: ``state``, ``cmd``, ``event`` or ``faults``; None for
    anything else (observations, ``unverified/...``, ``/scene``, keys the run does not have).
    Stable names (``/robot/3/cmd``) and the full keys of older recordings both count."""
    if not in_run(topic):
        return None
    rest = run_relative(topic).split("/")
    if rest == ["world", "state"]:
        return "state"
    if rest == ["world", "event"]:
        return "event"
    if rest == ["faults"]:
        return "faults"
    if len(rest) == 3 and rest[0] == "robot" and rest[2] == "cmd":
        return "cmd"
    return None


class _Reader:
    """One pass over the records of a run's parts, keeping only what the world said.

    A state whose robots are not the scenario's n is skipped and counted; of several states of
    one step the first counts. Telemetry is kept for robots 1..n only, the first heard for each
    of its steps, and only for a step the world had reached when it carried the command (its
    frame's state comes first); events are kept in the order recorded, one per seq.
    """

    def __init__(self, n: int | None) -> None:
        self.n = n
        self.metadata: dict[str, dict[str, str]] = {}
        self.topics: dict[str, TopicStats] = defaultdict(TopicStats)
        self.states: dict[int, State] = {}
        self.skipped_states: dict[str, int] = {}
        self.telemetry: dict[int, dict[int, Telemetry]] = defaultdict(dict)
        self.heard_steps: dict[int, list[int]] = defaultdict(list)
        self._newest_seq: dict[int, int] = {}
        self.ignored_telemetry = 0
        self.events: list[WorldEvent] = []
        self.ignored_events = 0
        self._event_seqs: set[int] = set()
        self.faults: dict[tuple[str, int], FaultReport] = {}
        self.malformed = 0
        self.truncated = False
        self.skipped_chunks: list[tuple[int, str]] = []
        self._frame_step = -1

    def read(self, path: Path) -> None:
        channels: dict[int, str] = {}
        records = McapRecords(path)
        for record in records:
            if isinstance(record, Channel):
                channels[record.id] = record.topic
            elif isinstance(record, Metadata):
                self.metadata.setdefault(record.name, dict(record.metadata))
            elif isinstance(record, Message):
                self._message(channels.get(record.channel_id, "?"), record)
        self.truncated = self.truncated or records.truncated
        self.skipped_chunks += records.skipped

    def _message(self, recorded_as: str, record: Message) -> None:
        topic = stable_topic(recorded_as)
        stats = self.topics[topic]
        stats.count += 1
        if record.publish_time and record.publish_time != record.log_time:
            stats.latencies_ns.append(record.log_time - record.publish_time)
        kind = topic_kind(topic)
        try:
            if kind == "state":
                self._state(record.data)
            elif kind == "cmd":
                self._command(robot_id_of_topic(topic), record.data)
            elif kind == "event":
                self._event(decode_world_event(record.data))
            elif kind == "faults":
                # the supervisor re-sends what a restarted recorder missed: keep one
                fr = decode_fault_report(record.data)
                self.faults.setdefault((fr.source, fr.seq), fr)
        except MessageError:
            self.malformed += 1

    def _n(self) -> int:
        """The run's robot count, from the scenario metadata (written before any message)."""
        if self.n is None:
            self.n = _scenario_n(self.metadata)
        return 0 if self.n is None else self.n

    def _state(self, payload: bytes) -> None:
        s = decode_world_state(payload)
        why = troop_mismatch(s, self._n())
        if why is not None:
            self.skipped_states[why] = self.skipped_states.get(why, 0) + 1
            return
        self._frame_step = s.step
        self.states.setdefault(
            s.step,
            (
                s.t_s,
                [(r.x, r.y, r.theta) for r in s.robots],
                [(r.phi1_dot, r.phi2_dot) for r in s.robots],
                s.target,
                s.held_commands,
                [r.live for r in s.robots],
            ),
        )

    def _command(self, robot_id: int | None, payload: bytes) -> None:
        tm = decode_command(payload).telemetry
        if tm is None:
            return
        if (
            robot_id is None
            or not 1 <= robot_id <= self._n()
            or not 0 <= tm.step <= self._frame_step
        ):
            self.ignored_telemetry += 1
            return
        if tm.seq > self._newest_seq.get(robot_id, 0):  # the world applies only a newer seq
            self._newest_seq[robot_id] = tm.seq
            self.heard_steps[robot_id].append(self._frame_step)
        if tm.step in self.telemetry[robot_id]:
            self.ignored_telemetry += 1  # a stale or repeated command of a step already heard
            return
        self.telemetry[robot_id][tm.step] = tm

    def _event(self, event: WorldEvent) -> None:
        if event.seq in self._event_seqs:
            self.ignored_events += 1
            return
        self._event_seqs.add(event.seq)
        self.events.append(event)


def troop_mismatch(state: WorldState, n: int) -> str | None:
    """Why ``state`` is not one of a troop of robots 1..n, in order (``"7 robots"``); None
    when it is."""
    if len(state.robots) != n:
        return f"{len(state.robots)} robots"
    if [r.id for r in state.robots] != list(range(1, n + 1)):
        return "robots not 1..n"
    return None


def scenario_of(metadata: dict[str, dict[str, str]], path: Path) -> Scenario:
    """The scenario of a run from its metadata records, or a one-line LogError naming
    ``path``."""
    if "scenario" not in metadata or "json" not in metadata["scenario"]:
        raise LogError(f"{path}: no scenario metadata (not a swarm run log?)")
    try:
        return scenario_from_dict(json.loads(metadata["scenario"]["json"]), f"{path} metadata")
    except (ScenarioError, json.JSONDecodeError) as exc:
        raise LogError(f"{path}: bad scenario metadata: {exc}") from None


def _scenario_n(metadata: dict[str, dict[str, str]]) -> int | None:
    try:
        return scenario_from_dict(json.loads(metadata["scenario"]["json"]), "metadata").n
    except (KeyError, ScenarioError, json.JSONDecodeError):
        return None


def read_run(paths: str | Path | list[Path]) -> RunLog:
    """Read one run as a single RunLog: its first file (the parts a restarted recorder wrote
    beside it come along) or its files in order."""
    path_list = checked_run_files(paths)
    reader = _Reader(None)
    for path in path_list:
        reader.read(path)
    metadata = reader.metadata
    scenario = scenario_of(metadata, path_list[0])
    states = reader.states
    if not states:
        skipped = ", ".join(f"{c} with {why}" for why, c in reader.skipped_states.items())
        raise LogError(
            f"{path_list[0]}: no world/state messages of the run's {scenario.n} robots"
            + (f" ({skipped} skipped)" if skipped else "")
        )
    ordered = [states[k] for k in sorted(states)]
    return RunLog(
        paths=path_list,
        scenario=scenario,
        run=metadata.get("run", {}).get("run", ""),
        t_s=np.array([s[0] for s in ordered]),
        steps=np.array(sorted(states), dtype=np.int64),
        poses=np.array([s[1] for s in ordered]).transpose(1, 0, 2),
        wheels=np.array([s[2] for s in ordered]).transpose(1, 0, 2),
        target=np.array([s[3] for s in ordered]),
        held_commands=max(s[4] for s in ordered),
        telemetry={i: [tm[k] for k in sorted(tm)] for i, tm in sorted(reader.telemetry.items())},
        live=np.array([s[5] for s in ordered], dtype=np.bool_).T.reshape(scenario.n, -1),
        heard_steps={
            i: np.unique(np.array(heard, dtype=np.int64))
            for i, heard in sorted(reader.heard_steps.items())
        },
        events=reader.events,
        faults=sorted(reader.faults.values(), key=lambda f: (f.step, f.source, f.seq)),
        topics=dict(reader.topics),
        metadata=metadata,
        malformed=reader.malformed,
        truncated=reader.truncated,
        skipped_states=reader.skipped_states,
        ignored_telemetry=reader.ignored_telemetry,
        ignored_events=reader.ignored_events,
        skipped_chunks=reader.skipped_chunks,
    )
