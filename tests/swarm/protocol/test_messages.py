"""swarm.protocol.messages: round trips and MessageError for every malformed payload."""

from __future__ import annotations

import dataclasses
import math

import msgpack
import pytest

from swarm.errors import MessageError
from swarm.protocol.messages import (
    Command,
    decode_command,
    decode_fault_report,
    decode_observation,
    decode_world_event,
    decode_world_state,
    decode_world_step,
    peek_wall_ns,
    readable,
)
from tests.swarm.protocol.samples import (
    CMD,
    CMD_TEL,
    EVENT,
    FAULTS,
    OBS,
    OBS_NO_TARGET,
    STATE,
    STEP,
)

CASES = [
    (OBS, decode_observation),
    (OBS_NO_TARGET, decode_observation),
    (CMD, decode_command),
    (CMD_TEL, decode_command),
    (STATE, decode_world_state),
    (STEP, decode_world_step),
    (EVENT, decode_world_event),
    (FAULTS, decode_fault_report),
]
DECODERS = [
    decode_observation,
    decode_command,
    decode_world_state,
    decode_world_step,
    decode_world_event,
    decode_fault_report,
]


@pytest.mark.parametrize("message, decode", CASES)
def test_round_trip(message, decode):
    assert decode(message.encode()) == message


@pytest.mark.parametrize("message, decode", CASES)
def test_peek_wall_ns(message, decode):
    assert peek_wall_ns(message.encode()) == message.wall_ns


def test_peek_wall_ns_on_garbage():
    assert peek_wall_ns(b"\xc1") is None
    assert peek_wall_ns(msgpack.packb([1, 2])) is None


@pytest.mark.parametrize("message, decode", CASES)
@pytest.mark.parametrize("wall_ns", [0, 5, 2**32 - 1, 2**32, 1_797_420_211_205_276_966, 2**64 - 1])
def test_peek_wall_ns_reads_the_header_as_unpacking_does(message, decode, wall_ns):
    """The byte-level read of a ``wall_ns`` this codec wrote, and the unpacked map's, agree
    for every size msgpack gives it (below 2**32 it is not the uint64 the read looks for)."""
    payload = dataclasses.replace(message, wall_ns=wall_ns).encode()
    assert peek_wall_ns(payload) == msgpack.unpackb(payload)["wall_ns"] == wall_ns


def test_peek_wall_ns_of_another_layout_is_unpacked():
    """A map not laid out as this codec writes it (keys in another order, or the bytes of a
    ``wall_ns`` entry inside another value) is read by unpacking it."""
    other = {"wall_ns": 2**40, "v": 2, "t_s": 0.5}
    assert peek_wall_ns(msgpack.packb(other)) == 2**40
    decoy = {"v": 2, "note": b"\xa7wall_ns\xcf" + bytes(8), "t_s": 0.5, "wall_ns": 2**40}
    assert peek_wall_ns(msgpack.packb(decoy)) == 2**40
    assert peek_wall_ns(msgpack.packb({"v": 2, "t_s": 0.5, "wall_ns": "late"})) is None


def tamper(message, **changes):
    """The message's map with fields changed; ``telemetry__role`` reaches into the nested
    telemetry map."""
    obj = msgpack.unpackb(message.encode(), raw=False)
    for path, value in changes.items():
        *outer, key = path.split("__")
        where = obj
        for name in outer:
            where = where[name]
        if value is DELETE:
            del where[key]
        else:
            where[key] = value
    return msgpack.packb(obj, use_bin_type=True)


DELETE = object()


@pytest.mark.parametrize("decode", DECODERS)
def test_not_msgpack(decode):
    with pytest.raises(MessageError, match="not msgpack"):
        decode(b"\xc1")  # 0xc1 is never used by msgpack


@pytest.mark.parametrize("decode", DECODERS)
def test_truncated_and_empty(decode):
    with pytest.raises(MessageError):
        decode(CMD.encode()[:-3])
    with pytest.raises(MessageError):
        decode(b"")


@pytest.mark.parametrize("decode", DECODERS)
def test_list_instead_of_map(decode):
    with pytest.raises(MessageError, match="map"):
        decode(msgpack.packb([1, 0, 0.0]))


@pytest.mark.parametrize("message, decode", CASES)
@pytest.mark.parametrize("version", [1, 3, 0, "2", None])
def test_wrong_version(message, decode, version):
    with pytest.raises(MessageError, match="version"):
        decode(tamper(message, v=version))


@pytest.mark.parametrize("message, decode", CASES)
def test_missing_version(message, decode):
    with pytest.raises(MessageError, match="version"):
        decode(tamper(message, v=DELETE))


def test_bool_or_float_is_not_the_version():
    # 2.0 == 2 in Python (and True == 1), but neither is an integer format version
    accepted = []
    for message, decode in CASES:
        for version in (True, 2.0):
            try:
                decode(tamper(message, v=version))
            except MessageError:
                continue
            accepted.append((type(message).__name__, version))
    assert accepted == []


@pytest.mark.parametrize(
    "message, decode, field",
    [
        (OBS, decode_observation, "t_s"),
        (OBS, decode_observation, "step"),
        (OBS, decode_observation, "encoders_rad"),
        (OBS, decode_observation, "neighbors"),
        (CMD, decode_command, "phi1_dot"),
        (CMD, decode_command, "seq"),
        (CMD_TEL, decode_command, "telemetry__role"),
        (CMD_TEL, decode_command, "telemetry__target_seen"),
        (CMD_TEL, decode_command, "telemetry__v_desired"),
        (STATE, decode_world_state, "robots"),
        (STEP, decode_world_step, "state"),
        (STEP, decode_world_step, "obs"),
        (STEP, decode_world_step, "cmd"),
        (STATE, decode_world_state, "target"),
        (EVENT, decode_world_event, "kind"),
    ],
)
def test_missing_field_is_named(message, decode, field):
    with pytest.raises(MessageError, match=field.replace("__", r"\.")):
        decode(tamper(message, **{field: DELETE}))


@pytest.mark.parametrize(
    "message, decode, field, value",
    [
        (OBS, decode_observation, "t_s", "0.01"),  # string instead of number
        (CMD, decode_command, "phi1_dot", "20.5"),
        (CMD, decode_command, "phi2_dot", True),  # bool instead of number
        (OBS, decode_observation, "step", False),
        (OBS, decode_observation, "step", 2.0),  # float instead of integer
        (CMD_TEL, decode_command, "telemetry__theta_dot_rad_s", True),
        (CMD_TEL, decode_command, "telemetry__target_seen", 1),
        (CMD_TEL, decode_command, "telemetry__role", "middle"),
        (CMD_TEL, decode_command, "telemetry__formation", [1.0]),
        (CMD_TEL, decode_command, "telemetry", [1.0]),
        (STEP, decode_world_step, "state", "bytes please"),
        (STEP, decode_world_step, "obs", [[0, b"robot ids start at 1"]]),
        (STEP, decode_world_step, "obs", [[True, b""]]),
        (STEP, decode_world_step, "cmd", [[1, "a string, not bytes"]]),
        (STEP, decode_world_step, "cmd", [[1]]),
        (OBS, decode_observation, "neighbors", [[0.0, "a"]]),
        (OBS, decode_observation, "others", [[True, 0.0]]),
        (OBS, decode_observation, "target", "ahead"),
        (STATE, decode_world_state, "robots", "none"),
        (EVENT, decode_world_event, "kind", "exploded"),
        (EVENT, decode_world_event, "counts", {"held_commands": "1"}),
        (EVENT, decode_world_event, "counts", {"held_commands": True}),
        (EVENT, decode_world_event, "counts", None),
        (FAULTS, decode_fault_report, "items", [{"key": "robot/1/obs"}]),
        (FAULTS, decode_fault_report, "source", 3),
    ],
)
def test_wrong_type_is_named(message, decode, field, value):
    with pytest.raises(MessageError, match=field.replace("__", r"\.")):
        decode(tamper(message, **{field: value}))


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
@pytest.mark.parametrize(
    "message, decode, field",
    [
        (OBS, decode_observation, "t_s"),
        (CMD, decode_command, "phi1_dot"),
        (CMD, decode_command, "phi2_dot"),
        (CMD_TEL, decode_command, "telemetry__theta_odom_rad"),
        (STATE, decode_world_state, "t_s"),
        (STEP, decode_world_step, "t_s"),
    ],
)
def test_non_finite_numbers(message, decode, field, bad):
    with pytest.raises(MessageError, match=field.replace("__", r"\.")):
        decode(tamper(message, **{field: bad}))


@pytest.mark.parametrize("bad", [math.nan, math.inf])
def test_non_finite_in_vectors(bad):
    with pytest.raises(MessageError, match=r"obs\.neighbors\[1\]"):
        decode_observation(tamper(OBS, neighbors=[[0.0, 0.5], [bad, 0.0]]))
    with pytest.raises(MessageError, match=r"obs\.target"):
        decode_observation(tamper(OBS, target=[0.0, bad]))
    with pytest.raises(MessageError, match=r"obs\.encoders_rad"):
        decode_observation(tamper(OBS, encoders_rad=[bad, 0.0]))
    with pytest.raises(MessageError, match=r"cmd\.telemetry\.v_desired"):
        decode_command(tamper(CMD_TEL, telemetry__v_desired=[bad, 0.0]))


def test_telemetry_shares_its_command_header():
    command = decode_command(CMD_TEL.encode())
    assert command.telemetry is not None
    assert (command.telemetry.seq, command.telemetry.step, command.telemetry.wall_ns) == (
        command.seq,
        command.step,
        command.wall_ns,
    )
    assert decode_command(CMD.encode()).telemetry is None


def test_world_step_carries_payloads_byte_for_byte():
    frame = decode_world_step(STEP.encode())
    assert decode_world_state(frame.state) == STATE
    assert [decode_observation(p) for _, p in frame.observations] == [OBS, OBS_NO_TARGET]
    assert frame.commands[1] == (1, b"\xc1 malformed, carried as heard")


def test_world_state_nested_errors_are_named():
    obj = msgpack.unpackb(STATE.encode(), raw=False)
    obj["robots"][1]["x"] = math.nan
    with pytest.raises(MessageError, match=r"robots\[1\]\.x"):
        decode_world_state(msgpack.packb(obj))
    obj = msgpack.unpackb(STATE.encode(), raw=False)
    obj["robots"][0] = [1, 2, 3]
    with pytest.raises(MessageError, match=r"robots\[0\]"):
        decode_world_state(msgpack.packb(obj))
    obj = msgpack.unpackb(STATE.encode(), raw=False)
    obj["target"]["vx"] = "fast"
    with pytest.raises(MessageError, match=r"target\.vx"):
        decode_world_state(msgpack.packb(obj))


def test_world_state_live_must_be_boolean():
    obj = msgpack.unpackb(STATE.encode(), raw=False)
    obj["robots"][1]["live"] = "no"
    with pytest.raises(MessageError, match="live"):
        decode_world_state(msgpack.packb(obj))


def test_readable_unpacks_what_a_world_step_carries():
    shown = readable(STEP.encode())
    assert shown["state"]["robots"][0]["id"] == 1
    assert shown["obs"][0] == [1, msgpack.unpackb(OBS.encode())]
    assert shown["cmd"][1] == [1, {"undecodable_hex": b"\xc1 malformed, carried as heard".hex()}]
    assert readable(CMD.encode()) == msgpack.unpackb(CMD.encode())


@pytest.mark.parametrize(
    "message, decode, field, value",
    [
        (EVENT, decode_world_event, "robot", -1),
        (STATE, decode_world_state, "held_commands", -1),
        (CMD_TEL, decode_command, "telemetry__rx_stale", -2),
        (
            FAULTS,
            decode_fault_report,
            "items",
            [{"key": "k", "action": "delay", "delay_s": -0.1, "detail": ""}],
        ),
        (
            FAULTS,
            decode_fault_report,
            "items",
            [{"key": "k", "action": "melt", "delay_s": 0.0, "detail": ""}],
        ),
    ],
)
def test_out_of_a_declared_range_is_named(message, decode, field, value):
    with pytest.raises(MessageError, match=field.split("__")[-1]):
        decode(tamper(message, **{field: value}))


def test_robot_ids_in_the_state_start_at_1():
    obj = msgpack.unpackb(STATE.encode(), raw=False)
    obj["robots"][0]["id"] = 0
    with pytest.raises(MessageError, match=r"robots\[0\]\.id"):
        decode_world_state(msgpack.packb(obj))


def test_an_event_without_counts_reads_as_none_counted():
    assert decode_world_event(tamper(EVENT, counts=DELETE)).counts == {}


def test_a_watchdog_stop_before_any_observation_says_step_minus_1():
    stop = Command(seq=1, step=-1, t_s=0.0, phi1_dot=0.0, phi2_dot=0.0)
    assert decode_command(stop.encode()) == stop
