"""The /scene SceneUpdate: geometry, stable ids, schema conformance, downsampling."""

from __future__ import annotations

import dataclasses
import json
import math
from typing import Any

import pytest

from recorder.recording import SceneSampler
from swarm.foxglove.scene import encode_scene, scene_update, sim_time
from swarm.foxglove.scene_schema import LINE_STRIP, SCENE_UPDATE_SCHEMA, schema_bytes
from swarm.protocol.scenario import BUILTIN
from tests.recorder.recorder_testlib import schema_errors, world_state

FIG13 = BUILTIN["fig13"]


def _entities(update: dict[str, Any]) -> dict[str, dict[str, Any]]:
    return {e["id"]: e for e in update["entities"]}


def test_entities_have_stable_ids_and_the_world_frame() -> None:
    first = scene_update(world_state(0), FIG13)
    later = scene_update(world_state(200, live=False), FIG13)
    expected = {f"robot/{i}" for i in range(1, 9)} | {"chain", "target", "obstacle/1", "obstacle/2"}
    assert set(_entities(first)) == set(_entities(later)) == expected
    assert len(first["entities"]) == len(expected)  # no duplicate ids
    for entity in later["entities"]:
        assert entity["frame_id"] == "world"
        assert entity["timestamp"] == sim_time(1.0)
        assert entity["lifetime"] == {"sec": 0, "nsec": 0}
    assert first["deletions"] == []


def test_robots_are_cylinders_to_scale_with_heading_arrows_and_labels() -> None:
    state = world_state(37)
    entities = _entities(scene_update(state, FIG13))
    for robot in state.robots:
        entity = entities[f"robot/{robot.id}"]
        (body,) = entity["cylinders"]
        assert body["size"] == {
            "x": 2 * FIG13.body.radius_m,
            "y": 2 * FIG13.body.radius_m,
            "z": 0.05,
        }
        assert body["pose"]["position"]["x"] == robot.x
        assert body["pose"]["position"]["y"] == robot.y
        (arrow,) = entity["arrows"]
        q = arrow["pose"]["orientation"]
        assert q["x"] == q["y"] == 0.0
        assert math.hypot(q["z"], q["w"]) == pytest.approx(1.0)
        yaw = 2 * math.atan2(q["z"], q["w"])
        assert math.remainder(yaw - robot.theta, 2 * math.pi) == pytest.approx(0.0, abs=1e-12)
        (label,) = entity["texts"]
        assert label["text"] == f"R{robot.id}"
        meta = {kv["key"]: kv["value"] for kv in entity["metadata"]}
        assert meta["live"] == "true"


def test_lost_robots_look_different() -> None:
    live = _entities(scene_update(world_state(0, live=True), FIG13))["robot/1"]
    lost = _entities(scene_update(world_state(0, live=False), FIG13))["robot/1"]
    assert live["cylinders"][0]["color"] != lost["cylinders"][0]["color"]


def test_target_is_a_red_sphere_and_obstacles_grey_cylinders_to_scale() -> None:
    entities = _entities(scene_update(world_state(0), FIG13))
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
    (line,) = _entities(scene_update(shuffled, FIG13))["chain"]["lines"]
    assert line["type"] == LINE_STRIP
    assert [(p["x"], p["y"]) for p in line["points"]] == [(r.x, r.y) for r in state.robots]


def test_updates_conform_to_our_schema_and_encode_as_json() -> None:
    assert json.loads(schema_bytes()) == SCENE_UPDATE_SCHEMA
    for scenario in (FIG13, BUILTIN["fig7"]):
        update = scene_update(world_state(3), scenario)
        assert schema_errors(SCENE_UPDATE_SCHEMA, update) == []
        assert json.loads(encode_scene(update)) == update
    broken = scene_update(world_state(3), FIG13)
    del broken["entities"][0]["arrows"][0]["head_length"]
    broken["entities"][1]["frame_id"] = 7
    assert len(schema_errors(SCENE_UPDATE_SCHEMA, broken)) == 2  # the checker does check


def test_schema_is_valid_json_schema_when_jsonschema_is_installed() -> None:
    jsonschema = pytest.importorskip("jsonschema")
    jsonschema.Draft7Validator.check_schema(SCENE_UPDATE_SCHEMA)
    jsonschema.validate(scene_update(world_state(3), FIG13), SCENE_UPDATE_SCHEMA)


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
    assert (stamp["sec"], stamp["nsec"]) == expected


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
