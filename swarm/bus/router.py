"""``swarm router``: a Zenoh router, from the Python binding, so that a swarm spread over
several hosts needs nothing else installed. Clients on every host connect to it; its config
file (``deploy/``) carries authentication and access control.
"""

from __future__ import annotations

import argparse
import logging
import threading

import zenoh

from swarm.bus.process import bind_to_parent, setup_logging, stop_event
from swarm.bus.session import BusConfig, BusError, open_session

DEFAULT_LISTEN = "tcp/127.0.0.1:7447"
REFUSALS_LOG = (
    "error,zenoh_link_tls=debug,zenoh_transport::unicast::establishment::accept=debug,"
    "zenoh::net::routing::interceptor::access_control=info"
)
"""What a router logs unless RUST_LOG says otherwise: errors, every TLS link it refuses (a
certificate of another CA, none) or accepts, with the certificate's name, every sign-in it
refuses (``Invalid password.``, ``Invalid user.``), and every session whose identity no
access-control subject names. Zenoh 1.10 logs each access-control decision (allowed and
denied alike) only at trace level, and counts none:
``RUST_LOG=error,zenoh::net::routing::interceptor::access_control=trace`` shows them all."""


def router_config(
    listen: tuple[str, ...],
    connect: tuple[str, ...] = (),
    config_file: str | None = None,
    lowlatency: bool = False,
    tls_dir: str | None = None,
    acl_file: str | None = None,
    credentials_file: str | None = None,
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
        tls_dir=tls_dir,
        acl_file=acl_file,
        credentials_file=credentials_file,
    )


def serve(config: BusConfig, stop: threading.Event, log: logging.Logger) -> None:
    """Run the router until ``stop`` is set, logging every session that joins or leaves."""
    session = open_session(config)

    def on_transport(event: zenoh.TransportEvent) -> None:
        verb = "joined" if event.kind == zenoh.SampleKind.PUT else "left"
        log.info("%s %s %s", event.transport.whatami, event.transport.zid, verb)

    try:
        listener = session.info.declare_transport_events_listener(on_transport)
        endpoints = ", ".join(config.listen) or f"the endpoints of {config.config_file}"
        log.info("router %s listening on %s", session.info.zid(), endpoints)
        stop.wait()
        listener.undeclare()
    finally:
        session.close()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m swarm.bus.router", description="A Zenoh router for a multi-host swarm."
    )
    parser.add_argument("--listen", action="append", default=[], metavar="ENDPOINT")
    parser.add_argument(
        "--connect", action="append", default=[], metavar="ENDPOINT", help="other routers"
    )
    parser.add_argument("--zenoh-config", default=None, metavar="FILE")
    parser.add_argument(
        "--run", default=None, help="the run that started it (a label: it serves any run)"
    )
    parser.add_argument(
        "--lowlatency", action="store_true", help="Zenoh's low-latency transport (QoS off)"
    )
    parser.add_argument(
        "--tls", default=None, metavar="DIR", help="ca.pem and router.pem/.key (mutual TLS)"
    )
    parser.add_argument(
        "--credentials", default=None, metavar="FILE", help="user:password lines it checks"
    )
    parser.add_argument(
        "--acl", default=None, metavar="FILE", help="access control (JSON), with --tls or "
        "--credentials"
    )  # fmt: skip
    args = parser.parse_args(argv)
    log = setup_logging("router")
    zenoh.init_log_from_env_or(REFUSALS_LOG)  # before open_session, whose default is quieter
    stop = stop_event()
    bind_to_parent(stop)
    config = router_config(
        tuple(args.listen), tuple(args.connect), args.zenoh_config, args.lowlatency,
        args.tls, args.acl, args.credentials,
    )  # fmt: skip
    try:
        serve(config, stop, log)
    except BusError as exc:
        log.error("%s", exc)
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
