"""bus.topics (pure parts) and the JSON forms of swarm topic echo/pub (foxglove.export)."""

from __future__ import annotations

import pytest

from swarm.bus.topics import (
    TopicError,
    full_key,
    listened_key,
    publisher_role,
    rate_of,
    shown_payload,
)
from swarm.errors import MessageError
from swarm.foxglove.message_schemas import from_json, message_json
from swarm.protocol.messages import (
    Command,
    Observation,
    Telemetry,
    WorldStep,
    decode_command,
    decode_observation,
)


def _observation() -> Observation:
    return Observation(3, 2, 0.01, (0.1, 0.2), [(1.0, 0.0)], [(1.0, 0.0)], [], None, wall_ns=5)


def _command() -> Command:
    telemetry = Telemetry(1, 2, 0.01, (0.3, 0.4), (1.0, 2.0), "end", False, 0.5, 0.1, wall_ns=7)
    return Command(1, 2, 0.01, 1.5, -1.5, wall_ns=7, telemetry=telemetry)


def test_keys_are_run_relative_or_full() -> None:
    assert full_key("robot/3/cmd", "r1") == "swarm/r1/robot/3/cmd"
    assert full_key("/robot/3/cmd/", "r1") == "swarm/r1/robot/3/cmd"
    assert full_key("swarm/other/world/step", "r1") == "swarm/other/world/step"
    with pytest.raises(TopicError, match="give --run"):
        full_key("robot/3/cmd", None)
    with pytest.raises(TopicError, match="not a valid key"):
        full_key("robot/**/x**", "r1")


def test_the_state_is_heard_inside_the_step_frame() -> None:
    assert listened_key("swarm/r/world/state") == "swarm/r/world/step"
    assert listened_key("swarm/r/robot/1/cmd") == "swarm/r/robot/1/cmd"
    frame = WorldStep(1, 1, 0.0, b"STATE", [], []).encode()
    assert shown_payload("swarm/r/world/state", "swarm/r/world/step", frame) == (
        "swarm/r/world/state",
        b"STATE",
    )
    assert shown_payload("swarm/r/world/state", "swarm/r/world/step", b"junk") is None
    assert shown_payload("swarm/r/**", "swarm/r/world/step", b"junk") == (
        "swarm/r/world/step",
        b"junk",
    )


def test_publishers_by_the_protocol() -> None:
    assert publisher_role("robot/4/cmd") == "robot/4"
    assert publisher_role("robot/4/obs") == "world"
    assert publisher_role("log/robot4") == "robot4"
    assert publisher_role("world/step") == "world"
    assert publisher_role("faults") == "world, supervisor"
    assert publisher_role("something/else") == "?"


def test_rate_like_ros2_topic_hz() -> None:
    assert rate_of([]) is None and rate_of([5]) is None
    rate = rate_of([0, 10_000_000, 30_000_000, 40_000_000])
    assert rate is not None
    assert rate.count == 4
    assert rate.mean_hz == pytest.approx(1 / (0.04 / 3))
    assert (rate.min_interval_s, rate.max_interval_s) == pytest.approx((0.01, 0.02))
    assert rate.std_interval_s == pytest.approx(0.0047140452)


def test_echo_prints_the_export_form_and_pub_takes_it_back() -> None:
    for key, message, decode in (
        ("swarm/r/robot/2/obs", _observation(), decode_observation),
        ("swarm/r/robot/2/cmd", _command(), decode_command),
    ):
        shown = message_json(key, message.encode())  # type: ignore[attr-defined]
        assert shown["schema"] in ("swarm.Observation", "swarm.Command")
        assert decode(from_json(key, shown["message"])) == message
    obs = message_json("swarm/r/robot/2/obs", _observation().encode())["message"]
    assert obs["encoders_rad"] == {"phi1": 0.1, "phi2": 0.2} and "target" not in obs


def test_echo_unpacks_a_step_frame_and_shows_what_does_not_decode() -> None:
    frame = WorldStep(1, 2, 0.01, b"bad", [(2, _observation().encode())], [(2, b"x")])
    shown = message_json("swarm/r/world/step", frame.encode())
    assert shown["schema"] == "swarm.WorldStep"
    body = shown["message"]
    assert body["obs"][0]["message"]["seq"] == 3
    assert set(body["cmd"][0]["message"]) == {"hex", "error"}
    assert set(body["state"]) == {"hex", "error"}
    assert message_json("swarm/r/robot/1/cmd", b"\xc1")["schema"] == "swarm.Malformed"


def test_pub_refuses_what_is_not_a_message_of_the_key() -> None:
    with pytest.raises(MessageError, match=r"cmd\.seq"):
        from_json("swarm/r/robot/1/cmd", {"v": 2})
    with pytest.raises(MessageError, match="JSON object"):
        from_json("swarm/r/robot/1/cmd", [1, 2])
    assert from_json("swarm/r/anything", {"a": 1})  # no kind: any map


def test_each_key_s_message_type_by_the_protocol() -> None:
    from swarm.bus.topics import message_type

    shown = {
        key: message_type(key)
        for key in (
            "robot/3/cmd",
            "robot/12/obs",
            "world/step",
            "world/state",
            "world/clock",
            "world/event",
            "faults",
            "log/robot3",
            "scenario",
            "robot/3/x",
        )
    }
    assert shown == {
        "robot/3/cmd": "Command",
        "robot/12/obs": "Observation",
        "world/step": "WorldStep",
        "world/state": "WorldState",
        "world/clock": "WorldClock",
        "world/event": "WorldEvent",
        "faults": "FaultReport",
        "log/robot3": "LogLine",
        "scenario": "scenario TOML",
        "robot/3/x": "?",
    }


def test_a_burst_of_a_few_messages_has_no_rate() -> None:
    from swarm.bus.topics import listened_rate_hz

    burst = [1_000_000_000 + k * 50_000 for k in range(5)]  # 5 messages in 0.2 ms
    assert listened_rate_hz(burst) is None
    few = [k * 100_000_000 for k in range(9)]  # 9 messages, 10 Hz, over 0.8 s
    assert listened_rate_hz(few) is None
    brief = [k * 1_000_000 for k in range(300)]  # 1 kHz, but for 0.3 s only
    assert listened_rate_hz(brief) is None
    steady = [k * 10_000_000 for k in range(100)]  # 100 Hz over 0.99 s
    assert listened_rate_hz(steady) == pytest.approx(100.0)
