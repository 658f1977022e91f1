"""A robot process imports what its law and its bus need, nothing else: every module it loads is
memory in each of hundreds of processes, so a heavy import must not come back unnoticed."""

from __future__ import annotations

import os
import time

from swarm.bus.process import PARENT_PID_ENV
from tests.robot_process import robot_on_a_hub, stopped, wait_until_joined

NOT_IN_A_ROBOT = (
    "numpy",  # the law computes on a handful of plain floats (robot_agent/control.py)
    "ctypes",  # only where there is no pidfd of the parent (swarm.bus.process)
    "tomli_w",  # a robot reads its scenario, never writes one
    "cryptography",  # the run's certificates are made by swarm up; Zenoh does the TLS
    "mcap",
    "zstandard",
    "pandas",
    "typer",
    "rich",
    "swarm.launch",
    "swarm.logs",
    "swarm.analysis",
    "swarm.cli",
)


def _imported(importtime_log: str) -> set[str]:
    """The modules a process imported, from what ``python -X importtime`` wrote: every one an
    ``import`` statement loaded (the law itself, loaded by importlib.import_module, is not
    among them, but whatever it imports is)."""
    names = set()
    for line in importtime_log.splitlines():
        if line.startswith("import time:") and "|" in line:
            name = line.rsplit("|", 1)[1].strip()
            if name != "imported package":  # the header line
                names.add(name)
    return names


def test_a_robot_up_on_the_bus_has_imported_none_of_the_heavy_modules(run_id: str) -> None:
    # Started as swarm up starts it (bound to its parent), waiting for a world that never comes:
    # by the time it joins the bus it has parsed its scenario and opened its session, and it
    # loads its law just after.
    with robot_on_a_hub(
        run_id,
        "--await",
        "world",
        "--start-timeout",
        "120",
        python=("-X", "importtime"),
        env={**os.environ, PARENT_PID_ENV: str(os.getpid())},
    ) as (hub, robot):
        wait_until_joined(hub, robot)
        time.sleep(0.5)  # into its wait for the world, its law loaded before that
        errors = stopped(robot)
    assert robot.returncode == 0, errors
    imported = _imported(errors)
    # the log is the robot's: its bus, its codec, its law's arithmetic
    assert {"zenoh", "msgpack", "robot_agent.agent", "robot_agent.control"} <= imported
    heavy = [
        banned
        for banned in NOT_IN_A_ROBOT
        if any(name == banned or name.startswith(f"{banned}.") for name in imported)
    ]
    assert not heavy, f"a robot process imported {heavy}"
