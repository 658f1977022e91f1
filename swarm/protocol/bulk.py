"""World states and commands decoded by the hundred thousand, for the tools that read a
recording: the values the analysis keeps, as plain tuples, without a dataclass per message.

Each decoder takes the common case first: a payload as this codec writes it (every float a
finite float, every int an int, nothing missing), checked type by type in C (``map(type,
...)`` against the declared types) and by a few comparisons. Anything else goes to the
validating decoder of swarm/protocol/messages.py, which stays the one definition of what is
valid: it raises :class:`MessageError` where it always did, or gives the values. So a payload
is malformed here exactly when it is malformed there (tests/swarm/protocol/test_bulk.py holds
the two to that, field by field).
"""

from __future__ import annotations

import math
from itertools import chain
from operator import itemgetter
from typing import Any, NamedTuple

import msgpack

from swarm.protocol.messages import (
    FORMAT_VERSION,
    ROLES,
    Command,
    RobotPose,
    Telemetry,
    WorldState,
    decode_command,
    decode_world_state,
)
from swarm.protocol.wire import (
    HEADER,
    VERSION,
    Exactly,
    Integer,
    Number,
    Pair,
    Text,
    WireType,
    slots_of,
)

ROBOT_FIELDS = tuple(slot.attr for slot in slots_of(RobotPose))
"""The columns of :attr:`StateValues.robots`, per robot: id, x, y, theta, phi1_dot,
phi2_dot, live (a bool as 0 or 1 once in an array)."""


def _common_type(wire_type: WireType) -> type:
    """The Python type msgpack gives for a value of ``wire_type`` as this codec writes it."""
    if isinstance(wire_type, Number):
        return float
    if isinstance(wire_type, Integer):
        return int
    if isinstance(wire_type, Exactly):
        return wire_type.py_type
    if isinstance(wire_type, Text):
        return str
    if isinstance(wire_type, Pair):
        return tuple  # as _unpack gives arrays
    raise TypeError(f"no common case for {wire_type!r}")


_ROBOT = itemgetter(*(slot.key for slot in slots_of(RobotPose)))
_ROBOT_TYPES = tuple(_common_type(slot.wire.type) for slot in slots_of(RobotPose))
_robot_types: dict[int, list[type]] = {}


def _types_of_robots(n: int) -> list[type]:
    found = _robot_types.get(n)
    if found is None:
        found = _robot_types[n] = list(_ROBOT_TYPES * n)
    return found


class StateValues(NamedTuple):
    """What a world state says, as the analysis keeps it."""

    step: int
    t_s: float
    robots: list[Any]
    """:data:`ROBOT_FIELDS` of every robot, one after the other (7 n values)."""
    target: tuple[float, float]
    held_commands: int


def _unpack(payload: bytes) -> Any:
    # The options of swarm.protocol.wire.unpack_map, so that what unpacks here unpacks there;
    # arrays as tuples, which msgpack builds faster (the validating decoder gets lists).
    return msgpack.unpackb(payload, raw=False, strict_map_key=True, use_list=False)


_STATE_HEAD = itemgetter("v", "seq", "step", "t_s", "wall_ns", "held_commands", "robots", "target")
_STATE_TYPES = (int, int, int, float, int, int, tuple, dict)
_TARGET = itemgetter("x", "y", "vx", "vy")
_FLOATS_4 = (float,) * 4


def world_state_values(payload: bytes) -> StateValues:
    """A world state's values; MessageError exactly when ``decode_world_state`` raises."""
    try:
        head = _STATE_HEAD(_unpack(payload))
        robots, target = head[6], _TARGET(head[7])
        flat = list(chain.from_iterable(map(_ROBOT, robots)))
        if (
            tuple(map(type, head)) == _STATE_TYPES
            and head[0] == FORMAT_VERSION
            and head[5] >= 0
            and tuple(map(type, target)) == _FLOATS_4
            and list(map(type, flat)) == _types_of_robots(len(robots))
            and (not flat or min(flat[0 :: len(ROBOT_FIELDS)]) >= 1)
            and math.isfinite(head[3] + sum(target) + sum(flat))
        ):
            return StateValues(head[2], head[3], flat, target[:2], head[5])
    except Exception:  # anything unusual is the validating decoder's to judge
        pass
    return _state_of(decode_world_state(payload))


def _state_of(state: WorldState) -> StateValues:
    flat = [getattr(r, name) for r in state.robots for name in ROBOT_FIELDS]
    return StateValues(state.step, state.t_s, flat, state.target, state.held_commands)


_TELEMETRY_SLOTS = slots_of(Telemetry)
TELEMETRY_FIELDS = (
    *HEADER,
    *(
        f"{slot.attr}_{label}" if isinstance(slot.wire.type, Pair) else slot.attr
        for slot in _TELEMETRY_SLOTS
        for label in (slot.wire.type.labels if isinstance(slot.wire.type, Pair) else ("",))
    ),
)
"""The values of a command's telemetry, in the order :func:`command_telemetry` gives them:
its command's header, then its fields (each pair as two values; the pairs come first)."""

_COMMAND_HEAD = itemgetter(VERSION.key, *HEADER, *(s.key for s in slots_of(Command)[:2]))
_COMMAND_TYPES = (int, int, int, float, int, float, float)
_TELEMETRY = itemgetter(*(slot.key for slot in _TELEMETRY_SLOTS))
_TELEMETRY_TYPES = tuple(_common_type(slot.wire.type) for slot in _TELEMETRY_SLOTS)
_ROLES = frozenset(ROLES)


def command_telemetry(payload: bytes) -> tuple[Any, ...] | None:
    """A command's telemetry as :data:`TELEMETRY_FIELDS`, None when it carries none;
    MessageError exactly when ``decode_command`` raises."""
    try:
        obj = _unpack(payload)
        head = _COMMAND_HEAD(obj)
        if (
            tuple(map(type, head)) == _COMMAND_TYPES
            and head[0] == FORMAT_VERSION
            and math.isfinite(head[3] + head[5] + head[6])
        ):
            telemetry = obj.get("telemetry")
            if telemetry is None:
                return None
            tm = _TELEMETRY(telemetry)
            pairs = tm[0] + tm[1]
            if (
                tuple(map(type, tm)) == _TELEMETRY_TYPES
                and len(tm[0]) == len(tm[1]) == 2
                and tuple(map(type, pairs)) == _FLOATS_4
                and tm[2] in _ROLES
                and min(tm[6:]) >= 0
                and math.isfinite(sum(pairs) + tm[4] + tm[5])
            ):
                return (head[1], head[2], head[3], head[4], *pairs, *tm[2:])
    except Exception:  # anything unusual is the validating decoder's to judge
        pass
    return _telemetry_of(decode_command(payload))


def _telemetry_of(command: Command) -> tuple[Any, ...] | None:
    tm: Telemetry | None = command.telemetry
    if tm is None:
        return None
    return (
        tm.seq,
        tm.step,
        tm.t_s,
        tm.wall_ns,
        *tm.v_desired,
        *tm.formation,
        tm.role,
        tm.target_seen,
        tm.theta_odom_rad,
        tm.theta_dot_rad_s,
        tm.rx_malformed,
        tm.rx_stale,
        tm.rx_duplicate,
    )


def telemetry_from(values: tuple[Any, ...]) -> Telemetry:
    """The Telemetry of :data:`TELEMETRY_FIELDS` values."""
    seq, step, t_s, wall_ns, vx, vy, fx, fy, role, seen, theta, theta_dot, rx_m, rx_s, rx_d = values
    return Telemetry(
        seq=seq,
        step=step,
        t_s=t_s,
        v_desired=(vx, vy),
        formation=(fx, fy),
        role=role,
        target_seen=seen,
        theta_odom_rad=theta,
        theta_dot_rad_s=theta_dot,
        rx_malformed=rx_m,
        rx_stale=rx_s,
        rx_duplicate=rx_d,
        wall_ns=wall_ns,
    )
