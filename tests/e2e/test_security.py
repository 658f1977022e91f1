"""A secured bus (``swarm deploy usrpwd``): a Zenoh router with user-password sign-in and
access control, on loopback. Strangers are refused, and a robot signed in as robot 1 cannot
move robot 2."""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from swarm.bus.session import (
    HEARTBEAT_S,
    REPORT_CACHE,
    BusConfig,
    BusError,
    open_session,
    publisher,
    recoverable_publisher,
    recovering_subscriber,
)
from swarm.launch.deploy import write_usrpwd_profile
from swarm.launch.spec import free_tcp_port
from swarm.logs.runlog import read_run
from swarm.protocol import keys
from swarm.protocol.messages import Command
from tests.e2e.helpers import swarm_up

INTRUDER_WHEELS = (40.0, -40.0)


@pytest.fixture
def profile(tmp_path: Path, run_id: str) -> tuple[Path, Path, str]:
    """The profile's credentials and router config, and the endpoint its router listens on."""
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    credentials, router_config = write_usrpwd_profile(tmp_path / "secure", 8, [endpoint], run_id)
    return credentials, router_config, endpoint


@pytest.fixture
def router(profile: tuple[Path, Path, str], run_id: str, tmp_path: Path) -> Iterator[str]:
    _, router_config, endpoint = profile
    with (tmp_path / "router.log").open("wb") as log:
        process = subprocess.Popen(
            [sys.executable, "-m", "swarm.bus.router", "--run", run_id,
             "--zenoh-config", str(router_config)],
            stdout=log, stderr=subprocess.STDOUT, start_new_session=True,
        )  # fmt: skip
    try:
        # the router is up once a signed-in client gets through
        credentials = profile[0]
        deadline = time.monotonic() + 20
        while True:
            try:
                open_session(_client(endpoint, credentials, "viewer")).close()
                break
            except BusError:
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.2)
        yield endpoint
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(process.pid, signal.SIGKILL)
        process.wait()


def _client(endpoint: str, credentials: Path | None, identity: str) -> BusConfig:
    return BusConfig(
        mode="client",
        connect=(endpoint,),
        credentials_file=str(credentials) if credentials else None,
        identity=identity,
        must_connect=True,
    )


def test_no_or_wrong_credentials_are_refused(
    router: str, profile: tuple[Path, Path, str], tmp_path: Path
) -> None:
    signed_in = open_session(_client(router, profile[0], "robot1"))
    assert signed_in.info.routers_zid(), "the right password gets through"
    signed_in.close()

    with pytest.raises(BusError):
        open_session(_client(router, None, "robot1"))
    wrong = tmp_path / "wrong"
    wrong.write_text("robot1:not-the-password\n")
    with pytest.raises(BusError, match="refused or unreachable"):
        open_session(_client(router, wrong, "robot1"))
    router_log = (tmp_path / "router.log").read_text()  # where an operator looks
    assert "Invalid password" in router_log, router_log[-2000:]


def test_a_peer_with_bad_credentials_exits_with_a_clear_error(
    router: str, run_id: str, tmp_path: Path
) -> None:
    wrong = tmp_path / "wrong"
    wrong.write_text("robot1:not-the-password\n")
    done = subprocess.run(
        [sys.executable, "-m", "robot_agent", "--run", run_id, "--id", "1", "--mode", "peer",
         "--connect", router, "--credentials", str(wrong)],
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert done.returncode == 2
    assert "cannot join the bus at" in done.stderr and "as 'robot1'" in done.stderr, done.stderr


def test_robot_1_cannot_move_robot_2(
    router: str, profile: tuple[Path, Path, str], run_id: str, tmp_path: Path
) -> None:
    credentials = profile[0]
    intruder = open_session(_client(router, credentials, "robot1"))
    stop = threading.Event()
    sent = {"robot/2/cmd": 0, "robot/1/cmd": 0}

    def attack() -> None:
        forged = publisher(intruder, keys.robot_cmd(run_id, 2))
        own = publisher(intruder, keys.robot_cmd(run_id, 1))
        seq = 10**9
        while not stop.is_set():
            seq += 1
            forged.put(Command(seq, 0, 0.0, *INTRUDER_WHEELS).encode())
            own.put(b"robot 1 may say this")  # allowed: proves the session is through
            sent["robot/2/cmd"] += 1
            sent["robot/1/cmd"] += 1
            time.sleep(0.005)

    thread = threading.Thread(target=attack)
    thread.start()
    try:
        code, output, record = swarm_up(
            tmp_path, run_id, "--duration", "3", "--world", "--recorder", "--robots", "all",
            "--connect", router, "--credentials", str(credentials),
        )  # fmt: skip
    finally:
        stop.set()
        thread.join()
        intruder.close()
    assert code == 0, output
    assert sent["robot/2/cmd"] > 100

    log = read_run([record])
    wheels_2 = log.wheels[1]
    assert not np.any(np.all(np.isclose(wheels_2, INTRUDER_WHEELS), axis=1)), "robot 2 obeyed"
    steps = len(log.t_s) - 1
    counts = log.message_counts()
    assert counts["robot/2/cmd"] <= steps, counts  # only robot 2's own commands were recorded
    # the intruder's own-key messages got through: heard by the world, recorded (inside
    # world/step) and counted as malformed
    assert counts["robot/1/cmd"] > steps
    assert log.malformed > 0


def test_mutual_tls_admits_only_certificates_of_the_ca_and_keeps_acl(
    run_id: str, tmp_path: Path
) -> None:
    from swarm.launch.deploy import write_mtls_profile

    endpoint = f"tls/127.0.0.1:{free_tcp_port()}"
    profile = tmp_path / "mtls"
    write_mtls_profile(profile, 8, [endpoint], ["127.0.0.1"], run_id)
    with (tmp_path / "router.log").open("wb") as log:
        process = subprocess.Popen(
            [sys.executable, "-m", "swarm.bus.router", "--run", run_id,
             "--zenoh-config", str(profile / "router.json5")],
            stdout=log, stderr=subprocess.STDOUT, start_new_session=True,
        )  # fmt: skip
    try:

        def tls_client(identity: str, tls_dir: Path | None) -> BusConfig:
            return BusConfig(
                mode="client",
                connect=(endpoint,),
                tls_dir=str(tls_dir) if tls_dir else None,
                identity=identity,
                must_connect=True,
            )

        deadline = time.monotonic() + 20
        while True:
            try:
                viewer = open_session(tls_client("viewer", profile / "tls"))
                break
            except BusError:
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.2)
        robot1 = open_session(tls_client("robot1", profile / "tls"))
        heard: list[str] = []
        viewer.declare_subscriber(f"swarm/{run_id}/**", lambda s: heard.append(str(s.key_expr)))
        time.sleep(0.5)
        robot1.put(keys.robot_cmd(run_id, 1), b"own")
        robot1.put(keys.robot_cmd(run_id, 2), b"forged")
        time.sleep(0.5)
        assert heard == [keys.robot_cmd(run_id, 1)]
        robot1.close()
        viewer.close()

        # Both strangers trust the router (they have its CA): the router is the one refusing.
        ca = json.dumps(str(profile / "tls" / "ca.pem"))
        no_certificate = replace(
            tls_client("robot1", None),
            extra_json5={"transport/link/tls/root_ca_certificate": ca},
        )
        with pytest.raises(BusError):
            open_session(no_certificate)
        rogue = tmp_path / "rogue"
        write_mtls_profile(rogue, 8, [endpoint], ["127.0.0.1"], run_id)  # another CA's certificates
        shutil.copy(profile / "tls" / "ca.pem", rogue / "tls" / "ca.pem")
        with pytest.raises(BusError, match="refused or unreachable"):
            open_session(tls_client("robot1", rogue / "tls"))
        # where an operator looks: the router's log names each refused link
        router_log = (tmp_path / "router.log").read_text()
        assert "invalid peer certificate" in router_log, router_log[-2000:]
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(process.pid, signal.SIGKILL)
        process.wait()


def test_a_profile_on_one_host_is_checked_by_a_local_router(run_id: str, tmp_path: Path) -> None:
    """``swarm up --credentials FILE`` on one host: a router of the run's own checks every
    password, and robot 1's cannot move robot 2."""
    from swarm.launch.run import RunResult, run_swarm
    from swarm.launch.spec import OwnSecrets, make_spec
    from swarm.protocol.scenario import load_scenario
    from tests.e2e.helpers import join_when_up

    credentials, _ = write_usrpwd_profile(tmp_path / "secure", 8, ["tcp/0.0.0.0:7447"], run_id)
    spec = make_spec(
        # long enough that the intruder is still sending when a loaded machine's start is slow
        load_scenario("fig7").with_duration(8.0), tmp_path / "run.mcap", tmp_path / "runs",
        run_id, own_secrets=OwnSecrets(credentials_file=str(credentials)),
    )  # fmt: skip
    assert spec.distributed and spec.here.router and spec.secrets is None
    results: list[RunResult] = []
    runner = threading.Thread(target=lambda: results.append(run_swarm(spec)), daemon=True)
    runner.start()
    intruder = join_when_up(spec.tool_bus("robot1"))
    try:
        with pytest.raises(BusError):
            open_session(replace(spec.tool_bus("robot1"), credentials_file=None, must_connect=True))
        seq = 10**9
        while runner.is_alive():
            seq += 1
            intruder.put(keys.robot_cmd(run_id, 2), Command(seq, 0, 0.0, *INTRUDER_WHEELS).encode())
            time.sleep(0.005)
        runner.join()
    finally:
        intruder.close()
    assert results and results[0].completed, results
    assert seq > 10**9 + 100
    wheels_2 = read_run(tmp_path / "run.mcap").wheels[1]
    assert not np.any(np.all(np.isclose(wheels_2, INTRUDER_WHEELS), axis=1)), "robot 2 obeyed"


@pytest.mark.parametrize(
    ("who", "key"), [("world", "world/step"), ("world", "world/event"), ("supervisor", "faults")]
)
def test_what_the_recorder_missed_it_asks_again_for_through_the_access_control(
    router: str, profile: tuple[Path, Path, str], run_id: str, who: str, key: str
) -> None:
    """Samples put while no recorder listened (a router restarting, a link cut) reach the
    recorder once it is back, from the publisher's cache; a robot cannot serve such a cache."""
    credentials = profile[0]
    full = f"{keys.run_prefix(run_id)}/{key}"
    sender = open_session(_client(router, credentials, who))
    forger = open_session(_client(router, credentials, "robot1"))
    recorder = open_session(_client(router, credentials, "recorder"))
    try:
        cache = recoverable_publisher(sender, full, cache_samples=REPORT_CACHE)
        forged = recoverable_publisher(forger, full, cache_samples=REPORT_CACHE)
        for i in range(20):
            cache.put(f"{i}".encode())
            forged.put(b"forged")
        heard: list[bytes] = []
        subscriber = recovering_subscriber(
            recorder, full, lambda s: heard.append(s.payload.to_bytes())
        )
        deadline = time.monotonic() + 10
        while len(heard) < 20 and time.monotonic() < deadline:
            time.sleep(0.05)
        time.sleep(3 * HEARTBEAT_S)  # time enough for the forger's, if it got through
        assert heard == [f"{i}".encode() for i in range(20)]
        subscriber.undeclare()
    finally:
        for session in (sender, forger, recorder):
            session.close()
