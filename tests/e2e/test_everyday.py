"""swarm ls and swarm echo against a live run."""

from __future__ import annotations

import json
import threading
from pathlib import Path

from swarm.bus import BusConfig, LivelinessWatch, open_session
from swarm.cli import app
from swarm.launch import RunResult, make_spec, run_swarm
from swarm.scenario import load_scenario
from tests.e2e.helpers import RUNNER


def test_ls_and_echo_see_a_live_run(tmp_path: Path, run_id: str) -> None:
    spec = make_spec(load_scenario("fig7").with_duration(8.0), None, tmp_path / "runs", run_id)
    results: list[RunResult] = []
    runner = threading.Thread(target=lambda: results.append(run_swarm(spec)), daemon=True)
    runner.start()
    session = open_session(BusConfig(connect=(spec.listen_endpoint,)))
    try:
        assert not LivelinessWatch(session, run_id).wait_for({"world"}, 30.0)
        listed = RUNNER.invoke(app, ["ls", "--connect", spec.listen_endpoint])
        assert listed.exit_code == 0, listed.output
        assert run_id in listed.output and "8: 1-8" in listed.output
        missing = RUNNER.invoke(app, ["ls", "--connect", spec.listen_endpoint, "--run", "nosuch"])
        assert missing.exit_code == 2 and "no run 'nosuch' on this bus" in missing.output
        echoed = RUNNER.invoke(
            app,
            [
                "echo",
                f"swarm/{run_id}/world/state",
                "--connect",
                spec.listen_endpoint,
                "--count",
                "3",
            ],
        )
        assert echoed.exit_code == 0, echoed.output
        lines = [json.loads(line) for line in echoed.stdout.strip().splitlines()]
        assert len(lines) == 3
        assert len(lines[0]["message"]["robots"]) == 8
        runner.join(timeout=120)
    finally:
        session.close()
    assert results and results[0].completed


def test_ls_without_a_bus_is_one_clear_line() -> None:
    result = RUNNER.invoke(app, ["ls"])
    assert result.exit_code == 2
    assert "--connect" in result.output and len(result.output.strip().splitlines()) == 1
