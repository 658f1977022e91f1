"""The bus every ``swarm up`` on one host runs by default is secured: a stranger on loopback
(no credentials, or another run's) can neither steer nor read the run, and a process holding
robot 2's certificate cannot speak for robot 3 or for the world. ``--insecure`` keeps the
open bus."""

from __future__ import annotations

import contextlib
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest
import zenoh

from swarm.bus.session import BusConfig, BusError, LivelinessWatch, open_session
from swarm.launch.deploy import write_run_secrets
from swarm.launch.run import RunResult, run_swarm
from swarm.launch.spec import RunSpec, make_spec
from swarm.logs.names import is_view_topic
from swarm.logs.runlog import RunLog, read_run
from swarm.protocol import keys
from swarm.protocol.messages import Command
from swarm.protocol.scenario import load_scenario
from tests.e2e.helpers import join_when_up, swarm_up

DURATION_S = 5.0
FORGED_WHEELS = (40.0, -40.0)


@dataclass
class Attacker:
    """One session that floods the run with forged commands for robot 3 and replays of the
    world's own messages, and counts what it hears of the run."""

    name: str
    session: zenoh.Session
    heard: list[str] = field(default_factory=list)
    sent: int = 0
    subscribers: list[object] = field(default_factory=list)

    def listen(self, run: str) -> None:
        """Robot 1's traffic, which no attacker puts (a session hears its own puts)."""
        self.subscribers.append(
            self.session.declare_subscriber(
                f"{keys.run_prefix(run)}/robot/1/**", lambda s: self.heard.append(str(s.key_expr))
            )
        )


@dataclass
class Attack:
    spec: RunSpec
    attackers: list[Attacker]
    replays: dict[str, bytes] = field(default_factory=dict)
    """The newest sample of each world key the insider heard: valid payloads to replay."""
    stop: threading.Event = field(default_factory=threading.Event)
    refused: list[str] = field(default_factory=list)

    def flood(self) -> None:
        run = self.spec.run
        seq = 10**9
        while not self.stop.is_set():
            seq += 1
            for attacker in self.attackers:
                step = seq - 10**9
                forged = Command(seq, step, step * 0.01, *FORGED_WHEELS).encode()
                attacker.session.put(keys.robot_cmd(run, 3), forged)
                for key in (keys.world_state(run), keys.world_step(run), keys.robot_obs(run, 3)):
                    attacker.session.put(key, b"forged")
                for key, payload in list(self.replays.items()):
                    attacker.session.put(key, payload)
                attacker.sent += 1
            time.sleep(0.005)


def _capture(attack: Attack, insider: Attacker) -> None:
    run = attack.spec.run
    for key in (keys.world_step(run), keys.world_state(run), keys.robot_obs(run, 3)):

        def keep(sample: zenoh.Sample, key: str = key) -> None:
            attack.replays[key] = sample.payload.to_bytes()

        insider.subscribers.append(insider.session.declare_subscriber(key, keep))


def _strangers(spec: RunSpec, tmp_path: Path) -> tuple[list[Attacker], list[str]]:
    """Sessions from outside the run: no credentials (over the run's endpoint as given and as
    plain TCP), and another run's certificates. A refused one is named, not used."""
    endpoint = spec.tool_bus().connect[0]
    plain = "tcp/" + endpoint.split("/", 1)[1]
    other = write_run_secrets(tmp_path / "other-run", spec.scenario.n, "another-run")
    patience = {"connect/timeout_ms": "2000"}
    configs = {
        "no credentials": BusConfig(connect=(endpoint, plain), extra_json5=patience),
        "another run's certificate": BusConfig(
            connect=(endpoint,), tls_dir=str(other.tls_dir), identity="robot3",
            extra_json5=patience,
        ),
    }  # fmt: skip
    attackers, refused = [], []
    for name, config in configs.items():
        try:
            attackers.append(Attacker(name, open_session(config)))
        except BusError:
            refused.append(name)
    return attackers, refused


def _run(tmp_path: Path, run_id: str, topology: str, attacked: bool) -> tuple[RunLog, Attack]:
    scenario = load_scenario("fig7").with_duration(DURATION_S)
    label = "attacked" if attacked else "clean"
    spec = make_spec(
        scenario, tmp_path / f"{label}.mcap", tmp_path / label, run_id, topology=topology
    )
    attack = Attack(spec, [])
    results: list[RunResult] = []
    runner = threading.Thread(target=lambda: results.append(run_swarm(spec)), daemon=True)
    flood = threading.Thread(target=attack.flood)
    runner.start()
    try:
        if attacked:
            insider = Attacker("robot 2's certificate", join_when_up(spec.tool_bus("robot2")))
            _capture(attack, insider)
            attack.attackers, attack.refused = _strangers(spec, tmp_path)
            attack.attackers.append(insider)
            for attacker in attack.attackers:
                attacker.listen(spec.run)
            flood.start()
        runner.join(timeout=120)
    finally:
        attack.stop.set()
        if flood.is_alive():
            flood.join()
        for attacker in attack.attackers:
            with contextlib.suppress(zenoh.ZError):
                attacker.session.close()
    assert results, "the run did not end"
    assert results[0].completed, results[0].failures
    return read_run(spec.record_path), attack


@pytest.mark.parametrize("topology", ["mesh", "router"])
def test_strangers_and_robot_2_cannot_steer_or_forge_the_run(
    tmp_path: Path, run_id: str, topology: str
) -> None:
    clean, _ = _run(tmp_path, run_id, topology, attacked=False)
    attacked, attack = _run(tmp_path, run_id, topology, attacked=True)

    by_name = {a.name: a for a in attack.attackers}
    insider = by_name["robot 2's certificate"]
    assert insider.heard, "robot 2's certificate is a member: it hears the run"
    assert {"world/step", "robot/3/obs"} <= {
        keys.relative(attack.spec.run, k) for k in attack.replays
    }
    for attacker in attack.attackers:
        assert attacker.sent > 100, attacker.name
        if attacker is not insider:
            assert not attacker.heard, f"{attacker.name} read the run"
    assert (
        "another run's certificate" in attack.refused
        or not by_name["another run's certificate"].heard
    )

    # Robot 3's trajectory, and everyone else's, is the unattacked run's, bit for bit.
    assert np.array_equal(attacked.poses, clean.poses)
    assert np.array_equal(attacked.wheels, clean.wheels)
    assert not np.any(np.all(attacked.wheels[2] == FORGED_WHEELS, axis=1))
    # no forged or replayed message got in, on any key (the recorder takes world/** as heard);
    # the Foxglove views differ by what the processes logged about the attack
    assert _wire_counts(attacked) == _wire_counts(clean)
    assert attacked.malformed == 0


def _wire_counts(log: RunLog) -> dict[str, int]:
    return {k: c for k, c in log.message_counts().items() if not is_view_topic("/" + k)}


def test_the_secrets_are_the_users_own(tmp_path: Path, run_id: str) -> None:
    spec = make_spec(load_scenario("fig7"), None, tmp_path / "runs", run_id)
    assert spec.secrets is not None
    folder = spec.secrets.tls_dir
    assert folder.parent == spec.run_dir
    assert folder.stat().st_mode & 0o077 == 0
    for path in folder.iterdir():
        if path.suffix in (".key", ".json"):
            assert path.stat().st_mode & 0o077 == 0, path
    assert not list(folder.glob("ca.key")), "the CA key is never written"


def test_insecure_keeps_the_open_bus_and_says_so(tmp_path: Path, run_id: str) -> None:
    code, output, record = swarm_up(tmp_path, run_id, "--duration", "1", "--insecure")
    assert code == 0, output
    assert "insecure" in output and "open bus" in output
    assert not (tmp_path / "runs" / run_id / "secrets").exists()
    assert read_run(record).steps.size > 0


def test_an_insecure_run_takes_anyone(tmp_path: Path, run_id: str) -> None:
    spec = make_spec(
        load_scenario("fig7").with_duration(3.0), None, tmp_path / "runs", run_id, secure=False
    )
    results: list[RunResult] = []
    runner = threading.Thread(target=lambda: results.append(run_swarm(spec)), daemon=True)
    runner.start()
    stranger = open_session(BusConfig(connect=(spec.listen_endpoint,)))
    try:
        assert not LivelinessWatch(stranger, run_id).wait_for({"world"}, 30.0)
        runner.join(timeout=90)
    finally:
        stranger.close()
    assert results and results[0].completed
