"""The bare floor of a lockstep step, measured with this project's own bus layer: what a step
costs when nothing but the transport is left.

A bare world (this process) and n bare robots (echo_peer.py ``--robot I`` children) join the
bus exactly as a run of the same n would (make_spec: the same topology, links, certificates
and access control, the same blocking publishers on the same keys). Each step the world puts
one observation (the runtime's encoding) on every robot's key and waits for every robot's
command; a robot decodes its observation and encodes a command. No simulation, no recorder,
no supervisor, no step frame.
"""

from __future__ import annotations

import os
import sys
import threading
import time
from pathlib import Path
from typing import Any

import zenoh

from swarm.bench.figures import cpu_per_step_ms
from swarm.bench.payloads import typical_observation
from swarm.bench.processes import cpu_s, start_child
from swarm.bus.args import ECHO, ROUTER
from swarm.bus.session import LivelinessWatch, open_session, publisher
from swarm.errors import MessageError
from swarm.launch.children import Child, stop_children
from swarm.launch.spec import RunSpec, make_spec
from swarm.private import private_dir
from swarm.protocol import keys
from swarm.protocol.messages import decode_command
from swarm.protocol.scenario import load_scenario

START_TIMEOUT_S = 60.0
STEP_TIMEOUT_S = 10.0
SETTLE_S = 0.5
"""After every robot's token is seen, before the first step: routes to fresh subscribers
take a moment, and a put before them reaches no one."""
WARMUP_STEPS = 50
MIN_STEPS = 200
"""Measured steps at least, however slow: CPU time comes in 10 ms ticks, and a robot spends
a fraction of a millisecond a step."""


class BareWorld:
    """The world's side of a bare lockstep: n observations out, n commands back, per step."""

    def __init__(self, session: zenoh.Session, run: str, n: int) -> None:
        self.n = n
        self.step = 0
        self._heard = 0
        self._all_heard = threading.Event()
        self._lock = threading.Lock()
        self._observations = {
            i: publisher(session, keys.robot_obs(run, i)) for i in range(1, n + 1)
        }
        self._commands = session.declare_subscriber(keys.robot_cmd_all(run), self._on_command)

    def _on_command(self, sample: zenoh.Sample) -> None:
        try:
            step = decode_command(sample.payload.to_bytes()).step
        except MessageError:
            return
        with self._lock:
            if step == self.step:
                self._heard += 1
                if self._heard == self.n:
                    self._all_heard.set()

    def one_step(self) -> None:
        with self._lock:
            self.step += 1
            self._heard = 0
            self._all_heard.clear()
        for observations in self._observations.values():
            observations.put(typical_observation(self.step))
        if not self._all_heard.wait(STEP_TIMEOUT_S):
            raise RuntimeError(
                f"bare lockstep n={self.n}: step {self.step} heard {self._heard} of {self.n} "
                f"commands in {STEP_TIMEOUT_S:g} s"
            )

    def close(self) -> None:
        self._commands.undeclare()


def _router(spec: RunSpec, logs: Path) -> list[Child]:
    if spec.placement is None or not spec.placement.parts.router:
        return []
    argv = ROUTER.command(sys.executable, run=spec.run, **spec.placement.router_arg_values())
    return [start_child("router", argv, logs / "router.log", spec.extra_env)]


def _robots(spec: RunSpec, logs: Path) -> dict[int, Child]:
    bus = spec.bus().arg_values()
    return {
        i: start_child(
            f"robot {i}",
            ECHO.command(sys.executable, run=spec.run, robot=i, **bus),
            logs / f"robot{i}.log",
            spec.extra_env,  # the run's Zenoh thread pools
        )
        for i in range(1, spec.scenario.n + 1)
    }


def _cpu_now(router: list[Child], robots: dict[int, Child]) -> dict[str, float]:
    """CPU seconds so far: the bare world is this process."""
    out = {"world": cpu_s(os.getpid()), "router": sum(cpu_s(c.pid) for c in router)}
    out |= {f"robot/{i}": cpu_s(c.pid) for i, c in robots.items()}
    return out


def measure_floor(
    n: int,
    workdir: Path,
    topology: str = "auto",
    secure: bool = True,
    seconds: float = 2.0,
    run: str | None = None,
) -> dict[str, Any]:
    """Steps per second and CPU per step (bare world, bare robots, router) of a bare lockstep
    of ``n`` robots over ``seconds`` of wall time (and MIN_STEPS steps at least), after a
    warm-up; ``run``: its run id (a new one by default)."""
    spec = make_spec(
        load_scenario("fig7").with_n(n),
        None,
        workdir / "floor",
        run,
        record_log=False,
        topology=topology,
        secure=secure,
    )
    logs = private_dir(spec.run_dir / "logs")
    router: list[Child] = []
    robots: dict[int, Child] = {}
    session: zenoh.Session | None = None
    try:
        router = _router(spec, logs)
        session = open_session(spec.hub_bus().as_identity("world"))
        robots = _robots(spec, logs)
        watch = LivelinessWatch(session, spec.run)
        missing = watch.wait_for({keys.alive_robot(i) for i in robots}, START_TIMEOUT_S)
        watch.undeclare()
        if missing:
            raise RuntimeError(f"bare lockstep n={n}: {len(missing)} robots did not come up")
        time.sleep(SETTLE_S)
        world = BareWorld(session, spec.run, n)
        for _ in range(WARMUP_STEPS):
            world.one_step()
        cpu_before, started, first = _cpu_now(router, robots), time.perf_counter(), world.step
        while time.perf_counter() - started < seconds or world.step - first < MIN_STEPS:
            world.one_step()
        elapsed_s, steps = time.perf_counter() - started, world.step - first
        cpu = cpu_per_step_ms(cpu_before, _cpu_now(router, robots), steps)
        world.close()
    finally:
        stop_children([*robots.values(), *router])
        if session is not None:
            session.close()
    return {
        "n": n,
        "topology": "router" if router else "mesh",
        "secure": secure,
        "steps": steps,
        "steps_per_s": round(steps / elapsed_s, 1),
        "ms_per_step": round(elapsed_s * 1e3 / steps, 4),
        **cpu,
    }
