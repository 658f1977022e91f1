"""swarm ls and swarm echo against a live run."""

from __future__ import annotations

import asyncio
import json
import threading
from pathlib import Path

import pytest

from swarm.bus.session import LivelinessWatch
from swarm.cli import app
from swarm.launch.run import RunResult, run_swarm
from swarm.launch.spec import make_spec
from swarm.protocol.scenario import load_scenario
from tests.e2e.helpers import RUNNER, join_run, tool_args


@pytest.mark.parametrize("topology", ["mesh", "router"])
def test_ls_and_echo_see_a_live_run(tmp_path: Path, run_id: str, topology: str) -> None:
    """Also with a local router, whose sessions take the low-latency transport: tools join
    it with Zenoh's usual one."""
    scenario = load_scenario("fig7").with_duration(8.0)
    spec = make_spec(scenario, None, tmp_path / "runs", run_id, topology=topology)
    bus = tool_args(spec)
    results: list[RunResult] = []
    runner = threading.Thread(target=lambda: results.append(run_swarm(spec)), daemon=True)
    runner.start()
    session = join_run(spec)
    try:
        assert not LivelinessWatch(session, run_id).wait_for({"world"}, 30.0)
        listed = RUNNER.invoke(app, ["ls", *bus])
        assert listed.exit_code == 0, listed.output
        assert run_id in listed.output and "8: 1-8" in listed.output
        missing = RUNNER.invoke(app, ["ls", *bus, "--run", "nosuch"])
        assert missing.exit_code == 2 and "no run 'nosuch' on this bus" in missing.output
        echoed = RUNNER.invoke(
            app,
            [
                "echo",
                f"swarm/{run_id}/world/state",
                *bus,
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


def test_view_attaches_to_a_running_swarm_and_ends_with_it(tmp_path: Path, run_id: str) -> None:
    from swarm.launch.spec import free_tcp_port
    from tests.e2e.test_foxglove_live import _receive_scenes

    # long enough that the "nosuch" view (which waits 3 s for an answer) leaves time to watch
    spec = make_spec(load_scenario("fig7").with_duration(20.0), None, tmp_path / "runs", run_id)
    results: list[RunResult] = []
    runner = threading.Thread(target=lambda: results.append(run_swarm(spec)), daemon=True)
    runner.start()
    session = join_run(spec)
    bus = tool_args(spec)
    try:
        assert not LivelinessWatch(session, run_id).wait_for({"world"}, 30.0)
        missing = RUNNER.invoke(app, ["view", "--run", "nosuch", *bus])
        assert missing.exit_code == 2
        assert "no run 'nosuch' on this bus serves its scenario" in missing.output
        port = free_tcp_port()
        scenes: list[dict[str, object]] = []
        client = threading.Thread(
            target=lambda: scenes.extend(
                asyncio.run(_receive_scenes(f"ws://127.0.0.1:{port}", 5, 30.0))
            )
        )
        client.start()
        viewed = RUNNER.invoke(
            app,
            ["view", "--run", run_id, *bus,
             "--foxglove", "--foxglove-port", str(port)],
        )  # fmt: skip
        client.join(timeout=60)
        runner.join(timeout=120)
    finally:
        session.close()
    assert viewed.exit_code == 0, viewed.output
    assert f"watching run {run_id}: fig7, n=8" in viewed.output
    assert f"run {run_id} finished" in viewed.output
    assert "steps/s" in viewed.output  # the dashboard's plain lines (not a terminal)
    paces = [line for line in viewed.output.splitlines() if "steps/s" in line]
    assert " 0.00x 0 steps/s " in paces[0]  # attached mid-run: no pace until it measured one
    assert len(scenes) == 5 and all("entities" in scene for scene in scenes)
    assert results and results[0].completed
