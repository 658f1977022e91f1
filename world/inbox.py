"""Commands as they arrive, from the bus's callback thread to the world's stepping thread.

Every command first passes ``world/intake.py``'s checks (rejections are counted and logged,
rate-limited, never raised). In lockstep the inbox is told which (robot, step) answers to
wait for; in real time it just collects everything for the next tick. No Zenoh here: the
edge hands over key and payload.
"""

from __future__ import annotations

import logging
import queue
import threading
import time
from collections.abc import Set as AbstractSet

from swarm.bus.process import RateLimitedLog
from swarm.protocol.digest import PayloadDigest
from swarm.protocol.limits import MAX_COMMAND_BYTES
from swarm.protocol.messages import Carried
from swarm.protocol.scenario import Scenario
from world.intake import CommandScreen, Rejection
from world.stepping import Received


class CommandInbox:
    def __init__(self, log: logging.Logger, scenario: Scenario, lockstep: bool) -> None:
        self.lockstep = lockstep
        self._cond = threading.Condition()
        self._screen = CommandScreen(scenario.n, scenario.body.wheel_radius_m)
        self._waiting: dict[int, set[int]] = {}
        self._received: list[Received] = []
        self._heard: list[Carried] = []
        self._stream: queue.SimpleQueue[Received] = queue.SimpleQueue()
        self._bad_input = RateLimitedLog(log)

    def counts(self) -> dict[str, int]:
        """Commands rejected so far, by kind (``malformed_commands``, ``seq_jump_commands``...)."""
        with self._cond:
            return self._screen.counts()

    def rejected(self) -> dict[tuple[str, str], int]:
        """Commands rejected so far, by (kind, sender)."""
        with self._cond:
            return dict(self._screen.rejected)

    def on_command(self, key: str, payload: bytes) -> None:
        """One sample on ``robot/*/cmd`` (called on the bus's thread)."""
        # The frame carries a digest of a payload too large to carry, hashed outside the lock.
        small = len(payload) <= MAX_COMMAND_BYTES
        carried = payload if small else PayloadDigest.of(payload).encode()
        with self._cond:
            rejection = self._take(key, payload, carried)
            if rejection is None:
                return
            count = self._screen.rejected[(rejection.kind, rejection.sender)]
        self._bad_input.warning(
            f"ignored a command ({rejection.kind}, #{count} from {rejection.sender}): "
            f"{rejection.detail}"
        )

    def _take(self, key: str, payload: bytes, carried: bytes) -> Rejection | None:
        verdict = self._screen.read(key, payload)
        robot_id = verdict[0] if isinstance(verdict, tuple) else self._screen.robot_of(key)
        if robot_id is not None:
            self._heard.append((robot_id, carried))
        if isinstance(verdict, Rejection):
            return verdict
        robot_id, command = verdict
        steps = self._waiting.get(robot_id)
        if self.lockstep and (steps is None or command.step not in steps):
            return self._screen.reject("stale", f"robot/{robot_id}", f"step {command.step}")
        rejection = self._screen.admit(robot_id, command)
        if rejection is not None:
            return rejection
        if steps is None:  # real time: everything admitted goes to the next tick
            self._stream.put((robot_id, command))
            return None
        steps.discard(command.step)
        if not steps:
            del self._waiting[robot_id]
        self._received.append((robot_id, command))
        if not self._waiting:
            self._cond.notify()
        return None

    def expect(
        self, answers: dict[int, set[int]], unawaited: AbstractSet[int] = frozenset()
    ) -> None:
        """The fresh steps about to be sent to each robot; in lockstep, the answers awaited
        from all but the ``unawaited`` robots."""
        with self._cond:
            self._screen.sent(answers)
            if self.lockstep:
                self._waiting = {
                    robot: set(steps)
                    for robot, steps in answers.items()
                    if steps and robot not in unawaited
                }
                self._received = []

    def follow(self, lost: list[int], joined: list[int], step: int) -> None:
        """Stop waiting for robots that went away; count afresh for those (re)joined."""
        with self._cond:
            for robot_id in lost:
                self._waiting.pop(robot_id, None)
            for robot_id in joined:
                self._screen.rejoin(robot_id, step)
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
