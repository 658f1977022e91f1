"""A process's arguments are declared once: what a launcher writes, the process reads back."""

from __future__ import annotations

from pathlib import Path

import pytest

from swarm.bus.args import ECHO, RECORDER, ROBOT, ROUTER, WORLD, ProcessArgs
from swarm.bus.session import BusConfig, bus_config_from_args
from swarm.launch.spec import make_spec
from swarm.launch.supervisor import Supervisor
from swarm.protocol.scenario import load_scenario


def test_a_command_line_parses_back_to_the_values_it_was_built_from() -> None:
    values = {
        "run": "r1",
        "scenario": "fig13",
        "await_roles": ["world", "recorder"],
        "start_timeout": 12.5,
        "id": 3,
        "watchdog_s": 0.25,
        "connect": ["tcp/127.0.0.1:7000"],
        "lowlatency": True,
    }
    args = ROBOT.parse(ROBOT.command("python", **values)[3:])
    for name, value in values.items():
        assert getattr(args, name) == value


def test_a_bus_config_survives_its_trip_through_a_child_command_line() -> None:
    bus = BusConfig(
        mode="client",
        connect=("tcp/10.0.0.1:7447",),
        credentials_file="/tmp/creds",
        lowlatency=True,
    )
    args = WORLD.parse(["--run", "r1", *bus.to_args()])
    assert bus_config_from_args(args, "world") == bus.as_identity("world")


def test_a_launcher_typo_or_a_missing_required_flag_fails_loudly() -> None:
    with pytest.raises(ValueError, match="no such flag: idd"):
        ROBOT.command("python", run="r1", idd=3)
    with pytest.raises(ValueError, match="missing required --id"):
        ROBOT.command("python", run="r1")


@pytest.mark.parametrize("topology", ["mesh", "router"])
def test_every_child_swarm_up_starts_parses_its_command_line(tmp_path: Path, topology: str) -> None:
    spec = make_spec(
        load_scenario("fig7").with_n(2), None, tmp_path, topology=topology, realtime=True
    )
    supervisor = Supervisor(spec)
    by_module: dict[str, ProcessArgs] = {p.module: p for p in (ROBOT, WORLD, RECORDER, ROUTER)}
    for child in supervisor.children:
        process = by_module[child.argv[2]]
        args = process.parse(child.argv[3:])
        assert args.run == spec.run
    robot = ROBOT.parse(supervisor.robots[2].argv[3:])
    assert (robot.id, robot.await_roles) == (2, ["world", "recorder"])
    assert robot.watchdog_s == spec.scenario.observation_timeout_s


def test_the_echo_peer_takes_the_bus_flags() -> None:
    args = ECHO.parse(["--run", "b1", *BusConfig(connect=("tcp/127.0.0.1:1",)).to_args()])
    assert args.connect == ["tcp/127.0.0.1:1"]
