"""The world's first look at every command heard: which to believe, which to reject and count.

A command is rejected, counted by kind and sender, and never applied when
- its key does not name a robot of the run by its canonical id (``bad_key``);
- it is larger than a command ever is (``oversized``), or does not decode (``malformed``);
- it asks for a wheel speed no robot of the law asks for (``out_of_range``);
- it answers an observation not yet sent to that robot (``future_step``);
- its ``seq`` is not past the robot's high-water mark (``old_seq``), or jumps further than
  the robot's real commands can (``seq_jump``): between two of its commands a robot sends at
  most one per fresh observation, each for a newer step, plus one watchdog stop, so the jump
  from the mark (seq, step) is at most ``2 * (step - mark step) + 1``.
Only an accepted command moves the high-water mark, so a forged huge ``seq`` cannot make the
world drop the robot's real commands as duplicates. A ``seq`` carries the robot's incarnation
in its high bits (``swarm.protocol.messages.first_seq``): the first command of the next
incarnation (a restarted process) starts a fresh mark, whether or not the world saw the
robot's token go; any further incarnation jump is a ``seq_jump``.

Pure: no bus, no threads; ``world/inbox.py`` holds the lock around it.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass

from swarm.errors import MessageError
from swarm.protocol import keys
from swarm.protocol.limits import MAX_COMMAND_BYTES, MAX_WHEEL_RIM_SPEED_MPS
from swarm.protocol.messages import Command, decode_command, first_seq, incarnation_of

REJECTIONS = (
    "bad_key",
    "oversized",
    "malformed",
    "out_of_range",
    "future_step",
    "stale",
    "old_seq",
    "seq_jump",
)
# Distinct senders counted one by one; beyond, the rest share one count (a spray of made-up
# keys must not grow the world's memory).
MAX_SENDERS = 256
OTHER_SENDERS = "others"


@dataclass(frozen=True)
class Rejection:
    kind: str
    sender: str
    detail: str


@dataclass
class _Mark:
    """Per robot: the newest observation step sent to it, and its high-water mark."""

    sent_step: int = -1
    seq: int = 0
    step: int = -1
    before: _Mark | None = None
    """After a rejoin, until its first command is admitted: the mark from before, which the
    same process coming back over a healed link continues (a restarted one counts afresh)."""

    def seq_fault(self, command: Command) -> tuple[str, str] | None:
        """Why ``command``'s seq cannot follow this mark: (kind, detail), or None if it can."""
        if command.seq <= self.seq:
            return "old_seq", f"seq {command.seq} <= {self.seq}, already heard"
        most = 2 * max(0, command.step - self.step) + 1
        if command.seq - self.seq > most:
            jump = command.seq - self.seq
            return "seq_jump", f"seq {command.seq} jumps {jump} past {self.seq}; at most {most}"
        return None


def sender_of_key(key: str) -> str:
    """How a rejection names its sender: ``robot/3``, or the key's robot segment, quoted and cut."""
    parts = key.split("/", 4)
    segment = parts[3] if len(parts) >= 4 else key
    robot_id = keys.robot_id_of_key(key)
    return f"robot/{robot_id}" if robot_id is not None else f"robot/{segment[:24]!r}"


class CommandScreen:
    def __init__(self, n: int, wheel_radius_m: float) -> None:
        self.n = n
        self.max_wheel_rad_s = MAX_WHEEL_RIM_SPEED_MPS / wheel_radius_m
        self._marks = {i: _Mark() for i in range(1, n + 1)}
        self.rejected: Counter[tuple[str, str]] = Counter()

    def counts(self) -> dict[str, int]:
        """Running totals by kind, as ``<kind>_commands``."""
        totals = dict.fromkeys(REJECTIONS, 0)
        for (kind, _), count in self.rejected.items():
            totals[kind] += count
        return {f"{kind}_commands": count for kind, count in totals.items()}

    def reject(self, kind: str, sender: str, detail: str) -> Rejection:
        senders = {s for _, s in self.rejected}
        if sender not in senders and len(senders) >= MAX_SENDERS:
            sender = OTHER_SENDERS
        self.rejected[(kind, sender)] += 1
        return Rejection(kind, sender, detail)

    def robot_of(self, key: str) -> int | None:
        """The run's robot ``key`` belongs to, or None."""
        robot_id = keys.robot_id_of_key(key)
        return robot_id if robot_id is not None and robot_id <= self.n else None

    def sent(self, answers: dict[int, set[int]]) -> None:
        """The world sent these fresh observation steps (before putting them on the bus)."""
        for robot_id, steps in answers.items():
            mark = self._marks[robot_id]
            mark.sent_step = max(mark.sent_step, *steps)

    def rejoin(self, robot_id: int, step: int) -> None:
        """A robot (re)joined at ``step``: a new process counts its steps and sequence numbers
        afresh (from its incarnation's first seq: a restart's comes with the next incarnation),
        the same one (a healed cut) goes on from its mark."""
        old = self._marks[robot_id]
        self._marks[robot_id] = _Mark(
            sent_step=old.sent_step,
            seq=first_seq(incarnation_of(old.seq)),
            step=step - 1,
            before=old.before or old,
        )

    def read(self, key: str, payload: bytes) -> tuple[int, Command] | Rejection:
        """The checks of one command on its own: key, size, decoding, range, step."""
        robot_id = self.robot_of(key)
        if robot_id is None:
            return self.reject(
                "bad_key", sender_of_key(key), f"{key[-48:]!r} is no robot 1..{self.n}"
            )
        sender = f"robot/{robot_id}"
        if len(payload) > MAX_COMMAND_BYTES:
            return self.reject("oversized", sender, f"{len(payload)} bytes > {MAX_COMMAND_BYTES}")
        try:
            command = decode_command(payload)
        except MessageError as exc:
            return self.reject("malformed", sender, str(exc))
        fastest = max(abs(command.phi1_dot), abs(command.phi2_dot))
        if not fastest <= self.max_wheel_rad_s:
            return self.reject(
                "out_of_range",
                sender,
                f"wheel speed {fastest:.4g} rad/s > {self.max_wheel_rad_s:.4g}",
            )
        if command.step > self._marks[robot_id].sent_step:
            return self.reject(
                "future_step", sender, f"step {command.step}: not yet sent to robot {robot_id}"
            )
        return robot_id, command

    def admit(self, robot_id: int, command: Command) -> Rejection | None:
        """The sequence check; an admitted command moves the robot's high-water mark."""
        mark = self._marks[robot_id]
        if incarnation_of(command.seq) == incarnation_of(mark.seq) + 1:
            # a restarted process, whether or not its token was seen to go: it counts afresh
            mark = _Mark(mark.sent_step, first_seq(incarnation_of(command.seq)), command.step - 1)
        fault = mark.seq_fault(command)
        if fault is not None and mark.before is not None and mark.before.seq_fault(command) is None:
            fault = None  # the same process, back over a healed link
        if fault is not None:
            return self.reject(fault[0], f"robot/{robot_id}", fault[1])
        mark.seq, mark.step, mark.before = command.seq, command.step, None
        self._marks[robot_id] = mark
        return None
