"""Ctrl-C on ``swarm up`` as its own process: it says truthfully what was recorded."""

from __future__ import annotations

import os
import signal
import time
from pathlib import Path

from tests.e2e.helpers import swarm_up_process


def test_ctrl_c_before_the_recorder_opened_its_file_says_nothing_was_recorded(
    tmp_path: Path, run_id: str
) -> None:
    process = swarm_up_process(tmp_path, run_id, "--duration", "30")
    record = tmp_path / f"{run_id}.mcap"
    bus = tmp_path / "runs" / run_id / "bus.json"
    try:
        deadline = time.monotonic() + 60.0
        while not bus.exists() and process.poll() is None and time.monotonic() < deadline:
            time.sleep(0.01)  # bus.json is written just before the children start
        assert bus.exists(), process.communicate(timeout=30)
        os.kill(process.pid, signal.SIGINT)
        out, errors = process.communicate(timeout=60)
    finally:
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGKILL)
            process.wait()
    said = out + errors
    assert process.returncode == 130, said
    assert "interrupted" in errors
    if record.exists():  # the recorder was quicker than the signal: then it must say so
        assert f"recorded to {record}" in out and "log finished" in errors
    else:
        assert "recorded to" not in out and "log finished" not in errors, said
        assert f"nothing recorded to {record}" in errors, said
