"""A ``foxglove.SceneUpdate`` (JSON) of one WorldState: a pure function, no I/O.

Everything is in frame ``world`` (the scenario's static frame, z up, metres). Every update is
complete (robots, chain, TARGET and the obstacles), so Foxglove shows the whole scene at any
seek position, and every entity has a stable id so each update replaces the previous one:

- ``robot/<i>``: a cylinder (diameter 2 * body.radius_m, height 0.05 m), a heading arrow and
  the label ``R<i>``; grey when the robot has lost its liveliness token;
- ``chain``: a line strip through R1 .. Rn in id order;
- ``target``: a red sphere and the label ``TARGET``;
- ``obstacle/<k>``: a grey cylinder of the obstacle's radius, k = 1, 2, ... in scenario order.

The entity timestamp is simulated time ``t_s``.
"""

from __future__ import annotations

import json
import math
from typing import Any

from swarm.foxglove.scene_schema import LINE_STRIP
from swarm.protocol.messages import RobotPose, WorldState
from swarm.protocol.scenario import Obstacle, Scenario

FRAME_ID = "world"
ROBOT_HEIGHT_M = 0.05
OBSTACLE_HEIGHT_M = 0.2
TARGET_DIAMETER_M = 0.1
LABEL_FONT_PX = 14.0
CHAIN_THICKNESS_PX = 2.0
MAX_SEC = 2**32 - 1  # Foxglove times are uint32 seconds

Json = dict[str, Any]

ROBOT_COLOR = {"r": 0.15, "g": 0.45, "b": 0.95, "a": 1.0}
LOST_ROBOT_COLOR = {"r": 0.45, "g": 0.45, "b": 0.45, "a": 0.6}
HEADING_COLOR = {"r": 1.0, "g": 0.85, "b": 0.1, "a": 1.0}
CHAIN_COLOR = {"r": 0.2, "g": 0.8, "b": 0.3, "a": 0.9}
TARGET_COLOR = {"r": 1.0, "g": 0.0, "b": 0.0, "a": 1.0}
OBSTACLE_COLOR = {"r": 0.5, "g": 0.5, "b": 0.5, "a": 0.8}
LABEL_COLOR = {"r": 1.0, "g": 1.0, "b": 1.0, "a": 1.0}

_IDENTITY = {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}
_FOREVER = {"sec": 0, "nsec": 0}


def sim_time(t_s: float) -> Json:
    """``t_s`` as a Foxglove time ``{sec, nsec}``, clamped to what a uint32 ``sec`` holds."""
    if not t_s > 0.0:  # also NaN
        return {"sec": 0, "nsec": 0}
    if t_s >= MAX_SEC + 1:
        return {"sec": MAX_SEC, "nsec": 999_999_999}
    sec = int(t_s)
    nsec = round((t_s - sec) * 1e9)
    if nsec >= 1_000_000_000:
        sec, nsec = sec + 1, nsec - 1_000_000_000
    return {"sec": min(sec, MAX_SEC), "nsec": nsec}


def _yaw(theta: float) -> Json:
    half = 0.5 * theta
    return {"x": 0.0, "y": 0.0, "z": math.sin(half), "w": math.cos(half)}


def _pose(x: float, y: float, z: float, orientation: Json = _IDENTITY) -> Json:
    return {"position": {"x": x, "y": y, "z": z}, "orientation": orientation}


def _label(text: str, x: float, y: float, z: float) -> Json:
    return {
        "pose": _pose(x, y, z),
        "billboard": True,
        "font_size": LABEL_FONT_PX,
        "scale_invariant": True,
        "color": LABEL_COLOR,
        "text": text,
    }


def _entity(
    entity_id: str,
    timestamp: Json,
    *,
    metadata: dict[str, str] | None = None,
    arrows: list[Json] | None = None,
    spheres: list[Json] | None = None,
    cylinders: list[Json] | None = None,
    lines: list[Json] | None = None,
    texts: list[Json] | None = None,
) -> Json:
    return {
        "timestamp": timestamp,
        "frame_id": FRAME_ID,
        "id": entity_id,
        "lifetime": _FOREVER,
        "frame_locked": False,
        "metadata": [{"key": k, "value": v} for k, v in (metadata or {}).items()],
        "arrows": arrows or [],
        "cubes": [],
        "spheres": spheres or [],
        "cylinders": cylinders or [],
        "lines": lines or [],
        "triangles": [],
        "texts": texts or [],
        "models": [],
    }


def _robot(robot: RobotPose, radius_m: float, timestamp: Json) -> Json:
    body = {
        "pose": _pose(robot.x, robot.y, 0.5 * ROBOT_HEIGHT_M),
        "size": {"x": 2.0 * radius_m, "y": 2.0 * radius_m, "z": ROBOT_HEIGHT_M},
        "bottom_scale": 1.0,
        "top_scale": 1.0,
        "color": ROBOT_COLOR if robot.live else LOST_ROBOT_COLOR,
    }
    heading = {
        "pose": _pose(robot.x, robot.y, ROBOT_HEIGHT_M + 0.005, _yaw(robot.theta)),
        "shaft_length": 1.2 * radius_m,
        "shaft_diameter": 0.25 * radius_m,
        "head_length": 0.8 * radius_m,
        "head_diameter": 0.6 * radius_m,
        "color": HEADING_COLOR,
    }
    metadata = {
        "theta_rad": f"{robot.theta:.4f}",
        "phi1_dot_rad_s": f"{robot.phi1_dot:.4f}",
        "phi2_dot_rad_s": f"{robot.phi2_dot:.4f}",
        "live": "true" if robot.live else "false",
    }
    label = _label(f"R{robot.id}", robot.x, robot.y, ROBOT_HEIGHT_M + 2.0 * radius_m)
    return _entity(
        f"robot/{robot.id}",
        timestamp,
        metadata=metadata,
        arrows=[heading],
        cylinders=[body],
        texts=[label],
    )


def _obstacle(k: int, obstacle: Obstacle, timestamp: Json) -> Json:
    diameter = 2.0 * obstacle.radius_m
    cylinder = {
        "pose": _pose(obstacle.x, obstacle.y, 0.5 * OBSTACLE_HEIGHT_M),
        "size": {"x": diameter, "y": diameter, "z": OBSTACLE_HEIGHT_M},
        "bottom_scale": 1.0,
        "top_scale": 1.0,
        "color": OBSTACLE_COLOR,
    }
    return _entity(
        f"obstacle/{k}",
        timestamp,
        cylinders=[cylinder],
        metadata={"radius_m": f"{obstacle.radius_m:g}"},
    )


def scene_update(state: WorldState, scenario: Scenario) -> Json:
    """The whole scene at ``state.t_s`` as a ``foxglove.SceneUpdate`` (a JSON-ready dict)."""
    stamp = sim_time(state.t_s)
    radius = scenario.body.radius_m
    robots = sorted(state.robots, key=lambda r: r.id)
    entities = [_robot(r, radius, stamp) for r in robots]
    chain = {
        "type": LINE_STRIP,
        "pose": _pose(0.0, 0.0, 0.0),
        "thickness": CHAIN_THICKNESS_PX,
        "scale_invariant": True,
        "points": [{"x": r.x, "y": r.y, "z": 0.5 * ROBOT_HEIGHT_M} for r in robots],
        "color": CHAIN_COLOR,
        "colors": [],
        "indices": [],
    }
    entities.append(_entity("chain", stamp, lines=[chain]))
    tx, ty = state.target
    target = {
        "pose": _pose(tx, ty, 0.5 * TARGET_DIAMETER_M),
        "size": {"x": TARGET_DIAMETER_M, "y": TARGET_DIAMETER_M, "z": TARGET_DIAMETER_M},
        "color": TARGET_COLOR,
    }
    vx, vy = state.target_velocity
    entities.append(
        _entity(
            "target",
            stamp,
            spheres=[target],
            texts=[_label("TARGET", tx, ty, 1.5 * TARGET_DIAMETER_M + 0.05)],
            metadata={"vx_mps": f"{vx:g}", "vy_mps": f"{vy:g}"},
        )
    )
    entities.extend(_obstacle(k, o, stamp) for k, o in enumerate(scenario.obstacles, start=1))
    return {"deletions": [], "entities": entities}


def encode_scene(update: Json) -> bytes:
    """Compact JSON; raises ValueError on a NaN or infinity (decoded states have none)."""
    return json.dumps(update, separators=(",", ":"), allow_nan=False).encode()
