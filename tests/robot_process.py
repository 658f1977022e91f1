"""A real robot process on a bus of the test's own, started as swarm up starts one, and always
gone when the test ends."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator, Mapping
from contextlib import contextmanager

import zenoh

from swarm.bus.session import BusConfig, open_session
from swarm.launch.spec import free_tcp_port


@contextmanager
def robot_on_a_hub(
    run_id: str,
    *args: str,
    python: tuple[str, ...] = (),
    env: Mapping[str, str] | None = None,
) -> Iterator[tuple[zenoh.Session, subprocess.Popen[str]]]:
    """Robot 1 of ``run_id`` (with ``args``, the interpreter with the options ``python``),
    a client of a session of the test's (the hub); its stderr piped. Killed with its process
    group at the end if it is still there, and the hub closed."""
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    hub = open_session(BusConfig(listen=(endpoint,)))
    robot = subprocess.Popen(
        [sys.executable, *python, "-m", "robot_agent", "--run", run_id, "--id", "1", *args,
         *BusConfig(connect=(endpoint,)).to_args()],
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
        env=env,
    )  # fmt: skip
    try:
        yield hub, robot
    finally:
        if robot.poll() is None:
            os.killpg(robot.pid, signal.SIGKILL)
            robot.wait()
        hub.close()


def wait_until_joined(hub: zenoh.Session, robot: subprocess.Popen[str]) -> None:
    """Until the robot's session has joined the hub's (it has parsed its arguments, read its
    scenario and handles its stop signal by then)."""
    while not list(hub.info.peers_zid()):
        assert robot.poll() is None, robot.communicate()[1]
        time.sleep(0.05)


def stopped(robot: subprocess.Popen[str], signum: int = signal.SIGTERM) -> str:
    """Signal the robot, wait for its exit; its stderr."""
    os.kill(robot.pid, signum)
    return robot.communicate(timeout=60)[1]
