"""Messages held back by the fault plan until their due time, released in a fixed order."""

from __future__ import annotations

import heapq
from typing import Generic, TypeVar

Item = TypeVar("Item")


class DelayLine(Generic[Item]):
    """A priority queue by due time; ties keep insertion order, so release is deterministic."""

    def __init__(self) -> None:
        self._heap: list[tuple[float, int, Item]] = []
        self._order = 0

    def push(self, due: float, item: Item) -> None:
        self._order += 1
        heapq.heappush(self._heap, (due, self._order, item))

    def pop_due(self, now: float) -> list[Item]:
        out = []
        while self._heap and self._heap[0][0] <= now:
            out.append(heapq.heappop(self._heap)[2])
        return out

    def __len__(self) -> int:
        return len(self._heap)
