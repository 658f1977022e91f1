"""When the fault plan's process events are due.

In lockstep, a robot's kill or restart (and the recorder's kill) is carried out when the world
asks for it (its ``awaiting_fault`` event, at the event's step; the world holds until the
report on ``faults`` and the tokens show it done), so they replay bit for bit. The rest (real
time, the world's own events, a recorder's restart) are carried out on the wall clock once
``world/clock`` shows their simulated time (or, a recorder restart in lockstep, once the world
is seen waiting for its recorder).
"""

from __future__ import annotations

from swarm.launch.spec import RunSpec
from swarm.launch.supervisor import Supervisor
from swarm.protocol.faults import ProcessEvent


class PendingEvents:
    """The plan's process events still to do, in time order, with their index in the plan."""

    def __init__(self, spec: RunSpec) -> None:
        events = spec.scenario.faults.events
        self.pending = sorted(enumerate(events), key=lambda item: item[1].at_s)
        self.lockstep = not spec.realtime
        self.recorder_awaited = spec.record

    def due(self, supervisor: Supervisor) -> list[tuple[ProcessEvent, int | None]]:
        """The events to carry out now, each with the step the world holds at for it (None:
        one on the wall clock)."""
        out: list[tuple[ProcessEvent, int | None]] = []
        for index, event in list(self.pending):
            child = supervisor.child_named(event.target)
            if child is None:  # another host's supervisor carries it out
                self.pending.remove((index, event))
                continue
            if self.lockstep and event.held_for(self.recorder_awaited):
                if index in supervisor.asked_events:
                    out.append((event, supervisor.asked_events[index]))
                    self.pending.remove((index, event))
                continue
            # Lockstep holds simulated time while the recorder is down, so a recorder restart
            # cannot wait for its at_s: it happens as soon as the world is seen waiting.
            held = (
                event.target == "recorder"
                and event.action == "restart"
                and not child.running()
                and supervisor.sim_held_s() > 0.2
            )
            if supervisor.sim_t_s >= event.at_s or held:
                out.append((event, None))
                self.pending.remove((index, event))
        return out
