"""A bare echo peer for ``swarm bench``'s baseline: what one Zenoh round trip between two
processes costs with this runtime's bus setup (peer mode, loopback, blocking publishers)."""

from __future__ import annotations

import sys

import zenoh

from swarm.bus.args import ECHO
from swarm.bus.node import Node, nothing, run_node
from swarm.bus.process import wait_until_stopped
from swarm.bus.session import publisher


def ping_key(run: str) -> str:
    return f"swarm/{run}/bench/ping"


def pong_key(run: str) -> str:
    return f"swarm/{run}/bench/pong"


def _echo(node: Node[None]) -> int:
    pong = publisher(node.session, pong_key(node.args.run))

    def echo(sample: zenoh.Sample) -> None:
        pong.put(sample.payload.to_bytes())

    node.session.declare_subscriber(ping_key(node.args.run), echo)
    token = node.session.liveliness().declare_token(f"swarm/{node.args.run}/alive/echo")
    wait_until_stopped(node.stop)
    token.undeclare()
    return 0


def main(argv: list[str] | None = None) -> int:
    return run_node(
        ECHO,
        argv,
        identity=lambda _args: "echo",
        prepare=nothing,
        body=_echo,
        logs_on_bus=False,  # a benchmark peer: nothing but the echoes on the bus
    )


if __name__ == "__main__":
    sys.exit(main())
