"""The bulk decoders of swarm.protocol.bulk judge every payload as the validating decoders do:
malformed exactly when they raise, the same values when they do not."""

from __future__ import annotations

import copy
import math
from collections.abc import Callable, Iterator
from typing import Any

import msgpack
import pytest

from swarm.errors import MessageError
from swarm.protocol.bulk import (
    ROBOT_FIELDS,
    TELEMETRY_FIELDS,
    StateValues,
    command_telemetry,
    telemetry_from,
    world_state_values,
)
from swarm.protocol.messages import (
    Command,
    Telemetry,
    WorldState,
    decode_command,
    decode_world_state,
)
from swarm.protocol.wire import HEADER, Pair, slots_of
from tests.swarm.protocol.samples import CMD, CMD_INTS, CMD_TEL, STATE, TEL

ODD_VALUES: list[Any] = [
    None,
    True,
    0,
    -1,
    2**64 - 1,
    -(2**63),
    1.5,
    -0.0,
    math.nan,
    math.inf,
    "end",
    "x",
    b"\x00",
    [],
    [1.0],
    [1.0, 2.0],
    [1.0, 2.0, 3.0],
    [1, 2],
    {},
    {"x": 1.0},
]
"""What a field can be replaced with: every msgpack type, edge numbers, wrong shapes."""


def _paths(obj: Any, prefix: tuple[Any, ...] = ()) -> Iterator[tuple[Any, ...]]:
    """Every place in a nested map or list (a key of a map, an index of a list)."""
    items = obj.items() if isinstance(obj, dict) else enumerate(obj)
    for key, value in items:
        yield (*prefix, key)
        if isinstance(value, (dict, list)):
            yield from _paths(value, (*prefix, key))


def _mutants(obj: dict[str, Any]) -> Iterator[bytes]:
    """``obj`` with each place replaced by each odd value, or removed, or with a key added."""
    for path in _paths(obj):
        for value in [*ODD_VALUES, _REMOVE]:
            mutant = copy.deepcopy(obj)
            parent = mutant
            for key in path[:-1]:
                parent = parent[key]
            if value is _REMOVE:
                del parent[path[-1]]
            else:
                parent[path[-1]] = value
            yield msgpack.packb(mutant, use_bin_type=True)
    yield msgpack.packb({**obj, "extra": 1}, use_bin_type=True)
    yield b"\xc1 not msgpack"
    yield msgpack.packb([obj])


_REMOVE = object()


def _agree(
    fast: Callable[[bytes], Any], slow: Callable[[bytes], Any], payload: bytes
) -> tuple[bool, bool]:
    """(the slow decoder raised, the fast one gave its values); asserts the values agree."""
    try:
        expected = slow(payload)
    except MessageError:
        with pytest.raises(MessageError):
            fast(payload)
        return True, False
    assert fast(payload) == expected
    return False, True


def _state_values(payload: bytes) -> StateValues:
    state = decode_world_state(payload)
    flat = [getattr(r, name) for r in state.robots for name in ROBOT_FIELDS]
    return StateValues(state.step, state.t_s, flat, state.target, state.held_commands)


def _telemetry_values(payload: bytes) -> Telemetry | None:
    return decode_command(payload).telemetry


def _fast_telemetry(payload: bytes) -> Telemetry | None:
    values = command_telemetry(payload)
    return None if values is None else telemetry_from(values)


def test_a_state_is_malformed_exactly_when_the_validating_decoder_says_so() -> None:
    verdicts = [
        _agree(world_state_values, _state_values, p)
        for p in _mutants(msgpack.unpackb(STATE.encode()))
    ]
    assert any(bad for bad, _ in verdicts) and any(good for _, good in verdicts)


@pytest.mark.parametrize("command", [CMD, CMD_INTS, CMD_TEL], ids=["cmd", "ints", "telemetry"])
def test_a_command_is_malformed_exactly_when_the_validating_decoder_says_so(
    command: Command,
) -> None:
    verdicts = [
        _agree(_fast_telemetry, _telemetry_values, p)
        for p in _mutants(msgpack.unpackb(command.encode()))
    ]
    assert any(bad for bad, _ in verdicts) and any(good for _, good in verdicts)


def test_well_formed_payloads_give_the_decoded_values() -> None:
    assert world_state_values(STATE.encode()) == _state_values(STATE.encode())
    assert _fast_telemetry(CMD_TEL.encode()) == TEL
    assert command_telemetry(CMD.encode()) is None


def test_the_bulk_decoders_know_every_declared_field() -> None:
    """The fast paths read fields by position: a field added to these messages, or moved,
    must be taken into them (or the fast path would skip its check)."""
    assert [s.attr for s in slots_of(WorldState)] == [
        "robots",
        "target",
        "target_velocity",
        "held_commands",
    ]
    assert [s.attr for s in slots_of(Command)] == ["phi1_dot", "phi2_dot", "telemetry"]
    kinds = [type(s.wire.type) for s in slots_of(Telemetry)]
    assert kinds[:2] == [Pair, Pair] and Pair not in kinds[2:]  # the pairs come first
    assert TELEMETRY_FIELDS[: len(HEADER)] == tuple(HEADER)
