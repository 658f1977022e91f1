"""``swarm play``: a recording back onto the bus, and one robot process replayed against it.

:func:`play_recording` stands in for the recorded run: it serves the run's scenario, holds the
liveliness tokens of its world and robots, and republishes every recorded message on its key
(each step's ``world/step`` frame rebuilt, which is what live views listen to) at the recorded
pace, faster, or a step at a time. :func:`replay_robot` starts ``python -m robot_agent`` for
one robot, feeds it that robot's recorded observations one at a time, and diffs its commands
against the recorded ones.
"""

from __future__ import annotations

import contextlib
import os
import queue
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import zenoh

from swarm.bus.process import PARENT_PID_ENV
from swarm.bus.session import BusConfig, LivelinessWatch, open_session, publisher
from swarm.bus.topics import CLOSE_LINGER_S, wait_for_subscriber
from swarm.errors import LaunchError, MessageError
from swarm.launch.spec import free_tcp_port
from swarm.logs.play import (
    CommandDiff,
    Recorded,
    batches,
    diff_commands,
    recorded_messages,
    recording_about,
    robot_track,
    with_run,
)
from swarm.protocol import keys
from swarm.protocol.messages import Command, decode_command, decode_observation
from swarm.protocol.scenario import scenario_from_toml

ROBOT_START_TIMEOUT_S = 30.0


@dataclass
class PlayResult:
    run: str
    steps: int = 0
    published: dict[str, int] = field(default_factory=dict)
    stopped: bool = False
    """Ended before the end of the recording (stepwise input ended)."""


class _Sender:
    """Publishers of the played run, one per key, declared on first use."""

    def __init__(self, session: zenoh.Session, recorded_run: str, run: str) -> None:
        self.session = session
        self.recorded_run = recorded_run
        self.run = run
        self._publishers: dict[str, zenoh.Publisher] = {}
        self.published: dict[str, int] = {}

    def publisher(self, key: str) -> zenoh.Publisher:
        sender = self._publishers.get(key)
        if sender is None:
            sender = self._publishers[key] = publisher(self.session, key)
        return sender

    def send(self, message: Recorded) -> None:
        key = with_run(message.key, self.recorded_run, self.run)
        self.publisher(key).put(message.payload)
        self.published[key] = self.published.get(key, 0) + 1

    def undeclare(self) -> None:
        for sender in self._publishers.values():
            sender.undeclare()


def play_recording(
    path: Path,
    bus: BusConfig,
    *,
    run: str | None = None,
    rate: float = 1.0,
    next_step: Callable[[int], bool] | None = None,
    wait_s: float = 2.0,
    on_started: Callable[[str], None] | None = None,
) -> PlayResult:
    """Republish ``path`` onto ``bus`` as run ``run`` (default: the recorded run's id).

    ``rate``: 1 the recorded pace, 2 twice as fast, 0 as fast as the bus takes it.
    ``next_step(step)``, when given, is asked before each step is sent; False stops.
    Waits up to ``wait_s`` for a subscriber of ``world/step`` (a view, ``swarm topic echo``)
    before sending."""
    about = recording_about(path)
    played = keys.check_run_id(run) if run else about.run
    session = open_session(bus)
    toml = about.scenario_toml.encode()
    queryable = session.declare_queryable(
        keys.scenario(played), lambda query: query.reply(query.key_expr, toml)
    )
    # the recorded run's world and robots, as a live view counts them
    n = scenario_from_toml(about.scenario_toml, f"{path} metadata").n
    roles = ["world", *(keys.alive_robot(i) for i in range(1, n + 1))]
    tokens = [session.liveliness().declare_token(keys.alive(played, role)) for role in roles]
    sender = _Sender(session, about.run, played)
    result = PlayResult(played)
    try:
        if on_started is not None:
            on_started(played)
        # what views and ``swarm topic echo world/state`` listen to
        wait_for_subscriber(sender.publisher(keys.world_step(played)), wait_s)
        result.stopped = _send_all(path, sender, rate, next_step, result)
        time.sleep(CLOSE_LINGER_S)
    finally:
        result.published = dict(sender.published)
        sender.undeclare()
        for token in tokens:
            token.undeclare()
        queryable.undeclare()
        session.close()
    return result


def _send_all(
    path: Path,
    sender: _Sender,
    rate: float,
    next_step: Callable[[int], bool] | None,
    result: PlayResult,
) -> bool:
    """Send every batch at its time; True if ``next_step`` stopped it early."""
    started = time.monotonic()
    first_ns: int | None = None
    for batch in batches(recorded_messages(path)):
        first_ns = batch.log_ns if first_ns is None else first_ns
        if batch.frame is not None and next_step is not None and not next_step(result.steps):
            return True
        if rate > 0:
            due = started + (batch.log_ns - first_ns) / 1e9 / rate
            time.sleep(max(0.0, due - time.monotonic()))
        for message in batch.messages:
            sender.send(message)
        if batch.frame is not None:
            sender.send(batch.frame)
            result.steps += 1
    return False


# -- one robot replayed ----------------------------------------------------------------------


@dataclass(frozen=True)
class RobotReplay:
    run: str
    robot: int
    observations: int
    diff: CommandDiff


def replay_robot(
    path: Path,
    robot_id: int,
    *,
    run: str | None = None,
    scenario_file: Path | None = None,
    reply_timeout_s: float = 5.0,
    python: str = sys.executable,
) -> RobotReplay:
    """Start robot ``robot_id`` (``python -m robot_agent``) with the recorded scenario (or
    ``scenario_file``), feed it its recorded observations one at a time, waiting for each
    answer, and diff its commands against the recorded ones."""
    about = recording_about(path)
    played = keys.check_run_id(run) if run else about.run
    track = robot_track(recorded_messages(path, robots=(robot_id,)), robot_id)
    if not track.observations:
        raise LaunchError(f"{path}: no recorded observation of robot {robot_id}")
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    with tempfile.TemporaryDirectory(prefix="swarm-play-") as folder:
        if scenario_file is None:
            scenario_file = Path(folder) / "scenario.toml"
            scenario_file.write_text(about.scenario_toml, encoding="utf-8")
        session = open_session(BusConfig(listen=(endpoint,)))
        log_path = Path(folder) / "robot.log"
        robot: subprocess.Popen[bytes] | None = None
        try:
            replies: queue.Queue[bytes] = queue.Queue()
            subscriber = session.declare_subscriber(
                keys.robot_cmd(played, robot_id), lambda s: replies.put(s.payload.to_bytes())
            )
            watch = LivelinessWatch(session, played)
            robot = _start_robot(python, played, robot_id, scenario_file, endpoint, log_path)
            _await_robot(watch, robot, robot_id, log_path)
            obs_publisher = publisher(session, keys.robot_obs(played, robot_id))
            wait_for_subscriber(obs_publisher, ROBOT_START_TIMEOUT_S)
            replayed = _feed(track.observations, obs_publisher, replies, reply_timeout_s, robot)
            subscriber.undeclare()
        finally:
            if robot is not None:
                _stop(robot)
            session.close()
    return RobotReplay(
        played, robot_id, len(track.observations), diff_commands(track.commands, replayed)
    )


def _start_robot(
    python: str, run: str, robot_id: int, scenario: Path, endpoint: str, log_path: Path
) -> subprocess.Popen[bytes]:
    env = dict(os.environ)
    env[PARENT_PID_ENV] = str(os.getpid())
    with log_path.open("wb") as log:
        return subprocess.Popen(
            [
                *(python, "-m", "robot_agent", "--run", run, "--id", str(robot_id)),
                *("--scenario", str(scenario), "--connect", endpoint),
            ],
            stdout=subprocess.DEVNULL,
            stderr=log,
            env=env,
            start_new_session=True,
        )


def _await_robot(
    watch: LivelinessWatch, robot: subprocess.Popen[bytes], robot_id: int, log_path: Path
) -> None:
    role = keys.alive_robot(robot_id)
    deadline = time.monotonic() + ROBOT_START_TIMEOUT_S
    while watch.wait_for({role}, 0.2):
        if robot.poll() is not None or time.monotonic() > deadline:
            tail = log_path.read_text(encoding="utf-8", errors="replace").strip().splitlines()
            last = tail[-1] if tail else "no output"
            raise LaunchError(f"robot {robot_id} did not come up: {last}")


MAX_SILENT_REPLIES = 3
"""Observations in a row the robot may leave unanswered before the replay gives up on it."""


def _feed(
    observations: list[bytes],
    obs_publisher: zenoh.Publisher,
    replies: queue.Queue[bytes],
    timeout_s: float,
    robot: subprocess.Popen[bytes],
) -> dict[int, Command]:
    """Each observation in turn; a fresh one (a later step) waits for the robot's answer."""
    replayed: dict[int, Command] = {}
    last_step = -1
    silent = 0
    for payload in observations:
        obs_publisher.put(payload)
        try:
            step = decode_observation(payload).step
        except MessageError:
            continue  # the robot counts it and answers nothing
        if step <= last_step:
            continue
        last_step = step
        if _await_reply(step, replies, timeout_s, replayed):
            silent = 0
            continue
        silent += 1
        if robot.poll() is not None:
            raise LaunchError(f"the robot exited ({robot.returncode}) at step {step}")
        if silent >= MAX_SILENT_REPLIES:
            raise LaunchError(f"the robot answered none of {silent} observations up to step {step}")
    return replayed


def _await_reply(
    step: int, replies: queue.Queue[bytes], timeout_s: float, replayed: dict[int, Command]
) -> bool:
    """Collect replies until the one for ``step`` (True) or ``timeout_s`` passes (False)."""
    deadline = time.monotonic() + timeout_s
    while step not in replayed:
        try:
            reply = replies.get(timeout=max(0.0, deadline - time.monotonic()))
        except queue.Empty:
            return False
        with contextlib.suppress(MessageError):
            command = decode_command(reply)
            replayed.setdefault(command.step, command)
    return True


def _stop(robot: subprocess.Popen[bytes]) -> None:
    with contextlib.suppress(ProcessLookupError):
        os.killpg(robot.pid, signal.SIGTERM)
    try:
        robot.wait(5.0)
    except subprocess.TimeoutExpired:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(robot.pid, signal.SIGKILL)
        robot.wait()
