"""``swarm router``: a Zenoh router, from the Python binding, so that a swarm spread over
several hosts needs nothing else installed. Clients on every host connect to it; its config
file (``deploy/``) carries authentication and access control.
"""

from __future__ import annotations

import argparse
import logging
import threading

import zenoh

from swarm.bus.args import ROUTER
from swarm.bus.node import Node, nothing, run_node
from swarm.bus.process import wait_until_stopped
from swarm.bus.session import BusConfig, open_session

DEFAULT_LISTEN = "tcp/127.0.0.1:7447"


def router_config(
    listen: tuple[str, ...],
    connect: tuple[str, ...] = (),
    config_file: str | None = None,
    lowlatency: bool = False,
) -> BusConfig:
    """``listen`` empty: the config file's endpoints, or DEFAULT_LISTEN without a file."""
    if not listen and config_file is None:
        listen = (DEFAULT_LISTEN,)
    return BusConfig(
        mode="router",
        listen=listen,
        connect=connect,
        config_file=config_file,
        identity="router",
        lowlatency=lowlatency,
    )


def serve(config: BusConfig, stop: threading.Event, log: logging.Logger) -> None:
    """Run the router until ``stop`` is set, logging every session that joins or leaves."""
    session = open_session(config)
    try:
        serve_on(session, config, stop, log)
    finally:
        session.close()


def serve_on(
    session: zenoh.Session, config: BusConfig, stop: threading.Event, log: logging.Logger
) -> None:
    """The router's work on its open ``session``, until ``stop`` is set."""

    def on_transport(event: zenoh.TransportEvent) -> None:
        verb = "joined" if event.kind == zenoh.SampleKind.PUT else "left"
        log.info("%s %s %s", event.transport.whatami, event.transport.zid, verb)

    listener = session.info.declare_transport_events_listener(on_transport)
    endpoints = ", ".join(config.listen) or f"the endpoints of {config.config_file}"
    log.info("router %s listening on %s", session.info.zid(), endpoints)
    wait_until_stopped(stop)
    listener.undeclare()


def _config_from_args(args: argparse.Namespace, _identity: str) -> BusConfig:
    return router_config(
        tuple(args.listen), tuple(args.connect), args.zenoh_config, args.lowlatency
    )


def _serve(node: Node[None]) -> int:
    serve_on(node.session, _config_from_args(node.args, "router"), node.stop, node.log)
    return 0


def main(argv: list[str] | None = None) -> int:
    return run_node(
        ROUTER,
        argv,
        identity=lambda _args: "router",
        prepare=nothing,
        body=_serve,
        bus=_config_from_args,
    )


if __name__ == "__main__":
    raise SystemExit(main())
