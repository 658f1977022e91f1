"""Stopping a run's children: waiting for each is woken by its exit."""

from __future__ import annotations

import subprocess
import sys

from swarm.launch.children import wait_exit


def test_wait_exit_reaps_a_child_that_exits_and_reports_one_that_does_not() -> None:
    done = subprocess.Popen([sys.executable, "-c", "raise SystemExit(3)"])
    assert wait_exit(done, 60.0)
    assert done.returncode == 3
    assert wait_exit(done, 0.0)  # already reaped
    sleeper = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        assert not wait_exit(sleeper, 0.2)
        assert sleeper.returncode is None
    finally:
        sleeper.kill()
        sleeper.wait()
