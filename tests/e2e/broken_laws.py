"""Control laws that break the interface, each its own way; imported by robot processes."""

from __future__ import annotations

import math

from swarm.protocol.controller import Decision, Sensed, Setup

RAISES_AT_STEP = 100


class Raises:
    """Drives ahead, then divides by zero at step RAISES_AT_STEP."""

    def __init__(self, setup: Setup) -> None:
        self.setup = setup

    def step(self, sensed: Sensed) -> Decision:
        if sensed.observation.step >= RAISES_AT_STEP:
            return Decision(1.0 / 0.0, 0.0)
        return Decision(5.0, 5.0)


class ReturnsNaN:
    def __init__(self, setup: Setup) -> None:
        pass

    def step(self, sensed: Sensed) -> Decision:
        return Decision(math.nan, 0.0)


class WrongShape:
    def __init__(self, setup: Setup) -> None:
        pass

    def step(self, sensed: Sensed) -> tuple[float, float]:
        return (1.0, 1.0)
