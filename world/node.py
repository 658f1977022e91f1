"""The Zenoh edge of the world: stepping, ground truth, and the fault plan on the control loop.

Lockstep (the default), each step k: take the ground truth; pass every live robot's
observation through the fault plan and send those now due; wait for each robot's command
answering each fresh observation it was sent (or hold its last one after
``command_timeout_s``, counted and recorded); pass the commands through the fault plan and
apply those now due; stop a robot whose last applied command is older than
``command_hold_s``; publish ``world/step`` (the ground truth, the observations sent and the
commands heard, for the recorder and live views); integrate. Fault delays are counted in
steps, every decision comes from the plan's seed, so a run is reproducible bit for bit.

Real time (``--realtime``): the same, on the wall clock at the scenario's step, without
waiting: robots act on the newest observation and the world applies the newest command.
"""

from __future__ import annotations

import logging
import queue
import threading
import time

import zenoh

from swarm.bus.args import WORLD
from swarm.bus.node import Node, await_parts, run_node
from swarm.bus.process import RateLimitedLog
from swarm.bus.session import LivelinessWatch, publisher
from swarm.errors import MessageError
from swarm.protocol import keys
from swarm.protocol.faults import Decision, LinkFaults
from swarm.protocol.messages import (
    Carried,
    Command,
    Count,
    EventKind,
    FaultItem,
    FaultReport,
    WorldEvent,
    WorldStep,
    decode_command,
    wall_ns,
)
from swarm.protocol.scenario import Scenario, load_scenario
from world.delayline import DelayLine
from world.sim import WorldSim

Received = tuple[int, Command]


class CommandInbox:
    """Commands from Zenoh's callback thread. In lockstep it is told which (robot, step)
    answers to wait for; in real time it just collects everything for the next tick."""

    def __init__(self, log: logging.Logger, lockstep: bool) -> None:
        self.lockstep = lockstep
        self._cond = threading.Condition()
        self._waiting: dict[int, set[int]] = {}
        self._received: list[Received] = []
        self._heard: list[Carried] = []
        self._stream: queue.SimpleQueue[Received] = queue.SimpleQueue()
        self.malformed = 0
        self.stale = 0
        self._bad_input = RateLimitedLog(log)

    def on_sample(self, sample: zenoh.Sample) -> None:
        robot_id = keys.robot_id_of_key(str(sample.key_expr))
        payload = sample.payload.to_bytes()
        if robot_id is not None and robot_id >= 1:
            with self._cond:
                self._heard.append((robot_id, payload))
        try:
            command = decode_command(payload)
        except MessageError as exc:
            with self._cond:
                self.malformed += 1
            self._bad_input.warning(f"ignored malformed command from robot {robot_id}: {exc}")
            return
        if robot_id is None:
            return
        if not self.lockstep:
            self._stream.put((robot_id, command))
            return
        with self._cond:
            steps = self._waiting.get(robot_id)
            if steps is None or command.step not in steps:
                self.stale += 1
                return
            steps.discard(command.step)
            if not steps:
                del self._waiting[robot_id]
            self._received.append((robot_id, command))
            if not self._waiting:
                self._cond.notify()

    def expect(self, answers: dict[int, set[int]]) -> None:
        with self._cond:
            self._waiting = {robot: set(steps) for robot, steps in answers.items() if steps}
            self._received = []

    def forget(self, robot_id: int) -> None:
        """Stop waiting for a robot that went away."""
        with self._cond:
            self._waiting.pop(robot_id, None)
            if not self._waiting:
                self._cond.notify()

    def wait(self, timeout_s: float) -> tuple[list[Received], set[int]]:
        """Lockstep: the commands received, and the robots still owing one at the timeout."""
        deadline = time.monotonic() + timeout_s
        with self._cond:
            while self._waiting:
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    break
                self._cond.wait(remaining)
            missing = set(self._waiting)
            self._waiting = {}
            return list(self._received), missing

    def take_heard(self) -> list[Carried]:
        """Every command payload heard since the last call, for ``world/step``."""
        with self._cond:
            heard, self._heard = self._heard, []
        return heard

    def drain(self) -> list[Received]:
        """Real time: everything received since the last call."""
        out = []
        while True:
            try:
                out.append(self._stream.get_nowait())
            except queue.Empty:
                return out


class WorldNode:
    def __init__(
        self,
        session: zenoh.Session,
        run: str,
        scenario: Scenario,
        log: logging.Logger,
        *,
        realtime: bool = False,
        await_roles: frozenset[str] = frozenset(),
    ) -> None:
        self.run = run
        self.sim = WorldSim(scenario)
        self.log = log
        self.realtime = realtime
        self.await_roles = await_roles
        self.inbox = CommandInbox(log, lockstep=not realtime)
        self.held_commands = 0
        self.duplicates = 0
        self.missed_periods = 0
        self._event_seq = 0
        self._fault_seq = 0
        n = scenario.n
        robots = range(1, n + 1)
        plan = scenario.faults
        seed = plan.seed if plan.seed is not None else 0
        self.obs_faults = {i: LinkFaults(plan, i, "obs", seed, scenario.dt_s) for i in robots}
        self.cmd_faults = {i: LinkFaults(plan, i, "cmd", seed, scenario.dt_s) for i in robots}
        self.obs_line: DelayLine[tuple[int, int, bytes]] = DelayLine()
        self.cmd_line: DelayLine[Received] = DelayLine()
        self.last_sent_step = dict.fromkeys(robots, -1)
        self.last_applied_seq = dict.fromkeys(robots, 0)
        self.last_applied_t = dict.fromkeys(robots, 0.0)
        self.stopped: set[int] = set()
        self.live: set[int] = set()
        self._faults: list[FaultItem] = []
        self._sent: list[Carried] = []
        lossy = realtime  # events and fault reports are rare and the log needs every one
        self._step_pub = publisher(session, keys.world_step(run), lossy=lossy)
        self._event_pub = publisher(session, keys.world_event(run), express=False)
        self._fault_pub = publisher(session, keys.faults(run), express=False)
        self._obs_pubs = {
            i: publisher(session, keys.robot_obs(run, i), lossy=lossy) for i in robots
        }
        self._cmd_sub = session.declare_subscriber(keys.robot_cmd_all(run), self.inbox.on_sample)

    # -- records ------------------------------------------------------------------------------

    def event(
        self,
        kind: EventKind,
        robot: int = 0,
        detail: str = "",
        extra: dict[str, int] | None = None,
    ) -> None:
        self._event_seq += 1
        counts = (extra or {}) | {
            Count.HELD_COMMANDS: self.held_commands,
            Count.MALFORMED_COMMANDS: self.inbox.malformed,
            Count.STALE_COMMANDS: self.inbox.stale,
            Count.DUPLICATE_COMMANDS: self.duplicates,
            Count.MISSED_PERIODS: self.missed_periods,
        }
        self._event_pub.put(
            WorldEvent(
                seq=self._event_seq,
                step=self.sim.step,
                t_s=self.sim.t_s,
                kind=kind,
                robot=robot,
                detail=detail,
                counts=counts,
                wall_ns=wall_ns(),
            ).encode()
        )

    def _note(self, key: str, decision: Decision) -> None:
        if decision.dropped:
            self._faults.append(FaultItem(key, decision.reasons[0] if decision.reasons else "drop"))
            return
        for reason in decision.reasons:
            self._faults.append(FaultItem(key, reason, decision.delays_s[0]))

    def _flush_faults(self) -> None:
        if not self._faults:
            return
        self._fault_seq += 1
        self._fault_pub.put(
            FaultReport(
                seq=self._fault_seq,
                step=self.sim.step,
                t_s=self.sim.t_s,
                source="world",
                items=self._faults,
                wall_ns=wall_ns(),
            ).encode()
        )
        self._faults = []

    def ground_truth(self) -> bytes:
        """The encoded state of this step, taken before anything of the step happens; one a
        step, so seq = step + 1 (as for observations)."""
        return self.sim.world_state(self.sim.step + 1, self.live, self.held_commands).encode()

    def publish_step(self, state: bytes) -> None:
        frame = WorldStep(
            seq=self.sim.step + 1,
            step=self.sim.step,
            t_s=self.sim.t_s,
            state=state,
            observations=self._sent,
            commands=self.inbox.take_heard(),
            wall_ns=wall_ns(),
        )
        self._sent = []
        self._step_pub.put(frame.encode())

    # -- the control loop through the fault plan ------------------------------------------------

    def _now(self) -> float:
        """The clock fault delays count on: the step in lockstep, wall seconds in real time."""
        return time.monotonic() if self.realtime else float(self.sim.step)

    def _due(self, now: float, delay_s: float) -> float:
        return now + delay_s if self.realtime else now + round(delay_s / self.sim.scenario.dt_s)

    def _update_live(self, alive_roles: set[str]) -> None:
        alive = {i for i in self._obs_pubs if keys.alive_robot(i) in alive_roles}
        for robot_id in sorted(self.live - alive):
            self.log.warning("robot %d lost its liveliness token: no longer waited for", robot_id)
            self.sim.set_wheels(robot_id, 0.0, 0.0)
            self.stopped.add(robot_id)
            self.inbox.forget(robot_id)
            self.event(EventKind.ROBOT_LOST, robot_id, "liveliness token gone; body stays, stopped")
        for robot_id in sorted(alive - self.live):
            # A restarted robot counts its steps and sequence numbers afresh.
            self.last_sent_step[robot_id] = -1
            self.last_applied_seq[robot_id] = 0
            self.last_applied_t[robot_id] = self.sim.t_s
            if self.sim.step > 0:
                self.event(
                    EventKind.ROBOT_JOINED, robot_id, "liveliness token back; waited for again"
                )
        self.live = alive

    def _send_observations(self, now: float) -> dict[int, set[int]]:
        """Send what is due; return (and in lockstep, await) per robot the fresh steps it will
        answer."""
        t_s = self.sim.t_s
        for robot_id, obs in enumerate(self.sim.observations(), start=1):
            if robot_id not in self.live:
                continue
            decision = self.obs_faults[robot_id].decide(t_s)
            if decision.reasons:
                self._note(f"robot/{robot_id}/obs", decision)
            payload = obs.encode()
            for delay_s in decision.delays_s:
                self.obs_line.push(self._due(now, delay_s), (robot_id, obs.step, payload))
        due = [item for item in self.obs_line.pop_due(now) if item[0] in self.live]
        answers: dict[int, set[int]] = {}
        for robot_id, step, _ in due:
            if step > self.last_sent_step[robot_id]:  # the robot discards anything older
                self.last_sent_step[robot_id] = step
                answers.setdefault(robot_id, set()).add(step)
        if not self.realtime:  # before sending: an answer can come back before put() returns
            self.inbox.expect(answers)
        for robot_id, _, payload in due:
            self._obs_pubs[robot_id].put(payload)
            self._sent.append((robot_id, payload))
        return answers

    def _apply_commands(self, now: float, received: list[Received]) -> None:
        t_s = self.sim.t_s
        for robot_id, command in sorted(received, key=lambda rc: (rc[0], rc[1].seq)):
            if robot_id not in self.cmd_faults:
                continue
            decision = self.cmd_faults[robot_id].decide(t_s)
            if decision.reasons:
                self._note(f"robot/{robot_id}/cmd", decision)
            for delay_s in decision.delays_s:
                self.cmd_line.push(self._due(now, delay_s), (robot_id, command))
        for robot_id, command in self.cmd_line.pop_due(now):
            if robot_id not in self.live:
                continue
            if command.seq <= self.last_applied_seq[robot_id]:
                self.duplicates += 1  # a duplicate, or overtaken by a newer command
                continue
            self.last_applied_seq[robot_id] = command.seq
            self.last_applied_t[robot_id] = t_s
            self.sim.set_wheels(robot_id, command.phi1_dot, command.phi2_dot)
            self.stopped.discard(robot_id)

    def _enforce_hold_limit(self) -> None:
        hold_s = self.sim.scenario.command_hold_s
        for robot_id in sorted(self.live - self.stopped):
            if self.sim.t_s - self.last_applied_t[robot_id] > hold_s:
                self.sim.set_wheels(robot_id, 0.0, 0.0)
                self.stopped.add(robot_id)
                self.event(
                    EventKind.ROBOT_STOPPED,
                    robot_id,
                    f"no command applied for {hold_s} s; wheels stopped",
                )

    def _wait_for_awaited(self, watch: LivelinessWatch, timeout_s: float) -> bool:
        """Lockstep holds the simulation while an awaited part (the recorder) is down."""
        missing = self.await_roles - watch.alive()
        if not missing:
            return True
        started = time.monotonic()
        self.log.warning("paused: waiting for %s", ", ".join(sorted(missing)))
        still = watch.wait_for(self.await_roles, timeout_s)
        if still:
            self.log.error(
                "gave up after %.0f s waiting for %s", timeout_s, ", ".join(sorted(still))
            )
            return False
        self.event(
            EventKind.RESUMED,
            detail=f"held the simulation {time.monotonic() - started:.3f} s "
            f"while {', '.join(sorted(missing))} was down",
        )
        return True

    def step_lockstep(self, watch: LivelinessWatch, timeout_s: float) -> None:
        self._update_live(watch.alive())
        state = self.ground_truth()
        now = self._now()
        self._send_observations(now)
        received, missing = self.inbox.wait(timeout_s)
        self._apply_commands(now, received)
        for robot_id in sorted(missing & self.live):
            self.held_commands += 1
            self.event(
                EventKind.HELD_COMMAND,
                robot_id,
                f"no command for step {self.sim.step} within {timeout_s} s; holding the last",
            )
        self._enforce_hold_limit()
        self._flush_faults()
        self.publish_step(state)
        self.sim.integrate()

    def step_realtime(self, watch: LivelinessWatch) -> None:
        self._update_live(watch.alive())
        state = self.ground_truth()
        now = self._now()
        self._send_observations(now)
        self._apply_commands(now, self.inbox.drain())
        self._enforce_hold_limit()
        self._flush_faults()
        self.publish_step(state)
        self.sim.integrate()

    def run_scenario(
        self, watch: LivelinessWatch, stop: threading.Event, pause_timeout_s: float
    ) -> bool:
        """Run the scenario to its end; False if stopped early."""
        scenario = self.sim.scenario
        self._update_live(watch.alive())
        mode = "real time" if self.realtime else "lockstep"
        self.event(
            EventKind.STARTED,
            detail=f"{scenario.name}: n={scenario.n}, {scenario.steps} steps, {mode}",
        )
        period_s = scenario.dt_s
        started = next_tick = time.monotonic()
        while self.sim.step < scenario.steps:
            if stop.is_set():
                self.event(EventKind.FINISHED, detail=f"stopped at step {self.sim.step}")
                return False
            if self.realtime:
                self.step_realtime(watch)
                next_tick += period_s
                lag = time.monotonic() - next_tick
                if lag > 0:
                    self.missed_periods += 1
                    if lag > period_s:
                        next_tick = time.monotonic()  # fell far behind: do not try to catch up
                else:
                    time.sleep(-lag)
            else:
                if not self._wait_for_awaited(watch, pause_timeout_s):
                    self.event(EventKind.FINISHED, detail=f"gave up at step {self.sim.step}")
                    return False
                self.step_lockstep(watch, scenario.command_timeout_s)
        self.publish_step(self.ground_truth())
        stepping_us = round((time.monotonic() - started) * 1e6)
        self.event(
            EventKind.FINISHED,
            detail=f"completed {scenario.steps} steps",
            extra={Count.STEPS: scenario.steps, Count.STEPPING_US: stepping_us},
        )
        return True


def _serve(node: Node[Scenario]) -> int:
    args, session, scenario, log = node.args, node.session, node.prepared, node.log
    world = WorldNode(
        session,
        args.run,
        scenario,
        log,
        realtime=args.realtime,
        await_roles=frozenset(args.await_roles),
    )
    watch = LivelinessWatch(session, args.run)
    scenario_toml = scenario.to_toml().encode()
    # Whoever joins the run later (another host's supervisor, swarm view) asks for it.
    queryable = session.declare_queryable(
        keys.scenario(args.run), lambda query: query.reply(query.key_expr, scenario_toml)
    )
    token = session.liveliness().declare_token(keys.alive(args.run, "world"))
    wanted = {keys.alive_robot(i) for i in range(1, scenario.n + 1)} | set(args.await_roles)
    exit_code = await_parts(node, watch, wanted, stopped_exit=1)  # not completed
    if exit_code is not None:
        return exit_code
    started = time.monotonic()
    completed = world.run_scenario(watch, node.stop, args.start_timeout)
    wall_s = time.monotonic() - started
    log.info(
        "%s %d steps in %.2f s wall (%.0f steps/s), %d held commands",
        "completed" if completed else "stopped",
        world.sim.step,
        wall_s,
        world.sim.step / max(wall_s, 1e-9),
        world.held_commands,
    )
    token.undeclare()
    queryable.undeclare()
    return 0 if completed else 1


def main(argv: list[str] | None = None) -> int:
    return run_node(
        WORLD,
        argv,
        identity=lambda _args: "world",
        prepare=lambda args: load_scenario(args.scenario),
        body=_serve,
    )
