"""The Zenoh edge of the world: it sends, waits (in lockstep) and publishes; the rules of a
step are in ``world/stepping.py``."""

from __future__ import annotations

import logging
import threading
import time

import zenoh

from swarm.bus.args import WORLD
from swarm.bus.node import Node, await_parts, run_node
from swarm.bus.session import REPORT_CACHE, LivelinessWatch, publisher, recoverable_publisher
from swarm.bus.topics import wait_for_subscriber
from swarm.protocol import keys
from swarm.protocol.messages import (
    CLOCK_PERIOD_S,
    Command,
    FaultReport,
    Observation,
    WorldClock,
    WorldEvent,
    WorldState,
    WorldStep,
    wall_ns,
)
from swarm.protocol.scenario import Scenario, load_scenario
from swarm.protocol.wire import prepare
from world.holds import CarriedOut, wait_until_settled
from world.inbox import CommandInbox
from world.stepping import Happening, WorldRules, pace

FRAME_CACHE_BYTES = 16_000_000
"""What the world keeps at most of its last step frames for a recorder that missed them (a
router restarted, a link cut): at about FRAME_BYTES_PER_ROBOT a frame (fig7: 800 B of state,
1.5 kB of observations and 2.1 kB of commands a step at n = 8), 2000 frames of 8 robots (9 MB),
446 of 64. In lockstep the world pauses within a step or two of losing its recorder; in real
time 446 frames are 2.2 s at dt = 5 ms."""
FRAME_BYTES_PER_ROBOT = 560
FRAME_CACHE_RANGE = (64, 2000)


def frame_cache(n: int) -> int:
    """Step frames to keep for ``n`` robots."""
    low, high = FRAME_CACHE_RANGE
    return max(low, min(high, FRAME_CACHE_BYTES // (FRAME_BYTES_PER_ROBOT * max(n, 1))))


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
        frames_kept: int | None = None,
    ) -> None:
        prepare(Observation, Command, WorldState, WorldStep, WorldEvent, WorldClock, FaultReport)
        self.rules = WorldRules(scenario, realtime, recorder_awaited="recorder" in await_roles)
        self.sim = self.rules.sim
        self.log, self.await_roles = log, await_roles
        self.inbox = CommandInbox(log, scenario, lockstep=not realtime)
        lossy = realtime  # events and fault reports are rare and the log needs every one
        # What the recording needs is kept for a recorder that missed it (a router restarted):
        self._step_pub = recoverable_publisher(
            session,
            keys.world_step(run),
            cache_samples=frames_kept or frame_cache(scenario.n),
            lossy=lossy,
        )
        self._clock_pub = publisher(session, keys.world_clock(run), lossy=True)
        self._clock_due_s = 0.0
        self._event_pub = recoverable_publisher(
            session, keys.world_event(run), cache_samples=REPORT_CACHE, express=False
        )
        self._fault_pub = recoverable_publisher(
            session, keys.faults(run), cache_samples=REPORT_CACHE, express=False
        )
        self._obs_pubs = {
            i: publisher(session, keys.robot_obs(run, i), lossy=lossy) for i in self.rules.robots
        }
        self.carried_out = CarriedOut()
        self._faults_sub = session.declare_subscriber(
            keys.faults(run), lambda sample: self.carried_out.on_report(sample.payload.to_bytes())
        )
        self._cmd_sub = session.declare_subscriber(
            keys.robot_cmd_all(run),
            lambda sample: self.inbox.on_command(str(sample.key_expr), sample.payload.to_bytes()),
        )

    def report(self, *happenings: Happening) -> None:
        for happening in happenings:
            self._event_pub.put(self.rules.event(happening, self.inbox.counts()).encode())

    def publish_step(self, state: bytes) -> None:
        report = self.rules.fault_report()
        if report is not None:
            self._fault_pub.put(report.encode())
        heard = self.inbox.take_heard()
        self.rules.heard_from({robot_id for robot_id, _ in heard})
        frame = self.rules.step_frame(state, heard)
        self._step_pub.put(frame.encode())
        self._tell_time(frame.seq, frame.step, frame.t_s)

    def _tell_time(self, seq: int, step: int, t_s: float) -> None:
        """``world/clock`` when due: progress without the step frames' kilobytes per step;
        the last state is always told."""
        now_s = time.monotonic()
        if now_s >= self._clock_due_s or step >= self.sim.scenario.steps:
            self._clock_due_s = now_s + CLOCK_PERIOD_S
            self._clock_pub.put(WorldClock(seq, step, t_s, wall_ns()).encode())

    def _await_parts(self, watch: LivelinessWatch, stop: threading.Event, timeout_s: float) -> bool:
        """Lockstep holds the simulation while an awaited part (the recorder) is down, until
        it is back, the timeout, or the stop signal."""
        missing = self.await_roles - watch.alive()
        if not missing:
            return True
        started = time.monotonic()
        self.log.warning("paused: waiting for %s", ", ".join(sorted(missing)))
        still = watch.wait_for(self.await_roles, timeout_s, stop)
        if not still:
            self.report(self.rules.resumed(time.monotonic() - started, missing))
        elif not stop.is_set():
            self.log.error("gave up after %.0f s waiting for %s", timeout_s, ", ".join(still))
        return not still

    def _hold_for_events(
        self, watch: LivelinessWatch, stop: threading.Event, timeout_s: float
    ) -> bool:
        """Lockstep: hold before this step for each process event due, until the supervisor has
        carried it out and the tokens show it (the step then takes the new membership once, so
        a kill and a restart within one step leave the body moving); False if stopped or given
        up after ``timeout_s`` of wall time on one event."""
        hold = self.rules.hold_now()
        while hold is not None:
            self.report(self.rules.awaiting(hold))
            settled = wait_until_settled(hold, self.carried_out, watch.alive, stop, timeout_s)
            if not settled:
                what = f"{hold.event.action} {hold.role} at step {hold.step}"
                if not stop.is_set():
                    self.log.error(
                        "gave up after %.0f s waiting for the supervisor to %s", timeout_s, what
                    )
                return False
            self.rules.carried_out(hold)
            hold = self.rules.hold_now()
        return True

    def _update_live(self, watch: LivelinessWatch, *, at_end: bool = False) -> None:
        alive = watch.alive()
        change = self.rules.update_live_at_end(alive) if at_end else self.rules.update_live(alive)
        for robot_id in change.lost:
            self.log.warning("robot %d lost its liveliness token: no longer waited for", robot_id)
        self.inbox.follow(change.lost, change.joined, self.sim.step)
        self.report(*change.happenings)

    def step(self, watch: LivelinessWatch, timeout_s: float) -> None:
        """One step; in lockstep, waiting up to ``timeout_s`` for the answers."""
        self._update_live(watch)
        state = self.rules.ground_truth()
        now = time.monotonic() if self.rules.realtime else float(self.sim.step)
        sends = self.rules.send_observations(now)
        # before sending: an answer can come before put() returns
        self.inbox.expect(sends.answers, sends.unawaited)
        for robot_id, payload in sends.observations:
            self._obs_pubs[robot_id].put(payload)
        if self.rules.realtime:
            self.rules.apply_commands(now, self.inbox.drain())
        else:
            received, missing = self.inbox.wait(timeout_s)
            self.rules.apply_commands(now, received)
            self.report(*self.rules.hold_missing(missing, timeout_s))
        self.report(*self.rules.enforce_hold_limit())
        self.publish_step(state)
        self.sim.integrate()

    def _end_early(self, watch: LivelinessWatch, why: str) -> None:
        """A last look at the tokens and a last state before the early end: the membership is
        otherwise taken only at a step's start, so a robot killed during the last step (the
        supervisor then ends a run without restarts) would be recorded live to the end."""
        self._update_live(watch, at_end=True)
        self.publish_step(self.rules.ground_truth())
        self.report(self.rules.ended_early(why))

    def run_scenario(
        self, watch: LivelinessWatch, stop: threading.Event, pause_timeout_s: float
    ) -> bool:
        """Run the scenario to its end; False if stopped early."""
        scenario = self.sim.scenario
        self._update_live(watch)
        self.report(self.rules.started())
        started = next_tick = time.monotonic()
        while self.sim.step < scenario.steps:
            if stop.is_set():
                self._end_early(watch, "stopped")
                return False
            if self.rules.realtime:
                self.step(watch, 0.0)
                next_tick, sleep_s, missed = pace(next_tick, time.monotonic(), scenario.dt_s)
                self.rules.missed_periods += missed
                time.sleep(sleep_s)
            elif self._hold_for_events(watch, stop, pause_timeout_s) and self._await_parts(
                watch, stop, pause_timeout_s
            ):
                self.step(watch, scenario.command_timeout_s)
            elif not stop.is_set():  # stopped while paused: reported at the loop's top
                self._end_early(watch, "gave up")
                return False
        self.publish_step(self.rules.ground_truth())
        stepping_us = round((time.monotonic() - started) * 1e6)
        self.report(self.rules.finished(stepping_us, self.inbox.rejected()))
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
        frames_kept=args.frame_cache,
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
    if "recorder" in args.await_roles:
        # Its token can come before its subscriptions do (a router between): a frame put
        # before those reach this session is dropped here, and one the recorder never knew
        # of it cannot ask for again.
        probe = session.declare_publisher(keys.world_step(args.run))
        if not wait_for_subscriber(probe, args.start_timeout):
            log.warning("the recorder's subscription has not come: its first frames may be lost")
        probe.undeclare()
    started = time.monotonic()
    completed = world.run_scenario(watch, node.stop, args.start_timeout)
    wall_s = time.monotonic() - started
    log.info("%s", world.rules.summary(completed, wall_s))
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
