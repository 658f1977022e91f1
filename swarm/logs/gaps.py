"""What a recording lacks of what the world sent: the steps, event and fault-report sequence
numbers the recorder knows were sent (they come numbered, and the world tells its last step)
but never got, not even when it asked again for them.

The recorder writes them in the ``gaps`` metadata record of a finished file, one entry per
stream (``world/state``, ``world/event``, ``faults from <source>``) as ranges: ``"210, 305-309"``.
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

from mcap.reader import SeekingReader

from swarm.logs.mcapfile import TRUNCATION_ERRORS, summary_intact

GAPS_METADATA = "gaps"
_UNREADABLE: tuple[type[BaseException], ...] = (*TRUNCATION_ERRORS, OSError)
STATES = "world/state"
EVENTS = "world/event"
FAULTS_FROM = "faults from "
"""The entry of one source's fault reports: ``faults from supervisor@a``."""

Ranges = list[tuple[int, int]]
"""Inclusive (first, last) pairs, in order, not touching each other."""


class Tally:
    """The numbers of one stream seen so far (in any order, repeats allowed): the first, the
    last, and the holes between them."""

    def __init__(self) -> None:
        self.first: int | None = None
        self.last: int | None = None
        self._holes: Ranges = []

    def see(self, number: int) -> None:
        if self.first is None or self.last is None:
            self.first = self.last = number
        elif number > self.last:
            if number > self.last + 1:
                self._holes.append((self.last + 1, number - 1))
            self.last = number
        elif number < self.first:
            if number < self.first - 1:
                self._holes.insert(0, (number + 1, self.first - 1))
            self.first = number
        else:
            self._fill(number)

    def _fill(self, number: int) -> None:
        for k, (lo, hi) in enumerate(self._holes):
            if lo <= number <= hi:
                parts = [(lo, number - 1), (number + 1, hi)]
                self._holes[k : k + 1] = [(a, b) for a, b in parts if a <= b]
                return

    def missing(self, expected_first: int | None, expected_last: int | None) -> Ranges:
        """The holes, and what lies between ``expected_first`` and the first seen and between
        the last seen and ``expected_last`` (None: nothing expected there)."""
        if self.first is None or self.last is None:
            if expected_first is None or expected_last is None or expected_last < expected_first:
                return []
            return [(expected_first, expected_last)]
        out: Ranges = []
        if expected_first is not None and expected_first < self.first:
            out.append((expected_first, self.first - 1))
        out += self._holes
        if expected_last is not None and expected_last > self.last:
            out.append((self.last + 1, expected_last))
        return out


def count(ranges: Ranges) -> int:
    return sum(hi - lo + 1 for lo, hi in ranges)


def format_ranges(ranges: Ranges) -> str:
    """``[(210, 210), (305, 309)]`` as ``"210, 305-309"``."""
    return ", ".join(str(lo) if lo == hi else f"{lo}-{hi}" for lo, hi in ranges)


def parse_ranges(text: str) -> Ranges:
    """:func:`format_ranges` read back; ValueError for anything else."""
    out: Ranges = []
    for part in text.split(","):
        lo, sep, hi = part.strip().partition("-")
        first, last = int(lo), int(hi) if sep else int(lo)
        if last < first or first < 0 or (out and first <= out[-1][1] + 1):
            raise ValueError(f"{text!r}: not ranges in order")
        out.append((first, last))
    return out


def without(ranges: Ranges, held: Iterable[int]) -> Ranges:
    """The numbers of ``ranges`` (in any order, overlapping) that are not in ``held``, as
    ranges; the cost grows with how many are held, not with how wide the ranges are."""
    merged: Ranges = []
    for lo, hi in sorted(r for r in ranges if r[0] <= r[1]):
        if merged and lo <= merged[-1][1] + 1:
            merged[-1] = (merged[-1][0], max(merged[-1][1], hi))
        else:
            merged.append((lo, hi))
    out: Ranges = []
    numbers = sorted(set(held))
    k = 0
    for lo, hi in merged:
        while k < len(numbers) and numbers[k] < lo:
            k += 1
        start = lo
        while k < len(numbers) and numbers[k] <= hi:
            if numbers[k] > start:
                out.append((start, numbers[k] - 1))
            start = numbers[k] + 1
            k += 1
        if start <= hi:
            out.append((start, hi))
    return out


def describe(gaps: dict[str, str]) -> str:
    """One phrase for a ``gaps`` record: ``world/state steps 210, 305-309 (6); world/event
    seq 2-5 (4)``."""
    parts = []
    for stream, text in gaps.items():
        what = "steps" if stream == STATES else "seq"
        try:
            counted = f" ({count(parse_ranges(text))})"
        except ValueError:
            counted = ""
        parts.append(f"{stream} {what} {text}{counted}")
    return "; ".join(parts)


def recorded_gaps(path: Path) -> dict[str, str]:
    """The ``gaps`` record of a finished recording (empty: it lacks nothing, or it has no
    intact summary to say so: an unfinished file is reported as that)."""
    if not summary_intact(path):
        return {}
    try:
        with path.open("rb") as stream:
            for record in SeekingReader(stream).iter_metadata():
                if record.name == GAPS_METADATA:
                    return dict(record.metadata)
    except _UNREADABLE:
        return {}
    return {}
