"""A ROS 2 bag read back without rosbags, which wrote it: PyYAML for ``metadata.yaml``, mcap's
own reader for the MCAP file and mcap-ros2-support's CDR decoder, which builds its decoders
from the ``ros2msg`` schema text in the file alone."""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml
from mcap.reader import make_reader
from mcap.records import Header
from mcap_ros2.decoder import DecoderFactory

NS = 1_000_000_000


@dataclass
class Ros2Message:
    topic: str
    type: str
    log_time: int
    value: Any
    """The decoded message: attributes by field name (mcap-ros2-support's dynamic types)."""


@dataclass
class BagRead:
    info: dict[str, Any]
    """``rosbag2_bagfile_information`` of metadata.yaml."""
    header: Header
    channels: dict[str, tuple[str, str, str, dict[str, str]]]
    """Per topic: (schema name, schema encoding, message encoding, channel metadata)."""
    messages: list[Ros2Message]
    """In log-time order."""

    def on(self, topic: str) -> list[Ros2Message]:
        return [m for m in self.messages if m.topic == topic]

    def counts(self) -> Counter[str]:
        return Counter(m.topic for m in self.messages)


def read_bag(bag: Path) -> BagRead:
    document = yaml.safe_load((bag / "metadata.yaml").read_text(encoding="utf-8"))
    info = document["rosbag2_bagfile_information"]
    (relative,) = info["relative_file_paths"]
    with (bag / relative).open("rb") as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        header = reader.get_header()
        summary = reader.get_summary()
        assert summary is not None, "a finished bag has a summary"
        channels = {
            c.topic: (
                summary.schemas[c.schema_id].name,
                summary.schemas[c.schema_id].encoding,
                c.message_encoding,
                dict(c.metadata),
            )
            for c in summary.channels.values()
        }
        messages = [
            Ros2Message(channel.topic, schema.name if schema else "", message.log_time, value)
            for schema, channel, message, value in reader.iter_decoded_messages()
        ]
    return BagRead(info, header, channels, messages)


def stamp_ns(stamp: Any) -> int:
    """A builtin_interfaces/Time as nanoseconds."""
    return int(stamp.sec) * NS + int(stamp.nanosec)


def sim_ns(t_s: float) -> int:
    """Simulated seconds as the nanoseconds the bag should carry."""
    return round(t_s * NS)
