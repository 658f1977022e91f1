"""swarm.protocol.keys: building keys, and reading robot ids back out of them."""

from __future__ import annotations

import pytest

from swarm.protocol import keys


@pytest.mark.parametrize("robot_id", [1, 3, 8, 64, 999_999_999])
def test_robot_id_round_trips(robot_id: int) -> None:
    assert keys.robot_id_of_key(keys.robot_cmd("r", robot_id)) == robot_id
    assert keys.robot_id_of_key(keys.robot_obs("r", robot_id)) == robot_id


@pytest.mark.parametrize(
    "segment",
    [
        "18446744073709551616",  # overflows every fixed-width integer
        "1000000000",  # more digits than any run has robots
        "\u0663",  # ARABIC-INDIC DIGIT THREE: int() reads it as 3
        "03",  # a leading zero: not the canonical name of robot 3
        "0",  # robot ids start at 1
        "+3",
        "-3",
        " 3",
        "3 ",
        "3_0",  # int() accepts underscores
        "",
        "x",
    ],
)
def test_only_canonical_decimal_ids_are_robot_ids(segment: str) -> None:
    assert keys.robot_id_of_key(f"swarm/r/robot/{segment}/cmd") is None


def test_keys_outside_a_robot_have_no_robot_id() -> None:
    assert keys.robot_id_of_key("swarm/r/world/state") is None
    assert keys.robot_id_of_key("other/r/robot/3/cmd") is None
    assert keys.robot_id_of_key("swarm/r/robot") is None
