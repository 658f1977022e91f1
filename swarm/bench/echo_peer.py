"""A bare echo peer for ``swarm bench``'s baseline: what one Zenoh round trip between two
processes costs with this runtime's bus setup (peer mode, loopback, blocking publishers)."""

from __future__ import annotations

import argparse
import sys

import zenoh

from swarm.bus.process import bind_to_parent, stop_event
from swarm.bus.session import add_bus_arguments, bus_config_from_args, open_session, publisher


def ping_key(run: str) -> str:
    return f"swarm/{run}/bench/ping"


def pong_key(run: str) -> str:
    return f"swarm/{run}/bench/pong"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m swarm.bench.echo_peer")
    parser.add_argument("--run", required=True)
    add_bus_arguments(parser)
    args = parser.parse_args(argv)
    stop = stop_event()
    bind_to_parent(stop)
    session = open_session(bus_config_from_args(args, "echo"))
    pong = publisher(session, pong_key(args.run))

    def echo(sample: zenoh.Sample) -> None:
        pong.put(sample.payload.to_bytes())

    session.declare_subscriber(ping_key(args.run), echo)
    token = session.liveliness().declare_token(f"swarm/{args.run}/alive/echo")
    stop.wait()
    token.undeclare()
    session.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
