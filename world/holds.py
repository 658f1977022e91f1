"""A world held for a process event of the fault plan (lockstep): what the supervisor reports
it carried out, and the wait until the event has settled. Threads, but no Zenoh: the edge
(``world/node.py``) feeds the reports in."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable

from swarm.errors import MessageError
from swarm.protocol.limits import MAX_FAULT_REPORT_BYTES
from swarm.protocol.messages import decode_fault_report
from world.stepping import Hold

HOLD_POLL_S = 0.005
"""How often a world held for a process event looks at the supervisor's reports and tokens."""


class CarriedOut:
    """What the supervisor reports it carried out, as (step, process, action), from its
    reports on ``faults`` (the world's own and anything undecodable are ignored)."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._done: set[tuple[int, str, str]] = set()

    def on_report(self, payload: bytes) -> None:
        if len(payload) > MAX_FAULT_REPORT_BYTES:
            return
        try:
            report = decode_fault_report(payload)
        except MessageError:
            return
        if not report.source.startswith("supervisor"):
            return
        with self._lock:
            self._done.update((report.step, item.key, item.action) for item in report.items)

    def has(self, hold: Hold) -> bool:
        with self._lock:
            return (hold.step, hold.event.target, hold.event.action) in self._done


def wait_until_settled(
    hold: Hold,
    carried_out: CarriedOut,
    alive: Callable[[], set[str]],
    stop: threading.Event,
    timeout_s: float,
) -> bool:
    """Whether ``hold`` settled (reported and shown by the tokens ``alive`` returns) before
    the stop signal or ``timeout_s`` of wall time."""
    deadline = time.monotonic() + timeout_s
    while not hold.settled(carried_out.has(hold), alive()):
        if stop.is_set() or time.monotonic() > deadline:
            return False
        time.sleep(HOLD_POLL_S)
    return True
