"""Read a run's MCAP log into numpy arrays, also a file whose writer was killed (no summary).

One streaming pass over the records: world states become arrays, the telemetry in each robot's
commands is kept per robot, everything else is counted per topic with its send-to-receive
latency.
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
from swarm.logs.mcapfile import McapRecords, check_mcap, run_files
from swarm.protocol import keys
from swarm.protocol.messages import (
    FaultReport,
    Telemetry,
    WorldEvent,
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
    events: list[WorldEvent]
    faults: list[FaultReport]
    topics: dict[str, TopicStats]
    metadata: dict[str, dict[str, str]]
    malformed: int
    truncated: bool
    skipped_chunks: list[tuple[int, str]] = field(default_factory=list)
    """Damaged chunks left out: (byte offset in its file, one line naming file and offset)."""

    @property
    def n(self) -> int:
        return self.scenario.n

    def message_counts(self) -> dict[str, int]:
        """Messages per topic, named relative to the run (``robot/3/cmd``)."""
        return {keys.relative(self.run, topic): s.count for topic, s in sorted(self.topics.items())}


def read_run(paths: str | Path | list[Path]) -> RunLog:
    """Read one run as a single RunLog: its first file (the parts a restarted recorder wrote
    beside it come along) or its files in order."""
    path_list = run_files(paths)
    for path in path_list:
        check_mcap(path)

    channels: dict[int, str] = {}
    metadata: dict[str, dict[str, str]] = {}
    topics: dict[str, TopicStats] = defaultdict(TopicStats)
    states: dict[
        int,
        tuple[
            float,
            list[tuple[float, float, float]],
            list[tuple[float, float]],
            tuple[float, float],
            int,
        ],
    ] = {}
    telemetry: dict[int, dict[int, Telemetry]] = defaultdict(dict)
    events: dict[int, WorldEvent] = {}
    faults: dict[tuple[str, int], FaultReport] = {}
    malformed = 0
    truncated = False
    skipped: list[tuple[int, str]] = []
    for path in path_list:
        channels = {}
        records = McapRecords(path)
        for record in records:
            if isinstance(record, Channel):
                channels[record.id] = record.topic
            elif isinstance(record, Metadata):
                metadata.setdefault(record.name, dict(record.metadata))
            elif isinstance(record, Message):
                topic = channels.get(record.channel_id, "?")
                stats = topics[topic]
                stats.count += 1
                if record.publish_time and record.publish_time != record.log_time:
                    stats.latencies_ns.append(record.log_time - record.publish_time)
                try:
                    if topic.endswith("/world/state"):
                        s = decode_world_state(record.data)
                        states[s.step] = (
                            s.t_s,
                            [(r.x, r.y, r.theta) for r in s.robots],
                            [(r.phi1_dot, r.phi2_dot) for r in s.robots],
                            s.target,
                            s.held_commands,
                        )
                    elif topic.endswith("/cmd"):
                        robot_id = keys.robot_id_of_key(topic)
                        tm = decode_command(record.data).telemetry
                        if robot_id is not None and tm is not None:
                            telemetry[robot_id][tm.step] = tm
                    elif topic.endswith("/world/event"):
                        ev = decode_world_event(record.data)
                        events[ev.seq] = ev
                    elif topic.endswith("/faults"):
                        # the supervisor re-sends what a restarted recorder missed: keep one
                        fr = decode_fault_report(record.data)
                        faults[(fr.source, fr.seq)] = fr
                except MessageError:
                    malformed += 1
        truncated = truncated or records.truncated
        skipped += records.skipped

    if "scenario" not in metadata or "json" not in metadata["scenario"]:
        raise LogError(f"{path_list[0]}: no scenario metadata (not a swarm run log?)")
    try:
        scenario = scenario_from_dict(
            json.loads(metadata["scenario"]["json"]), f"{path_list[0]} metadata"
        )
    except (ScenarioError, json.JSONDecodeError) as exc:
        raise LogError(f"{path_list[0]}: bad scenario metadata: {exc}") from None
    if not states:
        raise LogError(f"{path_list[0]}: no world/state messages")
    ordered = [states[k] for k in sorted(states)]
    n = scenario.n
    poses = np.array([s[1] for s in ordered if len(s[1]) == n]).transpose(1, 0, 2)
    wheels = np.array([s[2] for s in ordered if len(s[2]) == n]).transpose(1, 0, 2)
    return RunLog(
        paths=path_list,
        scenario=scenario,
        run=metadata.get("run", {}).get("run", ""),
        t_s=np.array([s[0] for s in ordered]),
        steps=np.array(sorted(states), dtype=np.int64),
        poses=poses,
        wheels=wheels,
        target=np.array([s[3] for s in ordered]),
        held_commands=max(s[4] for s in ordered),
        telemetry={i: [tm[k] for k in sorted(tm)] for i, tm in sorted(telemetry.items())},
        events=[events[k] for k in sorted(events)],
        faults=sorted(faults.values(), key=lambda f: (f.step, f.source, f.seq)),
        topics=dict(topics),
        metadata=metadata,
        malformed=malformed,
        truncated=truncated,
        skipped_chunks=skipped,
    )
