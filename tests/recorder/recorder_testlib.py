"""Helpers for the recorder's tests: ports, messages, MCAP reading and a small schema check."""

from __future__ import annotations

import contextlib
import math
import signal
import socket
import struct
import subprocess
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import jsonschema
import zstandard
from mcap.exceptions import McapError
from mcap.reader import NonSeekingReader, make_reader
from mcap.records import Channel, Message, Schema

from swarm.logs.names import stable_topic
from swarm.protocol.messages import RobotPose, WorldState
from swarm.protocol.scenario import Scenario
from world.sim import WorldSim

# What mcap's readers raise on a file cut short: a missing record (EndOfFile, an McapError),
# a record cut inside a fixed-size field (struct.error) or a chunk cut inside its zstd frame.
TRUNCATION_ERRORS = (McapError, struct.error, zstandard.ZstdError)


def free_port() -> int:
    """A TCP port on 127.0.0.1 that nothing listens on right now."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        port: int = s.getsockname()[1]
        return port


def wait_listening(port: int, timeout_s: float) -> bool:
    """Whether something accepts TCP connections on 127.0.0.1:port within the timeout."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        try:
            with socket.create_connection(("127.0.0.1", port), timeout=0.5):
                return True
        except OSError:
            time.sleep(0.05)
    return False


def world_state(step: int, n: int = 8, dt_s: float = 0.005, live: bool = True) -> WorldState:
    """A plausible ground truth at ``step``: n robots on a line, each turning a little."""
    t_s = step * dt_s
    robots = [
        RobotPose(
            id=i,
            x=0.5 * i,
            y=5.0 - 0.1 * t_s,
            theta=-math.pi / 2 + 0.3 * t_s * i,
            phi1_dot=1.0 + i,
            phi2_dot=2.0 - i,
            live=live,
        )
        for i in range(1, n + 1)
    ]
    return WorldState(
        seq=step + 1,
        step=step,
        t_s=t_s,
        robots=robots,
        target=(3.0, 1.5),
        target_velocity=(0.0, 0.0),
        held_commands=0,
        wall_ns=time.time_ns(),
    )


def simulated_states(scenario: Scenario, steps: int) -> list[WorldState]:
    """The ground truth of ``steps`` steps of the world's own simulation, robot i's wheels held
    at (1 + i, 2 - i) rad/s: states that pass the recorder's checks, as the world's do."""
    sim = WorldSim(scenario)
    live = set(range(1, scenario.n + 1))
    for i in live:
        sim.set_wheels(i, 1.0 + i, 2.0 - i)
    states = []
    for _ in range(steps):
        states.append(sim.world_state(sim.step + 1, live, 0))
        sim.integrate()
    return states


@dataclass
class Recorded:
    """Everything in a finished MCAP file."""

    messages: list[tuple[Schema | None, Channel, Message]]
    metadata: dict[str, dict[str, str]]
    summary: Any

    def on(self, topic: str) -> list[Message]:
        """The messages on ``topic``, named by its stable name or by its bus key."""
        return [m for _, c, m in self.messages if c.topic == stable_topic(topic)]

    def channel(self, topic: str) -> Channel:
        return next(c for _, c, _ in self.messages if c.topic == stable_topic(topic))

    def schema(self, topic: str) -> Schema | None:
        return next(s for s, c, _ in self.messages if c.topic == stable_topic(topic))


def read_finished(path: Path) -> Recorded:
    """A complete file, read with the seeking reader (needs the summary and footer)."""
    with path.open("rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        messages = list(reader.iter_messages(log_time_order=False))
        metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
    return Recorded(messages, metadata, summary)


def read_streaming(
    path: Path,
) -> tuple[list[tuple[Schema | None, Channel, Message]], BaseException | None]:
    """Whatever a non-seeking reader gets from a possibly truncated (unfinished) file.

    ``log_time_order=False`` matters: the default sorts, i.e. reads everything before yielding
    anything, so a truncated file would give nothing at all.
    """
    messages: list[tuple[Schema | None, Channel, Message]] = []
    with path.open("rb") as f:
        reader = NonSeekingReader(f)
        try:
            for item in reader.iter_messages(log_time_order=False):
                messages.append(item)
        except TRUNCATION_ERRORS as exc:
            return messages, exc
    return messages, None


def streaming_metadata(path: Path) -> dict[str, dict[str, str]]:
    """The metadata records a non-seeking reader finds before the file ends or breaks off."""
    out: dict[str, dict[str, str]] = {}
    with path.open("rb") as f, contextlib.suppress(*TRUNCATION_ERRORS):
        for record in NonSeekingReader(f).iter_metadata():
            out[record.name] = dict(record.metadata)
    return out


@dataclass
class RecorderProcess:
    popen: subprocess.Popen[bytes]
    output: Path
    port: int
    log_path: Path

    @property
    def endpoint(self) -> str:
        return f"tcp/127.0.0.1:{self.port}"

    def log(self) -> str:
        return self.log_path.read_text(errors="replace")

    def stop(self, sig: int = signal.SIGTERM, timeout_s: float = 20.0) -> int:
        """Send ``sig`` to the recorder and wait for it to exit; its exit code."""
        self.popen.send_signal(sig)
        return self.popen.wait(timeout=timeout_s)


# -- a JSON Schema check for the keywords our schema uses (jsonschema is not a dependency) --


def schema_errors(schema: dict[str, Any], value: Any) -> list[str]:
    """Violations of ``schema`` by ``value`` (empty if it conforms), by the jsonschema package."""
    validator = jsonschema.validators.validator_for(schema)(schema)
    return [f"{error.json_path}: {error.message}" for error in validator.iter_errors(value)]
