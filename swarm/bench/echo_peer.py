"""The bare peers of ``swarm bench``, with this runtime's bus setup (its modes, links,
security and blocking publishers) and nothing else:

- the echo (``--robot 0``): puts every ping back as a pong, for the baseline round trip;
- a bare robot (``--robot I``): answers each of robot I's observations with one command, as
  robot I, decoding and encoding the runtime's real messages but running no control law: the
  robot side of the floor a lockstep step costs (measure.measure_floor).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable

import zenoh

from swarm.bench.payloads import typical_command
from swarm.bus.args import ECHO
from swarm.bus.node import Node, nothing, run_node
from swarm.bus.process import wait_until_stopped
from swarm.bus.session import publisher
from swarm.errors import MessageError
from swarm.protocol import keys
from swarm.protocol.messages import decode_observation


def ping_key(run: str) -> str:
    return f"swarm/{run}/bench/ping"


def pong_key(run: str) -> str:
    return f"swarm/{run}/bench/pong"


def _identity(args: argparse.Namespace) -> str:
    return keys.robot_identity(args.robot) if args.robot else "echo"


def answer_observation(payload: bytes) -> bytes | None:
    """A bare robot's reply: the command for the observation's step (None if malformed)."""
    try:
        observation = decode_observation(payload)
    except MessageError:
        return None
    return typical_command(observation.step, observation.t_s)


def _serve(node: Node[None]) -> int:
    run, robot = node.args.run, node.args.robot
    if robot:
        listen, reply = keys.robot_obs(run, robot), keys.robot_cmd(run, robot)
        role = keys.alive_robot(robot)
        answer: Callable[[bytes], bytes | None] = answer_observation
    else:
        listen, reply, role = ping_key(run), pong_key(run), "echo"
        answer = bytes
    out = publisher(node.session, reply)

    def on_sample(sample: zenoh.Sample) -> None:
        payload = answer(sample.payload.to_bytes())
        if payload is not None:
            out.put(payload)

    node.session.declare_subscriber(listen, on_sample)
    token = node.session.liveliness().declare_token(keys.alive(run, role))
    wait_until_stopped(node.stop)
    token.undeclare()
    return 0


def main(argv: list[str] | None = None) -> int:
    return run_node(
        ECHO,
        argv,
        identity=_identity,
        prepare=nothing,
        body=_serve,
        logs_on_bus=False,  # a benchmark peer: nothing but its answers on the bus
    )


if __name__ == "__main__":
    sys.exit(main())
