"""world/clock: what ``swarm up`` follows progress on, instead of every world/step frame."""

from __future__ import annotations

import itertools
import threading
import time
from pathlib import Path

from swarm.bus.session import LivelinessWatch
from swarm.launch.run import RunResult, run_swarm
from swarm.launch.spec import make_spec
from swarm.logs.info import run_info
from swarm.protocol import keys
from swarm.protocol.messages import CLOCK_PERIOD_S, WorldClock, decode_world_clock
from swarm.protocol.scenario import load_scenario
from tests.e2e.helpers import join_run


def test_the_clock_is_told_at_most_every_period_and_ends_on_the_last_step(
    tmp_path: Path, run_id: str
) -> None:
    scenario = load_scenario("fig7").with_duration(4.0)
    spec = make_spec(scenario, None, tmp_path / "runs", run_id)
    results: list[RunResult] = []
    runner = threading.Thread(target=lambda: results.append(run_swarm(spec)), daemon=True)
    runner.start()
    session = join_run(spec)
    told: list[tuple[float, WorldClock]] = []
    try:
        clock = session.declare_subscriber(
            keys.world_clock(run_id),
            lambda sample: told.append(
                (time.monotonic(), decode_world_clock(sample.payload.to_bytes()))
            ),
        )
        assert not LivelinessWatch(session, run_id).wait_for({"world"}, 30.0)
        runner.join(timeout=120)
        clock.undeclare()
    finally:
        session.close()
    assert results and results[0].completed
    steps = [c.step for _, c in told]
    assert steps and steps[-1] == scenario.steps
    assert steps == sorted(set(steps)), "the clock only moves forward"
    # Far fewer than one a step: the last is told at once, every other one a period of the
    # world's wall clock after the one before (its own stamps, 1 ms for the two clocks).
    assert len(steps) < scenario.steps / 2
    sent_ns = [c.wall_ns for _, c in told[:-1]]
    gaps_s = [(b - a) / 1e9 for a, b in itertools.pairwise(sent_ns)]
    assert min(gaps_s) >= CLOCK_PERIOD_S - 0.001
    # Progress, not a record: the log has no world/clock channel.
    topics = {channel["topic"] for channel in run_info(results[0].record_path)["channels"]}
    assert not any("clock" in topic for topic in topics)
