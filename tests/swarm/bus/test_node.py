"""The shared process skeleton: a part waiting for others still stops when asked."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

from swarm.bus.session import BusConfig, open_session
from swarm.launch.supervisor import free_tcp_port


def test_a_robot_waiting_for_a_world_that_never_comes_stops_on_sigterm(run_id: str) -> None:
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    hub = open_session(BusConfig(listen=(endpoint,)))
    robot = subprocess.Popen(
        [sys.executable, "-m", "robot_agent", "--run", run_id, "--id", "1", "--await", "world",
         "--start-timeout", "120", *BusConfig(connect=(endpoint,)).to_args()],
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )  # fmt: skip
    try:
        # Its session is open once it joins ours: its stop signal is handled from before that,
        # and the world it awaits never comes.
        while not list(hub.info.peers_zid()):
            assert robot.poll() is None, robot.communicate()[1]
            time.sleep(0.05)
        os.kill(robot.pid, signal.SIGTERM)
        _, errors = robot.communicate(timeout=60)  # well within its 120 s start timeout
    finally:
        if robot.poll() is None:
            os.killpg(robot.pid, signal.SIGKILL)
            robot.wait()
        hub.close()
    assert robot.returncode == 0, errors
    assert "gave up" not in errors
