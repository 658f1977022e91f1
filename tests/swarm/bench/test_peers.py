"""The bench's bare robot answers like a robot, and its CPU hogs never outlive their block."""

from __future__ import annotations

from pathlib import Path

import pytest

from swarm.bench.echo_peer import answer_observation
from swarm.bench.payloads import typical_observation
from swarm.bench.processes import cpu_hogs
from swarm.protocol.messages import decode_command


def test_a_bare_robot_answers_an_observation_with_a_command_for_its_step() -> None:
    reply = answer_observation(typical_observation(step=41))
    assert reply is not None
    command = decode_command(reply)
    assert command.step == 41 and command.telemetry is not None


def test_a_bare_robot_ignores_a_malformed_observation() -> None:
    assert answer_observation(b"\xc1 not msgpack") is None


def test_cpu_hogs_are_killed_when_the_block_fails() -> None:
    with pytest.raises(RuntimeError), cpu_hogs(2) as pids:
        assert all(Path(f"/proc/{pid}").exists() for pid in pids)
        raise RuntimeError("a measurement failed")
    assert len(pids) == 2
    assert not any(Path(f"/proc/{pid}").exists() for pid in pids)
