"""The export's JSON Schemas and JSON forms come from the message declarations: every declared
field is in its schema, and every sample message's JSON form is valid against it."""

from __future__ import annotations

import json

import jsonschema
import pytest

from swarm.foxglove.message_schemas import EXPORTED, SCHEMAS, schema_name, to_json
from swarm.protocol import keys
from swarm.protocol.wire import HEADER, VERSION, Message, slots_of
from tests.swarm.protocol import samples

RUN = "schemas"
TOPICS = {
    "obs": keys.robot_obs(RUN, 2),
    "cmd": keys.robot_cmd(RUN, 2),
    "world/state": keys.world_state(RUN),
    "world/event": keys.world_event(RUN),
    "faults": keys.faults(RUN),
}
SAMPLES = [m for m in vars(samples).values() if isinstance(m, Message) and type(m) in EXPORTED]


@pytest.mark.parametrize("cls", EXPORTED, ids=lambda c: c.__name__)
def test_a_schema_lists_the_envelope_and_every_declared_field(cls: type[Message]) -> None:
    properties = SCHEMAS[schema_name(cls)]["properties"]
    declared = dict.fromkeys(slot.key for slot in slots_of(cls))
    assert list(properties) == [VERSION.key, *HEADER, *declared]


def test_every_exported_kind_has_a_sample() -> None:
    assert {type(m) for m in SAMPLES} == set(EXPORTED)


@pytest.mark.parametrize("message", SAMPLES, ids=lambda m: f"{type(m).__name__}-{m.seq}")
def test_a_json_form_is_valid_against_its_schema(message: Message) -> None:
    name, data = to_json(TOPICS[message.KIND], message.encode())
    assert name == schema_name(type(message))
    jsonschema.Draft202012Validator(SCHEMAS[name]).validate(json.loads(data))


def test_the_schemas_do_check() -> None:
    _, data = to_json(TOPICS["cmd"], samples.CMD_TEL.encode())
    obj = json.loads(data)
    del obj["phi1_dot"]
    obj["telemetry"]["role"] = "middle"
    errors = list(jsonschema.Draft202012Validator(SCHEMAS["swarm.Command"]).iter_errors(obj))
    assert len(errors) == 2
