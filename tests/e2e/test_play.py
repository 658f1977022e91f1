"""swarm play: a recording back on the bus, every message on its key in order; --robot diffs."""

from __future__ import annotations

import re
import subprocess
import sys
import threading
import time
from pathlib import Path

from swarm.bus.session import BusConfig, LivelinessWatch, open_session, query_scenario_toml
from swarm.cli import app
from swarm.errors import SwarmError
from swarm.launch.rundir import RunBus, find_run
from swarm.logs.play import recorded_messages, recording_about
from swarm.protocol.messages import decode_world_step
from tests.e2e.helpers import RUNNER, swarm_up


def _recorded_run(tmp_path: Path, run_id: str) -> Path:
    code, output, record = swarm_up(tmp_path, run_id, "--duration", "3")
    assert code == 0, output
    return record


def _wait_for_bus(run: str, runs: Path, player: subprocess.Popen[bytes]) -> RunBus:
    deadline = time.monotonic() + 30.0
    while True:
        try:
            return find_run(run, runs)
        except SwarmError:
            assert player.poll() is None, "swarm play exited before it was up"
            assert time.monotonic() < deadline
            time.sleep(0.05)


def test_play_republishes_every_recorded_message_on_its_key_in_order(
    tmp_path: Path, run_id: str
) -> None:
    record = _recorded_run(tmp_path, run_id)
    runs = tmp_path / "play-runs"
    player = subprocess.Popen(
        [
            *(sys.executable, "-c", "from swarm.cli import app; app()", "play", str(record)),
            *("--run-id", run_id, "--rate", "0", "--wait-s", "30", "--runs-dir", str(runs)),
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        start_new_session=True,
    )
    heard: list[tuple[str, bytes]] = []
    lock = threading.Lock()

    def on_sample(sample: object) -> None:
        with lock:
            heard.append((str(sample.key_expr), sample.payload.to_bytes()))  # type: ignore[attr-defined]

    try:
        bus = _wait_for_bus(run_id, runs, player)
        session = open_session(BusConfig(connect=bus.connect, must_connect=True))
        try:
            served = query_scenario_toml(session, run_id)
            roles = {"world", *(f"robot/{i}" for i in range(1, 9))}
            assert not LivelinessWatch(session, run_id).wait_for(roles, 10.0)
            subscriber = session.declare_subscriber(f"swarm/{run_id}/**", on_sample)
            out, err = player.communicate(timeout=120)
            subscriber.undeclare()
        finally:
            session.close()
    finally:
        if player.poll() is None:
            player.kill()
            player.wait()
    assert player.returncode == 0, err.decode()
    assert served == recording_about(record).scenario_toml

    recorded = [(m.key, m.payload) for m in recorded_messages(record)]
    keys = {key for key, _ in recorded}
    for key in keys:
        assert [p for k, p in heard if k == key] == [p for k, p in recorded if k == key], key
    assert [(k, p) for k, p in heard if k in keys] == recorded  # and in the recorded order
    states = sum(1 for k, _ in recorded if k.endswith("/world/state"))
    frames = [decode_world_step(p) for k, p in heard if k.endswith("/world/step")]
    assert [f.state for f in frames] == [p for k, p in recorded if k.endswith("/world/state")]
    assert f"played {states} steps, {len(recorded) + states} messages" in out.decode()
    assert not runs.joinpath(run_id, "bus.json").exists()


def test_play_robot_finds_no_difference_for_the_same_law_and_some_for_another_gain(
    tmp_path: Path, run_id: str
) -> None:
    record = _recorded_run(tmp_path, run_id)
    same = RUNNER.invoke(app, ["play", str(record), "--robot", "3", "--run-id", run_id])
    assert same.exit_code == 0, same.output
    assert re.search(r"robot 3: \d+ observations fed, \d+ commands compared, 0 differ", same.output)

    toml = recording_about(record).scenario_toml
    changed = tmp_path / "changed.toml"
    changed.write_text(re.sub(r"(?m)^tau_target = .*$", "tau_target = 3.0", toml))
    assert changed.read_text() != toml
    other = RUNNER.invoke(
        app,
        ["play", str(record), "--robot", "3", "--run-id", run_id, "--robot-scenario", str(changed)],
    )
    assert other.exit_code == 1, other.output
    differing = int(re.search(r"(\d+) differ", other.output).group(1))  # type: ignore[union-attr]
    assert differing > 0 and "first difference: step" in other.output
    broken = tmp_path / "broken.toml"
    broken.write_text("this is not toml [")
    refused = RUNNER.invoke(
        app,
        ["play", str(record), "--robot", "3", "--run-id", run_id, "--robot-scenario", str(broken)],
    )
    assert refused.exit_code == 2
    lines = refused.output.strip().splitlines()
    assert len(lines) == 1 and "robot 3 did not come up" in lines[0], refused.output
