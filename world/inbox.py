"""Commands as they arrive, from the bus's callback thread to the world's stepping thread.

In lockstep the inbox is told which (robot, step) answers to wait for; in real time it just
collects everything for the next tick. No Zenoh here: the edge hands over key and payload.
"""

from __future__ import annotations

import logging
import queue
import threading
import time

from swarm.bus.process import RateLimitedLog
from swarm.errors import MessageError
from swarm.protocol import keys
from swarm.protocol.messages import Carried, decode_command
from world.stepping import Received


class CommandInbox:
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

    def counts(self) -> dict[str, int]:
        return {"malformed_commands": self.malformed, "stale_commands": self.stale}

    def on_command(self, key: str, payload: bytes) -> None:
        """One sample on ``robot/*/cmd`` (called on the bus's thread)."""
        robot_id = keys.robot_id_of_key(key)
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
