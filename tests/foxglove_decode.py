"""Decoding Foxglove channels the way a Foxglove client does: from the schema record alone
(protobuf FileDescriptorSet or JSON Schema), not from swarm's own code."""

from __future__ import annotations

import json
from collections.abc import Callable
from typing import Any

from google.protobuf import descriptor_pb2, descriptor_pool, json_format, message_factory

Decoded = dict[str, Any]


def decoder(schema_name: str, encoding: str, data: bytes) -> Callable[[bytes], Decoded]:
    """A function from a message's bytes to a dict (protobuf fields by their proto names,
    every field present, 64-bit integers as ints)."""
    if encoding == "jsonschema":
        return lambda payload: dict(json.loads(payload))
    assert encoding == "protobuf", encoding
    files = descriptor_pb2.FileDescriptorSet.FromString(data)
    pool = descriptor_pool.DescriptorPool()
    for proto in files.file:
        pool.Add(proto)
    cls = message_factory.GetMessageClass(pool.FindMessageTypeByName(schema_name))

    def decode(payload: bytes) -> Decoded:
        message = cls.FromString(payload)
        return json_format.MessageToDict(
            message,
            preserving_proto_field_name=True,
            always_print_fields_with_no_presence=True,
        )

    return decode
