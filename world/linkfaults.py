"""The seeded link-fault engine: what a fault plan does to each message on one link.

Every decision for one link (one key, e.g. ``robot/3/obs``) comes from that link's own random
stream, seeded from the plan's seed and the key, and is taken in message order; so in lockstep
the same scenario, plan and seed give the same decisions, bit for bit, run after run.
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass, field

import numpy as np

from swarm.protocol.faults import FaultPlan, Rule


@dataclass(frozen=True)
class Decision:
    """What happens to one message: one delay (s) per copy delivered; none means dropped."""

    delays_s: tuple[float, ...]
    reasons: tuple[str, ...] = ()

    @property
    def dropped(self) -> bool:
        return not self.delays_s


PASS = Decision((0.0,))


@dataclass
class LinkFaults:
    """Decisions for one link (robot i's obs or cmd), from that link's own random stream."""

    plan: FaultPlan
    robot_id: int
    kind: str
    seed: int
    reorder_slot_s: float
    _rules: list[Rule] = field(init=False)
    _rng: np.random.Generator = field(init=False)
    _burst_bad: dict[int, bool] = field(init=False, default_factory=dict)

    def __post_init__(self) -> None:
        self._rules = [r for r in self.plan.rules if r.matches(self.robot_id, self.kind)]
        stream = zlib.crc32(f"robot/{self.robot_id}/{self.kind}".encode())
        self._rng = np.random.default_rng([self.seed, stream])

    @property
    def idle(self) -> bool:
        return not self._rules and not self.plan.partitions

    def decide(self, t_s: float) -> Decision:
        if self.idle:
            return PASS
        # Every matching rule draws the same six numbers for every message, whatever happens
        # to it, so one rule's setting never shifts another rule's random stream.
        draws = [self._rng.random(6) for _ in self._rules]
        dropped_by: str | None = None
        delay = 0.0
        copies = 1
        reasons: list[str] = []
        for k, (rule, (u_drop, u_burst, u_state, u_jitter, u_dup, u_reorder)) in enumerate(
            zip(self._rules, draws, strict=True)
        ):
            if not rule.active(t_s):
                continue
            burst_lost = self._burst_loses(k, rule, u_state, u_burst)
            if dropped_by is None and burst_lost:
                dropped_by = "burst"
            if dropped_by is None and u_drop < rule.drop:
                dropped_by = "drop"
            if rule.delay_s or rule.jitter_s:
                delay += max(0.0, rule.delay_s + rule.jitter_s * (2.0 * u_jitter - 1.0))
                reasons.append("delay")
            if u_reorder < rule.reorder:
                delay += self.reorder_slot_s
                reasons.append("reorder")
            if u_dup < rule.duplicate:
                copies += 1
                reasons.append("duplicate")
        if any(part.cuts(self.robot_id, t_s) for part in self.plan.partitions):
            return Decision((), ("partition",))
        if dropped_by is not None:
            return Decision((), (dropped_by,))
        return Decision((delay,) * copies, tuple(reasons))

    def _burst_loses(self, k: int, rule: Rule, u_state: float, u_loss: float) -> bool:
        """Rule k's Gilbert-Elliott chain takes its step; whether it loses this message."""
        if rule.burst is None:
            return False
        bad = self._burst_bad.get(k, False)
        bad = (u_state >= rule.burst.p_exit) if bad else (u_state < rule.burst.p_enter)
        self._burst_bad[k] = bad
        return u_loss < (rule.burst.loss_bad if bad else rule.burst.loss_good)
