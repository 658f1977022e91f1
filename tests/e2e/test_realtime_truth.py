"""A --realtime run says the pace it kept and how many robots stopped their wheels for want of
a fresh observation, rather than claiming real time in its header."""

from __future__ import annotations

import re
from pathlib import Path

from swarm.cli import app
from tests.e2e.helpers import RUNNER


def test_a_real_time_run_tells_its_pace_and_the_robots_its_watchdogs_stopped(
    tmp_path: Path, run_id: str
) -> None:
    # 97 % of observations dropped: gaps longer than the observation timeout are certain
    result = RUNNER.invoke(
        app,
        [
            "up",
            *("-n", "2", "--insecure", "--realtime", "--duration", "3"),
            *("--drop", "0.97", "--on", "robot/*/obs", "--seed", "3"),
            *("--run-id", run_id, "--runs-dir", str(tmp_path / "runs")),
        ],
    )
    assert result.exit_code == 0, result.output
    header = result.stdout.splitlines()[0]
    assert header.startswith(f"run {run_id}:") and "(real time)" not in header, header
    assert "asked for real time" in header, header
    assert re.search(r"the world kept \d+\.\d\dx real time", result.stdout), result.stdout
    stopped = re.search(
        r"(\d) of 2 robots stopped their wheels \d+ times? for want of a fresh observation",
        result.stderr,
    )
    assert stopped and int(stopped.group(1)) >= 1, result.stderr


def test_without_a_terminal_no_line_of_swarm_up_is_wrapped(tmp_path: Path, run_id: str) -> None:
    """A log or a pipe gets each line whole: rich wraps at 80 columns when it sees no tty."""
    from tests.conftest import kill_run, wait_until_gone

    long_id = f"{run_id}-{'x' * 40}"  # the header is past 80 columns
    try:
        result = RUNNER.invoke(
            app,
            [
                "up",
                *("-n", "2", "--insecure", "--duration", "0.5", "--run-id", long_id),
                *("--runs-dir", str(tmp_path / "runs"), "--record", str(tmp_path / "r.mcap")),
            ],
        )
    finally:
        left = wait_until_gone(long_id)
        kill_run(long_id)
    assert result.exit_code == 0 and not left, result.output
    assert re.search(rf"^run {long_id}: fig7, n=2, .* 4 processes$", result.stdout, re.M), (
        result.stdout
    )
    assert re.search(
        r"^warning: insecure: an open bus, .* \(tcp/127\.0\.0\.1:\d+\)$", result.stderr, re.M
    ), result.stderr
