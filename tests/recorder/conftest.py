"""Fixtures for the recorder's tests: recorder subprocesses and Zenoh sessions.

The unique ``run_id`` comes from tests/conftest.py.
"""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import IO

import pytest
import zenoh

from swarm.bus.process import PARENT_PID_ENV
from swarm.bus.session import BusConfig, LivelinessWatch, open_session
from tests.recorder.recorder_testlib import RecorderProcess, free_port, wait_listening

START_TIMEOUT_S = 20.0


@pytest.fixture
def start_recorder(tmp_path: Path, run_id: str) -> Iterator[Callable[..., RecorderProcess]]:
    """Starts ``python -m recorder`` listening on a free port; kills its process group after.

    Uses ``run_id`` (tests/conftest.py) only so that this teardown runs before that one's
    check for orphan processes of the run.
    """
    started: list[subprocess.Popen[bytes]] = []
    logs: list[IO[bytes]] = []

    def start(run: str, scenario: str = "fig13", name: str = "run.mcap") -> RecorderProcess:
        port = free_port()
        output = tmp_path / name
        log_path = tmp_path / f"{name}.log"
        log = log_path.open("wb")
        logs.append(log)
        env = dict(os.environ, **{PARENT_PID_ENV: str(os.getpid())})
        popen = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "recorder",
                "--run",
                run,
                "--scenario",
                scenario,
                "--output",
                str(output),
                "--listen",
                f"tcp/127.0.0.1:{port}",
            ],
            stdout=log,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            env=env,
            cwd=tmp_path,
            start_new_session=True,
        )
        started.append(popen)
        process = RecorderProcess(popen, output, port, log_path)
        if not wait_listening(port, START_TIMEOUT_S):
            raise AssertionError(f"recorder never listened on {port}:\n{process.log()}")
        return process

    yield start
    for popen in started:
        with contextlib.suppress(ProcessLookupError, PermissionError):
            os.killpg(popen.pid, signal.SIGKILL)
        with contextlib.suppress(subprocess.TimeoutExpired):
            popen.wait(timeout=10)
    for log in logs:
        log.close()


@pytest.fixture
def connect() -> Iterator[Callable[[RecorderProcess, str], zenoh.Session]]:
    """Opens a peer session to a recorder and waits for its liveliness token."""
    sessions: list[zenoh.Session] = []

    def open_to(recorder: RecorderProcess, run: str) -> zenoh.Session:
        session = open_session(BusConfig(connect=(recorder.endpoint,)))
        sessions.append(session)
        watch = LivelinessWatch(session, run)
        missing = watch.wait_for({"recorder"}, START_TIMEOUT_S)
        watch.undeclare()
        assert not missing, f"no recorder token:\n{recorder.log()}"
        return session

    yield open_to
    for session in sessions:
        session.close()
