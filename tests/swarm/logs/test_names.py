"""logs.names: stable topic names, and recordings made before them still read the same."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from mcap.records import Channel, Message, Metadata, Schema
from mcap.writer import Writer

from swarm.logs.mcapfile import McapRecords
from swarm.logs.names import (
    bus_key,
    in_run,
    is_view_topic,
    recorded_topic,
    robot_id_of_topic,
    run_relative,
    stable_topic,
)
from swarm.logs.play import recorded_messages
from swarm.logs.runlog import read_run, topic_kind
from swarm.protocol import keys
from tests.swarm.runlog_fixture import RUN_ID, FixtureRun


def test_a_key_is_recorded_without_its_run_id() -> None:
    assert recorded_topic("r1", keys.robot_cmd("r1", 3)) == "/robot/3/cmd"
    assert recorded_topic("r1", keys.unverified("r1", keys.world_state("r1"))) == (
        "/unverified/world/state"
    )
    assert bus_key("r2", "/robot/3/cmd") == "swarm/r2/robot/3/cmd"


def test_old_and_new_names_read_the_same() -> None:
    for old, new in [
        ("swarm/r1/robot/3/cmd", "/robot/3/cmd"),
        ("swarm/r1/world/state", "/world/state"),
        ("/scene", "/scene"),
    ]:
        assert stable_topic(old) == stable_topic(new) == new
        assert run_relative(old) == run_relative(new) == new[1:]
        assert topic_kind(old) == topic_kind(new)
    assert topic_kind("/robot/3/cmd") == "cmd"
    assert topic_kind("/robot/3/plot") is None
    assert robot_id_of_topic("swarm/r/robot/12/obs") == robot_id_of_topic("/robot/12/obs") == 12
    assert robot_id_of_topic("/robot/03/obs") is None
    assert not in_run("robot/3/cmd") and not in_run("other/r/robot/3/cmd")


def test_view_topics_are_told_from_bus_keys() -> None:
    assert all(is_view_topic(t) for t in ("/scene", "/tf", "/log", "/robot/7/plot"))
    assert not any(is_view_topic(t) for t in ("/robot/7/cmd", "/world/state", "/robot/07/plot"))


def _with_old_names(source: Path, dest: Path, run: str) -> None:
    """``source`` rewritten as the recorder wrote files before names were stable: every wire
    channel's topic is its full key ``swarm/<run>/...``."""
    with dest.open("wb") as stream:
        writer = Writer(stream)
        writer.start(profile="", library="old recorder")
        schemas: dict[int, int] = {0: 0}
        channels: dict[int, int] = {}
        for record in McapRecords(source):
            if isinstance(record, Schema):
                schemas[record.id] = writer.register_schema(
                    record.name, record.encoding, record.data
                )
            elif isinstance(record, Channel):
                topic = record.topic
                if record.message_encoding == "msgpack":
                    topic = bus_key(run, topic)
                channels[record.id] = writer.register_channel(
                    topic, record.message_encoding, schemas[record.schema_id]
                )
            elif isinstance(record, Message):
                writer.add_message(
                    channels[record.channel_id],
                    record.log_time,
                    record.data,
                    record.publish_time,
                    record.sequence,
                )
            elif isinstance(record, Metadata):
                writer.add_metadata(record.name, dict(record.metadata))
        writer.finish()


def test_a_recording_with_the_old_names_reads_as_the_new(
    fig7_run: FixtureRun, tmp_path: Path
) -> None:
    old = tmp_path / "old.mcap"
    _with_old_names(fig7_run.path, old, RUN_ID)
    assert any(t.startswith(f"swarm/{RUN_ID}/") for t, _ in McapRecords(old).messages())
    new_log, old_log = read_run(fig7_run.path), read_run(old)
    np.testing.assert_array_equal(old_log.poses, new_log.poses)
    assert old_log.message_counts() == new_log.message_counts()
    assert old_log.telemetry == new_log.telemetry
    assert list(recorded_messages(old)) == list(recorded_messages(fig7_run.path))
    assert all(m.key.startswith(f"swarm/{RUN_ID}/") for m in recorded_messages(old))
