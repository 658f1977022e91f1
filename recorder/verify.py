"""Which of the samples heard under a run's keys are the world's own; no Zenoh, no I/O.

Zenoh 1.10 does not tell a subscriber which session published a sample: ``Sample.source_info``
is whatever the publisher chose to attach (None by default, any id it likes otherwise), so it
proves nothing. What the recorder can check instead is that a sample came on a key the world
declared (``world/step`` and ``world/event``) and that it is consistent with the run: the
scenario's robot count, steps that move forward, t = step x dt, TARGET where the scenario puts
it, and every robot where its wheels can have taken it since the last frame (a forged frame of
the next step can reach the recorder before the world's own, over another link). A forger who
computes the true next state passes these checks, and so does one who moves a robot less than
it can move in a step; only a secured bus, on which no session but the world's may publish
``world/**``, keeps such a forger out.
"""

from __future__ import annotations

import math
from typing import Generic, TypeVar

from swarm.protocol.messages import WorldEvent, WorldState, WorldStep
from swarm.protocol.scenario import Scenario

STEP_GAP_S = 1.0
"""A step frame may skip at most this much simulated time past the last one accepted (a lossy
real-time publisher drops frames; a forged frame far in the future must not hide every real
frame behind it). An event may lie at most this far past the last frame accepted (and never
before the last event's step)."""

EVENT_SEQ_GAP = 64
"""An event's seq may jump at most this far past the last one accepted."""

HELD_STEPS = 8
"""Frames of this many later steps held give up waiting for a missing step; frames of this
many consecutive steps further ahead than STEP_GAP_S say the world went on past a gap the
bus lost for good (a forged frame far ahead is one, and is put aside)."""

MOTION_SLACK = 1e-6
"""Relative slack on how far a robot may move and turn in one step (float rounding)."""


def _is_step_time(t_s: float, step: int, dt_s: float) -> bool:
    return math.isclose(t_s, step * dt_s, rel_tol=1e-9, abs_tol=1e-9)


Held = TypeVar("Held")


class WorldGate(Generic[Held]):
    """Judges step frames and events of one run in the order they arrive (one thread).

    A frame that skips a step is held until the step before it comes (the world's own frames
    come in order, but a forger's can overtake them on another link), or until frames of
    HELD_STEPS later steps are held (a real-time world drops frames): then the earliest held
    step is taken without the motion check. A frame further ahead than STEP_GAP_S is held
    apart until HELD_STEPS consecutive steps are (the world went on past a long gap): then
    they are taken as after a gap, and whatever else was held that far ahead is put aside.
    ``frame`` returns the frames decided by this one, in the order to record them, as (what
    was offered with it, None if accepted else the reason, a short phrase for the counts);
    :meth:`finish` decides what is still held.
    """

    def __init__(self, scenario: Scenario) -> None:
        self.scenario = scenario
        self.n = scenario.n
        self.dt_s = scenario.dt_s
        self.steps = scenario.steps
        self.step_gap = max(1, round(STEP_GAP_S / scenario.dt_s))
        self.last_state: WorldState | None = None
        self.last_event_seq: int | None = None
        self.last_event_step = 0
        self._held: list[tuple[WorldState, Held]] = []
        self._far: list[tuple[WorldState, Held]] = []

    @property
    def last_step(self) -> int | None:
        return None if self.last_state is None else self.last_state.step

    def frame(
        self, frame: WorldStep, state: WorldState, item: Held
    ) -> list[tuple[Held, str | None]]:
        """Offer ``frame`` (whose ``state`` is decoded), with ``item`` to hand back."""
        reason = self._frame_shape(frame, state) or self._target(state) or self._start(state)
        if reason is not None:
            return [(item, reason)]
        if self._too_far(state):
            return self._hold_far(state, item)
        self._held.append((state, item))
        return self._release(final=False)

    def finish(self) -> list[tuple[Held, str | None]]:
        """Decide every frame still held, in step order."""
        far, self._far = self._far, []
        return self._release(final=True) + [(item, TOO_FAR) for _, item in far]

    def _too_far(self, state: WorldState) -> bool:
        last = self.last_step
        return last is not None and state.step > last + self.step_gap

    def _hold_far(self, state: WorldState, item: Held) -> list[tuple[Held, str | None]]:
        """Hold a frame far ahead; once the last HELD_STEPS held are consecutive steps, take
        them as the world's after a gap (the rest held is put aside)."""
        self._far.append((state, item))
        chain = self._far[-HELD_STEPS:]
        steps = [s.step for s, _ in chain]
        put_aside: list[tuple[Held, str | None]] = [
            (held, TOO_FAR) for _, held in self._far[:-HELD_STEPS]
        ]
        self._far = chain
        if len(chain) < HELD_STEPS or steps != list(range(steps[0], steps[0] + HELD_STEPS)):
            return put_aside
        self._far = []
        self._held += chain
        return put_aside + self._release(final=False)

    def _release(self, final: bool) -> list[tuple[Held, str | None]]:
        out: list[tuple[Held, str | None]] = []
        while self._held:
            last = self.last_step
            if last is not None:
                behind = [h for h in self._held if h[0].step <= last]
                out.extend((item, _behind(state.step, last)) for state, item in behind)
            ahead = [h for h in self._held if last is None or h[0].step > last]
            steps = {h[0].step for h in ahead}
            gap = last is None or last + 1 not in steps
            if not ahead or (gap and last is not None and not final and len(steps) < HELD_STEPS):
                self._held = ahead
                break
            step = min(steps)
            self._held = [h for h in ahead if h[0].step != step]
            for state, item in (h for h in ahead if h[0].step == step):
                out.append((item, self._take(state, gap)))
        return out

    def _take(self, state: WorldState, gap: bool) -> str | None:
        """Accept ``state`` as the next step unless one of its step was taken already or (right
        after the last one) it moves a robot as its wheels cannot."""
        if self.last_step == state.step:
            return "step frame repeating a step"
        reason = None if gap else self._motion(state)
        if reason is None:
            self.last_state = state
        return reason

    def _target(self, state: WorldState) -> str | None:
        tg = self.scenario.target
        x, y = state.target
        expected = (tg.x + tg.vx_mps * state.t_s, tg.y + tg.vy_mps * state.t_s)
        if not all(math.isclose(a, b, abs_tol=1e-9) for a, b in zip((x, y), expected, strict=True)):
            return "step frame whose TARGET is not where the scenario puts it"
        return None

    def _start(self, state: WorldState) -> str | None:
        """Step 0 has every robot where the scenario starts it (the first frame has no frame
        before it to be checked against)."""
        if state.step != 0:
            return None
        for robot, start in zip(state.robots, self.scenario.robots, strict=True):
            if (robot.x, robot.y, robot.theta) != (start.x, start.y, start.theta):
                return "step frame of step 0 with robots off their start"
        return None

    def _motion(self, state: WorldState) -> str | None:
        """From the last frame to a consecutive one, each robot moves at most |v| dt and turns
        by its wheels' rate x dt, with the wheels this state reports (those it moved with;
        except for a robot lost at this step, whose wheels the world has just stopped)."""
        last = self.last_state
        if last is None:
            return None
        body = self.scenario.body
        reach = 0.5 * body.wheel_radius_m * self.dt_s * (1 + MOTION_SLACK)
        turn = body.wheel_radius_m / (2.0 * body.half_wheelbase_m) * self.dt_s
        for before, after in zip(last.robots, state.robots, strict=True):
            if before.live and not after.live:
                continue  # lost at this step: the world zeroed its wheels after it moved
            moved = math.hypot(after.x - before.x, after.y - before.y)
            if moved > reach * abs(after.phi1_dot + after.phi2_dot) + 1e-9:
                return "step frame moving a robot further than its wheels can"
            expected = turn * (after.phi1_dot - after.phi2_dot)
            if abs(after.theta - before.theta - expected) > MOTION_SLACK * abs(expected) + 1e-9:
                return "step frame turning a robot other than its wheels do"
        return None

    def _frame_shape(self, frame: WorldStep, state: WorldState) -> str | None:
        if len(state.robots) != self.n:
            return f"step frame with {len(state.robots)} robots, not {self.n}"
        if [r.id for r in state.robots] != list(range(1, self.n + 1)):
            return "step frame whose robots are not 1..n in order"
        if state.step != frame.step or state.t_s != frame.t_s:
            return "step frame whose state is of another step"
        if not _is_step_time(frame.t_s, frame.step, self.dt_s):
            return "step frame whose t is not step x dt"
        if not 0 <= frame.step <= self.steps:
            return "step frame outside the run's steps"
        return None

    def event(self, event: WorldEvent) -> str | None:
        """Whether ``event`` fits this run's world: its time, its step, its sequence."""
        if not _is_step_time(event.t_s, event.step, self.dt_s):
            return "event whose t is not step x dt"
        if not 0 <= event.step <= self.steps:
            return "event outside the run's steps"
        last = self.last_step
        if last is not None and event.step > last + self.step_gap:
            return EVENT_AHEAD
        if event.step < self.last_event_step:
            return "event going back in steps"
        seq = self.last_event_seq
        if seq is not None and not seq < event.seq <= seq + EVENT_SEQ_GAP:
            return "event out of sequence"
        self.last_event_seq = event.seq
        self.last_event_step = event.step
        return None


TOO_FAR = "step frame skipping too far ahead"
EVENT_AHEAD = "event ahead of the step frames"
"""Not yet: an event of a step the frames have not come near (they come on their own key, and
after a gap the bus lost, the world's events can be had again before its frames)."""


def _behind(step: int, last: int) -> str:
    return "step frame repeating a step" if step == last else "step frame going back"
