"""Golden bytes: every message encodes to, and decodes from, the exact bytes today's encoder
wrote when this file was made, so no format drift slips in and old MCAPs keep reading.

If one of these fails, the wire changed: that needs a new format version (``v``) and a note in
docs/PROTOCOL.md, not a new hex string here.
"""

from __future__ import annotations

import dataclasses

import pytest

from swarm.protocol.messages import (
    Observation,
    RobotPose,
    WorldClock,
    WorldState,
    decode_command,
    decode_fault_report,
    decode_observation,
    decode_world_event,
    decode_world_state,
    decode_world_step,
)
from swarm.protocol.wire import encode_rows, encode_with_records, prepare, slots_of
from tests.swarm.protocol.samples import (
    CMD,
    CMD_INTS,
    CMD_TEL,
    EVENT,
    EVENT_END,
    FAULTS,
    OBS,
    OBS_NO_TARGET,
    STATE,
    STEP,
)

MESSAGES = {
    "OBS": (OBS, decode_observation),
    "OBS_NO_TARGET": (OBS_NO_TARGET, decode_observation),
    "CMD": (CMD, decode_command),
    "CMD_INTS": (CMD_INTS, decode_command),
    "CMD_TEL": (CMD_TEL, decode_command),
    "STATE": (STATE, decode_world_state),
    "STEP": (STEP, decode_world_step),
    "EVENT": (EVENT, decode_world_event),
    "EVENT_END": (EVENT_END, decode_world_event),
    "FAULTS": (FAULTS, decode_fault_report),
}

# Captured from the encoder of commit eb0bba9, before messages.py became declarative.
GOLDEN_HEX = {
    "OBS": (
        "8aa17602a373657103a47374657002a3745f73cb3f847ae147ae147ba777616c6c5f6e737bac656e636f6465"
        "72735f72616492cb3ff8000000000000cbbfd0000000000000a96e65696768626f72739292cb000000000000"
        "0000cb3fe000000000000092cb3fb999999999999acbbfe0000000000000a66f74686572739192cb3ff00000"
        "00000000cb0000000000000000a96f62737461636c65739292cbbff3333333333333cb000000000000000092"
        "cb4000000000000000cb4008000000000000a674617267657492cb4008000000000000cb3ffc000000000000"
    ),
    "OBS_NO_TARGET": (
        "8aa17602a373657101a47374657000a3745f73cb0000000000000000a777616c6c5f6e7300ac656e636f6465"
        "72735f72616492cb0000000000000000cb0000000000000000a96e65696768626f72739192cb000000000000"
        "0000cb3ff0000000000000a66f746865727390a96f62737461636c657390a6746172676574c0"
    ),
    "CMD": (
        "88a17602a373657109a47374657008a3745f73cb3fa47ae147ae147ba777616c6c5f6e73cd01c8a870686931"
        "5f646f74cb4034800000000000a8706869325f646f74cbc024800000000000a974656c656d65747279c0"
    ),
    "CMD_INTS": (
        "88a17602a373657101a47374657000a3745f7300a777616c6c5f6e73cf17979cfe362a0000a8706869315f64"
        "6f7400a8706869325f646f74fda974656c656d65747279c0"
    ),
    "CMD_TEL": (
        "88a17602a373657109a47374657008a3745f73cb3fa47ae147ae147ba777616c6c5f6e73cd01c8a870686931"
        "5f646f74cb4034800000000000a8706869325f646f74cbc024800000000000a974656c656d6574727989a976"
        "5f6465736972656492cb3ff0000000000000cbc000000000000000a9666f726d6174696f6e92cbc00576c8b4"
        "395810cb3ff578d4fdf3b646a4726f6c65a3656e64ab7461726765745f7365656ec3ae74686574615f6f646f"
        "6d5f726164cbbff8000000000000af74686574615f646f745f7261645f73cb4004000000000000ac72785f6d"
        "616c666f726d656401a872785f7374616c6502ac72785f6475706c696361746500"
    ),
    "STATE": (
        "88a17602a373657105a47374657004a3745f73cb3f947ae147ae147ba777616c6c5f6e736fa6726f626f7473"
        "9287a2696401a178cb3ff4000000000000a179cb4014000000000000a57468657461cbbff91eb851eb851fa8"
        "706869315f646f74cb3ff0000000000000a8706869325f646f74cb4000000000000000a46c697665c387a269"
        "6402a178cb3ffc000000000000a179cb4014000000000000a57468657461cbbff91eb851eb851fa870686931"
        "5f646f74cb0000000000000000a8706869325f646f74cb0000000000000000a46c697665c2a6746172676574"
        "84a178cb4008000000000000a179cb4000000000000000a27678cbbfb999999999999aa27679cbbfa9999999"
        "99999aad68656c645f636f6d6d616e647301"
    ),
    "STEP": (
        "88a17602a373657105a47374657004a3745f73cb3f947ae147ae147ba777616c6c5f6e73cd014da573746174"
        "65c5011a88a17602a373657105a47374657004a3745f73cb3f947ae147ae147ba777616c6c5f6e736fa6726f"
        "626f74739287a2696401a178cb3ff4000000000000a179cb4014000000000000a57468657461cbbff91eb851"
        "eb851fa8706869315f646f74cb3ff0000000000000a8706869325f646f74cb4000000000000000a46c697665"
        "c387a2696402a178cb3ffc000000000000a179cb4014000000000000a57468657461cbbff91eb851eb851fa8"
        "706869315f646f74cb0000000000000000a8706869325f646f74cb0000000000000000a46c697665c2a67461"
        "7267657484a178cb4008000000000000a179cb4000000000000000a27678cbbfb999999999999aa27679cbbf"
        "a999999999999aad68656c645f636f6d6d616e647301a36f6273929201c4dc8aa17602a373657103a4737465"
        "7002a3745f73cb3f847ae147ae147ba777616c6c5f6e737bac656e636f646572735f72616492cb3ff8000000"
        "000000cbbfd0000000000000a96e65696768626f72739292cb0000000000000000cb3fe000000000000092cb"
        "3fb999999999999acbbfe0000000000000a66f74686572739192cb3ff0000000000000cb0000000000000000"
        "a96f62737461636c65739292cbbff3333333333333cb000000000000000092cb4000000000000000cb400800"
        "0000000000a674617267657492cb4008000000000000cb3ffc0000000000009202c47e8aa17602a373657101"
        "a47374657000a3745f73cb0000000000000000a777616c6c5f6e7300ac656e636f646572735f72616492cb00"
        "00000000000000cb0000000000000000a96e65696768626f72739192cb0000000000000000cb3ff000000000"
        "0000a66f746865727390a96f62737461636c657390a6746172676574c0a3636d64929202c4fd88a17602a373"
        "657109a47374657008a3745f73cb3fa47ae147ae147ba777616c6c5f6e73cd01c8a8706869315f646f74cb40"
        "34800000000000a8706869325f646f74cbc024800000000000a974656c656d6574727989a9765f6465736972"
        "656492cb3ff0000000000000cbc000000000000000a9666f726d6174696f6e92cbc00576c8b4395810cb3ff5"
        "78d4fdf3b646a4726f6c65a3656e64ab7461726765745f7365656ec3ae74686574615f6f646f6d5f726164cb"
        "bff8000000000000af74686574615f646f745f7261645f73cb4004000000000000ac72785f6d616c666f726d"
        "656401a872785f7374616c6502ac72785f6475706c6963617465009201c41dc1206d616c666f726d65642c20"
        "63617272696564206173206865617264"
    ),
    "EVENT": (
        "89a17602a373657102a4737465700aa3745f73cb3fa999999999999aa777616c6c5f6e73ccdea46b696e64ac"
        "68656c645f636f6d6d616e64a5726f626f7403a664657461696ca46c617465a6636f756e747382ad68656c64"
        "5f636f6d6d616e647301b26d616c666f726d65645f636f6d6d616e647300"
    ),
    "EVENT_END": (
        "89a17602a373657109a473746570cd0320a3745f73cb4010000000000000a777616c6c5f6e73cf17979cfe3d"
        "85cd15a46b696e64a866696e6973686564a5726f626f7400a664657461696cb3636f6d706c65746564203830"
        "30207374657073a6636f756e747387ad68656c645f636f6d6d616e647300b26d616c666f726d65645f636f6d"
        "6d616e647300ae7374616c655f636f6d6d616e647300b26475706c69636174655f636f6d6d616e647300ae6d"
        "69737365645f706572696f647300a57374657073cd0320ab7374657070696e675f7573ce005f5e10"
    ),
    "FAULTS": (
        "87a17602a373657104a47374657007a3745f73cb3fa1eb851eb851eca777616c6c5f6e73cd0309a6736f7572"
        "6365b073757065727669736f7240686f737442a56974656d739284a36b6579ab726f626f742f312f6f6273a6"
        "616374696f6ea564656c6179a764656c61795f73cb3fa999999999999aa664657461696ca53530206d7384a3"
        "6b6579a7726f626f742f34a6616374696f6ea46b696c6ca764656c61795f73cb0000000000000000a6646574"
        "61696ca0"
    ),
}


@pytest.mark.parametrize("name", MESSAGES)
def test_encodes_to_the_golden_bytes(name: str) -> None:
    message, _ = MESSAGES[name]
    assert message.encode().hex() == GOLDEN_HEX[name]


@pytest.mark.parametrize("name", MESSAGES)
def test_decodes_the_golden_bytes(name: str) -> None:
    message, decode = MESSAGES[name]
    assert decode(bytes.fromhex(GOLDEN_HEX[name])) == message


def test_observations_encoded_from_columns_are_the_bytes_of_each_one_encoded() -> None:
    """The world encodes a step's observations from columns (``encode_rows``); each payload
    is the one its dataclass would give, tuples or lists, a target or none."""
    header = (OBS.seq, OBS.step, OBS.t_s, OBS.wall_ns)
    rows = [
        OBS,
        dataclasses.replace(
            OBS_NO_TARGET, seq=OBS.seq, step=OBS.step, t_s=OBS.t_s, wall_ns=OBS.wall_ns
        ),
        dataclasses.replace(OBS, others=[], neighbors=[(0.5, -0.25)], target=(-1.0, 2.0)),
    ]
    names = [slot.attr for slot in slots_of(Observation)]
    columns = [[getattr(row, name) for row in rows] for name in names]
    assert encode_rows(Observation, header, columns) == [row.encode() for row in rows]
    as_lists = [[list(v) if isinstance(v, tuple) else v for v in column] for column in columns]
    assert encode_rows(Observation, header, as_lists) == [row.encode() for row in rows]


def test_every_message_s_codecs_compile_before_the_run() -> None:
    """``prepare`` compiles what each message has: a header-only clock has no columns."""
    prepare(*{type(message) for message, _ in MESSAGES.values()}, WorldClock)


def test_a_state_encoded_with_its_poses_as_columns_is_the_bytes_of_the_state_encoded() -> None:
    fields = {name: getattr(STATE, name) for name in ("seq", "step", "t_s", "wall_ns")}
    fields |= {s.attr: getattr(STATE, s.attr) for s in slots_of(WorldState) if s.attr != "robots"}
    poses = [[getattr(pose, s.attr) for pose in STATE.robots] for s in slots_of(RobotPose)]
    assert encode_with_records(WorldState, fields, "robots", poses) == STATE.encode()
    with pytest.raises(TypeError, match="not a list of records"):
        encode_with_records(WorldState, fields, "target", poses)
