"""Every message that crosses the bus: msgpack maps with a format version ``v``.

docs/PROTOCOL.md is the reference for fields, units and frames; the dataclasses here are its
code form. ``decode_*`` raise :class:`MessageError` on anything that is not a well-formed
message of that kind (not msgpack, wrong version, wrong types, NaN or infinite numbers), so a
process can count and log bad input instead of crashing on it.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace
from typing import Any, Protocol

import msgpack

from swarm.errors import MessageError

FORMAT_VERSION = 2

Vec2 = tuple[float, float]


def wall_ns() -> int:
    """Wall-clock send time stamped into every message, for latency measurement only."""
    return time.time_ns()


# -- validation helpers -------------------------------------------------------------------


def _unpack(payload: bytes, kind: str) -> dict[str, Any]:
    try:
        obj = msgpack.unpackb(payload, raw=False, strict_map_key=True)
    except Exception as exc:  # msgpack raises several unrelated types
        raise MessageError(f"{kind}: not msgpack ({type(exc).__name__})") from None
    if not isinstance(obj, dict):
        raise MessageError(f"{kind}: expected a map, got {type(obj).__name__}")
    version = obj.get("v")
    if isinstance(version, bool) or not isinstance(version, int) or version != FORMAT_VERSION:
        raise MessageError(f"{kind}: format version {version!r}, expected {FORMAT_VERSION}")
    return obj


def _num(obj: dict[str, Any], name: str, kind: str) -> float:
    value = obj.get(name)
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise MessageError(f"{kind}.{name}: expected a number, got {type(value).__name__}")
    if not math.isfinite(value):
        raise MessageError(f"{kind}.{name}: not finite ({value})")
    return float(value)


def _int(obj: dict[str, Any], name: str, kind: str) -> int:
    value = obj.get(name)
    if isinstance(value, bool) or not isinstance(value, int):
        raise MessageError(f"{kind}.{name}: expected an integer, got {type(value).__name__}")
    return value


def _vec(value: Any, where: str) -> Vec2:
    if not isinstance(value, (list, tuple)) or len(value) != 2:
        raise MessageError(f"{where}: expected [x, y]")
    x, y = value
    for c in (x, y):
        if isinstance(c, bool) or not isinstance(c, (int, float)) or not math.isfinite(c):
            raise MessageError(f"{where}: expected two finite numbers")
    return (float(x), float(y))


def _vec_list(obj: dict[str, Any], name: str, kind: str) -> list[Vec2]:
    value = obj.get(name)
    if not isinstance(value, list):
        raise MessageError(f"{kind}.{name}: expected a list of [x, y]")
    return [_vec(item, f"{kind}.{name}[{k}]") for k, item in enumerate(value)]


def _bool(obj: dict[str, Any], name: str, kind: str) -> bool:
    value = obj.get(name)
    if not isinstance(value, bool):
        raise MessageError(f"{kind}.{name}: expected a boolean, got {type(value).__name__}")
    return value


def _str(obj: dict[str, Any], name: str, kind: str) -> str:
    value = obj.get(name)
    if not isinstance(value, str):
        raise MessageError(f"{kind}.{name}: expected a string, got {type(value).__name__}")
    return value


class _Stamped(Protocol):
    @property
    def seq(self) -> int: ...
    @property
    def step(self) -> int: ...
    @property
    def t_s(self) -> float: ...
    @property
    def wall_ns(self) -> int: ...


def _header(msg: _Stamped) -> dict[str, Any]:
    """The fields every message starts with (docs/PROTOCOL.md, "Messages")."""
    return {
        "v": FORMAT_VERSION,
        "seq": msg.seq,
        "step": msg.step,
        "t_s": msg.t_s,
        "wall_ns": msg.wall_ns,
    }


def _pack(obj: dict[str, Any]) -> bytes:
    return msgpack.packb(obj, use_bin_type=True)  # type: ignore[no-any-return]


# -- observation: world -> robot i ---------------------------------------------------------


@dataclass(frozen=True, slots=True)
class Observation:
    """What robot i senses at one step, every position in its own frame Sigma_i (m)."""

    seq: int
    step: int
    t_s: float
    encoders_rad: Vec2
    neighbors: list[Vec2]
    others: list[Vec2]
    obstacles: list[Vec2]
    target: Vec2 | None
    wall_ns: int = 0

    def encode(self) -> bytes:
        return _pack(
            {
                **_header(self),
                "encoders_rad": list(self.encoders_rad),
                "neighbors": [list(p) for p in self.neighbors],
                "others": [list(p) for p in self.others],
                "obstacles": [list(p) for p in self.obstacles],
                "target": None if self.target is None else list(self.target),
            }
        )


def decode_observation(payload: bytes) -> Observation:
    kind = "obs"
    obj = _unpack(payload, kind)
    target_raw = obj.get("target")
    return Observation(
        seq=_int(obj, "seq", kind),
        step=_int(obj, "step", kind),
        t_s=_num(obj, "t_s", kind),
        wall_ns=_int(obj, "wall_ns", kind),
        encoders_rad=_vec(obj.get("encoders_rad"), f"{kind}.encoders_rad"),
        neighbors=_vec_list(obj, "neighbors", kind),
        others=_vec_list(obj, "others", kind),
        obstacles=_vec_list(obj, "obstacles", kind),
        target=None if target_raw is None else _vec(target_raw, f"{kind}.target"),
    )


# -- telemetry: what robot i computed, carried in its command --------------------------------

ROLES = ("end", "non-end", "isolated")


@dataclass(frozen=True, slots=True)
class Telemetry:
    """What robot i computed at ``step``; vectors in its own frame Sigma_i. It travels inside
    the robot's :class:`Command` and shares its header (seq, step, t_s, wall_ns)."""

    seq: int
    step: int
    t_s: float
    v_desired: Vec2
    formation: Vec2
    role: str
    target_seen: bool
    theta_odom_rad: float
    theta_dot_rad_s: float
    rx_malformed: int = 0
    rx_stale: int = 0
    rx_duplicate: int = 0
    wall_ns: int = 0

    def fields(self) -> dict[str, Any]:
        """The map nested in the command (everything but the shared header)."""
        return {
            "v_desired": list(self.v_desired),
            "formation": list(self.formation),
            "role": self.role,
            "target_seen": self.target_seen,
            "theta_odom_rad": self.theta_odom_rad,
            "theta_dot_rad_s": self.theta_dot_rad_s,
            "rx_malformed": self.rx_malformed,
            "rx_stale": self.rx_stale,
            "rx_duplicate": self.rx_duplicate,
        }


def _telemetry_from(obj: Any, header: _Stamped) -> Telemetry:
    kind = "cmd.telemetry"
    if not isinstance(obj, dict):
        raise MessageError(f"{kind}: expected a map or nil")
    role = _str(obj, "role", kind)
    if role not in ROLES:
        raise MessageError(f"{kind}.role: {role!r} is not one of {ROLES}")
    return Telemetry(
        seq=header.seq,
        step=header.step,
        t_s=header.t_s,
        wall_ns=header.wall_ns,
        v_desired=_vec(obj.get("v_desired"), f"{kind}.v_desired"),
        formation=_vec(obj.get("formation"), f"{kind}.formation"),
        role=role,
        target_seen=_bool(obj, "target_seen", kind),
        theta_odom_rad=_num(obj, "theta_odom_rad", kind),
        theta_dot_rad_s=_num(obj, "theta_dot_rad_s", kind),
        rx_malformed=_int(obj, "rx_malformed", kind),
        rx_stale=_int(obj, "rx_stale", kind),
        rx_duplicate=_int(obj, "rx_duplicate", kind),
    )


# -- command: robot i -> world -------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class Command:
    """Wheel angular velocities (rad/s) robot i asks for, answering the observation of ``step``,
    with the telemetry of that decision (None for a watchdog's stop command).

    Telemetry rides in the command rather than on a key of its own: one message a robot a
    step instead of two, which is a quarter of the bus traffic of a step (docs/PROTOCOL.md)."""

    seq: int
    step: int
    t_s: float
    phi1_dot: float
    phi2_dot: float
    wall_ns: int = 0
    telemetry: Telemetry | None = None

    def encode(self) -> bytes:
        return _pack(
            {
                **_header(self),
                "phi1_dot": self.phi1_dot,
                "phi2_dot": self.phi2_dot,
                "telemetry": None if self.telemetry is None else self.telemetry.fields(),
            }
        )


def decode_command(payload: bytes) -> Command:
    kind = "cmd"
    obj = _unpack(payload, kind)
    command = Command(
        seq=_int(obj, "seq", kind),
        step=_int(obj, "step", kind),
        t_s=_num(obj, "t_s", kind),
        wall_ns=_int(obj, "wall_ns", kind),
        phi1_dot=_num(obj, "phi1_dot", kind),
        phi2_dot=_num(obj, "phi2_dot", kind),
    )
    telemetry = obj.get("telemetry")
    if telemetry is None:
        return command
    return replace(command, telemetry=_telemetry_from(telemetry, command))


# -- world state: ground truth, every step -------------------------------------------------


@dataclass(frozen=True, slots=True)
class RobotPose:
    """One robot's ground truth in the static frame: position (m), heading (rad), wheels (rad/s)."""

    id: int
    x: float
    y: float
    theta: float
    phi1_dot: float
    phi2_dot: float
    live: bool


@dataclass(frozen=True, slots=True)
class WorldState:
    """Ground truth at ``step`` (time ``t_s``), before that step is integrated."""

    seq: int
    step: int
    t_s: float
    robots: list[RobotPose]
    target: Vec2
    target_velocity: Vec2
    held_commands: int
    wall_ns: int = 0

    def encode(self) -> bytes:
        return _pack(
            {
                **_header(self),
                "robots": [
                    {
                        "id": r.id,
                        "x": r.x,
                        "y": r.y,
                        "theta": r.theta,
                        "phi1_dot": r.phi1_dot,
                        "phi2_dot": r.phi2_dot,
                        "live": r.live,
                    }
                    for r in self.robots
                ],
                "target": {
                    "x": self.target[0],
                    "y": self.target[1],
                    "vx": self.target_velocity[0],
                    "vy": self.target_velocity[1],
                },
                "held_commands": self.held_commands,
            }
        )


def decode_world_state(payload: bytes) -> WorldState:
    kind = "world/state"
    obj = _unpack(payload, kind)
    robots_raw = obj.get("robots")
    if not isinstance(robots_raw, list):
        raise MessageError(f"{kind}.robots: expected a list")
    robots = []
    for k, r in enumerate(robots_raw):
        where = f"{kind}.robots[{k}]"
        if not isinstance(r, dict):
            raise MessageError(f"{where}: expected a map")
        robots.append(
            RobotPose(
                id=_int(r, "id", where),
                x=_num(r, "x", where),
                y=_num(r, "y", where),
                theta=_num(r, "theta", where),
                phi1_dot=_num(r, "phi1_dot", where),
                phi2_dot=_num(r, "phi2_dot", where),
                live=_bool(r, "live", where),
            )
        )
    target = obj.get("target")
    if not isinstance(target, dict):
        raise MessageError(f"{kind}.target: expected a map")
    where = f"{kind}.target"
    return WorldState(
        seq=_int(obj, "seq", kind),
        step=_int(obj, "step", kind),
        t_s=_num(obj, "t_s", kind),
        wall_ns=_int(obj, "wall_ns", kind),
        robots=robots,
        target=(_num(target, "x", where), _num(target, "y", where)),
        target_velocity=(_num(target, "vx", where), _num(target, "vy", where)),
        held_commands=_int(obj, "held_commands", kind),
    )


# -- world step: one step as the world saw it, for the recorder and live views -------------

Carried = tuple[int, bytes]
"""A message the world sent or received for robot i: (i, payload exactly as on the bus)."""


@dataclass(frozen=True, slots=True)
class WorldStep:
    """Step ``step`` as the world saw it: the ground truth (an encoded :class:`WorldState`),
    the observations it put on the bus this step and the commands it heard this step
    (malformed and stale ones included), each payload byte for byte.

    The recorder writes these out on the channels of their own keys, so the robots send each
    command once, to the world, and the world sends each observation once, to its robot,
    instead of every message twice (docs/PROTOCOL.md, "What the recorder hears")."""

    seq: int
    step: int
    t_s: float
    state: bytes
    observations: list[Carried]
    commands: list[Carried]
    wall_ns: int = 0

    def encode(self) -> bytes:
        return _pack(
            {
                **_header(self),
                "state": self.state,
                "obs": [list(c) for c in self.observations],
                "cmd": [list(c) for c in self.commands],
            }
        )


def _carried(obj: dict[str, Any], name: str, kind: str) -> list[Carried]:
    value = obj.get(name)
    if not isinstance(value, list):
        raise MessageError(f"{kind}.{name}: expected a list of [robot, payload]")
    out = []
    for k, item in enumerate(value):
        if (
            not isinstance(item, list)
            or len(item) != 2
            or isinstance(item[0], bool)
            or not isinstance(item[0], int)
            or item[0] < 1
            or not isinstance(item[1], bytes)
        ):
            raise MessageError(f"{kind}.{name}[{k}]: expected [robot id >= 1, payload bytes]")
        out.append((item[0], item[1]))
    return out


def decode_world_step(payload: bytes) -> WorldStep:
    """The frame only; its state and commands are decoded by who needs them."""
    kind = "world/step"
    obj = _unpack(payload, kind)
    state = obj.get("state")
    if not isinstance(state, bytes):
        raise MessageError(f"{kind}.state: expected bytes, got {type(state).__name__}")
    return WorldStep(
        seq=_int(obj, "seq", kind),
        step=_int(obj, "step", kind),
        t_s=_num(obj, "t_s", kind),
        wall_ns=_int(obj, "wall_ns", kind),
        state=state,
        observations=_carried(obj, "obs", kind),
        commands=_carried(obj, "cmd", kind),
    )


def readable(payload: bytes) -> object:
    """A payload as plain data for display (``swarm echo``): the msgpack map, with the
    messages a ``world/step`` carries unpacked in place; a payload that is not msgpack as
    ``{"undecodable_hex": ...}``."""
    try:
        obj = msgpack.unpackb(payload, raw=False)
    except Exception:
        return {"undecodable_hex": payload.hex()}
    try:
        frame = decode_world_step(payload)
    except MessageError:
        return obj
    obj["state"] = readable(frame.state)
    obj["obs"] = [[i, readable(p)] for i, p in frame.observations]
    obj["cmd"] = [[i, readable(p)] for i, p in frame.commands]
    return obj


# -- world events: anything the world did that is not the plain law -------------------------

EVENT_KINDS = (
    "started",
    "finished",
    "held_command",
    "malformed_command",
    "stale_command",
    "robot_lost",
    "robot_joined",
    "robot_stopped",
    "duplicate_command",
    "paused",
    "resumed",
)


@dataclass(frozen=True, slots=True)
class WorldEvent:
    """A counted, recorded incident: ``kind`` from EVENT_KINDS, ``robot`` 0 when not one robot's."""

    seq: int
    step: int
    t_s: float
    kind: str
    robot: int
    detail: str = ""
    counts: dict[str, int] = field(default_factory=dict)
    wall_ns: int = 0

    def encode(self) -> bytes:
        return _pack(
            {
                **_header(self),
                "kind": self.kind,
                "robot": self.robot,
                "detail": self.detail,
                "counts": self.counts,
            }
        )


def decode_world_event(payload: bytes) -> WorldEvent:
    kind = "world/event"
    obj = _unpack(payload, kind)
    event_kind = _str(obj, "kind", kind)
    if event_kind not in EVENT_KINDS:
        raise MessageError(f"{kind}.kind: {event_kind!r} is not one of {EVENT_KINDS}")
    counts = obj.get("counts", {})
    if not isinstance(counts, dict) or not all(
        isinstance(k, str) and isinstance(v, int) for k, v in counts.items()
    ):
        raise MessageError(f"{kind}.counts: expected a map of string to integer")
    return WorldEvent(
        seq=_int(obj, "seq", kind),
        step=_int(obj, "step", kind),
        t_s=_num(obj, "t_s", kind),
        wall_ns=_int(obj, "wall_ns", kind),
        kind=event_kind,
        robot=_int(obj, "robot", kind),
        detail=_str(obj, "detail", kind),
        counts=counts,
    )


def peek_wall_ns(payload: bytes) -> int | None:
    """The sender's ``wall_ns`` of any message, or None when the payload is not one of ours."""
    try:
        obj = msgpack.unpackb(payload, raw=False)
    except Exception:
        return None
    if isinstance(obj, dict):
        value = obj.get("wall_ns")
        if isinstance(value, int) and not isinstance(value, bool):
            return value
    return None


# -- injected faults: what the fault plan did, where and when --------------------------------

FAULT_ACTIONS = (
    "drop",
    "burst",
    "partition",
    "delay",
    "duplicate",
    "reorder",  # on messages
    "kill",
    "restart",
    "down",  # on processes
)


@dataclass(frozen=True, slots=True)
class FaultItem:
    """One injected fault: ``key`` relative to the run (``robot/3/obs``, or a process role)."""

    key: str
    action: str
    delay_s: float = 0.0
    detail: str = ""


@dataclass(frozen=True, slots=True)
class FaultReport:
    """The faults one process injected at one step; ``source`` is ``world`` or ``supervisor``."""

    seq: int
    step: int
    t_s: float
    source: str
    items: list[FaultItem]
    wall_ns: int = 0

    def encode(self) -> bytes:
        return _pack(
            {
                **_header(self),
                "source": self.source,
                "items": [
                    {"key": f.key, "action": f.action, "delay_s": f.delay_s, "detail": f.detail}
                    for f in self.items
                ],
            }
        )


def decode_fault_report(payload: bytes) -> FaultReport:
    kind = "faults"
    obj = _unpack(payload, kind)
    items_raw = obj.get("items")
    if not isinstance(items_raw, list):
        raise MessageError(f"{kind}.items: expected a list")
    items = []
    for k, item in enumerate(items_raw):
        where = f"{kind}.items[{k}]"
        if not isinstance(item, dict):
            raise MessageError(f"{where}: expected a map")
        action = _str(item, "action", where)
        if action not in FAULT_ACTIONS:
            raise MessageError(f"{where}.action: {action!r} is not one of {FAULT_ACTIONS}")
        items.append(
            FaultItem(
                key=_str(item, "key", where),
                action=action,
                delay_s=_num(item, "delay_s", where),
                detail=_str(item, "detail", where),
            )
        )
    return FaultReport(
        seq=_int(obj, "seq", kind),
        step=_int(obj, "step", kind),
        t_s=_num(obj, "t_s", kind),
        wall_ns=_int(obj, "wall_ns", kind),
        source=_str(obj, "source", kind),
        items=items,
    )
