"""A recorded run written as a ROS 2 bag: a rosbag2 folder with one MCAP file (profile
``ros2``, CDR messages, ``ros2msg`` schemas) and the ``metadata.yaml`` that ``ros2 bag`` reads,
both written by rosbags.

=============================  ==================================  ===============================
topic                          type                                from
=============================  ==================================  ===============================
``/clock``                     ``rosgraph_msgs/msg/Clock``         every world state's ``t_s``
``/tf``                        ``tf2_msgs/msg/TFMessage``          every world state: ``world`` ->
                                                                   ``robot_<i>``
``/robot_<i>/odom``            ``nav_msgs/msg/Odometry``           every world state: robot i's
                                                                   pose, and its twist from the
                                                                   wheel speeds applied
``/robot_<i>/cmd_vel``         ``geometry_msgs/msg/TwistStamped``  every command the world heard
                                                                   from robot i, as v and ω
``/robot_<i>/wheel_cmd``       ``sensor_msgs/msg/JointState``      the same command's wheel speeds
``/markers``                   ``visualization_msgs/msg/           the troop, TARGET and the
                               MarkerArray``                       obstacles, every
                                                                   ``MARKER_PERIOD_S``
``/rosout``                    ``rcl_interfaces/msg/Log``          every process's log lines
                                                                   (``/log``) and world event
=============================  ==================================  ===============================

Every stamp and every log time is simulated time (:mod:`swarm.ros2.messages`), so the bag
starts at 0 and ``/clock`` is what a node with ``use_sim_time`` follows. A command is stamped
with the step it answers, a world event with its own ``t_s``; a process's log line, stamped
by its sender's wall clock, gets the simulated time of the last world state the world had sent
by then.

Only what the world said is read, as :mod:`swarm.logs.runlog` reads it: world states of the
run's robots 1..n (the first of each step), commands of robots 1..n, events once per seq.
Anything else on those channels (an undecodable payload, a state of another troop) is left
out and counted in :attr:`Exported.skipped`; a file cut short or with damaged chunks exports up
to its cut, saying what was lost.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar, Literal, Protocol

from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from mcap.records import Channel, Message, Metadata, Schema
from rosbags.interfaces import (
    Connection,
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)
from rosbags.rosbag2 import Writer
from rosbags.rosbag2.enums import CompressionFormat, CompressionMode, StoragePlugin
from rosbags.typesys import Stores, get_typestore

from swarm import __version__
from swarm.errors import LogError, MessageError
from swarm.logs.mcapfile import McapRecords, checked_run_files
from swarm.logs.names import LOG_TOPIC, robot_id_of_topic, stable_topic
from swarm.logs.runlog import scenario_of, topic_kind, troop_mismatch
from swarm.protocol.messages import (
    Command,
    WorldEvent,
    WorldState,
    decode_command,
    decode_world_event,
    decode_world_state,
)
from swarm.protocol.scenario import Scenario
from swarm.ros2 import messages as ros

STORE = Stores.ROS2_HUMBLE
BAG_VERSION: Literal[8] = 8
"""metadata.yaml's version. Humble reads version 8 (it takes ``offered_qos_profiles`` as a
YAML string, which version 9 made a list it cannot read); Iron, Jazzy and later read it too."""
MARKER_PERIOD_S = 0.05
"""The markers every this many simulated seconds (the recording's ``/scene`` rate); between
updates a robot's markers move with its frame on ``/tf``."""
QOS = [
    Qos(
        history=QosHistory.KEEP_LAST,
        depth=10,
        reliability=QosReliability.RELIABLE,
        durability=QosDurability.VOLATILE,
        deadline=QosTime(0, 0),
        lifespan=QosTime(0, 0),
        liveliness=QosLiveliness.AUTOMATIC,
        liveliness_lease_duration=QosTime(0, 0),
        avoid_ros_namespace_conventions=False,
    )
]
"""What ``ros2 bag play`` offers each topic with: ROS 2's default publisher profile."""
_FOXGLOVE_LEVELS = {
    1: ros.Log.DEBUG,
    2: ros.Log.INFO,
    3: ros.Log.WARN,
    4: ros.Log.ERROR,
    5: ros.Log.FATAL,
}
"""foxglove.LogLevel (Debug 1 .. Fatal 5; 0 unknown, taken as INFO) to rcl_interfaces/Log."""


class _Ros2Message(Protocol):
    __msgtype__: ClassVar[str]


@dataclass(frozen=True)
class Exported:
    """What an export wrote and left out."""

    counts: dict[str, int]
    """Messages written per topic of the bag."""
    skipped: dict[str, int]
    """Recorded messages left out, per reason."""
    losses: list[str]
    """One line per damaged chunk skipped and per file read only up to a cut."""


class _Bag:
    """The bag being written: a connection per topic, made on its first message."""

    def __init__(self, writer: Writer) -> None:
        self.writer = writer
        self.typestore = get_typestore(STORE)
        self.connections: dict[str, Connection] = {}
        self.counts: Counter[str] = Counter()

    def write(self, topic: str, message: _Ros2Message, ns: int) -> None:
        connection = self.connections.get(topic)
        if connection is None:
            connection = self.connections[topic] = self.writer.add_connection(
                topic, message.__msgtype__, typestore=self.typestore, offered_qos_profiles=QOS
            )
        self.writer.write(
            connection, ns, self.typestore.serialize_cdr(message, message.__msgtype__)
        )
        self.counts[topic] += 1


@dataclass
class _Line:
    """A process's log line waiting for its simulated time."""

    wall_ns: int
    level: int
    name: str
    text: str
    file: str
    line: int


def _protobuf_class(schema: Schema) -> Any:
    """The protobuf class of a Foxglove channel's schema (a FileDescriptorSet)."""
    files = descriptor_pb2.FileDescriptorSet.FromString(schema.data)
    pool = descriptor_pool.DescriptorPool()
    for proto in files.file:
        pool.Add(proto)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(schema.name))


class _Converter:
    """One pass over a run's parts, each message the world said written as it is read."""

    def __init__(self, bag: _Bag) -> None:
        self.bag = bag
        self.scenario: Scenario | None = None
        self.run = ""
        self.skipped: Counter[str] = Counter()
        self.losses: list[str] = []
        self.states = 0
        self._steps: set[int] = set()
        self._event_seqs: set[int] = set()
        self._marker_stride = 1
        self._lines: list[_Line] = []
        self._last_state_ns: int | None = None
        self._log_classes: dict[int, Any] = {}

    # -- records ---------------------------------------------------------------------------

    def read(self, path: Path) -> None:
        records = McapRecords(path)
        for record in records:
            if isinstance(record, Message):
                channel = records.channels.get(record.channel_id)
                if channel is not None:
                    schema = records.schemas.get(channel.schema_id)
                    self._message(path, channel, schema, record.data)
            elif isinstance(record, Metadata):
                self._metadata(path, record)
        self.losses += records.losses()

    def _metadata(self, path: Path, record: Metadata) -> None:
        if record.name == "scenario" and self.scenario is None:
            self.scenario = scenario_of({"scenario": dict(record.metadata)}, path)
            self._marker_stride = max(1, round(MARKER_PERIOD_S / self.scenario.dt_s))
        elif record.name == "run" and not self.run:
            self.run = record.metadata.get("run", "")

    def _message(self, path: Path, channel: Channel, schema: Schema | None, data: bytes) -> None:
        topic = stable_topic(channel.topic)
        if topic == LOG_TOPIC:
            self._log_line(schema, data)
            return
        kind = topic_kind(topic)
        if kind not in ("state", "cmd", "event"):
            return  # observations, faults, the Foxglove views, unverified/...
        if self.scenario is None:
            raise LogError(f"{path}: no scenario metadata before its messages (not a swarm run?)")
        try:
            if kind == "state":
                self._state(decode_world_state(data), self.scenario)
            elif kind == "cmd":
                self._command(robot_id_of_topic(topic), decode_command(data), self.scenario)
            else:
                self._event(decode_world_event(data))
        except MessageError:
            self.skipped[f"malformed {kind} messages"] += 1

    # -- what the world said ---------------------------------------------------------------

    def _state(self, state: WorldState, scenario: Scenario) -> None:
        mismatch = troop_mismatch(state, scenario.n)
        if mismatch is not None:
            self.skipped[f"world states with {mismatch}"] += 1
            return
        if state.step in self._steps:
            self.skipped["world states of a step already written"] += 1
            return
        self._steps.add(state.step)
        self.states += 1
        ns = ros.time_ns(state.t_s)
        # a line sent before this state was sent belongs to the state before (if any)
        self._release_lines(
            state.wall_ns, ns if self._last_state_ns is None else self._last_state_ns
        )
        self._last_state_ns = ns
        bag = self.bag
        bag.write(ros.CLOCK_TOPIC, ros.clock(ns), ns)
        bag.write(ros.TF_TOPIC, ros.transforms(state, ns), ns)
        for robot in state.robots:
            bag.write(ros.odom_topic(robot.id), ros.odometry(robot, ns, scenario.body), ns)
        if state.step % self._marker_stride == 0:
            bag.write(ros.MARKERS_TOPIC, ros.markers(state, ns, scenario), ns)

    def _command(self, robot_id: int | None, command: Command, scenario: Scenario) -> None:
        if robot_id is None or not 1 <= robot_id <= scenario.n:
            self.skipped["commands of robots the run does not have"] += 1
            return
        ns = ros.time_ns(command.t_s)
        twist = ros.command_twist(command, robot_id, ns, scenario.body)
        self.bag.write(ros.cmd_vel_topic(robot_id), twist, ns)
        self.bag.write(ros.wheel_cmd_topic(robot_id), ros.command_wheels(command, robot_id, ns), ns)

    def _event(self, event: WorldEvent) -> None:
        if event.seq in self._event_seqs:
            self.skipped["world events already written"] += 1
            return
        self._event_seqs.add(event.seq)
        ns = ros.time_ns(event.t_s)
        self.bag.write(ros.ROSOUT_TOPIC, ros.event_log(event, ns), ns)

    # -- process logs ----------------------------------------------------------------------

    def _log_line(self, schema: Schema | None, data: bytes) -> None:
        """A ``foxglove.Log`` line, kept until a world state tells its simulated time."""
        if schema is None or schema.encoding != "protobuf" or schema.name != "foxglove.Log":
            self.skipped["log lines without the foxglove.Log schema"] += 1
            return
        try:
            cls = self._log_classes.get(schema.id)
            if cls is None:
                cls = self._log_classes[schema.id] = _protobuf_class(schema)
            line = cls.FromString(data)
        except Exception:  # protobuf's DecodeError, or a schema that is not a descriptor set
            self.skipped["undecodable log lines"] += 1
            return
        self._lines.append(
            _Line(
                wall_ns=line.timestamp.seconds * 1_000_000_000 + line.timestamp.nanos,
                level=_FOXGLOVE_LEVELS.get(line.level, ros.Log.INFO),
                name=line.name,
                text=line.message,
                file=line.file,
                line=line.line,
            )
        )

    def _release_lines(self, sent_before_ns: int | None, ns: int) -> None:
        """Write at ``ns`` the lines sent before wall time ``sent_before_ns`` (None: all)."""
        waiting = []
        for line in self._lines:
            if sent_before_ns is not None and line.wall_ns >= sent_before_ns:
                waiting.append(line)
                continue
            message = ros.log(ns, line.level, line.name, line.text, line.file, line.line)
            self.bag.write(ros.ROSOUT_TOPIC, message, ns)
        self._lines = waiting

    def finish(self) -> None:
        """The lines sent after the last world state, at its time."""
        self._release_lines(None, self._last_state_ns or 0)


def _nothing_to_export(path: Path, converter: _Converter) -> str:
    if converter.scenario is None:
        return f"{path}: no scenario metadata (not a swarm run log?)"
    skipped = ", ".join(f"{c} {why}" for why, c in converter.skipped.items() if "state" in why)
    return f"{path}: no world/state messages of the run's robots" + (
        f" ({skipped} skipped)" if skipped else ""
    )


def _is_bag(path: Path) -> bool:
    return path.is_dir() and (path / "metadata.yaml").is_file()


def _check_output(inputs: list[Path], out: Path, force: bool) -> None:
    for path in inputs:
        resolved = path.resolve()
        if resolved == out.resolve() or out.resolve() in resolved.parents:
            raise LogError(f"{out}: holds the input {path}; write the bag somewhere else")
    if not (out.exists() or out.is_symlink()):
        return
    if not force:
        raise LogError(f"{out}: exists; pass --force to replace it")
    if not _is_bag(out):
        raise LogError(f"{out}: exists and is not a ROS 2 bag (no metadata.yaml): not replaced")


def _open(bag_dir: Path) -> Writer:
    writer = Writer(bag_dir, version=BAG_VERSION, storage_plugin=StoragePlugin.MCAP)
    writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
    return writer


def _put_in_place(bag_dir: Path, out: Path, staging: Path) -> None:
    """Move the finished bag to ``out``; a bag already there (``--force``) goes to staging,
    which the caller removes, and comes back if the move fails."""
    replaced = staging / "replaced"
    if _is_bag(out):
        os.rename(out, replaced)
    try:
        os.rename(bag_dir, out)
    except OSError:
        if replaced.exists():
            os.rename(replaced, out)
        raise


def write_bag(paths: list[Path], out: Path, *, force: bool = False) -> Exported:
    """Write the run of ``paths`` (one run; a single path brings its ``.partN`` files) to the
    bag folder ``out``.

    The bag is written beside ``out`` and moved there once finished, so ``out`` never holds
    half a bag. Raises LogError (one line) for a missing, non-MCAP or non-swarm input, a run
    without world states, or an ``out`` that exists (unless ``force`` and it is a bag).
    """
    inputs = checked_run_files(paths)
    out = Path(out)
    _check_output(inputs, out, force)
    try:
        staging = Path(tempfile.mkdtemp(prefix=f".{out.name}.", suffix=".partial", dir=out.parent))
    except OSError as exc:
        raise LogError(f"{out}: cannot write: {exc.strerror or exc}") from None
    try:
        bag_dir = staging / out.name
        writer = _open(bag_dir)
        writer.open()
        converter = _Converter(_Bag(writer))
        try:
            for path in inputs:
                converter.read(path)
            converter.finish()
        except BaseException:
            writer.abort()
            raise
        scenario = converter.scenario
        if scenario is None or converter.states == 0:
            writer.abort()
            raise LogError(_nothing_to_export(inputs[0], converter))
        writer.set_custom_data("swarm_run", converter.run)
        writer.set_custom_data("swarm_scenario", scenario.name)
        writer.set_custom_data("swarm_version", __version__)
        writer.set_custom_data("swarm_time", "simulated")
        writer.close()
        _put_in_place(bag_dir, out, staging)
    except OSError as exc:
        raise LogError(f"{out}: cannot write: {exc.strerror or exc}") from None
    finally:
        with contextlib.suppress(OSError):
            shutil.rmtree(staging)
    return Exported(
        counts=dict(sorted(converter.bag.counts.items())),
        skipped=dict(sorted(converter.skipped.items())),
        losses=converter.losses,
    )
