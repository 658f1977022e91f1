from __future__ import annotations

from pathlib import Path

import pytest

from swarm.errors import LaunchError
from swarm.launch import ROUTER_FROM_N, Parts, Placement, make_spec
from swarm.scenario import load_scenario

FIG7 = load_scenario("fig7")


def test_auto_topology_is_a_mesh_for_few_robots_and_a_router_for_many(tmp_path: Path) -> None:
    few = make_spec(FIG7, None, tmp_path)
    many = make_spec(FIG7.with_n(ROUTER_FROM_N), None, tmp_path)
    assert not few.here.router and few.bus().mode == "peer"
    assert many.here.router and many.bus().mode == "client"
    assert many.here.robots == tuple(range(1, ROUTER_FROM_N + 1))
    assert make_spec(FIG7, None, tmp_path, topology="router").here.router
    assert not make_spec(FIG7.with_n(64), None, tmp_path, topology="mesh").here.router


def test_a_split_run_needs_a_shared_run_id_and_a_router(tmp_path: Path) -> None:
    robots = Placement(parts=Parts(robots=(1, 2), world=False, recorder=False))
    with pytest.raises(LaunchError, match="--connect ROUTER_ENDPOINT"):
        make_spec(FIG7, None, tmp_path, "lab", placement=robots)
    dialled = Placement(parts=robots.parts, connect=("tcp/10.0.0.1:7447",))
    with pytest.raises(LaunchError, match="--run-id is needed"):
        make_spec(FIG7, None, tmp_path, placement=dialled)
    spec = make_spec(FIG7, None, tmp_path, "lab", placement=dialled)
    assert spec.here.roles() == ["robot/1", "robot/2"]
    assert spec.bus().connect == ("tcp/10.0.0.1:7447",)
    with pytest.raises(LaunchError, match="--topology"):
        make_spec(FIG7, None, tmp_path, topology="star")
