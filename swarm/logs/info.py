"""What an MCAP file holds: run, scenario, duration and every channel with its message count.

One streaming pass over the records (never the summary), so a file whose writer was killed is
described up to its cut, and the counts are what is really in the file.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mcap.records import Attachment, Channel, Header, Message, Metadata, Schema

from swarm.logs.mcapfile import McapRecords


@dataclass
class _ChannelInfo:
    topic: str
    message_encoding: str
    schema_id: int
    messages: int = 0


def run_info(path: Path) -> dict[str, Any]:
    """Describe ``path``; raises LogError (one line) if it does not exist or is not MCAP.

    The result (JSON-ready)::

        {"path", "bytes", "library", "profile",
         "scenario", "run", "swarm_version",        # from the metadata; None when absent
         "metadata": [names], "attachments": int,
         "messages": int, "start_ns", "end_ns",     # first and last log time (None if empty)
         "duration_s": float,                       # (end_ns - start_ns) / 1e9, 0 if empty
         "complete": bool, "truncated": bool, "cut": str,   # cut: why a truncated file ends
         "channels": [{"topic", "message_encoding", "schema", "schema_encoding", "messages"}]}

    ``channels`` is sorted by topic; ``schema`` is "" for a schemaless channel.
    """
    path = Path(path)
    records = McapRecords(path)
    header: Header | None = None
    schemas: dict[int, Schema] = {}
    channels: dict[int, _ChannelInfo] = {}
    metadata: dict[str, dict[str, str]] = {}
    attachments = 0
    messages = 0
    start_ns: int | None = None
    end_ns: int | None = None
    for record in records:
        if isinstance(record, Message):
            messages += 1
            start_ns = record.log_time if start_ns is None else min(start_ns, record.log_time)
            end_ns = record.log_time if end_ns is None else max(end_ns, record.log_time)
            channel = channels.get(record.channel_id)
            if channel is None:  # a message before its channel: count it all the same
                channel = channels[record.channel_id] = _ChannelInfo("?", "", 0)
            channel.messages += 1
        elif isinstance(record, Channel):
            known = channels.get(record.id)
            if known is None or known.topic == "?":
                channels[record.id] = _ChannelInfo(
                    record.topic,
                    record.message_encoding,
                    record.schema_id,
                    known.messages if known else 0,
                )
        elif isinstance(record, Schema):
            schemas.setdefault(record.id, record)
        elif isinstance(record, Metadata):
            metadata.setdefault(record.name, dict(record.metadata))
        elif isinstance(record, Header):
            header = record
        elif isinstance(record, Attachment):
            attachments += 1

    def schema_of(channel: _ChannelInfo) -> tuple[str, str]:
        schema = schemas.get(channel.schema_id)
        return ("", "") if schema is None else (schema.name, schema.encoding)

    listed = []
    for channel in sorted(channels.values(), key=lambda c: (c.topic, c.message_encoding)):
        name, encoding = schema_of(channel)
        listed.append(
            {
                "topic": channel.topic,
                "message_encoding": channel.message_encoding,
                "schema": name,
                "schema_encoding": encoding,
                "messages": channel.messages,
            }
        )
    scenario = metadata.get("scenario", {})
    run = metadata.get("run", {})
    return {
        "path": str(path),
        "bytes": path.stat().st_size,
        "library": header.library if header else None,
        "profile": header.profile if header else None,
        "scenario": scenario.get("name"),
        "run": run.get("run"),
        "swarm_version": run.get("swarm_version"),
        "metadata": sorted(metadata),
        "attachments": attachments,
        "messages": messages,
        "start_ns": start_ns,
        "end_ns": end_ns,
        "duration_s": 0.0 if start_ns is None or end_ns is None else (end_ns - start_ns) / 1e9,
        "complete": records.complete,
        "truncated": records.truncated,
        "cut": records.cut,
        "channels": listed,
    }
