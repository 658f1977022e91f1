"""The key-expression layout of a run. docs/PROTOCOL.md describes it; this module builds it.

Every key of a run lives under ``swarm/<run>/`` so that several runs can share one bus.
"""

from __future__ import annotations

import re

ROOT = "swarm"
_RUN_ID = re.compile(r"^[A-Za-z0-9_-]{1,64}$")
# A robot id as a key segment: ASCII decimal, no sign, no leading zero, at most nine digits
# (int() alone would also take "03", "+3", "3_0", " 3" and non-ASCII digits such as "\u0663").
_ROBOT_ID = re.compile(r"[1-9][0-9]{0,8}", re.ASCII)


def check_run_id(run: str) -> str:
    """Return ``run`` if it is usable as one key chunk, else raise ValueError."""
    if not _RUN_ID.match(run):
        raise ValueError(f"run id {run!r} must be 1-64 characters of [A-Za-z0-9_-]")
    return run


def run_prefix(run: str) -> str:
    return f"{ROOT}/{run}"


def run_all(run: str) -> str:
    """Everything a run publishes."""
    return f"{ROOT}/{run}/**"


def recorded(run: str) -> tuple[str, ...]:
    """What the recorder subscribes to: the world's keys, fault reports and every process's
    log lines. Observations and commands reach it inside ``world/step``, so that each
    travels the bus once."""
    return (*recovered(run), log_all(run))


def recovered(run: str) -> tuple[str, str]:
    """The recorded keys whose samples the recorder asks again for when it missed them (the
    world's step frames and events, every fault report): the recording must hold them all."""
    return (f"{ROOT}/{run}/world/**", faults(run))


def world_step(run: str) -> str:
    """One frame a step from the world: state, observations sent, commands heard."""
    return f"{ROOT}/{run}/world/step"


def world_clock(run: str) -> str:
    """The world's simulated time, at most every 10 ms of wall time (``WorldClock``)."""
    return f"{ROOT}/{run}/world/clock"


def world_state(run: str) -> str:
    """The channel the recorder writes ground truth on (unpacked from ``world/step``)."""
    return f"{ROOT}/{run}/world/state"


def unverified(run: str, key: str) -> str:
    """The recorder's channel for ``key`` heard under the run but not from the world's own step
    frames and events (a put on ``world/state``, a forged frame): ``swarm/<run>/unverified/...``,
    recorded on ``/unverified/...``. No process publishes on it."""
    return f"{ROOT}/{run}/unverified/{relative(run, key)}"


def world_event(run: str) -> str:
    return f"{ROOT}/{run}/world/event"


def faults(run: str) -> str:
    return f"{ROOT}/{run}/faults"


def log(run: str, identity: str) -> str:
    """Where a process publishes its log lines: ``swarm/<run>/log/<identity>`` (``world``,
    ``recorder``, ``robot3``: its name on a secured bus, so the access control can hold each
    to its own key)."""
    return f"{ROOT}/{run}/log/{identity}"


def log_all(run: str) -> str:
    return f"{ROOT}/{run}/log/*"


def identity_of_log_key(run: str, key: str) -> str | None:
    """``swarm/<run>/log/robot3`` -> ``robot3``; None for any other key."""
    prefix = f"{ROOT}/{run}/log/"
    name = key.removeprefix(prefix)
    return name if key.startswith(prefix) and name and "/" not in name else None


def scenario(run: str) -> str:
    """Queryable of the world: the run's scenario as TOML, for hosts and viewers that join."""
    return f"{ROOT}/{run}/scenario"


def robot_obs(run: str, robot_id: int) -> str:
    return f"{ROOT}/{run}/robot/{robot_id}/obs"


def robot_cmd(run: str, robot_id: int) -> str:
    return f"{ROOT}/{run}/robot/{robot_id}/cmd"


def robot_cmd_all(run: str) -> str:
    return f"{ROOT}/{run}/robot/*/cmd"


def alive(run: str, role: str) -> str:
    """Liveliness token of one process: role is ``world``, ``recorder`` or ``robot/<i>``."""
    return f"{ROOT}/{run}/alive/{role}"


def alive_all(run: str) -> str:
    return f"{ROOT}/{run}/alive/**"


def robot_identity(robot_id: int) -> str:
    """Robot i's name on a secured bus (its user, or its certificate's CN): ``robot3``."""
    return f"robot{robot_id}"


def alive_robot(robot_id: int) -> str:
    return f"robot/{robot_id}"


def role_of_alive_key(key: str) -> str | None:
    """``swarm/<run>/alive/robot/3`` -> ``robot/3``; None if the key is not a token key."""
    parts = key.split("/", 3)
    if len(parts) == 4 and parts[0] == ROOT and parts[2].startswith("alive"):
        rest = key.split("/alive/", 1)
        return rest[1] if len(rest) == 2 else None
    return None


def run_of_key(key: str) -> str | None:
    """``swarm/<run>/...`` -> ``<run>``; None if the key is not a run's."""
    parts = key.split("/", 2)
    return parts[1] if len(parts) == 3 and parts[0] == ROOT and parts[1] else None


def robot_id_of_role(role: str) -> int | None:
    """``robot/3`` (a token's role) -> 3; None for ``world``, ``recorder`` and the like."""
    kind, _, number = role.partition("/")
    return int(number) if kind == "robot" and number.isdecimal() else None


def robot_id_of_key(key: str) -> int | None:
    """The robot id in ``swarm/<run>/robot/<i>/...``, or None unless ``<i>`` is the canonical
    decimal name of an id >= 1 (whether the run has that robot is for the caller to check)."""
    parts = key.split("/", 4)
    if len(parts) < 4 or parts[0] != ROOT or parts[2] != "robot":
        return None
    return int(parts[3]) if _ROBOT_ID.fullmatch(parts[3]) else None


def relative(run: str, key: str) -> str:
    """``swarm/<run>/robot/3/cmd`` -> ``robot/3/cmd`` (how fault plans and tables name keys)."""
    prefix = run_prefix(run) + "/"
    return key.removeprefix(prefix)
