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
import functools
import json
import logging
import os
from collections import Counter
from collections.abc import Callable
from pathlib import Path
from typing import Any

import msgpack
from mcap.records import Attachment, Channel, Message, Metadata, Schema

from swarm import __version__
from swarm.errors import LogError, MessageError
from swarm.logs.mcapfile import McapRecords, check_mcap, run_files
from swarm.logs.writer import McapLog
from swarm.protocol import keys
from swarm.protocol.messages import (
    EVENT_KINDS,
    FAULT_ACTIONS,
    FORMAT_VERSION,
    ROLES,
    decode_command,
    decode_fault_report,
    decode_observation,
    decode_world_event,
    decode_world_state,
)

log = logging.getLogger(__name__)

SCHEMA_ENCODING = "jsonschema"
MESSAGE_ENCODING = "json"
RAW_ENCODING = "msgpack"
MALFORMED_SUFFIX = "/malformed"
CHUNK_SIZE = 1 << 20

JsonSchema = dict[str, Any]
Json = dict[str, Any]

# -- the JSON Schemas (docs/PROTOCOL.md in JSON Schema form) --------------------------------


def _num(description: str) -> JsonSchema:
    return {"type": "number", "description": description}


def _int(description: str) -> JsonSchema:
    return {"type": "integer", "description": description}


def _str(description: str, enum: tuple[str, ...] = ()) -> JsonSchema:
    out: JsonSchema = {"type": "string", "description": description}
    if enum:
        out["enum"] = list(enum)
    return out


def _bool(description: str) -> JsonSchema:
    return {"type": "boolean", "description": description}


def _obj(
    description: str,
    properties: dict[str, JsonSchema],
    required: list[str] | None = None,
    **extra: Any,
) -> JsonSchema:
    return {
        "type": "object",
        "description": description,
        "properties": properties,
        "required": list(properties) if required is None else required,
        **extra,
    }


def _array(description: str, items: JsonSchema) -> JsonSchema:
    return {"type": "array", "description": description, "items": items}


def _point(description: str) -> JsonSchema:
    return _obj(description, {"x": _num("x (m)"), "y": _num("y (m)")})


def _vel(description: str) -> JsonSchema:
    return _obj(description, {"x": _num("x (m/s)"), "y": _num("y (m/s)")})


def _message(name: str, description: str, fields: dict[str, JsonSchema], **kw: Any) -> JsonSchema:
    """A top-level message schema: the common fields of every message, then ``fields``."""
    common = {
        "v": _int(f"format version, currently {FORMAT_VERSION}"),
        "seq": _int("per-publisher sequence number, from 1"),
        "step": _int("lockstep step the message belongs to"),
        "t_s": _num("simulated time of that step (s)"),
        "wall_ns": _int("sender's wall clock at send (ns since the Unix epoch); latency only"),
    }
    schema = _obj(description, {**common, **fields}, **kw)
    return {"$schema": "https://json-schema.org/draft/2020-12/schema", "title": name, **schema}


SCHEMAS: dict[str, JsonSchema] = {
    "swarm.Observation": _message(
        "swarm.Observation",
        "What robot i senses at one step (robot/<i>/obs); every position in its own frame "
        "Sigma_i: origin at its centre, x along its heading (m).",
        {
            "encoders_rad": _obj(
                "wheel angles since the start (rad), the robot's odometry",
                {"phi1": _num("wheel 1 angle (rad)"), "phi2": _num("wheel 2 angle (rad)")},
            ),
            "neighbors": _array(
                "chain neighbours L_i (always sensed): one for an end robot, two otherwise",
                _point("a neighbour's centre, Sigma_i"),
            ),
            "others": _array(
                "other robots M_i within the sensing range (chain neighbours excluded)",
                _point("a robot's centre, Sigma_i"),
            ),
            "obstacles": _array(
                "nearest surface point of every obstacle N_i", _point("a point, Sigma_i")
            ),
            "target": _point(
                "TARGET, Sigma_i; absent when the line of sight crosses an obstacle (nil)"
            ),
        },
        required=[
            *("v", "seq", "step", "t_s", "wall_ns"),
            *("encoders_rad", "neighbors", "others", "obstacles"),
        ],
    ),
    "swarm.Command": _message(
        "swarm.Command",
        "Wheel angular velocities robot i asks for (robot/<i>/cmd), eqs. (9)-(12); step and "
        "t_s echo the observation answered. The telemetry of that decision rides along.",
        {
            "phi1_dot": _num("wheel 1 angular velocity (rad/s)"),
            "phi2_dot": _num("wheel 2 angular velocity (rad/s)"),
            "telemetry": _obj(
                "what robot i computed for this command, vectors in its frame Sigma_i; absent "
                "for a watchdog's stop command (nil)",
                {
                    "v_desired": _vel("desired velocity v~ of eq. (1), Sigma_i (m/s)"),
                    "formation": _point("formation vector d, Sigma_i"),
                    "role": _str("the robot's place in the chain", ROLES),
                    "target_seen": _bool("TARGET was in sight"),
                    "theta_odom_rad": _num("heading from odometry (rad, static frame origin)"),
                    "theta_dot_rad_s": _num("heading rate its policy asked for (rad/s)"),
                    "rx_malformed": _int("observations rejected as malformed so far"),
                    "rx_stale": _int("observations rejected as older than the newest used so far"),
                    "rx_duplicate": _int("observations rejected as repeated so far"),
                },
            ),
        },
        required=[*("v", "seq", "step", "t_s", "wall_ns"), "phi1_dot", "phi2_dot"],
    ),
    "swarm.WorldState": _message(
        "swarm.WorldState",
        "Ground truth (world/state) at a step, before it is integrated; static frame.",
        {
            "robots": _array(
                "every robot, by id",
                _obj(
                    "one robot's ground truth",
                    {
                        "id": _int("robot id, 1..n along the chain"),
                        "x": _num("x (m)"),
                        "y": _num("y (m)"),
                        "theta": _num("heading (rad)"),
                        "phi1_dot": _num("wheel 1 speed applied over this step (rad/s)"),
                        "phi2_dot": _num("wheel 2 speed applied over this step (rad/s)"),
                        "live": _bool("the robot's liveliness token is up"),
                    },
                ),
            ),
            "target": _obj(
                "TARGET",
                {
                    "x": _num("x (m)"),
                    "y": _num("y (m)"),
                    "vx": _num("x velocity (m/s)"),
                    "vy": _num("y velocity (m/s)"),
                },
            ),
            "held_commands": _int("commands replaced by the last one so far (all robots)"),
        },
    ),
    "swarm.WorldEvent": _message(
        "swarm.WorldEvent",
        "Something the world did that is not the plain law (world/event).",
        {
            "kind": _str("what happened", EVENT_KINDS),
            "robot": _int("robot concerned, 0 for none"),
            "detail": _str("human-readable detail"),
            "counts": _obj(
                "running totals",
                {
                    "held_commands": _int("commands held so far"),
                    "malformed_commands": _int("malformed commands so far"),
                    "stale_commands": _int("stale commands so far"),
                },
                required=[],
                additionalProperties={"type": "integer"},
            ),
        },
        required=["v", "seq", "step", "t_s", "wall_ns", "kind", "robot", "detail"],
    ),
    "swarm.FaultReport": _message(
        "swarm.FaultReport",
        "The faults one process injected at one step (faults); (source, seq) identifies it.",
        {
            "source": _str("who injected them: world or supervisor"),
            "items": _array(
                "one entry per fault",
                _obj(
                    "one injected fault",
                    {
                        "key": _str("relative key (robot/3/obs) or process (robot/4, recorder)"),
                        "action": _str("what was done", FAULT_ACTIONS),
                        "delay_s": _num("the delay given (s)"),
                        "detail": _str("human-readable detail"),
                    },
                ),
            ),
        },
    ),
    "swarm.Msgpack": {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": "swarm.Msgpack",
        "type": "object",
        "description": "A msgpack map on a topic that is not one of the protocol's, as it is.",
        "properties": {},
    },
    "swarm.Malformed": {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": "swarm.Malformed",
        "type": "object",
        "description": "A payload on <topic> that is not a valid message of its kind, kept as hex.",
        "properties": {
            "hex": _str("the payload's bytes as lowercase hex"),
            "error": _str("why it is not a valid message"),
        },
        "required": ["hex", "error"],
    },
}


@functools.cache
def schema_bytes(name: str) -> bytes:
    """The schema record's data for ``name`` (one of SCHEMAS)."""
    return json.dumps(SCHEMAS[name], indent=1).encode()


# -- turning one msgpack payload into JSON ----------------------------------------------------


def _xy(value: Any) -> Json:
    return {"x": value[0], "y": value[1]}


def _observation(obj: Json) -> Json:
    out = dict(obj)
    e1, e2 = obj["encoders_rad"]
    out["encoders_rad"] = {"phi1": e1, "phi2": e2}
    for name in ("neighbors", "others", "obstacles"):
        out[name] = [_xy(p) for p in obj[name]]
    if obj.get("target") is None:
        out.pop("target", None)
    else:
        out["target"] = _xy(obj["target"])
    return out


def _command(obj: Json) -> Json:
    out = dict(obj)
    telemetry = obj.get("telemetry")
    if telemetry is None:
        out.pop("telemetry", None)
    else:
        out["telemetry"] = {
            **telemetry,
            "v_desired": _xy(telemetry["v_desired"]),
            "formation": _xy(telemetry["formation"]),
        }
    return out


def _same(obj: Json) -> Json:
    return obj


Kind = tuple[str, Callable[[bytes], object], Callable[[Json], Json]]

_ROBOT_KINDS: dict[str, Kind] = {
    "obs": ("swarm.Observation", decode_observation, _observation),
    "cmd": ("swarm.Command", decode_command, _command),
}
_RUN_KINDS: dict[str, Kind] = {
    "world/state": ("swarm.WorldState", decode_world_state, _same),
    "world/event": ("swarm.WorldEvent", decode_world_event, _same),
    "faults": ("swarm.FaultReport", decode_fault_report, _same),
}


def _no_check(payload: bytes) -> object:
    return None


_UNKNOWN: Kind = ("swarm.Msgpack", _no_check, _same)


def message_kind(topic: str) -> Kind:
    """The schema name, validating decoder and JSON transform for a msgpack topic."""
    parts = topic.split("/")
    if len(parts) < 3 or parts[0] != keys.ROOT:
        return _UNKNOWN
    relative = "/".join(parts[2:])
    if relative in _RUN_KINDS:
        return _RUN_KINDS[relative]
    if len(parts) == 5 and parts[2] == "robot" and keys.robot_id_of_key(topic) is not None:
        return _ROBOT_KINDS.get(parts[4], _UNKNOWN)
    return _UNKNOWN


def to_json(topic: str, payload: bytes) -> tuple[str, bytes]:
    """(schema name, JSON bytes) for one msgpack payload on ``topic``.

    Raises MessageError when the payload is not a valid message of the topic's kind.
    """
    schema, check, transform = message_kind(topic)
    check(payload)  # raises MessageError
    try:
        obj = msgpack.unpackb(payload, raw=False, strict_map_key=True)
    except Exception as exc:  # msgpack raises several unrelated types
        raise MessageError(f"not msgpack ({type(exc).__name__})") from None
    if not isinstance(obj, dict):
        raise MessageError(f"expected a map, got {type(obj).__name__}")
    try:
        data = json.dumps(transform(obj), separators=(",", ":"), allow_nan=False)
    except (TypeError, ValueError, KeyError, IndexError) as exc:
        raise MessageError(f"not representable as JSON: {exc}") from None
    return schema, data.encode()


def malformed_json(payload: bytes, error: str) -> bytes:
    return json.dumps({"hex": payload.hex(), "error": error}, separators=(",", ":")).encode()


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
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    records = McapRecords(path)
    for record in records:
        if isinstance(record, Message):
            channel = channels.get(record.channel_id)
            if channel is None:
                topic = f"?{record.channel_id}{MALFORMED_SUFFIX}"
                error = f"message on channel id {record.channel_id} before its channel record"
                cid = out.channel(topic, MESSAGE_ENCODING, out.swarm_schema("swarm.Malformed"))
                out.write(cid, topic, record, malformed_json(record.data, error))
            elif channel.message_encoding == RAW_ENCODING:
                try:
                    schema_name, data = to_json(channel.topic, record.data)
                    topic = channel.topic
                except MessageError as exc:
                    schema_name, topic = "swarm.Malformed", channel.topic + MALFORMED_SUFFIX
                    data = malformed_json(record.data, str(exc))
                cid = out.channel(topic, MESSAGE_ENCODING, out.swarm_schema(schema_name))
                out.write(cid, topic, record, data)
            else:
                schema = schemas.get(channel.schema_id)
                schema_id = (
                    0 if schema is None else out.schema(schema.name, schema.encoding, schema.data)
                )
                cid = out.channel(channel.topic, channel.message_encoding, schema_id)
                out.write(cid, channel.topic, record, record.data)
        elif isinstance(record, Channel):
            channels.setdefault(record.id, record)
        elif isinstance(record, Schema):
            schemas.setdefault(record.id, record)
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
    if not paths:
        raise LogError("export: no input file")
    inputs = run_files(paths)
    for path in inputs:
        check_mcap(path)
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
