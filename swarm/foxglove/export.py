"""A run's MCAP rewritten for Foxglove: every msgpack channel as JSON with a JSON Schema.

The recorder writes bus messages as the msgpack bytes that crossed the wire, on schemaless
channels. Foxglove can show those, but cannot list their fields or plot them by name. This
rewrites each of them as ``json`` with a ``jsonschema`` schema per kind of message:

==========================  =======================  ==============================================
topic (under swarm/<run>/)  schema                   JSON form
==========================  =======================  ==============================================
``robot/<i>/obs``           ``swarm.Observation``    positions as ``{"x", "y"}`` objects, the
                                                     encoders as ``{"phi1", "phi2"}``, ``target``
                                                     left out when it was nil (not in sight)
``robot/<i>/cmd``           ``swarm.Command``        its ``telemetry``'s ``v_desired`` and
                                                     ``formation`` as ``{"x", "y"}``, the
                                                     ``telemetry`` left out when it was nil
``world/state``             ``swarm.WorldState``     as on the wire
``world/event``             ``swarm.WorldEvent``     as on the wire
``faults``                  ``swarm.FaultReport``    as on the wire
anything else (msgpack)     ``swarm.Msgpack``        the map as it is
==========================  =======================  ==============================================

(Foxglove's JSON Schema reader takes neither arrays of arrays nor ``"type": [..., "null"]``,
hence the ``{"x", "y"}`` objects and the left-out ``target`` and ``telemetry``.) A payload
that is not a valid message of its topic's kind (not msgpack, wrong version, bad field) is
never dropped: it goes to ``<topic>/malformed`` as ``{"hex", "error"}`` (schema
``swarm.Malformed``). Channels that are not msgpack (``/scene``) keep their encoding and schema
as they are; log and publish times, sequence numbers, metadata and attachments are copied.

The input is streamed record by record, so a file whose recorder was killed exports up to its
cut; the parts of one run (``run.mcap``, ``run.part2.mcap``, ...) become one file.
"""

from __future__ import annotations

import contextlib
import logging
import os
from collections import Counter
from pathlib import Path

from mcap.records import Attachment, Message, Metadata

from swarm import __version__
from swarm.errors import LogError, MessageError
from swarm.foxglove.message_schemas import malformed_json, schema_bytes, to_json
from swarm.logs.mcapfile import McapRecords, checked_run_files
from swarm.logs.names import stable_topic
from swarm.logs.writer import McapLog

log = logging.getLogger(__name__)

SCHEMA_ENCODING = "jsonschema"
MESSAGE_ENCODING = "json"
RAW_ENCODING = "msgpack"
MALFORMED_SUFFIX = "/malformed"
CHUNK_SIZE = 1 << 20

# -- the export -------------------------------------------------------------------------------


class _Output:
    """The Foxglove file being written: schemas and channels registered once, by content."""

    def __init__(self, writer: McapLog) -> None:
        self.writer = writer
        self.schemas: dict[tuple[str, str, bytes], int] = {}
        self.swarm_schemas: dict[str, int] = {}
        self.channels: dict[tuple[str, str, int], int] = {}
        self.counts: Counter[str] = Counter()

    def schema(self, name: str, encoding: str, data: bytes) -> int:
        key = (name, encoding, data)
        if key not in self.schemas:
            self.schemas[key] = self.writer.add_schema(name, encoding, data)
        return self.schemas[key]

    def swarm_schema(self, name: str) -> int:
        schema_id = self.swarm_schemas.get(name)
        if schema_id is None:
            schema_id = self.swarm_schemas[name] = self.schema(
                name, SCHEMA_ENCODING, schema_bytes(name)
            )
        return schema_id

    def channel(self, topic: str, encoding: str, schema_id: int) -> int:
        key = (topic, encoding, schema_id)
        if key not in self.channels:
            self.channels[key] = self.writer.add_channel(topic, encoding, schema_id)
        return self.channels[key]

    def write(self, channel_id: int, topic: str, message: Message, data: bytes) -> None:
        self.writer.write(
            channel_id, message.log_time, message.publish_time, data, message.sequence
        )
        self.counts[topic] += 1


def _export_file(path: Path, out: _Output, metadata_seen: set[str]) -> None:
    records = McapRecords(path)
    for record in records:
        if isinstance(record, Message):
            channel = records.channels.get(record.channel_id)
            if channel is None:
                topic = f"?{record.channel_id}{MALFORMED_SUFFIX}"
                error = f"message on channel id {record.channel_id} before its channel record"
                cid = out.channel(topic, MESSAGE_ENCODING, out.swarm_schema("swarm.Malformed"))
                out.write(cid, topic, record, malformed_json(record.data, error))
            elif channel.message_encoding == RAW_ENCODING:
                try:
                    schema_name, data = to_json(channel.topic, record.data)
                    topic = stable_topic(channel.topic)
                except MessageError as exc:
                    schema_name = "swarm.Malformed"
                    topic = stable_topic(channel.topic) + MALFORMED_SUFFIX
                    data = malformed_json(record.data, str(exc))
                cid = out.channel(topic, MESSAGE_ENCODING, out.swarm_schema(schema_name))
                out.write(cid, topic, record, data)
            else:
                schema = records.schemas.get(channel.schema_id)
                schema_id = (
                    0 if schema is None else out.schema(schema.name, schema.encoding, schema.data)
                )
                cid = out.channel(channel.topic, channel.message_encoding, schema_id)
                out.write(cid, channel.topic, record, record.data)
        elif isinstance(record, Metadata):
            if record.name not in metadata_seen:
                metadata_seen.add(record.name)
                out.writer.add_metadata(record.name, dict(record.metadata))
        elif isinstance(record, Attachment):
            out.writer.add_attachment(
                record.create_time, record.log_time, record.name, record.media_type, record.data
            )
    for line in records.losses():
        log.warning("%s", line)


def export_foxglove(paths: list[Path], out: Path) -> dict[str, int]:
    """Write ``paths`` (one run; a single path brings its ``.partN`` files) to ``out`` for
    Foxglove; return the messages written per output topic.

    ``out`` is written beside itself first and renamed at the end, so it never holds half an
    export. Raises LogError (one line) for a missing or non-MCAP input, or if ``out`` is one
    of the inputs.
    """
    inputs = checked_run_files(paths)
    out = Path(out)
    if any(out.resolve() == p.resolve() for p in inputs):
        raise LogError(f"{out}: is an input; write the export somewhere else")
    partial = out.with_name(out.name + ".partial")
    try:
        mcap = McapLog(str(partial), library=f"swarm export {__version__}", chunk_size=CHUNK_SIZE)
    except OSError as exc:
        raise LogError(f"{out}: cannot write: {exc.strerror or exc}") from None
    try:
        output = _Output(mcap)
        metadata_seen: set[str] = set()
        for path in inputs:
            _export_file(path, output, metadata_seen)
        mcap.finish()
        os.replace(partial, out)
    except BaseException as exc:
        mcap.close()
        with contextlib.suppress(OSError):
            partial.unlink()
        if isinstance(exc, OSError):
            raise LogError(f"{out}: cannot write: {exc.strerror or exc}") from None
        raise
    return dict(sorted(output.counts.items()))
