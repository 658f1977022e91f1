"""Hundreds of robots (issue 21): 256 robot processes start and run on this 2-core machine,
started as a user starts them (the secured default, no --quiet), saying how far the start has
got while the robots join, and the recording holds every step."""

from __future__ import annotations

import itertools
import re
from pathlib import Path

from swarm.cli import app
from swarm.protocol.scenario import load_scenario
from tests.e2e.helpers import RUNNER
from tests.e2e.test_partitions import _states

N = 256
DURATION_S = 0.5
"""100 steps: every robot moves on its own commands, and the run takes seconds."""
STARTING = re.compile(
    r"starting: (\d+)/(\d+) processes started, (\d+) on the bus, (\d+)/(\d+) tokens seen"
)


def _one_host(tmp_path: Path, run_id: str) -> tuple[str, Path]:
    record = tmp_path / "one-host.mcap"
    result = RUNNER.invoke(
        app,
        ["up", "-n", str(N), "--duration", str(DURATION_S), "--run-id", run_id,
         "--runs-dir", str(tmp_path / "runs"), "--record", str(record)],
    )  # fmt: skip
    assert result.exit_code == 0, result.output
    return result.output, record


def test_256_robots_start_on_one_host_saying_how_far_the_start_has_got(
    tmp_path: Path, run_id: str
) -> None:
    output, record = _one_host(tmp_path, run_id)
    progress = [tuple(map(int, m.groups())) for m in STARTING.finditer(output)]
    assert progress, output
    assert all(p[1] == N + 3 and p[4] == N + 2 for p in progress), progress  # router too
    for before, after in itertools.pairwise(progress):
        assert all(a >= b for a, b in zip(after, before, strict=True)), progress
    assert re.search(rf"started: {N + 3} processes, {N + 2}/{N + 2} tokens seen", output)
    states = _states(record)
    assert len(states) == round(DURATION_S / load_scenario("fig7").dt_s) + 1
