"""The ``main()`` every swarm process shares: parse its declared arguments, log under its name,
stop on SIGINT/SIGTERM or when its parent dies, check its run id, prepare what it needs before
the bus (scenario, config), open its one session, run, close the session.

Exit codes: 0 done, 2 bad arguments or no bus (before anything ran), 3 the parts it waited for
never came (:func:`await_parts`), anything else the process's own.
"""

from __future__ import annotations

import argparse
import logging
import threading
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from typing import Generic, TypeVar

import zenoh

from swarm.bus.args import ProcessArgs
from swarm.bus.process import STOP_POLL_S, bind_to_parent, setup_logging, stop_event
from swarm.bus.session import BusConfig, LivelinessWatch, bus_config_from_args, open_session
from swarm.errors import SwarmError
from swarm.protocol import keys

EXIT_BAD_START = 2
EXIT_GAVE_UP = 3

Prepared = TypeVar("Prepared")


@dataclass(frozen=True)
class Node(Generic[Prepared]):
    """What a process's body gets: its arguments, log, stop signal, session, and what its
    ``prepare`` made before the bus was joined."""

    args: argparse.Namespace
    log: logging.Logger
    stop: threading.Event
    session: zenoh.Session
    prepared: Prepared


def run_node(
    process: ProcessArgs,
    argv: Sequence[str] | None,
    *,
    identity: Callable[[argparse.Namespace], str],
    prepare: Callable[[argparse.Namespace], Prepared],
    body: Callable[[Node[Prepared]], int],
    bus: Callable[[argparse.Namespace, str], BusConfig] = bus_config_from_args,
) -> int:
    """Run one process to its exit code. ``identity`` names it in the log and on a secured bus;
    ``prepare`` may raise SwarmError or ValueError for input it cannot take (exit 2, one line
    logged, no session opened)."""
    args = process.parse(argv)
    name = identity(args)
    log = setup_logging(name)
    stop = stop_event()
    bind_to_parent(stop)
    try:
        if process.has("run") and args.run is not None:
            keys.check_run_id(args.run)
        prepared = prepare(args)
        session = open_session(bus(args, name))
    except (SwarmError, ValueError) as exc:
        log.error("%s", exc)
        return EXIT_BAD_START
    try:
        return body(Node(args, log, stop, session, prepared))
    finally:
        session.close()


def nothing(_args: argparse.Namespace) -> None:
    """A ``prepare`` for a process that needs nothing before the bus."""


def await_parts(
    node: Node[Prepared], watch: LivelinessWatch, roles: Iterable[str], *, stopped_exit: int
) -> int | None:
    """Wait up to ``--start-timeout`` for ``roles`` to be alive. None once they all are; else
    the exit code: EXIT_GAVE_UP (one line logged) at the timeout, ``stopped_exit`` if the stop
    signal came first (a part restarted near a run's end may wait for a world that has
    already gone, and must still stop when asked)."""
    wanted = set(roles)
    deadline = time.monotonic() + node.args.start_timeout
    while not node.stop.is_set():
        missing = watch.wait_for(wanted, min(STOP_POLL_S, max(0.0, deadline - time.monotonic())))
        if not missing:
            return None
        if time.monotonic() >= deadline:
            node.log.error(
                "gave up after %.0f s waiting for %s",
                node.args.start_timeout,
                ", ".join(sorted(missing)),
            )
            return EXIT_GAVE_UP
    return stopped_exit
