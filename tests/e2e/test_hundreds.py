"""Hundreds of robots (issue 21): 256 robot processes on this 2-core machine, split over four
"hosts" (network namespaces, as in test_multihost: the router, world and recorder on a, robots
1-86 on b, 87-171 on c, 172-256 on d), record the same ground truth, every record of it, as
the same run on one host; the one-host run, started as a user starts it (the secured default,
no --quiet), says how far its start has got while the robots join."""

from __future__ import annotations

import itertools
import re
from pathlib import Path

import pytest

from swarm.cli import app
from swarm.protocol.scenario import load_scenario
from tests.e2e.helpers import RUNNER
from tests.e2e.netns import SKIP_REASON, Hosts, can_make_namespaces
from tests.e2e.test_multihost import start_hosts
from tests.e2e.test_partitions import _finish, _states

pytestmark = pytest.mark.skipif(not can_make_namespaces(), reason=SKIP_REASON)

N = 256
DURATION_S = 0.5
"""100 steps: every robot moves on its own commands, and the run takes seconds."""
ROBOT_HOSTS = {"b": "1-86", "c": "87-171", "d": "172-256"}
RUN_TIMEOUT_S = 600
"""A start of 256 robots takes about a minute on 2 cores, more while others load them."""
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


def test_256_robots_over_four_hosts_record_the_one_host_run_s_world_state(
    tmp_path: Path, run_id: str
) -> None:
    record = tmp_path / "split.mcap"
    hosts = Hosts(["a", "b", "c", "d"], links=[("a", host) for host in ROBOT_HOSTS])
    with hosts:
        started = start_hosts(
            hosts, tmp_path, run_id, record, "-n", str(N), "--duration", str(DURATION_S),
            robot_hosts=ROBOT_HOSTS,
        )  # fmt: skip
        results = _finish(started, tmp_path, RUN_TIMEOUT_S)
    assert all(code == 0 for code, _ in results.values()), results

    output, single = _one_host(tmp_path, run_id + "one")
    print(output)
    progress = [tuple(map(int, m.groups())) for m in STARTING.finditer(output)]
    assert progress, output
    assert all(p[1] == N + 3 and p[4] == N + 2 for p in progress), progress  # router too
    for before, after in itertools.pairwise(progress):
        assert all(a >= b for a, b in zip(after, before, strict=True)), progress
    assert re.search(rf"started: {N + 3} processes, {N + 2}/{N + 2} tokens seen", output)

    split, alone = _states(record), _states(single)
    assert len(split) == len(alone) == round(DURATION_S / load_scenario("fig7").dt_s) + 1
    differ = [k for k, (a, b) in enumerate(zip(split, alone, strict=True)) if a != b]
    assert differ == [], f"{len(differ)} states differ, the first at step {differ[0]}"
