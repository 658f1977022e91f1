"""Start a run's processes, watch them, and stop them all: the library behind ``swarm up``.

Every child runs in its own session (process group) with SWARM_PARENT_PID set, so it gets
SIGTERM if this supervisor dies, and is killed with its group when the run stops. The
supervisor's own Zenoh session is the hub the children connect to; it also follows
``world/state`` (newest sample only) to report progress.
"""

from __future__ import annotations

import contextlib
import os
import secrets
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import zenoh

from swarm import keys
from swarm.bus import BusConfig, open_session
from swarm.errors import LaunchError, MessageError
from swarm.messages import decode_world_state
from swarm.process import PARENT_PID_ENV
from swarm.scenario import Scenario

STOP_GRACE_S = 5.0


def free_tcp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


def new_run_id(scenario_name: str) -> str:
    stamp = time.strftime("%Y%m%d-%H%M%S")
    return keys.check_run_id(f"{scenario_name}-{stamp}-{secrets.token_hex(2)}")


@dataclass
class Child:
    name: str
    argv: list[str]
    log_path: Path
    process: subprocess.Popen[bytes] | None = None
    expected_exit: bool = False

    def start(self, env: dict[str, str]) -> None:
        with self.log_path.open("wb") as log:
            self.process = subprocess.Popen(
                self.argv,
                stdin=subprocess.DEVNULL,
                stdout=log,
                stderr=subprocess.STDOUT,
                start_new_session=True,
                env=env,
            )

    @property
    def pid(self) -> int:
        return self.process.pid if self.process else -1

    def poll(self) -> int | None:
        return self.process.poll() if self.process else None

    def signal_group(self, signum: int) -> None:
        if self.process is None:
            return
        with contextlib.suppress(ProcessLookupError):
            os.killpg(self.process.pid, signum)

    def log_tail(self, lines: int = 5) -> str:
        try:
            text = self.log_path.read_text(errors="replace").strip().splitlines()
        except OSError:
            return ""
        return "\n".join(text[-lines:])


@dataclass
class RunSpec:
    """What to run: the scenario (already validated), where to record, how to reach the bus."""

    scenario: Scenario
    run: str
    record_path: Path
    run_dir: Path
    listen_endpoint: str
    python: str = sys.executable
    extra_env: dict[str, str] = field(default_factory=dict)


@dataclass
class RunResult:
    run: str
    record_path: Path
    completed: bool
    wall_s: float
    sim_s: float
    failures: list[str]
    interrupted: bool = False


ProgressFn = Callable[[float], None]


class Supervisor:
    def __init__(self, spec: RunSpec) -> None:
        self.spec = spec
        spec.run_dir.mkdir(parents=True, exist_ok=True)
        spec.record_path.parent.mkdir(parents=True, exist_ok=True)
        self.scenario_file = spec.run_dir / "scenario.toml"
        self.scenario_file.write_text(spec.scenario.to_toml(), encoding="utf-8")
        bus = BusConfig(connect=(spec.listen_endpoint,)).to_args()
        common = ["--run", spec.run, "--scenario", str(self.scenario_file), *bus]
        logs = spec.run_dir / "logs"
        logs.mkdir(exist_ok=True)

        def child(name: str, module: str, *args: str) -> Child:
            return Child(
                name,
                [spec.python, "-m", module, *common, *args],
                logs / f"{name.replace(' ', '')}.log",
            )

        self.recorder = child("recorder", "recorder", "--output", str(spec.record_path))
        self.robots = [
            child(
                f"robot {i}",
                "robot_agent",
                "--id",
                str(i),
                "--await",
                "world",
                "--await",
                "recorder",
            )
            for i in range(1, spec.scenario.n + 1)
        ]
        self.world = child("world", "world", "--await", "recorder")
        self.children = [self.recorder, *self.robots, self.world]
        self._session: zenoh.Session | None = None
        self._state_sub: zenoh.Subscriber | None = None  # type: ignore[type-arg]

    def _env(self) -> dict[str, str]:
        env = dict(os.environ)
        env[PARENT_PID_ENV] = str(os.getpid())
        env.update(self.spec.extra_env)
        return env

    def start(self) -> None:
        self._session = open_session(BusConfig(listen=(self.spec.listen_endpoint,)))
        self._state_sub = self._session.declare_subscriber(
            keys.world_state(self.spec.run), zenoh.handlers.RingChannel(1)
        )
        env = self._env()
        for c in self.children:
            c.start(env)

    def sim_time_s(self) -> float | None:
        if self._state_sub is None:
            return None
        sample = self._state_sub.try_recv()
        if sample is None:
            return None
        try:
            return decode_world_state(sample.payload.to_bytes()).t_s
        except MessageError:
            return None

    def unexpected_exits(self) -> list[str]:
        out = []
        for c in self.children:
            code = c.poll()
            if code is not None and not c.expected_exit and not (c is self.world and code == 0):
                out.append(f"{c.name} (pid {c.pid}) exited with {_describe(code)}")
        return out

    def stop(self, children: list[Child] | None = None) -> None:
        """SIGTERM the given children (default: all, world and robots before the recorder so it
        records to the end), wait, then SIGKILL any group still there."""
        targets = children if children is not None else [self.world, *self.robots, self.recorder]
        for group in (
            [c for c in targets if c is not self.recorder],
            [c for c in targets if c is self.recorder],
        ):
            for c in group:
                c.expected_exit = True
                c.signal_group(signal.SIGTERM)
            deadline = time.monotonic() + STOP_GRACE_S
            for c in group:
                if c.process is None:
                    continue
                with contextlib.suppress(subprocess.TimeoutExpired):
                    c.process.wait(max(0.0, deadline - time.monotonic()))
                c.signal_group(signal.SIGKILL)
                c.process.wait()

    def close(self) -> None:
        if self._session is not None:
            self._session.close()
            self._session = None


def _describe(code: int) -> str:
    if code < 0:
        try:
            return f"signal {signal.Signals(-code).name}"
        except ValueError:
            return f"signal {-code}"
    return f"code {code}"


def run_swarm(
    spec: RunSpec, on_progress: ProgressFn | None = None, poll_s: float = 0.1
) -> RunResult:
    """Run to the end (world exits 0), to a child's unexpected death, or to Ctrl-C."""
    supervisor = Supervisor(spec)
    started = time.monotonic()
    sim_s = 0.0
    failures: list[str] = []
    interrupted = False
    completed = False
    try:
        supervisor.start()
        while True:
            t = supervisor.sim_time_s()
            if t is not None:
                sim_s = t
                if on_progress:
                    on_progress(t)
            failures = supervisor.unexpected_exits()
            if failures:
                break
            if supervisor.world.poll() == 0:
                completed = True
                sim_s = spec.scenario.duration_s
                if on_progress:
                    on_progress(sim_s)
                break
            time.sleep(poll_s)
    except KeyboardInterrupt:
        interrupted = True
    finally:
        wall_s = time.monotonic() - started
        supervisor.stop()
        supervisor.close()
    if failures:
        for c in supervisor.children:
            if any(f.startswith(c.name + " ") for f in failures):
                tail = c.log_tail()
                if tail:
                    failures.append(f"last lines of {c.log_path}:\n{tail}")
    return RunResult(
        run=spec.run,
        record_path=spec.record_path,
        completed=completed,
        wall_s=wall_s,
        sim_s=sim_s,
        failures=failures,
        interrupted=interrupted,
    )


def make_spec(
    scenario: Scenario, record: Path | None, runs_dir: Path, run: str | None = None
) -> RunSpec:
    run_id = keys.check_run_id(run) if run else new_run_id(scenario.name)
    run_dir = runs_dir / run_id
    record_path = record if record is not None else run_dir / f"{scenario.name}.mcap"
    if record_path.exists() and record_path.is_dir():
        raise LaunchError(f"--record {record_path}: is a directory")
    return RunSpec(
        scenario=scenario,
        run=run_id,
        record_path=record_path,
        run_dir=run_dir,
        listen_endpoint=f"tcp/127.0.0.1:{free_tcp_port()}",
    )
