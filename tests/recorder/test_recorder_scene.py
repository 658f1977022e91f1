"""The Foxglove views of a world state (/scene, /tf, /robot/<i>/plot): geometry, frames,
stable ids, decoded from the SDK's own schemas as a Foxglove client does; downsampling."""

from __future__ import annotations

import dataclasses
import json
import math
from typing import Any

import pytest

from recorder.recording import SceneSampler
from swarm.foxglove.scene import (
    PLOT_SCHEMA,
    SCENE_SCHEMA,
    TF_SCHEMA,
    ViewChannels,
    frame_transforms,
    robot_frame,
    scene_update,
    sim_time,
)
from swarm.protocol.messages import Telemetry, WorldState
from swarm.protocol.scenario import BUILTIN
from tests.foxglove_decode import decoder
from tests.recorder.recorder_testlib import schema_errors, world_state

FIG13 = BUILTIN["fig13"]
_SCENE = decoder(SCENE_SCHEMA.name, SCENE_SCHEMA.encoding, SCENE_SCHEMA.data)
_TF = decoder(TF_SCHEMA.name, TF_SCHEMA.encoding, TF_SCHEMA.data)


def _decoded(state: WorldState, telemetry: dict[int, Telemetry] | None = None) -> dict[str, Any]:
    return _SCENE(scene_update(state, FIG13, telemetry).encode())


def _entities(update: dict[str, Any]) -> dict[str, dict[str, Any]]:
    return {e["id"]: e for e in update["entities"]}


def _yaw(q: dict[str, float]) -> float:
    assert q["x"] == q["y"] == 0.0
    assert math.hypot(q["z"], q["w"]) == pytest.approx(1.0)
    return 2 * math.atan2(q["z"], q["w"])


def test_entities_have_stable_ids_robots_their_own_frame_the_rest_world() -> None:
    first = _decoded(world_state(0))
    later = _decoded(world_state(200, live=False))
    expected = {f"robot/{i}" for i in range(1, 9)} | {"chain", "target", "obstacle/1", "obstacle/2"}
    assert set(_entities(first)) == set(_entities(later)) == expected
    assert len(first["entities"]) == len(expected)  # no duplicate ids
    for entity in later["entities"]:
        robot = entity["id"].startswith("robot/")
        expected_frame = robot_frame(int(entity["id"].split("/")[1])) if robot else "world"
        assert entity["frame_id"] == expected_frame
        assert entity["timestamp"] == "1970-01-01T00:00:01Z"
        assert entity["lifetime"] == "0s"
    assert first["deletions"] == []


def test_robots_are_cylinders_to_scale_with_heading_arrows_and_labels_in_their_frame() -> None:
    state = world_state(37)
    entities = _entities(_decoded(state))
    for robot in state.robots:
        entity = entities[f"robot/{robot.id}"]
        (body,) = entity["cylinders"]
        assert body["size"] == {
            "x": 2 * FIG13.body.radius_m,
            "y": 2 * FIG13.body.radius_m,
            "z": 0.05,
        }
        assert (body["pose"]["position"]["x"], body["pose"]["position"]["y"]) == (0.0, 0.0)
        (arrow,) = entity["arrows"]
        assert _yaw(arrow["pose"]["orientation"]) == 0.0  # the robot's x axis is its heading
        (label,) = entity["texts"]
        assert label["text"] == f"R{robot.id}"
        meta = {kv["key"]: kv["value"] for kv in entity["metadata"]}
        assert meta["live"] == "true"


def test_transforms_put_each_robot_frame_at_its_pose_and_heading() -> None:
    state = world_state(37)
    transforms = _TF(frame_transforms(state).encode())["transforms"]
    assert [t["child_frame_id"] for t in transforms] == [robot_frame(r.id) for r in state.robots]
    for robot, transform in zip(state.robots, transforms, strict=True):
        assert transform["parent_frame_id"] == "world"
        assert (transform["translation"]["x"], transform["translation"]["y"]) == (robot.x, robot.y)
        yaw = _yaw(transform["rotation"])
        assert math.remainder(yaw - robot.theta, 2 * math.pi) == pytest.approx(0.0, abs=1e-12)
        assert transform["timestamp"] == _decoded(state)["entities"][0]["timestamp"]


def test_telemetry_adds_v_and_d_arrows_in_the_robot_frame_and_plot_rows() -> None:
    state = world_state(3)
    tm = Telemetry(
        seq=1, step=3, t_s=0.015, v_desired=(0.0, 0.2), formation=(3.0, 0.0), role="end",
        target_seen=True, theta_odom_rad=0.0, theta_dot_rad_s=0.0, rx_malformed=0,
        rx_stale=0, rx_duplicate=0,
    )  # fmt: skip
    arrows = _entities(_decoded(state, {1: tm}))["robot/1"]["arrows"]
    assert len(arrows) == 3
    assert _yaw(arrows[1]["pose"]["orientation"]) == pytest.approx(math.pi / 2)
    assert _yaw(arrows[2]["pose"]["orientation"]) == pytest.approx(0.0)
    views = ViewChannels(FIG13).messages(state, {1: tm}, {1: 4})
    rows = {v.topic: json.loads(v.data) for v in views if v.topic.endswith("plot")}
    assert set(rows) == {f"/robot/{i}/plot" for i in range(1, 9)}
    first = rows["/robot/1/plot"]
    assert first["v_desired_mps"] == pytest.approx(0.2)
    assert first["formation_m"] == pytest.approx(3.0)
    assert (first["role"], first["missed_commands"]) == ("end", 4)
    r1 = state.robots[0]
    assert first["distance_to_target_m"] == pytest.approx(
        math.hypot(r1.x - state.target[0], r1.y - state.target[1])
    )
    for row in rows.values():
        assert schema_errors(PLOT_SCHEMA, row) == []
    assert "v_desired_mps" not in rows["/robot/2/plot"]  # no telemetry heard yet


def test_lost_robots_look_different() -> None:
    live = _entities(_decoded(world_state(0, live=True)))["robot/1"]
    lost = _entities(_decoded(world_state(0, live=False)))["robot/1"]
    assert live["cylinders"][0]["color"] != lost["cylinders"][0]["color"]


def test_target_is_a_red_sphere_and_obstacles_grey_cylinders_to_scale() -> None:
    entities = _entities(_decoded(world_state(0)))
    (sphere,) = entities["target"]["spheres"]
    assert sphere["color"] == {"r": 1.0, "g": 0.0, "b": 0.0, "a": 1.0}
    assert (sphere["pose"]["position"]["x"], sphere["pose"]["position"]["y"]) == (3.0, 1.5)
    for k, obstacle in enumerate(FIG13.obstacles, start=1):
        (cylinder,) = entities[f"obstacle/{k}"]["cylinders"]
        assert cylinder["size"]["x"] == cylinder["size"]["y"] == 2 * obstacle.radius_m
        position = cylinder["pose"]["position"]
        assert (position["x"], position["y"]) == (obstacle.x, obstacle.y)
        color = cylinder["color"]
        assert color["r"] == color["g"] == color["b"]


def test_chain_is_a_line_strip_through_r1_to_rn_in_id_order() -> None:
    state = world_state(5)
    shuffled = dataclasses.replace(state, robots=list(reversed(state.robots)))
    (line,) = _entities(_decoded(shuffled))["chain"]["lines"]
    assert line["type"] == "LINE_STRIP"
    assert [(p["x"], p["y"]) for p in line["points"]] == [(r.x, r.y) for r in state.robots]


@pytest.mark.parametrize(
    ("t_s", "expected"),
    [
        (0.0, (0, 0)),
        (1.25, (1, 250_000_000)),
        (0.15000000000000002, (0, 150_000_000)),
        (2.9999999999, (3, 0)),  # rounding carries into sec
        (-1.0, (0, 0)),
        (float("nan"), (0, 0)),
        (1e300, (2**32 - 1, 999_999_999)),
    ],
)
def test_sim_time(t_s: float, expected: tuple[int, int]) -> None:
    stamp = sim_time(t_s)
    assert (stamp.sec, stamp.nsec) == expected


def test_sampler_lets_through_at_most_20_hz_of_simulated_time() -> None:
    sampler = SceneSampler()
    due = [step for step in range(101) if sampler.due(step * 0.005)]
    assert due == list(range(0, 101, 10))
    fine = SceneSampler()
    assert sum(fine.due(step * 0.001) for step in range(1001)) == 21
    coarse = SceneSampler()
    assert all(coarse.due(step * 0.1) for step in range(20))  # slower than 20 Hz: every one


def test_sampler_starts_over_when_time_goes_back() -> None:
    sampler = SceneSampler()
    assert sampler.due(5.0)
    assert not sampler.due(5.01)
    assert sampler.due(0.0)
    assert not sampler.due(0.02)
