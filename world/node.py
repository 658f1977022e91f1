"""The Zenoh edge of the world: lockstep stepping, ground truth and the commands it waits for.

Each step: publish ``world/state``, send every live robot its observation, wait for each
awaited robot's command for that step (or hold its last one after ``command_timeout_s``,
counted and recorded as a ``held_command`` event), then integrate.
"""

from __future__ import annotations

import argparse
import logging
import threading
import time

import zenoh

from swarm import keys
from swarm.bus import LivelinessWatch, add_bus_arguments, bus_config_from_args, open_session
from swarm.errors import MessageError, SwarmError
from swarm.messages import Command, WorldEvent, decode_command, wall_ns
from swarm.process import RateLimitedLog, bind_to_parent, setup_logging, stop_event
from swarm.scenario import Scenario, load_scenario
from world.sim import WorldSim


class CommandInbox:
    """Commands for the step being waited on, filled from Zenoh's callback thread."""

    def __init__(self, log: logging.Logger) -> None:
        self._cond = threading.Condition()
        self._step = -1
        self._waiting_for: set[int] = set()
        self._received: dict[int, Command] = {}
        self.malformed = 0
        self.stale = 0
        self._bad_input = RateLimitedLog(log)

    def on_sample(self, sample: zenoh.Sample) -> None:
        robot_id = keys.robot_id_of_key(str(sample.key_expr))
        try:
            command = decode_command(sample.payload.to_bytes())
        except MessageError as exc:
            with self._cond:
                self.malformed += 1
            self._bad_input.warning(f"ignored malformed command from robot {robot_id}: {exc}")
            return
        with self._cond:
            if robot_id not in self._waiting_for or command.step != self._step:
                self.stale += 1
                return
            self._received[robot_id] = command
            self._waiting_for.discard(robot_id)
            if not self._waiting_for:
                self._cond.notify()

    def expect(self, step: int, robots: set[int]) -> None:
        with self._cond:
            self._step = step
            self._waiting_for = set(robots)
            self._received = {}

    def forget(self, robot_id: int) -> None:
        """Stop waiting for a robot that went away."""
        with self._cond:
            self._waiting_for.discard(robot_id)
            if not self._waiting_for:
                self._cond.notify()

    def wait(self, timeout_s: float) -> tuple[dict[int, Command], set[int]]:
        """The commands received, and the robots still missing at the timeout."""
        deadline = time.monotonic() + timeout_s
        with self._cond:
            while self._waiting_for:
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    break
                self._cond.wait(remaining)
            return dict(self._received), set(self._waiting_for)


class WorldNode:
    def __init__(self, session: zenoh.Session, run: str, scenario: Scenario,
                 log: logging.Logger) -> None:
        self.session = session
        self.run = run
        self.sim = WorldSim(scenario)
        self.log = log
        self.inbox = CommandInbox(log)
        self.held_commands = 0
        self._seq = 0
        self._event_seq = 0
        n = scenario.n
        self._state_pub = session.declare_publisher(keys.world_state(run), express=True)
        self._event_pub = session.declare_publisher(keys.world_event(run))
        self._obs_pubs = {i: session.declare_publisher(keys.robot_obs(run, i), express=True)
                          for i in range(1, n + 1)}
        self._cmd_sub = session.declare_subscriber(keys.robot_cmd_all(run), self.inbox.on_sample)
        self.live: set[int] = set()

    def event(self, kind: str, robot: int = 0, detail: str = "") -> None:
        self._event_seq += 1
        counts = {"held_commands": self.held_commands, "malformed_commands": self.inbox.malformed,
                  "stale_commands": self.inbox.stale}
        self._event_pub.put(WorldEvent(seq=self._event_seq, step=self.sim.step, t_s=self.sim.t_s,
                                       kind=kind, robot=robot, detail=detail, counts=counts,
                                       wall_ns=wall_ns()).encode())

    def _update_live(self, alive_roles: set[str]) -> None:
        alive = {i for i in self._obs_pubs if keys.alive_robot(i) in alive_roles}
        for robot_id in sorted(self.live - alive):
            self.log.warning("robot %d lost its liveliness token: no longer waited for", robot_id)
            self.sim.set_wheels(robot_id, 0.0, 0.0)
            self.inbox.forget(robot_id)
            self.event("robot_lost", robot_id, "liveliness token gone; body stays, stopped")
        for robot_id in sorted(alive - self.live):
            if self.sim.step > 0:
                self.event("robot_joined", robot_id, "liveliness token back")
        self.live = alive

    def publish_state(self) -> None:
        self._seq += 1
        self._state_pub.put(self.sim.world_state(self._seq, self.live, self.held_commands).encode())

    def step_once(self, watch: LivelinessWatch, timeout_s: float) -> None:
        self._update_live(watch.alive())
        self.publish_state()
        step = self.sim.step
        self.inbox.expect(step, self.live)
        for i, obs in enumerate(self.sim.observations(), start=1):
            if i in self.live:
                self._obs_pubs[i].put(obs.encode())
        received, missing = self.inbox.wait(timeout_s)
        for robot_id, command in received.items():
            self.sim.set_wheels(robot_id, command.phi1_dot, command.phi2_dot)
        for robot_id in sorted(missing & self.live):
            self.held_commands += 1
            self.event("held_command", robot_id,
                       f"no command for step {step} within {timeout_s} s; holding the last one")
        self.sim.integrate()

    def run_lockstep(self, watch: LivelinessWatch, stop: threading.Event) -> bool:
        """Run the scenario to its end; False if stopped early."""
        scenario = self.sim.scenario
        self.live = {i for i in self._obs_pubs if keys.alive_robot(i) in watch.alive()}
        self.event("started", detail=f"{scenario.name}: n={scenario.n}, {scenario.steps} steps")
        while self.sim.step < scenario.steps:
            if stop.is_set():
                self.event("finished", detail=f"stopped at step {self.sim.step}")
                return False
            self.step_once(watch, scenario.command_timeout_s)
        self.publish_state()
        self.event("finished", detail=f"completed {scenario.steps} steps")
        return True


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m world",
                                     description="The simulated world of a swarm run.")
    parser.add_argument("--run", required=True)
    parser.add_argument("--scenario", default="fig7", help="built-in name or TOML file")
    parser.add_argument("--await", dest="await_roles", action="append", default=[],
                        metavar="ROLE", help="start stepping only once ROLE is alive, "
                        "besides every robot (e.g. recorder); repeatable")
    parser.add_argument("--start-timeout", type=float, default=30.0, metavar="S")
    add_bus_arguments(parser)
    args = parser.parse_args(argv)
    log = setup_logging("world")
    bind_to_parent()
    stop = stop_event()
    try:
        keys.check_run_id(args.run)
        scenario = load_scenario(args.scenario)
        session = open_session(bus_config_from_args(args))
    except (SwarmError, ValueError) as exc:
        log.error("%s", exc)
        return 2
    try:
        node = WorldNode(session, args.run, scenario, log)
        watch = LivelinessWatch(session, args.run)
        token = session.liveliness().declare_token(keys.alive(args.run, "world"))
        wanted = {keys.alive_robot(i) for i in range(1, scenario.n + 1)} | set(args.await_roles)
        missing = watch.wait_for(wanted, args.start_timeout)
        if missing:
            log.error("gave up after %.0f s waiting for %s", args.start_timeout,
                      ", ".join(sorted(missing)))
            return 3
        started = time.monotonic()
        completed = node.run_lockstep(watch, stop)
        wall_s = time.monotonic() - started
        log.info("%s %d steps in %.2f s wall (%.0f steps/s), %d held commands",
                 "completed" if completed else "stopped", node.sim.step, wall_s,
                 node.sim.step / max(wall_s, 1e-9), node.held_commands)
        token.undeclare()
    finally:
        session.close()
    return 0 if completed else 1
