"""Start a run's processes, watch them, carry out the fault plan's process events, and stop
them all: the library behind ``swarm up``.

Every child runs in its own session (process group) with SWARM_PARENT_PID set, so it gets
SIGTERM if this supervisor dies, and is killed with its group when the run stops. The
supervisor's own Zenoh session is the hub the children connect to; it follows
``world/clock`` (newest sample only) for progress, and publishes the process faults it injects
on ``faults``.

The fault plan's process events: in lockstep, a robot's kill or restart (and the recorder's
kill) is carried out when the world asks for it (its ``awaiting_fault`` event, at the event's
step; the world holds until the report on ``faults`` and the tokens show it done), so they
replay bit for bit. The rest (real time, the world's own events, a recorder's restart) are
carried out on the wall clock once ``world/clock`` shows their simulated time (or, a recorder
restart in lockstep, once the world is seen waiting for its recorder).
"""

from __future__ import annotations

import contextlib
import os
import secrets
import select
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field, replace
from pathlib import Path
from types import FrameType

import zenoh

from swarm.bus.args import RECORDER, ROBOT, ROUTER, WORLD, ProcessArgs
from swarm.bus.process import PARENT_PID_ENV
from swarm.bus.router import ZENOH_RUNTIME_ENV
from swarm.bus.session import (
    BusConfig,
    LivelinessWatch,
    open_session,
    publisher,
    query_scenario_toml,
)
from swarm.errors import LaunchError, MessageError, SwarmError
from swarm.launch.capacity import check_memory, mem_available_mb
from swarm.launch.deploy import RunSecrets, write_acl, write_run_secrets
from swarm.launch.linkwatch import (
    LOST_LIMIT_FRACTION,
    WORLD_GONE_S,
    AbsentRobots,
    LinkWatch,
    Sight,
)
from swarm.launch.rundir import remove_run_bus, write_run_bus
from swarm.protocol import keys
from swarm.protocol.faults import FaultPlanError, ProcessEvent
from swarm.protocol.messages import (
    Count,
    EventKind,
    FaultItem,
    FaultReport,
    WorldEvent,
    decode_world_clock,
    decode_world_event,
    wall_ns,
)
from swarm.protocol.scenario import Scenario, scenario_from_toml

STOP_GRACE_S = 5.0
RESTART_POLICIES = ("never", "on-failure")
TOPOLOGIES = ("auto", "mesh", "router")
ROUTER_FROM_N = 48
"""From this many robots on one host, processes are clients of a router rather than a peer
mesh: a robot in a mesh holds a link to every other process, and its resident memory grows
from 44 MB (n = 8) to 53 MB (32) and 64 MB (64, over the 60 MB budget); as a client it holds
one link and stays at 42 MB, for 0-17 % fewer steps per second at n = 64 and 15 % fewer at
n = 8 (two hops instead of one; ``swarm bench``, 2 cores)."""


def free_tcp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


def port_is_free(port: int, host: str = "127.0.0.1") -> bool:
    """Whether a server could listen on ``port`` now. SO_REUSEADDR as every server sets it:
    without it a connection closed a moment ago (TIME_WAIT) reads as "in use" for a minute."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            sock.bind((host, port))
        except OSError:
            return False
    return True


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
    starts: int = 0

    def start(self, env: dict[str, str]) -> None:
        self.starts += 1
        self.expected_exit = False
        with _stop_signals_held(), self.log_path.open("ab") as log:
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

    def running(self) -> bool:
        return self.process is not None and self.process.poll() is None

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


@contextlib.contextmanager
def _stop_signals_held() -> Iterator[None]:
    """Ctrl-C or SIGTERM while a child is being spawned waits until it is: a Popen cut short
    by KeyboardInterrupt leaves a process that no one knows of, and so no one stops."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    caught: list[int] = []
    held = (signal.SIGINT, signal.SIGTERM)
    previous = {signum: signal.signal(signum, lambda n, _: caught.append(n)) for signum in held}
    try:
        yield
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)
    if caught:
        signal.raise_signal(caught[0])  # now to the handler it was meant for


def child_env(extra: dict[str, str] | None = None) -> dict[str, str]:
    """The environment of a child that must not outlive this process (see bind_to_parent)."""
    env = dict(os.environ)
    env[PARENT_PID_ENV] = str(os.getpid())
    env.update(extra or {})
    return env


def stop_children(children: list[Child], grace_s: float = STOP_GRACE_S) -> list[Child]:
    """SIGTERM each child's group, give them ``grace_s`` together, then SIGKILL the groups
    still there; returns the children that were still running at the deadline."""
    for c in children:
        c.expected_exit = True
        c.signal_group(signal.SIGTERM)
    deadline = time.monotonic() + grace_s
    killed = []
    for c in children:
        if c.process is None:
            continue
        if not wait_exit(c.process, max(0.0, deadline - time.monotonic())):
            killed.append(c)
        c.signal_group(signal.SIGKILL)
        c.process.wait()
    return killed


def wait_exit(process: subprocess.Popen[bytes], timeout_s: float) -> bool:
    """Whether ``process`` exits within ``timeout_s`` (then it is reaped). Woken by its exit
    through a pidfd where there is one: Popen.wait with a timeout sleeps and looks again,
    up to 50 ms late for each child (a stop of 64 robots waits for the sum of those)."""
    try:
        pidfd = os.pidfd_open(process.pid)
    except (AttributeError, OSError):  # no pidfd here, or already reaped
        pidfd = None
    try:
        if pidfd is not None and process.returncode is None:
            select.select([pidfd], [], [], timeout_s)
        process.wait(0.0 if pidfd is not None else timeout_s)
    except subprocess.TimeoutExpired:
        return False
    finally:
        if pidfd is not None:
            os.close(pidfd)
    return True


@dataclass(frozen=True)
class Parts:
    """Which of a run's processes this host runs (all of them, unless split over hosts)."""

    robots: tuple[int, ...]
    world: bool = True
    recorder: bool = True
    router: bool = False

    @classmethod
    def everything(cls, n: int) -> Parts:
        return cls(robots=tuple(range(1, n + 1)))

    def roles(self) -> list[str]:
        out = ["router"] if self.router else []
        out += ["world"] if self.world else []
        out += ["recorder"] if self.recorder else []
        return out + [keys.alive_robot(i) for i in self.robots]

    def describe(self) -> str:
        named: list[str] = [r for r in ("router", "world", "recorder") if r in self.roles()]
        if self.robots:
            named.append(f"robots {format_robot_range(self.robots)}")
        return ", ".join(named) or "nothing"


def parse_robot_range(text: str, n: int) -> tuple[int, ...]:
    """``"5-8"``, ``"1,3,5-6"`` or ``"all"`` -> robot ids, each within 1..n."""
    if text.strip() == "all":
        return tuple(range(1, n + 1))
    ids: set[int] = set()
    for item in text.split(","):
        low, sep, high = item.strip().partition("-")
        try:
            first, last = int(low), int(high) if sep else int(low)
        except ValueError:
            raise LaunchError(f"--robots {text!r}: expected ids and ranges like 1-4,7") from None
        if first > last or first < 1 or last > n:
            raise LaunchError(f"--robots {text!r}: {item.strip()} is not within 1..{n}")
        ids.update(range(first, last + 1))
    return tuple(sorted(ids))


def format_robot_range(ids: tuple[int, ...]) -> str:
    spans: list[str] = []
    for i in ids:
        if spans and spans[-1].split("-")[-1] == str(i - 1):
            spans[-1] = f"{spans[-1].split('-')[0]}-{i}"
        else:
            spans.append(str(i))
    return ",".join(spans)


@dataclass
class RunSpec:
    """What to run: the scenario (already validated, fault plan included), where to record,
    how to reach the bus, and how to treat crashed children.

    On one host (``connect`` empty, no router here) the supervisor's session is the hub its
    children join as peers on ``listen_endpoint``. Split over hosts, every process of this host
    is a client of the routers at ``connect`` (or of the router this host starts)."""

    scenario: Scenario
    run: str
    record_path: Path
    run_dir: Path
    listen_endpoint: str
    realtime: bool = False
    restart: str = "never"
    record: bool = True
    """Whether the run has a recorder (on whichever host): the world waits for it."""
    python: str = sys.executable
    extra_env: dict[str, str] = field(default_factory=dict)
    placement: Placement | None = None
    """This host's share of a run split over hosts; None runs everything here."""
    secrets: RunSecrets | None = None
    """One host: the run's own certificates and access control (None: an open bus)."""
    partition_timeout_s: float | None = None
    """Split over hosts: how long (wall seconds) a host cut off from the world keeps its
    processes waiting for the link to heal; None: the scenario's duration."""

    @property
    def here(self) -> Parts:
        if self.placement is not None:
            return self.placement.parts
        return replace(Parts.everything(self.scenario.n), recorder=self.record)

    @property
    def distributed(self) -> bool:
        return self.placement is not None

    @property
    def host(self) -> str | None:
        return self.placement.host if self.placement else None

    def bus(self) -> BusConfig:
        """How this host's processes join the bus."""
        if self.placement is None:
            return replace(self._secured(BusConfig()), connect=(self.listen_endpoint,))
        return self.placement.bus()

    def hub_bus(self) -> BusConfig:
        """How this host's supervisor joins: on one host its session is the hub."""
        if self.distributed:
            return self.bus().as_identity("supervisor")
        return self._secured(BusConfig(listen=(self.listen_endpoint,))).as_identity("supervisor")

    def _secured(self, config: BusConfig) -> BusConfig:
        if self.secrets is None:
            return config
        return replace(
            config, tls_dir=str(self.secrets.tls_dir), acl_file=str(self.secrets.acl_file)
        )

    def tool_bus(self, identity: str = "viewer") -> BusConfig:
        """How a tool or a test joins this host's run from outside, as ``identity`` (on the
        default secured bus it signs in with the run's certificate for that identity)."""
        return self.bus().as_identity(identity)


@dataclass(frozen=True)
class Placement:
    """This host's share of a multi-host run: its parts, and how they reach the routers."""

    parts: Parts
    connect: tuple[str, ...] = ()
    router_listen: tuple[str, ...] = ()
    router_config: str | None = None
    credentials_file: str | None = None
    tls_dir: str | None = None
    host: str | None = None
    """This host's name (inventory): marks its supervisor's fault reports."""
    lowlatency: bool = False
    """Zenoh's low-latency transport on every session of this host (BusConfig.lowlatency)."""
    router_acl: str | None = None
    """The access control the router started here enforces (a one-host run's own; a
    multi-host router has it in its --router-config)."""

    def bus(self) -> BusConfig:
        """How this host's processes join: clients of the router, which does the checking."""
        return BusConfig(
            mode="client",
            connect=self.connect or tuple(_dialable(e) for e in self.router_listen),
            credentials_file=self.credentials_file,
            tls_dir=self.tls_dir,
            lowlatency=self.lowlatency,
        )

    def router_arg_values(self) -> dict[str, object]:
        """The flags (``swarm.bus.args.ROUTER``) of this host's router: a router of its own
        checks this host's secrets with the access control it is given."""
        own = self.router_acl is not None
        return {
            "listen": self.router_listen,
            "zenoh_config": self.router_config,
            "acl": self.router_acl,
            "tls": self.tls_dir if own else None,
            "credentials": self.credentials_file if own else None,
            "lowlatency": self.lowlatency,
        }

    def check(self) -> None:
        if not self.connect and not self.parts.router:
            raise LaunchError(
                "a run split over hosts needs --connect ROUTER_ENDPOINT (or --router here)"
            )
        if self.parts.router and not self.router_listen:
            raise LaunchError("--router needs --listen ENDPOINT (where the other hosts dial)")


def _dialable(endpoint: str) -> str:
    """A listen endpoint on every address (0.0.0.0) is reached here through loopback."""
    return endpoint.replace("/0.0.0.0:", "/127.0.0.1:").replace("/[::]:", "/[::1]:")


@dataclass
class RunResult:
    run: str
    record_paths: list[Path]
    completed: bool
    wall_s: float
    sim_s: float
    failures: list[str]
    restarts: list[str] = field(default_factory=list)
    interrupted: bool = False
    stepping_s: float | None = None
    """Wall time the world spent stepping (from its ``finished`` event), start-up excluded."""
    notices: list[str] = field(default_factory=list)
    """What this host saw of its link to the run: cuts, heals (see linkwatch.LinkWatch)."""
    robots_lost: list[str] = field(default_factory=list)
    """The world's host: a line per robot the world lost, and for how long."""
    robots_lost_too_long: bool = False
    """Some robot was away longer than LOST_LIMIT_FRACTION of the run."""

    @property
    def record_path(self) -> Path:
        return self.record_paths[0]


ProgressFn = Callable[[float], None]
NoticeFn = Callable[[str], None]


def check_events(scenario: Scenario) -> None:
    """Process events the supervisor cannot carry out are refused before anything starts."""
    for k, event in enumerate(scenario.faults.events):
        if event.target == "world" and event.action == "restart":
            raise FaultPlanError(
                f"faults.events[{k}]: restarting the world is not supported: its state lives "
                "only in its process"
            )


class Supervisor:
    def __init__(self, spec: RunSpec) -> None:
        self.spec = spec
        here = spec.here
        spec.run_dir.mkdir(parents=True, exist_ok=True)
        if here.recorder:
            spec.record_path.parent.mkdir(parents=True, exist_ok=True)
        self.scenario_file = spec.run_dir / "scenario.toml"
        self.scenario_file.write_text(spec.scenario.to_toml(), encoding="utf-8")
        bus = spec.bus().arg_values()
        common = {"run": spec.run, "scenario": str(self.scenario_file), **bus}
        logs = spec.run_dir / "logs"
        logs.mkdir(exist_ok=True)

        def child(name: str, process: ProcessArgs, **values: object) -> Child:
            argv = process.command(spec.python, **values)
            return Child(name, argv, logs / f"{name.replace(' ', '')}.log")

        self.record_parts = [spec.record_path] if here.recorder else []
        self.cut_on_purpose: set[Path] = set()
        """Record parts the fault plan cut short by killing their recorder."""
        self.router: Child | None = None
        if spec.placement is not None and here.router:
            self.router = child(
                "router", ROUTER, run=spec.run, **spec.placement.router_arg_values()
            )
        self.recorder: Child | None = None
        if here.recorder:
            self.recorder = child("recorder", RECORDER, **common, output=str(spec.record_path))
        awaited = ["recorder"] if spec.record else []
        watchdog_s = spec.scenario.observation_timeout_s if spec.realtime else None
        self.robots = {
            i: child(
                f"robot {i}",
                ROBOT,
                **common,
                id=i,
                incarnation=0,
                await_roles=["world", *awaited],
                watchdog_s=watchdog_s,
            )
            for i in here.robots
        }
        self.world: Child | None = None
        if here.world:
            self.world = child(
                "world", WORLD, **common, await_roles=awaited, realtime=spec.realtime
            )
        # Started in this order: the world has the longest start (numpy) and every robot
        # waits for it, so it goes first, and the robots last.
        self.children = [
            c for c in [self.router, self.world, self.recorder, *self.robots.values()] if c
        ]
        self.fault_source = f"supervisor@{spec.host}" if spec.host else "supervisor"
        self._scenario_checked = False
        self._world_seen_at: float | None = None
        self.world_finished: bool | None = None
        """Set from the world's ``finished`` event: True if it ran every step."""
        self.restarts: list[str] = []
        self._session: zenoh.Session | None = None
        self._clock_sub: zenoh.Subscriber | None = None  # type: ignore[type-arg]
        self._fault_pub: zenoh.Publisher | None = None
        self._watch: LivelinessWatch | None = None
        self._reports: list[FaultReport] = []
        self._unrecorded_from = 0  # index into _reports of the first the recorder may lack
        self.sim_t_s = 0.0
        self.sim_step = 0
        self.stepping_s: float | None = None
        self._event_sub: zenoh.Subscriber | None = None  # type: ignore[type-arg]
        self._sim_moved_at = time.monotonic()
        self.asked_events: dict[int, int] = {}
        """Lockstep: the plan's process events the world holds for, by index in [[events]],
        with the step it holds at (from its ``awaiting_fault`` events)."""
        self.link = LinkWatch(
            spec.partition_timeout_s
            if spec.partition_timeout_s is not None
            else spec.scenario.duration_s
        )
        self.absent = AbsentRobots()

    @property
    def session(self) -> zenoh.Session | None:
        return self._session

    @property
    def watch(self) -> LivelinessWatch | None:
        return self._watch

    def _env(self) -> dict[str, str]:
        return child_env(self.spec.extra_env)

    def child_named(self, target: str) -> Child | None:
        """The child a fault plan's target names, or None if it runs on another host."""
        if target == "world":
            return self.world
        if target == "recorder":
            return self.recorder
        return self.robots.get(int(target.split("/")[1]))

    def start(self) -> None:
        env = self._env()
        if self.router is not None:
            self.router.start(env)
        self._session = open_session(self.spec.hub_bus())
        self._clock_sub = self._session.declare_subscriber(
            keys.world_clock(self.spec.run), zenoh.handlers.RingChannel(1)
        )
        self._fault_pub = publisher(self._session, keys.faults(self.spec.run), express=False)
        self._watch = LivelinessWatch(self._session, self.spec.run)
        self._event_sub = self._session.declare_subscriber(
            keys.world_event(self.spec.run), self._on_world_event
        )
        write_run_bus(self.spec.run_dir, self.spec.run, self.spec.bus().connect)
        for c in self.children:
            if c is not self.router:
                c.start(env)

    def _on_world_event(self, sample: zenoh.Sample) -> None:
        try:
            event = decode_world_event(sample.payload.to_bytes())
        except MessageError:
            return
        if event.kind == EventKind.AWAITING_FAULT:
            self._note_asked(event)
        elif event.kind == EventKind.ROBOT_LOST:
            self.absent.lost(event.robot, event.t_s)
        elif event.kind == EventKind.ROBOT_JOINED:
            self.absent.joined(event.robot, event.t_s)
        elif event.kind == EventKind.FINISHED:
            self.world_finished = Count.STEPS in event.counts
            if Count.STEPPING_US in event.counts:
                self.stepping_s = event.counts[Count.STEPPING_US] / 1e6

    def _note_asked(self, event: WorldEvent) -> None:
        """The world holds for one of the plan's process events: noted if it names one, at the
        step that event is due."""
        index = event.counts.get(Count.PROCESS_EVENT, -1)
        events = self.spec.scenario.faults.events
        if 0 <= index < len(events) and events[index].step(self.spec.scenario.dt_s) == event.step:
            self.asked_events[index] = event.step

    def poll_sim_time(self) -> float | None:
        """The newest simulated time told on ``world/clock``, or None if nothing new. Every
        host follows it (the world tells its last step there too, so a host whose robots
        outlive the world's finished event still sees the run end); it is a few dozen bytes
        at most every 10 ms, and dropped rather than queued for a cut-off host."""
        if self._clock_sub is None:
            return None
        sample = self._clock_sub.try_recv()
        if sample is None:
            return None
        try:
            frame = decode_world_clock(sample.payload.to_bytes())
        except MessageError:
            return None
        if frame.step != self.sim_step:
            self._sim_moved_at = time.monotonic()
        self.sim_t_s, self.sim_step = frame.t_s, frame.step
        return frame.t_s

    def sim_held_s(self) -> float:
        """How long simulated time has stood still (lockstep holds it while no recorder)."""
        return time.monotonic() - self._sim_moved_at

    # -- faults on processes ------------------------------------------------------------------

    def report(self, items: list[FaultItem], step: int | None = None) -> None:
        """Publish what was done: at ``step`` when the world held for it, else at the last
        step seen."""
        if self._fault_pub is None:
            return
        t_s = self.sim_t_s if step is None else step * self.spec.scenario.dt_s
        fault = FaultReport(
            seq=len(self._reports) + 1,
            step=self.sim_step if step is None else step,
            t_s=t_s,
            source=self.fault_source,
            items=items,
            wall_ns=wall_ns(),
        )
        self._reports.append(fault)
        self._fault_pub.put(fault.encode())

    def carry_out(self, event: ProcessEvent, step: int | None) -> None:
        """One process event of the plan; ``step``: the one the world holds at for it (then
        it is reported even when there was nothing to do, so the world goes on)."""
        child = self.child_named(event.target)
        assert child is not None  # _Events keeps only this host's events
        why = f"fault plan: {event.action} at t = {event.at_s} s"
        if event.action == "kill":
            self.kill(child, why, step)
        elif not child.running():
            self.restart(child, why, step)
        elif step is not None:
            self.report([FaultItem(_role(child), "restart", detail=f"{why}: running")], step)

    def kill(self, child: Child, why: str, step: int | None = None) -> None:
        child.expected_exit = True
        child.signal_group(signal.SIGKILL)
        if child.process is not None:
            child.process.wait()
        if child is self.recorder:
            self.cut_on_purpose.add(self.record_parts[-1])
            self._unrecorded_from = len(self._reports)
            self._wait_until_gone("recorder")
        self.report([FaultItem(_role(child), "kill", detail=why)], step)

    def _wait_until_gone(self, role: str, timeout_s: float = 10.0) -> None:
        """Until the bus has seen a killed process's token go: only then does a token for the
        same role mean its successor is up."""
        deadline = time.monotonic() + timeout_s
        while self._watch is not None and role in self._watch.alive():
            if time.monotonic() > deadline:
                return
            time.sleep(0.01)

    def restart(self, child: Child, why: str, step: int | None = None) -> None:
        """Start a child again: a robot as its next incarnation, a recorder continuing the
        run in a new part file."""
        if child is self.recorder:
            from swarm.logs.mcapfile import part_path  # see unfinished_recordings

            part = part_path(self.spec.record_path, len(self.record_parts) + 1)
            self.record_parts.append(part)
            child.argv = _with_flag(child.argv, "--output", str(part))
        elif child in self.robots.values():
            child.argv = _with_flag(child.argv, "--incarnation", str(child.starts))
        child.start(self._env())
        self.restarts.append(f"{child.name} restarted ({why})")
        self.report([FaultItem(_role(child), "restart", detail=why)], step)
        if child is self.recorder:
            self._replay_to_new_recorder()

    def _replay_to_new_recorder(self) -> None:
        """Re-publish the supervisor's reports the dead recorder may have lost (the analysis
        drops repeats by (source, seq)), once the new recorder listens."""
        if self._watch is None or self._fault_pub is None:
            return
        if self._watch.wait_for({"recorder"}, 30.0):
            return
        for fault in self._reports[self._unrecorded_from :]:
            self._fault_pub.put(fault.encode())

    def check_scenario(self) -> str | None:
        """Once another host's world is up: why its scenario differs from ours, if it does.
        Hosts given different scenarios (or -n) would wait for each other forever."""
        if self._scenario_checked or self.world is not None or self._session is None:
            return None
        if self._watch is None or "world" not in self._watch.alive():
            return None
        self._scenario_checked = True
        theirs = query_scenario_toml(self._session, self.spec.run)
        if theirs is None or theirs == self.spec.scenario.to_toml():
            return None
        try:
            other = scenario_from_toml(theirs, "the world's scenario")
        except SwarmError:
            return "the world serves a scenario this host cannot read"
        return (
            f"this host's scenario ({self.spec.scenario.name}, n={self.spec.scenario.n}) "
            f"differs from the world's ({other.name}, n={other.n}): give every host the same "
            "--scenario, -n, --duration and faults"
        )

    def world_done(self) -> bool | None:
        """True once the world has run every step, False if it stopped early (or this host
        was cut off from it for too long), None while it runs. A world on another host is
        followed through its ``finished`` event, and through a cut by ``self.link``."""
        if self.world is not None:
            return True if self.world.poll() == 0 else None
        if self.world_finished is not None:
            return self.world_finished
        if self._watch is None:
            return None
        sight = Sight(
            time.monotonic(), self.sim_t_s, self._router_in_sight(), "world" in self._watch.alive()
        )
        self.link.look(sight)
        if sight.world or sight.router is False:
            self._world_seen_at = sight.now_s
        # Its finished event can be lost (real time drops late messages): a world that has
        # left the bus after its last step has finished too.
        gone_s = sight.now_s - (self._world_seen_at or sight.now_s)
        if gone_s > WORLD_GONE_S and self.sim_step >= self.spec.scenario.steps:
            return True
        if self.link.ended is not None:
            return self.sim_step >= self.spec.scenario.steps
        return None

    def _router_in_sight(self) -> bool | None:
        """Whether this host's session has a router now (None: it has none to lose)."""
        if not self.spec.distributed or self._session is None:
            return None
        return bool(self._session.info.routers_zid())

    def unexpected_exits(self) -> list[Child]:
        out = []
        for c in self.children:
            code = c.poll()
            if code is not None and not c.expected_exit and not (c is self.world and code == 0):
                out.append(c)
        return out

    def stop(self, interrupted: bool = False) -> list[str]:
        """SIGTERM every child (world and robots before the recorder so it records to the
        end), wait, then SIGKILL any group still there. Returns what that lost: a line for
        each child killed at the deadline and each recording left unfinished (or, unless
        ``interrupted`` before it could be, never written)."""
        started = [c for c in self.children if c.process is not None]
        last = [c for c in started if c in (self.recorder, self.router)]
        first = [c for c in started if c not in last]
        killed = stop_children(first) + stop_children(last)
        lines = [
            f"{c.name} (pid {c.pid}) did not stop within {STOP_GRACE_S:g} s of SIGTERM: killed"
            for c in killed
        ]
        return lines + self.unfinished_recordings(missing_ok=interrupted)

    def unfinished_recordings(self, missing_ok: bool = False) -> list[str]:
        """A line for each record part that lacks its footer, unless the plan cut it."""
        # Imported here, not at the top: mcap and zstandard are 20 ms of every start's CPU,
        # and only a run's end (or a recorder's restart) reads a recording.
        from swarm.logs.mcapfile import has_footer

        out = []
        for part in self.record_parts:
            if part in self.cut_on_purpose or has_footer(part):
                continue
            if missing_ok and not part.exists():
                continue
            if part.exists():
                why = "unfinished (no footer): what came after its last flush is lost"
            else:
                why = "never written"
            out.append(f"recording {part} is {why}")
        return out

    def close(self) -> None:
        remove_run_bus(self.spec.run_dir)
        if self._watch is not None:
            self._watch.undeclare()
            self._watch = None
        if self._session is not None:
            self._session.close()
            self._session = None


def _role(child: Child) -> str:
    return child.name.replace(" ", "/")


def _with_flag(argv: list[str], flag: str, value: str) -> list[str]:
    """``argv`` with ``flag``'s value replaced by ``value`` (appended if it has none)."""
    if flag not in argv:
        return [*argv, flag, value]
    at = argv.index(flag) + 1
    return [*argv[:at], value, *argv[at + 1 :]]


def describe_exit(code: int) -> str:
    if code < 0:
        try:
            return f"signal {signal.Signals(-code).name}"
        except ValueError:
            return f"signal {-code}"
    return f"code {code}"


class _Events:
    """The plan's process events still to do, in time order, with their index in the plan."""

    def __init__(self, spec: RunSpec) -> None:
        events = spec.scenario.faults.events
        self.pending = sorted(enumerate(events), key=lambda item: item[1].at_s)
        self.lockstep = not spec.realtime
        self.recorder_awaited = spec.record

    def due(self, supervisor: Supervisor) -> list[tuple[ProcessEvent, int | None]]:
        """The events to carry out now, each with the step the world holds at for it (None:
        one on the wall clock)."""
        out: list[tuple[ProcessEvent, int | None]] = []
        for index, event in list(self.pending):
            child = supervisor.child_named(event.target)
            if child is None:  # another host's supervisor carries it out
                self.pending.remove((index, event))
                continue
            if self.lockstep and event.held_for(self.recorder_awaited):
                if index in supervisor.asked_events:
                    out.append((event, supervisor.asked_events[index]))
                    self.pending.remove((index, event))
                continue
            # Lockstep holds simulated time while the recorder is down, so a recorder restart
            # cannot wait for its at_s: it happens as soon as the world is seen waiting.
            held = (
                event.target == "recorder"
                and event.action == "restart"
                and not child.running()
                and supervisor.sim_held_s() > 0.2
            )
            if supervisor.sim_t_s >= event.at_s or held:
                out.append((event, None))
                self.pending.remove((index, event))
        return out


def run_swarm(
    spec: RunSpec,
    on_progress: ProgressFn | None = None,
    poll_s: float = 0.02,
    monitor: Callable[[Supervisor], None] | None = None,
    on_notice: NoticeFn | None = None,
) -> RunResult:
    """Run to the end (world exits 0), to a child's unexpected death, to a cut longer than
    the partition timeout, or to Ctrl-C/SIGTERM. ``on_notice`` gets each line about this
    host's link (lost the router, cut off from the world, rejoined) as it happens."""
    check_events(spec.scenario)
    supervisor = Supervisor(spec)
    events = _Events(spec)
    started = time.monotonic()
    failures: list[str] = []
    interrupted = False
    completed = False
    restore = _sigterm_as_interrupt()
    try:
        try:
            supervisor.start()
        except SwarmError as exc:  # this host's own session: e.g. the router is not there
            failures.append(str(exc))
        told = 0
        while not failures:
            failures, world_done = _look_once(supervisor, events, on_progress, monitor)
            for line in supervisor.link.notices[told:]:
                if on_notice:
                    on_notice(line)
            told = len(supervisor.link.notices)
            if world_done is not None:
                completed = world_done
                if not completed:
                    failures.append(
                        supervisor.link.ended or "the world stopped before the end of the scenario"
                    )
                elif on_progress:
                    on_progress(spec.scenario.duration_s)
                break
            time.sleep(poll_s)
    except KeyboardInterrupt:
        interrupted = True
    finally:
        restore()
        wall_s = time.monotonic() - started
        lost_at_stop = supervisor.stop(interrupted)
        supervisor.close()
    failures = _with_log_tails(supervisor, failures + lost_at_stop)
    robots_lost, lost_too_long = _absent_robots(supervisor)
    return RunResult(
        run=spec.run,
        record_paths=supervisor.record_parts,
        completed=completed,
        wall_s=wall_s,
        sim_s=spec.scenario.duration_s if completed else supervisor.sim_t_s,
        failures=failures,
        restarts=supervisor.restarts,
        interrupted=interrupted,
        stepping_s=supervisor.stepping_s,
        notices=list(supervisor.link.notices),
        robots_lost=robots_lost,
        robots_lost_too_long=lost_too_long,
    )


def _absent_robots(supervisor: Supervisor) -> tuple[list[str], bool]:
    """The world's host: every robot the world lost and for how long, and whether one was
    away longer than LOST_LIMIT_FRACTION of the run (other hosts report their own cuts)."""
    if supervisor.world is None:
        return [], False
    end_t_s = supervisor.sim_t_s
    limit_s = LOST_LIMIT_FRACTION * supervisor.spec.scenario.duration_s
    return supervisor.absent.summary(end_t_s), supervisor.absent.longest_s(end_t_s) > limit_s


def _look_once(
    supervisor: Supervisor,
    events: _Events,
    on_progress: ProgressFn | None,
    monitor: Callable[[Supervisor], None] | None,
) -> tuple[list[str], bool | None]:
    """One look at the run: progress, the plan's due events, exits. Returns what failed and
    whether the world has finished (True: every step; False: stopped early; None: running)."""
    t = supervisor.poll_sim_time()
    if t is not None and on_progress:
        on_progress(t)
    if monitor is not None:
        monitor(supervisor)
    for event, step in events.due(supervisor):
        supervisor.carry_out(event, step)
    failures = _unexpected_exits(supervisor)
    if failures:
        return failures, None
    mismatch = supervisor.check_scenario()
    if mismatch:
        return [mismatch], None
    return [], supervisor.world_done()


def _unexpected_exits(supervisor: Supervisor) -> list[str]:
    """Children that died on their own: restarted under ``--restart on-failure`` (not the
    world), or a line each that ends the run."""
    failures = []
    for child in supervisor.unexpected_exits():
        code = describe_exit(child.poll() or 0)
        if supervisor.spec.restart == "on-failure" and child is not supervisor.world:
            supervisor.report([FaultItem(_role(child), "down", detail=f"exited: {code}")])
            supervisor.restart(child, f"--restart on-failure after {code}")
        else:
            failures.append(f"{child.name} (pid {child.pid}) exited with {code}")
    return failures


def _with_log_tails(supervisor: Supervisor, failures: list[str]) -> list[str]:
    """``failures`` and, for each child a failure names, the last lines of its log."""
    out = list(failures)
    for c in supervisor.children:
        if any(f.startswith(c.name + " ") for f in failures):
            tail = c.log_tail()
            if tail:
                out.append(f"last lines of {c.log_path}:\n{tail}")
    return out


def _sigterm_as_interrupt() -> Callable[[], None]:
    """Make SIGTERM stop the run like Ctrl-C (children stopped, log finished); returns the undo."""
    if threading.current_thread() is not threading.main_thread():
        return lambda: None

    def handle(signum: int, frame: FrameType | None) -> None:
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, handle)

    def undo() -> None:
        signal.signal(signal.SIGTERM, previous)

    return undo


def make_spec(
    scenario: Scenario,
    record: Path | None,
    runs_dir: Path,
    run: str | None = None,
    *,
    realtime: bool = False,
    restart: str = "never",
    record_log: bool = True,
    placement: Placement | None = None,
    topology: str = "auto",
    secure: bool = True,
    own_secrets: OwnSecrets | None = None,
    memory_check: bool = True,
    partition_timeout_s: float | None = None,
) -> RunSpec:
    """``topology`` (one host): ``mesh`` makes every process a peer of every other; ``router``
    makes them clients of one local router; ``auto`` takes the router from ROUTER_FROM_N
    robots on (``swarm bench`` measures both).

    ``secure`` (one host): write the run's own secrets into its folder (write_run_secrets)
    and have every link signed and every message checked against its sender's role;
    without it the bus is open to anyone who reaches loopback. ``own_secrets`` (one host):
    the user's profile from ``swarm deploy`` instead, checked by a local router. A run split
    over hosts brings its own (``swarm deploy``).

    ``memory_check``: refuse (LaunchError, with the figures) a share of robots this machine's
    available memory cannot hold, before anything is written.

    ``partition_timeout_s`` (split over hosts): how long a host cut off from the world waits
    for the link to heal (default: the scenario's duration)."""
    if restart not in RESTART_POLICIES:
        raise LaunchError(f"--restart {restart!r}: expected one of {', '.join(RESTART_POLICIES)}")
    if topology not in TOPOLOGIES:
        raise LaunchError(f"--topology {topology!r}: expected one of {', '.join(TOPOLOGIES)}")
    if partition_timeout_s is not None and not partition_timeout_s > 0:
        raise LaunchError(f"--partition-timeout {partition_timeout_s}: must be positive seconds")
    check_events(scenario)
    if placement is not None:
        placement.check()
        if not run:
            raise LaunchError(
                "--run-id is needed when the run is split over hosts: every host must use the "
                "same one"
            )
    # Before the local router may make this a placement: every process of the run is ours.
    one_host = placement is None
    run_id = keys.check_run_id(run) if run else new_run_id(scenario.name)
    run_dir = runs_dir / run_id
    record_path = record if record is not None else run_dir / f"{scenario.name}.mcap"
    if record_path.exists() and record_path.is_dir():
        raise LaunchError(f"--record {record_path}: is a directory")
    local_router = placement is None and (
        own_secrets is not None
        or topology == "router"
        or (topology == "auto" and scenario.n >= ROUTER_FROM_N)
    )
    if memory_check:
        robots_here = len(placement.parts.robots) if placement is not None else scenario.n
        mesh = placement is None and not local_router
        check_memory(robots_here, mesh=mesh, available_mb=mem_available_mb())
    secrets: RunSecrets | None = None
    if placement is None and own_secrets is not None:
        placement = own_secrets.local_router(scenario.n, record_log, run_dir / "secrets", run_id)
    elif placement is None and secure:
        secrets = write_run_secrets(run_dir / "secrets", scenario.n, run_id)
    link = "tls" if secrets else "tcp"
    if placement is None and local_router:
        placement = _local_router(scenario.n, record_log, link, secrets)
    return RunSpec(
        scenario=scenario,
        run=run_id,
        record_path=record_path,
        run_dir=run_dir,
        listen_endpoint=f"{link}/127.0.0.1:{free_tcp_port()}",
        realtime=realtime,
        restart=restart,
        record=record_log,
        placement=placement,
        secrets=secrets,
        partition_timeout_s=partition_timeout_s,
        extra_env=one_host_runtime() if one_host else {},
    )


def one_host_runtime() -> dict[str, str]:
    """The environment that gives each process of a one-host run Zenoh's thread pools of one
    thread each (unless ``ZENOH_RUNTIME`` is set already: the user's wins). On two cores the
    run's 10 to 70 processes, each with Zenoh's default pools, fought for them: at n = 64
    one thread a pool took 13-16 % less CPU a step (51 and 46 against 44 and 41 steps/s, back
    to back); at n = 8 the same within noise. Not for a run split over hosts, where a
    receiving thread can block in Zenoh's 10 s TCP linger on a cut link (see
    swarm.bus.router.RX_THREADS)."""
    if ZENOH_RUNTIME_ENV in os.environ:
        return {}
    pools = ", ".join(f"{pool}: (worker_threads: 1)" for pool in ("rx", "tx", "net", "acc", "app"))
    return {ZENOH_RUNTIME_ENV: f"({pools})"}


def describe_security(spec: RunSpec) -> str:
    """One line for the terminal: who can join this host's bus."""
    if spec.placement is not None and spec.placement.router_acl and spec.secrets is None:
        return (
            "security: a local router checks every sign-in against your profile, and this "
            "run's access control"
        )
    if spec.distributed:
        if spec.bus().secured:
            return "security: this host's processes sign in with your deploy profile"
        return (
            "warning: no sign-in: anyone who reaches the router can read and steer the run "
            "(swarm deploy makes a profile)"
        )
    if spec.secrets is None:
        return (
            "warning: insecure: an open bus, anyone on this host can read and steer the run "
            f"({spec.listen_endpoint})"
        )
    return (
        f"security: mutual TLS and access control with this run's own certificates "
        f"(tools join with --tls {spec.secrets.tls_dir})"
    )


@dataclass(frozen=True)
class OwnSecrets:
    """A profile of ``swarm deploy`` used on one host (``swarm up --credentials|--tls``)."""

    credentials_file: str | None = None
    tls_dir: str | None = None
    """With ``router.pem`` naming 127.0.0.1 (``swarm deploy mtls --router-name 127.0.0.1``)."""

    def local_router(self, n: int, record_log: bool, folder: Path, run_id: str) -> Placement:
        """Every process a client of a router of this host's, which checks every sign-in and
        this run's access control: a password proves its sender only to the one it is sent
        to, so one router, not a mesh of peers, has to be the one that checks."""
        kind = "cert_common_names" if self.tls_dir else "usernames"
        acl_file = write_acl(folder, n, run_id, kind)
        link = "tls" if self.tls_dir else "tcp"
        return replace(
            _local_router(n, record_log, link, None),
            credentials_file=self.credentials_file,
            tls_dir=self.tls_dir,
            router_acl=str(acl_file),
        )


def _local_router(n: int, record_log: bool, link: str, secrets: RunSecrets | None) -> Placement:
    """Everything on this host, as clients of a router of its own (which enforces the run's
    access control when the run has secrets)."""
    # Every session of this bus is ours, so all can take the low-latency transport (in a
    # peer mesh it left pairs of peers unconnected; with one router it does not).
    return Placement(
        parts=replace(Parts.everything(n), recorder=record_log, router=True),
        router_listen=(f"{link}/127.0.0.1:{free_tcp_port()}",),
        lowlatency=True,
        tls_dir=str(secrets.tls_dir) if secrets else None,
        router_acl=str(secrets.acl_file) if secrets else None,
    )
