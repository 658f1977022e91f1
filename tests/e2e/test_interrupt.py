"""Ctrl-C on ``swarm up`` as its own process: it says truthfully what was recorded."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import pytest

from tests.conftest import wait_until_gone
from tests.e2e.helpers import swarm_up_process


def test_ctrl_c_before_the_recorder_opened_its_file_says_nothing_was_recorded(
    tmp_path: Path, run_id: str
) -> None:
    process = swarm_up_process(tmp_path, run_id, "--duration", "30")
    record = tmp_path / f"{run_id}.mcap"
    bus = tmp_path / "runs" / run_id / "bus.json"

    def until_the_children_start() -> None:
        deadline = time.monotonic() + 60.0
        while not bus.exists() and process.poll() is None and time.monotonic() < deadline:
            time.sleep(0.01)  # bus.json is written just before the children start
        assert bus.exists(), process.communicate(timeout=30)

    out, errors = _interrupted(process, until_the_children_start)
    said = out + errors
    assert process.returncode == 130, said
    assert "interrupted" in errors
    if record.exists():  # the recorder was quicker than the signal: then it must say so
        assert f"recorded to {record}" in out and "log finished" in errors
    else:
        assert "recorded to" not in out and "log finished" not in errors, said
        assert f"nothing recorded to {record}" in errors, said


SWARM = Path(sys.executable).with_name("swarm")
"""The installed ``swarm`` command, as a user runs it (its first lines are part of the test)."""


def _interrupted(process: subprocess.Popen[str], first: Callable[[], None]) -> tuple[str, str]:
    """SIGINT ``process`` once ``first`` returns; its (stdout, stderr). Whatever is left of
    its process group is killed, whatever happens."""
    try:
        first()
        os.kill(process.pid, signal.SIGINT)
        return process.communicate(timeout=60)
    finally:
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGKILL)
            process.wait()


def _interrupted_after(delay_s: float, args: list[str], cwd: Path) -> tuple[int, str, str]:
    """Run ``swarm ARGS`` in its own process group, SIGINT it after ``delay_s``: (exit code,
    stdout, stderr)."""
    process = subprocess.Popen(
        [str(SWARM), *args],
        cwd=cwd,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    out, errors = _interrupted(process, lambda: time.sleep(delay_s))
    return process.returncode, out, errors


@pytest.mark.parametrize("delay_s", [0.3, 0.5, 0.7, 1.0, 1.5])
def test_ctrl_c_while_swarm_up_starts_says_what_was_recorded_never_a_traceback(
    tmp_path: Path, run_id: str, delay_s: float
) -> None:
    record = tmp_path / "r.mcap"
    args = ["up", "-n", "2", "--insecure", "--record", str(record), "--run-id", run_id]
    code, out, errors = _interrupted_after(
        delay_s, [*args, "--runs-dir", str(tmp_path / "runs"), "--duration", "30"], tmp_path
    )
    said = out + errors
    assert "Traceback" not in said, said
    assert code == 130, said
    if record.exists():  # the recorder was quicker than the signal
        assert f"recorded to {record}" in out and "log finished" in errors, said
    else:
        assert f"nothing recorded to {record}" in errors, said
    assert wait_until_gone(run_id) == [], "a child outlived swarm up"


@pytest.mark.parametrize("delay_s", [0.3, 0.6, 1.0, 1.5])
def test_ctrl_c_while_swarm_view_starts_stops_watching_without_a_traceback(
    tmp_path: Path, run_id: str, delay_s: float
) -> None:
    process = swarm_up_process(tmp_path, run_id, "-n", "2", "--insecure", "--duration", "60")
    bus = tmp_path / "runs" / run_id / "bus.json"
    try:
        deadline = time.monotonic() + 60.0
        while not bus.exists() and process.poll() is None and time.monotonic() < deadline:
            time.sleep(0.05)
        assert bus.exists(), process.communicate(timeout=30)
        view = ["view", "--run", run_id, "--runs-dir", str(tmp_path / "runs"), "--quiet"]
        code, out, errors = _interrupted_after(delay_s, view, tmp_path)
    finally:
        os.killpg(process.pid, signal.SIGINT)
        process.communicate(timeout=60)
    said = out + errors
    assert "Traceback" not in said, said
    assert code == 0 and "stopped watching" in out, said
