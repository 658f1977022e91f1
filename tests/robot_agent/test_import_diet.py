"""A robot process imports what its law and its bus need, nothing else: every module it loads is
memory in each of hundreds of processes, so a heavy import must not come back unnoticed."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

from swarm.bus.process import PARENT_PID_ENV
from swarm.bus.session import BusConfig, open_session
from swarm.launch.spec import free_tcp_port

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
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    hub = open_session(BusConfig(listen=(endpoint,)))
    # Started as swarm up starts it (bound to its parent), waiting for a world that never comes:
    # by the time it joins the bus it has parsed its scenario, loaded its law and opened its
    # session.
    robot = subprocess.Popen(
        [sys.executable, "-X", "importtime", "-m", "robot_agent", "--run", run_id, "--id", "1",
         "--await", "world", "--start-timeout", "120", *BusConfig(connect=(endpoint,)).to_args()],
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
        env={**os.environ, PARENT_PID_ENV: str(os.getpid())},
    )  # fmt: skip
    try:
        while not list(hub.info.peers_zid()):
            assert robot.poll() is None, robot.communicate()[1]
            time.sleep(0.05)
        time.sleep(0.5)  # into its wait for the world, its law loaded before that
        os.kill(robot.pid, signal.SIGTERM)
        _, errors = robot.communicate(timeout=60)
    finally:
        if robot.poll() is None:
            os.killpg(robot.pid, signal.SIGKILL)
            robot.wait()
        hub.close()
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
