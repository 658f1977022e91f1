"""The world's per-step rules without I/O: the fault plan on the control loop, who is waited
for, holds and stops, and what goes into the step frame.

Lockstep (the default), each step k: take the ground truth; pass every live robot's
observation through the fault plan and send those now due; wait for each robot's command
answering each fresh observation it was sent (or hold its last one after
``command_timeout_s``, counted and recorded); pass the commands through the fault plan and
apply those now due; stop a robot whose last applied command is older than
``command_hold_s``; publish ``world/step`` (the ground truth, the observations sent and the
commands heard, for the recorder and live views); integrate. Fault delays are counted in
steps, every decision comes from the plan's seed, so a run is reproducible bit for bit.

Process events of the plan (kill or restart a robot, kill the recorder) happen at a step
in lockstep: before step round(at_s / dt) the world announces the event it holds for
(``awaiting_fault``) and steps on only once the supervisor reports it carried it out and the
liveliness tokens show it (the killed robot's gone, the restarted one's up); then it takes the
new membership at that step. So kills and restarts replay bit for bit too.

A robot that let a step's timeout pass is silent: it is not waited for (its command held,
counted each step) until a command of its is heard again or it rejoins, so one cut-off host
costs the others one timeout, not one per step; it is sent an observation only every
``SILENT_PROBE_S`` (one to answer, not a backlog that fills the router's queue to a cut-off
host and stalls the router when it drops that host). A fault plan's
partitions never make a robot silent (the world drops those messages itself and waits for
no answer), so they replay exactly; a real cut is recorded as it happened (held commands,
``robot_lost`` / ``robot_joined`` with its length).

Real time: the same, on the wall clock at the scenario's step, without waiting: robots act
on the newest observation and the world applies the newest command; the supervisor carries
out process events when it sees the world's simulated time reach them.

The edge (``world/node.py``) does the waiting and the sending; :class:`WorldRules` decides.
"""

from __future__ import annotations

from collections.abc import Set as AbstractSet
from dataclasses import dataclass, field

from swarm.protocol import keys
from swarm.protocol.faults import ProcessEvent
from swarm.protocol.messages import (
    Carried,
    Command,
    Count,
    EventKind,
    FaultItem,
    FaultReport,
    WorldEvent,
    WorldStep,
    first_seq,
    incarnation_of,
    wall_ns,
)
from swarm.protocol.scenario import Scenario
from world.delayline import DelayLine
from world.linkfaults import Decision, LinkFaults
from world.sim import WorldSim

Received = tuple[int, Command]


@dataclass(frozen=True)
class Happening:
    """Something the world reports on ``world/event``."""

    kind: EventKind
    robot: int = 0
    detail: str = ""
    extra: dict[str, int] = field(default_factory=dict)


@dataclass(frozen=True)
class Membership:
    """What changed in who is live: robots lost, robots (re)joined, and the events to report."""

    lost: list[int]
    joined: list[int]
    happenings: list[Happening]


@dataclass(frozen=True)
class Hold:
    """A process event of the plan the world holds for: its index in ``[[events]]``, the
    event, and the step before which it happens."""

    index: int
    event: ProcessEvent
    step: int

    @property
    def role(self) -> str:
        """The liveliness role that shows it done (``robot/4``, ``recorder``)."""
        return self.event.target

    def settled(self, reported: bool, alive_roles: AbstractSet[str]) -> bool:
        """Done: the supervisor ``reported`` it and the tokens agree (a killed part's gone, a
        restarted one's up)."""
        return reported and (self.role in alive_roles) == (self.event.action == "restart")


def holds_of(scenario: Scenario, recorder_awaited: bool) -> list[Hold]:
    """The plan's process events a lockstep world holds for, in the order it takes them."""
    holds = [
        Hold(index, event, event.step(scenario.dt_s))
        for index, event in enumerate(scenario.faults.events)
        if event.held_for(recorder_awaited)
    ]
    return sorted(holds, key=lambda hold: (hold.step, hold.index))


@dataclass(frozen=True)
class Sends:
    """Observations due now, (robot, payload) in the order to put them, and per robot the
    fresh steps it will answer (the answers lockstep waits for)."""

    observations: list[Carried]
    answers: dict[int, set[int]]
    unawaited: frozenset[int] = frozenset()
    """Silent robots among them: sent their observations, their answers not waited for."""


def pace(tick_s: float, now_s: float, period_s: float) -> tuple[float, float, bool]:
    """Real time, after the step of tick ``tick_s``: (the next tick, how long to sleep until it,
    whether the period was missed). Fallen more than a period behind, the next tick is now:
    the world does not try to catch up."""
    next_tick_s = tick_s + period_s
    lag_s = now_s - next_tick_s
    if lag_s <= 0:
        return next_tick_s, -lag_s, False
    return (now_s if lag_s > period_s else next_tick_s), 0.0, True


SILENT_PROBE_S = 0.1
"""How often (simulated) a silent robot is sent an observation."""

SUMMARY_SENDERS = 10  # (kind, sender) pairs named in the finished event; the rest counted


def rejections_summary(rejected: dict[tuple[str, str], int]) -> str:
    """``; rejected 5 seq_jump from robot/3, 1 bad_key from robot/'03'``, the most first;
    empty when nothing was rejected."""
    if not rejected:
        return ""
    top = sorted(rejected.items(), key=lambda item: (-item[1], item[0]))[:SUMMARY_SENDERS]
    named = ", ".join(f"{count} {kind} from {sender}" for (kind, sender), count in top)
    more = len(rejected) - len(top)
    return f"; rejected {named}" + (f" and {more} more kinds or senders" if more else "")


class WorldRules:
    """The world's state between steps and the rules that move it on.

    ``now`` is the clock fault delays count on: the step in lockstep, wall seconds in real
    time; the edge supplies it.
    """

    def __init__(
        self, scenario: Scenario, realtime: bool, *, recorder_awaited: bool = False
    ) -> None:
        self.sim = WorldSim(scenario)
        self.realtime = realtime
        self.holds = [] if realtime else holds_of(scenario, recorder_awaited)
        """Lockstep: the process events still to hold for, the next first."""
        self._carried: list[Hold] = []
        self.held_commands = 0
        self.duplicates = 0
        self.missed_periods = 0
        self.watchdog_stops: dict[int, int] = {}
        """Robot id: stop commands applied that its watchdog sent (no telemetry)."""
        self._event_seq = 0
        self._fault_seq = 0
        self.robots = robots = range(1, scenario.n + 1)
        plan = scenario.faults
        seed = plan.seed if plan.seed is not None else 0
        self.obs_faults = {i: LinkFaults(plan, i, "obs", seed, scenario.dt_s) for i in robots}
        self.cmd_faults = {i: LinkFaults(plan, i, "cmd", seed, scenario.dt_s) for i in robots}
        self.obs_line: DelayLine[tuple[int, int, bytes]] = DelayLine()
        self._obs_faultless = all(faults.idle for faults in self.obs_faults.values())
        self.cmd_line: DelayLine[Received] = DelayLine()
        self.last_sent_step = dict.fromkeys(robots, -1)
        self.last_applied_seq = dict.fromkeys(robots, 0)
        self.last_applied_t = dict.fromkeys(robots, 0.0)
        self.stopped: set[int] = set()
        self.live: set[int] = set()
        self.silent: set[int] = set()
        """Robots not waited for: they let a timeout pass and have not been heard since."""
        self.lost_at: dict[int, float] = {}
        """Simulated time each robot now lost was lost at."""
        self._faults: list[FaultItem] = []
        self._sent: list[Carried] = []

    # -- records ------------------------------------------------------------------------------

    def counts(self) -> dict[str, int]:
        return {
            "held_commands": self.held_commands,
            "duplicate_commands": self.duplicates,
            "missed_periods": self.missed_periods,
            Count.WATCHDOG_STOPS: sum(self.watchdog_stops.values()),
            Count.WATCHDOG_ROBOTS: len(self.watchdog_stops),
        }

    def started(self) -> Happening:
        scenario = self.sim.scenario
        mode = "real time" if self.realtime else "lockstep"
        detail = f"{scenario.name}: n={scenario.n}, {scenario.steps} steps, {mode}"
        return Happening(EventKind.STARTED, detail=detail)

    def ended_early(self, why: str) -> Happening:
        """The run ended before its last step: ``why`` is ``stopped`` or ``gave up``."""
        return Happening(EventKind.FINISHED, detail=f"{why} at step {self.sim.step}")

    def finished(self, stepping_us: int, rejected: dict[tuple[str, str], int]) -> Happening:
        """The run completed its steps in ``stepping_us`` of wall time; ``rejected`` counts
        the commands rejected by (kind, sender)."""
        steps = self.sim.scenario.steps
        extra = {"steps": steps, "stepping_us": stepping_us}
        detail = f"completed {steps} steps{rejections_summary(rejected)}"
        return Happening(EventKind.FINISHED, detail=detail, extra=extra)

    def resumed(self, held_s: float, roles: AbstractSet[str]) -> Happening:
        """The simulation went on after ``held_s`` of wall time waiting for ``roles``."""
        down = ", ".join(sorted(roles))
        return Happening(
            EventKind.RESUMED, detail=f"held the simulation {held_s:.3f} s while {down} was down"
        )

    def event(self, happening: Happening, intake_counts: dict[str, int]) -> WorldEvent:
        """The next ``world/event``, with the running counts (the intake's among them)."""
        self._event_seq += 1
        counts = happening.extra | self.counts() | intake_counts
        return WorldEvent(
            seq=self._event_seq,
            step=self.sim.step,
            t_s=self.sim.t_s,
            kind=happening.kind,
            robot=happening.robot,
            detail=happening.detail,
            counts=counts,
            wall_ns=wall_ns(),
        )

    def _note(self, key: str, decision: Decision) -> None:
        if decision.dropped:
            self._faults.append(FaultItem(key, decision.reasons[0] if decision.reasons else "drop"))
            return
        for reason in decision.reasons:
            self._faults.append(FaultItem(key, reason, decision.delays_s[0]))

    def fault_report(self) -> FaultReport | None:
        """The faults injected this step, if any (taken: the next call starts afresh)."""
        if not self._faults:
            return None
        self._fault_seq += 1
        report = FaultReport(
            seq=self._fault_seq,
            step=self.sim.step,
            t_s=self.sim.t_s,
            source="world",
            items=self._faults,
            wall_ns=wall_ns(),
        )
        self._faults = []
        return report

    def ground_truth(self) -> bytes:
        """The encoded state of this step, taken before anything of the step happens; one a
        step, so seq = step + 1 (as for observations)."""
        return self.sim.encoded_world_state(self.sim.step + 1, self.live, self.held_commands)

    def step_frame(self, state: bytes, heard: list[Carried]) -> WorldStep:
        """The step frame: ground truth, observations sent since the last frame, commands heard."""
        frame = WorldStep(
            seq=self.sim.step + 1,
            step=self.sim.step,
            t_s=self.sim.t_s,
            state=state,
            observations=self._sent,
            commands=heard,
            wall_ns=wall_ns(),
        )
        self._sent = []
        return frame

    # -- the control loop through the fault plan ------------------------------------------------

    def _due(self, now: float, delay_s: float) -> float:
        return now + delay_s if self.realtime else now + round(delay_s / self.sim.scenario.dt_s)

    def update_live(self, alive_roles: set[str]) -> Membership:
        """Follow the liveliness tokens: a robot gone is stopped and no longer waited for, one
        back is waited for again, and so is one the plan restarted within this step (killed
        and back between two looks: its body never stopped, its new incarnation counts
        afresh)."""
        alive = {i for i in self.obs_faults if keys.alive_robot(i) in alive_roles}
        lost = sorted(self.live - alive)
        happenings = []
        for robot_id in lost:
            self.sim.set_wheels(robot_id, 0.0, 0.0)
            self.stopped.add(robot_id)
            self.silent.discard(robot_id)
            self.lost_at[robot_id] = self.sim.t_s
            happenings.append(
                Happening(
                    EventKind.ROBOT_LOST, robot_id, "liveliness token gone; body stays, stopped"
                )
            )
        joined = sorted(alive - self.live)
        in_place = sorted(self._restarted_in_place(alive) - set(joined))
        for robot_id, detail in [(i, self._back(i)) for i in joined] + [
            (i, "restarted within this step; waited for afresh, its body never stopped")
            for i in in_place
        ]:
            self._count_afresh(robot_id)
            self.silent.discard(robot_id)
            if self.sim.step > 0:
                happenings.append(Happening(EventKind.ROBOT_JOINED, robot_id, detail))
        self.live = alive
        return Membership(lost, sorted(joined + in_place), happenings)

    def update_live_at_end(self, alive_roles: set[str]) -> Membership:
        """The last look at the tokens of a run ended early: the supervisor stops every
        process at once, so the tokens go with the run; only a robot the world was already
        not hearing (silent, stopped, or no command applied for ``SILENT_PROBE_S``) is lost
        by its token's absence: a killed one, its death the reason the run ends."""
        quiet = self.silent | self.stopped
        quiet |= {i for i in self.live if self.sim.t_s - self.last_applied_t[i] > SILENT_PROBE_S}
        going = {keys.alive_robot(i) for i in self.live - quiet}
        return self.update_live(alive_roles | going)

    def _count_afresh(self, robot_id: int) -> None:
        """A restarted robot counts its steps and sequence numbers afresh."""
        self.last_sent_step[robot_id] = -1
        self.last_applied_seq[robot_id] = first_seq(incarnation_of(self.last_applied_seq[robot_id]))
        self.last_applied_t[robot_id] = self.sim.t_s

    def _restarted_in_place(self, alive: set[int]) -> set[int]:
        """The robots the plan killed and then restarted since the last look, live then and
        now (a restart of a robot running all along is none: its seq goes on)."""
        carried, self._carried = self._carried, []
        killed: set[int] = set()
        restarted: set[int] = set()
        for hold in carried:
            robot_id = int(hold.role.split("/")[1])
            if hold.event.action == "kill":
                killed.add(robot_id)
            elif robot_id in killed:
                restarted.add(robot_id)
        return {i for i in restarted if i in self.live and i in alive}

    # -- process events: held for in lockstep ---------------------------------------------------

    def hold_now(self) -> Hold | None:
        """The process event to hold for before this step, if any (the next one, once the
        edge has called :meth:`carried_out` for this one)."""
        if self.holds and self.holds[0].step <= self.sim.step:
            return self.holds[0]
        return None

    def awaiting(self, hold: Hold) -> Happening:
        robot_id = int(hold.role.split("/")[1]) if hold.role.startswith("robot/") else 0
        detail = (
            f"holding step {self.sim.step} until the supervisor has carried out "
            f"[[events]][{hold.index}]: {hold.event.action} {hold.role} at {hold.event.at_s} s"
        )
        return Happening(
            EventKind.AWAITING_FAULT, robot_id, detail, extra={Count.PROCESS_EVENT: hold.index}
        )

    def carried_out(self, hold: Hold) -> None:
        """The edge saw ``hold`` settled; the membership is taken once the step's holds are
        all done (:meth:`update_live`)."""
        self.holds.remove(hold)
        if hold.role.startswith("robot/"):
            self._carried.append(hold)

    def summary(self, completed: bool, wall_s: float) -> str:
        """The world's last log line: how far it got, how fast, and how many commands it held."""
        rate = self.sim.step / max(wall_s, 1e-9)
        return (
            f"{'completed' if completed else 'stopped'} {self.sim.step} steps in {wall_s:.2f} s "
            f"wall ({rate:.0f} steps/s), {self.held_commands} held commands"
        )

    def _back(self, robot_id: int) -> str:
        lost_at = self.lost_at.pop(robot_id, None)
        if lost_at is None:
            return "liveliness token back; waited for again"
        return (
            f"liveliness token back after {self.sim.t_s - lost_at:.2f} s simulated "
            f"(lost at t = {lost_at:.2f} s); waited for again"
        )

    def send_observations(self, now: float) -> Sends:
        """Pass this step's observations through the fault plan; return those due now."""
        t_s, step = self.sim.t_s, self.sim.step
        probe_steps = max(1, round(SILENT_PROBE_S / self.sim.scenario.dt_s))
        probing = step % probe_steps == 0
        fresh = [
            (robot_id, step, payload)
            for robot_id, payload in enumerate(self.sim.encoded_observations(), start=1)
            if robot_id in self.live and (probing or robot_id not in self.silent)
        ]
        if self._obs_faultless:  # nothing is ever held back: the delay line stays empty
            due = fresh
        else:
            for robot_id, _, payload in fresh:
                decision = self.obs_faults[robot_id].decide(t_s)
                if decision.reasons:
                    self._note(f"robot/{robot_id}/obs", decision)
                for delay_s in decision.delays_s:
                    self.obs_line.push(self._due(now, delay_s), (robot_id, step, payload))
            due = [item for item in self.obs_line.pop_due(now) if item[0] in self.live]
        answers: dict[int, set[int]] = {}
        for robot_id, sent_step, _ in due:
            if sent_step > self.last_sent_step[robot_id]:  # the robot discards anything older
                self.last_sent_step[robot_id] = sent_step
                answers.setdefault(robot_id, set()).add(sent_step)
        sends = [(robot_id, payload) for robot_id, _, payload in due]
        self._sent.extend(sends)
        return Sends(sends, answers, frozenset(self.silent & set(answers)))

    def apply_commands(self, now: float, received: list[Received]) -> None:
        """Pass the commands received through the fault plan; apply those due now."""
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
            if command.telemetry is None:  # a robot's watchdog, not its law, stopped it
                self.watchdog_stops[robot_id] = self.watchdog_stops.get(robot_id, 0) + 1

    def hold_missing(self, missing: set[int], timeout_s: float) -> list[Happening]:
        """Lockstep: the robots that owed a command at the timeout keep their last one and go
        silent; silent robots keep theirs too, counted (without an event) each step."""
        self.held_commands += len(self.silent & self.live)
        happenings = []
        for robot_id in sorted(missing & self.live):
            self.held_commands += 1
            self.silent.add(robot_id)
            happenings.append(
                Happening(
                    EventKind.HELD_COMMAND,
                    robot_id,
                    f"no command for step {self.sim.step} within {timeout_s} s; holding the "
                    "last, not waited for again until it is heard",
                )
            )
        return happenings

    def heard_from(self, robots: AbstractSet[int]) -> None:
        """Commands of these robots were heard (in time or not): wait for them again."""
        self.silent -= robots

    def enforce_hold_limit(self) -> list[Happening]:
        """Stop every robot whose last applied command is older than ``command_hold_s``."""
        hold_s = self.sim.scenario.command_hold_s
        happenings = []
        for robot_id in sorted(self.live - self.stopped):
            if self.sim.t_s - self.last_applied_t[robot_id] > hold_s:
                self.sim.set_wheels(robot_id, 0.0, 0.0)
                self.stopped.add(robot_id)
                happenings.append(
                    Happening(
                        EventKind.ROBOT_STOPPED,
                        robot_id,
                        f"no command applied for {hold_s} s; wheels stopped",
                    )
                )
        return happenings
