"""The world's edge while it holds for a process event, without a bus: which reports count as
the supervisor's, and a hold that ends on its report and tokens, its stop signal or its
time limit (never hangs)."""

from __future__ import annotations

import threading

from swarm.protocol.faults import ProcessEvent
from swarm.protocol.limits import MAX_FAULT_REPORT_BYTES
from swarm.protocol.messages import FaultItem, FaultReport
from world.holds import CarriedOut, wait_until_settled
from world.stepping import Hold

KILL = Hold(0, ProcessEvent("kill", "robot/4", 5.0), 1000)


def _report(source: str, step: int, key: str = "robot/4", action: str = "kill") -> bytes:
    items = [FaultItem(key, action, detail="fault plan")]
    return FaultReport(seq=1, step=step, t_s=step * 0.005, source=source, items=items).encode()


def test_only_a_supervisors_report_of_that_event_at_that_step_counts():
    done = CarriedOut()
    done.on_report(_report("world", 1000))  # the world's own faults on the links
    done.on_report(_report("supervisor", 999))
    done.on_report(_report("supervisor", 1000, key="robot/3"))
    done.on_report(_report("supervisor", 1000, action="restart"))
    done.on_report(b"\x93garbage")
    done.on_report(b"\x00" * (MAX_FAULT_REPORT_BYTES + 1))
    assert not done.has(KILL)
    done.on_report(_report("supervisor@host-b", 1000))
    assert done.has(KILL)


def test_a_hold_ends_once_reported_and_the_token_is_gone():
    done = CarriedOut()
    done.on_report(_report("supervisor", 1000))
    roles = {"world", "robot/4"}
    stop = threading.Event()
    threading.Timer(0.05, lambda: roles.discard("robot/4")).start()
    assert wait_until_settled(KILL, done, lambda: set(roles), stop, timeout_s=30.0)


def test_a_hold_ends_on_the_stop_signal_or_its_time_limit():
    done = CarriedOut()  # the supervisor never reports
    stop = threading.Event()
    assert not wait_until_settled(KILL, done, lambda: {"robot/4"}, stop, timeout_s=0.05)
    stop.set()
    assert not wait_until_settled(KILL, done, lambda: {"robot/4"}, stop, timeout_s=30.0)
