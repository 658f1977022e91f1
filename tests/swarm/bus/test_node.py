"""The shared process skeleton: a part waiting for others still stops when asked."""

from __future__ import annotations

import ctypes
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from swarm.bus.session import BusConfig, LivelinessWatch, open_session
from swarm.launch.spec import free_tcp_port
from swarm.protocol import keys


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


def test_a_robot_stops_on_a_sigterm_the_kernel_hands_to_one_of_zenoh_s_threads(
    run_id: str,
) -> None:
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    hub = open_session(BusConfig(listen=(endpoint,)))
    watch = LivelinessWatch(hub, run_id)
    robot = subprocess.Popen(
        [sys.executable, "-m", "robot_agent", "--run", run_id, "--id", "1",
         *BusConfig(connect=(endpoint,)).to_args()],
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )  # fmt: skip
    try:
        # Its token is declared just before it waits for its stop signal.
        while watch.wait_for({keys.alive_robot(1)}, 0.5):
            assert robot.poll() is None, robot.communicate()[1]
        time.sleep(1.0)  # into its wait (sooner, the signal is seen before it blocks)
        other_threads = [
            int(t.name) for t in Path(f"/proc/{robot.pid}/task").iterdir() if t.name.isdigit()
        ]
        other_threads.remove(robot.pid)
        # What the kernel may do with a process-directed SIGTERM: deliver it to any thread.
        libc = ctypes.CDLL(None, use_errno=True)
        assert libc.tgkill(robot.pid, max(other_threads), signal.SIGTERM) == 0
        _, errors = robot.communicate(timeout=60)
    finally:
        if robot.poll() is None:
            os.killpg(robot.pid, signal.SIGKILL)
            robot.wait()
        watch.undeclare()
        hub.close()
    assert robot.returncode == 0, errors
