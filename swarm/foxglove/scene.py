"""What Foxglove shows of one world state, as foxglove-sdk typed messages: pure, no I/O.

The recorder writes these into the run's MCAP and ``swarm up --foxglove`` serves them live;
:class:`ViewChannels` is the one place both take them from, so the two look the same.

- ``/tf`` (``foxglove.FrameTransforms``): ``world`` -> ``robot<i>`` for every robot, at its
  true position and heading, so the transform tree lists every robot and any can be followed;
- ``/scene`` (``foxglove.SceneUpdate``), complete in every update, stable entity ids:
  ``robot/<i>`` in frame ``robot<i>`` (a cylinder of the body's diameter, a heading arrow along
  the robot's x axis, the label ``R<i>``, grey once its liveliness token is lost; with the
  robot's telemetry also its v~ and formation vector d as arrows, in its own frame as the
  robot computed them), and in frame ``world``: ``chain`` (a line strip R1 .. Rn), ``target``
  (a red sphere, ``TARGET``) and ``obstacle/<k>`` (k = 1, 2, ... in scenario order);
- ``/robot/<i>/plot`` (JSON with a JSON Schema): the quantities a researcher plots, see
  :data:`PLOT_SCHEMA`.

Message timestamps are simulated time ``t_s`` (the 3D panel pairs each entity with the
transforms of the same stamp); the MCAP log time is the wall time the state was received.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import foxglove
from foxglove.messages import (
    ArrowPrimitive,
    Color,
    CylinderPrimitive,
    Duration,
    FrameTransform,
    FrameTransforms,
    KeyValuePair,
    LinePrimitive,
    LinePrimitiveLineType,
    Point3,
    Pose,
    Quaternion,
    SceneEntity,
    SceneUpdate,
    SpherePrimitive,
    TextPrimitive,
    Timestamp,
    Vector3,
)

from swarm.logs.names import SCENE_TOPIC, TF_TOPIC, plot_topic
from swarm.protocol.messages import RobotPose, Telemetry, WorldState
from swarm.protocol.scenario import Obstacle, Scenario

FRAME_ID = "world"
ROBOT_HEIGHT_M = 0.05
OBSTACLE_HEIGHT_M = 0.2
TARGET_DIAMETER_M = 0.1
LABEL_FONT_PX = 14.0
CHAIN_THICKNESS_PX = 2.0
MAX_SEC = 2**32 - 1  # Foxglove times are uint32 seconds
VELOCITY_SCALE_S = 0.2
"""A v~ arrow is this many seconds of v~ long (m)."""
FORMATION_SCALE = 0.1
"""A formation-vector arrow is this fraction of d long (m): |d| = 3 draws 0.3 m."""

ROBOT_COLOR = Color(r=0.15, g=0.45, b=0.95, a=1.0)
LOST_ROBOT_COLOR = Color(r=0.45, g=0.45, b=0.45, a=0.6)
HEADING_COLOR = Color(r=1.0, g=0.85, b=0.1, a=1.0)
CHAIN_COLOR = Color(r=0.2, g=0.8, b=0.3, a=0.9)
TARGET_COLOR = Color(r=1.0, g=0.0, b=0.0, a=1.0)
OBSTACLE_COLOR = Color(r=0.5, g=0.5, b=0.5, a=0.8)
LABEL_COLOR = Color(r=1.0, g=1.0, b=1.0, a=1.0)
VELOCITY_COLOR = Color(r=1.0, g=0.3, b=0.9, a=1.0)
FORMATION_COLOR = Color(r=0.1, g=0.9, b=0.9, a=1.0)

Json = dict[str, Any]


def robot_frame(robot_id: int) -> str:
    """Robot i's frame id: ``robot<i>`` (x ahead, z up, origin at the wheel axle's centre)."""
    return f"robot{robot_id}"


def sim_time(t_s: float) -> Timestamp:
    """``t_s`` as a Foxglove time, clamped to what a uint32 ``sec`` holds."""
    if not t_s > 0.0:  # also NaN
        return Timestamp(sec=0, nsec=0)
    if t_s >= MAX_SEC + 1:
        return Timestamp(sec=MAX_SEC, nsec=999_999_999)
    sec = int(t_s)
    nsec = round((t_s - sec) * 1e9)
    if nsec >= 1_000_000_000:
        sec, nsec = sec + 1, nsec - 1_000_000_000
    return Timestamp(sec=min(sec, MAX_SEC), nsec=nsec)


def _yaw(theta: float) -> Quaternion:
    half = 0.5 * theta
    return Quaternion(x=0.0, y=0.0, z=math.sin(half), w=math.cos(half))


def _pose(x: float, y: float, z: float, orientation: Quaternion | None = None) -> Pose:
    return Pose(
        position=Vector3(x=x, y=y, z=z),
        orientation=orientation or Quaternion(x=0.0, y=0.0, z=0.0, w=1.0),
    )


def _label(text: str, x: float, y: float, z: float) -> TextPrimitive:
    return TextPrimitive(
        pose=_pose(x, y, z),
        billboard=True,
        font_size=LABEL_FONT_PX,
        scale_invariant=True,
        color=LABEL_COLOR,
        text=text,
    )


def _metadata(values: Mapping[str, str]) -> list[KeyValuePair]:
    return [KeyValuePair(key=k, value=v) for k, v in values.items()]


def _arrow(vector: tuple[float, float], scale: float, color: Color) -> ArrowPrimitive:
    """An arrow from the robot's origin along ``vector`` (robot frame), ``scale`` m per unit."""
    length = scale * math.hypot(*vector)
    return ArrowPrimitive(
        pose=_pose(0.0, 0.0, 0.08, _yaw(math.atan2(vector[1], vector[0]))),
        shaft_length=max(length - 0.03, 0.0),
        shaft_diameter=0.012,
        head_length=min(0.03, length),
        head_diameter=0.03,
        color=color,
    )


def _robot(robot: RobotPose, radius_m: float, stamp: Timestamp, tm: Telemetry | None) -> Any:
    body = CylinderPrimitive(
        pose=_pose(0.0, 0.0, 0.5 * ROBOT_HEIGHT_M),
        size=Vector3(x=2.0 * radius_m, y=2.0 * radius_m, z=ROBOT_HEIGHT_M),
        bottom_scale=1.0,
        top_scale=1.0,
        color=ROBOT_COLOR if robot.live else LOST_ROBOT_COLOR,
    )
    arrows = [
        ArrowPrimitive(
            pose=_pose(0.0, 0.0, ROBOT_HEIGHT_M + 0.005),
            shaft_length=1.2 * radius_m,
            shaft_diameter=0.25 * radius_m,
            head_length=0.8 * radius_m,
            head_diameter=0.6 * radius_m,
            color=HEADING_COLOR,
        )
    ]
    metadata = {
        "theta_rad": f"{robot.theta:.4f}",
        "phi1_dot_rad_s": f"{robot.phi1_dot:.4f}",
        "phi2_dot_rad_s": f"{robot.phi2_dot:.4f}",
        "live": "true" if robot.live else "false",
    }
    if tm is not None:
        arrows.append(_arrow(tm.v_desired, VELOCITY_SCALE_S, VELOCITY_COLOR))
        arrows.append(_arrow(tm.formation, FORMATION_SCALE, FORMATION_COLOR))
        metadata |= {"role": tm.role, "target_seen": str(tm.target_seen).lower()}
    return SceneEntity(
        timestamp=stamp,
        frame_id=robot_frame(robot.id),
        id=f"robot/{robot.id}",
        lifetime=Duration(sec=0, nsec=0),
        frame_locked=True,
        metadata=_metadata(metadata),
        arrows=arrows,
        cylinders=[body],
        texts=[_label(f"R{robot.id}", 0.0, 0.0, ROBOT_HEIGHT_M + 2.0 * radius_m)],
    )


def _in_world(entity_id: str, stamp: Timestamp, **primitives: Any) -> Any:
    return SceneEntity(
        timestamp=stamp,
        frame_id=FRAME_ID,
        id=entity_id,
        lifetime=Duration(sec=0, nsec=0),
        frame_locked=False,
        **primitives,
    )


def _obstacle(k: int, obstacle: Obstacle, stamp: Timestamp) -> Any:
    diameter = 2.0 * obstacle.radius_m
    cylinder = CylinderPrimitive(
        pose=_pose(obstacle.x, obstacle.y, 0.5 * OBSTACLE_HEIGHT_M),
        size=Vector3(x=diameter, y=diameter, z=OBSTACLE_HEIGHT_M),
        bottom_scale=1.0,
        top_scale=1.0,
        color=OBSTACLE_COLOR,
    )
    metadata = _metadata({"radius_m": f"{obstacle.radius_m:g}"})
    return _in_world(f"obstacle/{k}", stamp, cylinders=[cylinder], metadata=metadata)


def scene_update(
    state: WorldState, scenario: Scenario, telemetry: Mapping[int, Telemetry] | None = None
) -> SceneUpdate:
    """The whole scene at ``state.t_s``; ``telemetry`` (per robot id) adds v~ and d arrows."""
    stamp = sim_time(state.t_s)
    radius = scenario.body.radius_m
    robots = sorted(state.robots, key=lambda r: r.id)
    known = telemetry or {}
    entities = [_robot(r, radius, stamp, known.get(r.id)) for r in robots]
    chain = LinePrimitive(
        type=LinePrimitiveLineType.LineStrip,
        pose=_pose(0.0, 0.0, 0.0),
        thickness=CHAIN_THICKNESS_PX,
        scale_invariant=True,
        points=[Point3(x=r.x, y=r.y, z=0.5 * ROBOT_HEIGHT_M) for r in robots],
        color=CHAIN_COLOR,
    )
    entities.append(_in_world("chain", stamp, lines=[chain]))
    tx, ty = state.target
    target = SpherePrimitive(
        pose=_pose(tx, ty, 0.5 * TARGET_DIAMETER_M),
        size=Vector3(x=TARGET_DIAMETER_M, y=TARGET_DIAMETER_M, z=TARGET_DIAMETER_M),
        color=TARGET_COLOR,
    )
    vx, vy = state.target_velocity
    entities.append(
        _in_world(
            "target",
            stamp,
            spheres=[target],
            texts=[_label("TARGET", tx, ty, 1.5 * TARGET_DIAMETER_M + 0.05)],
            metadata=_metadata({"vx_mps": f"{vx:g}", "vy_mps": f"{vy:g}"}),
        )
    )
    entities.extend(_obstacle(k, o, stamp) for k, o in enumerate(scenario.obstacles, start=1))
    return SceneUpdate(deletions=[], entities=entities)


def frame_transforms(state: WorldState) -> FrameTransforms:
    """``world`` -> ``robot<i>`` for every robot of ``state``: its position and heading."""
    stamp = sim_time(state.t_s)
    return FrameTransforms(
        transforms=[
            FrameTransform(
                timestamp=stamp,
                parent_frame_id=FRAME_ID,
                child_frame_id=robot_frame(r.id),
                translation=Vector3(x=r.x, y=r.y, z=0.0),
                rotation=_yaw(r.theta),
            )
            for r in sorted(state.robots, key=lambda r: r.id)
        ]
    )


def _number(description: str) -> Json:
    return {"type": "number", "description": description}


PLOT_SCHEMA: Json = {
    "title": "swarm.RobotPlot",
    "description": "One robot's plottable quantities at one world state",
    "type": "object",
    "properties": {
        "t_s": _number("simulated time (s)"),
        "step": {"type": "integer", "description": "world step"},
        "distance_to_target_m": _number("ground-truth distance from the robot to TARGET (m)"),
        "wheel1_rad_s": _number("wheel 1 speed applied over this step (rad/s)"),
        "wheel2_rad_s": _number("wheel 2 speed applied over this step (rad/s)"),
        "live": {"type": "boolean", "description": "the robot's liveliness token is up"},
        "missed_commands": {
            "type": "integer",
            "description": "steps so far whose world frame sent this robot an observation "
            "but carried no command of it",
        },
        "v_desired_mps": _number("|v~|, the desired speed of eq. (1) (m/s); null: no telemetry"),
        "v_desired_x_mps": _number("v~ along the robot's x axis (m/s)"),
        "v_desired_y_mps": _number("v~ along the robot's y axis (m/s)"),
        "formation_x_m": _number("formation vector d along the robot's x axis (m)"),
        "formation_y_m": _number("formation vector d along the robot's y axis (m)"),
        "formation_m": _number("|d| (m)"),
        "role": {"type": "string", "description": "the robot's place in the chain"},
        "target_seen": {"type": "boolean", "description": "TARGET was in sight"},
    },
    "required": ["t_s", "step", "distance_to_target_m", "wheel1_rad_s", "wheel2_rad_s"],
}
"""The JSON Schema of ``/robot/<i>/plot``; the telemetry fields are absent until the robot's
first command with telemetry is heard."""


def robot_plot(state: WorldState, robot: RobotPose, tm: Telemetry | None, missed: int) -> Json:
    """Robot ``robot``'s row of :data:`PLOT_SCHEMA` at ``state``."""
    tx, ty = state.target
    row: Json = {
        "t_s": state.t_s,
        "step": state.step,
        "distance_to_target_m": math.hypot(robot.x - tx, robot.y - ty),
        "wheel1_rad_s": robot.phi1_dot,
        "wheel2_rad_s": robot.phi2_dot,
        "live": robot.live,
        "missed_commands": missed,
    }
    if tm is not None:
        row |= {
            "v_desired_mps": math.hypot(*tm.v_desired),
            "v_desired_x_mps": tm.v_desired[0],
            "v_desired_y_mps": tm.v_desired[1],
            "formation_x_m": tm.formation[0],
            "formation_y_m": tm.formation[1],
            "formation_m": math.hypot(*tm.formation),
            "role": tm.role,
            "target_seen": tm.target_seen,
        }
    return row


@dataclass(frozen=True, slots=True)
class ViewMessage:
    """One message for Foxglove: its topic, the schema of that topic's channel, its bytes."""

    topic: str
    data: bytes


SCENE_SCHEMA = SceneUpdate.get_schema()
TF_SCHEMA = FrameTransforms.get_schema()
PLOT_CHANNEL_SCHEMA = foxglove.Schema(
    name="swarm.RobotPlot", encoding="jsonschema", data=json.dumps(PLOT_SCHEMA).encode()
)


def message_encoding(schema: foxglove.Schema) -> str:
    """The MCAP message encoding of a channel with ``schema``: ``protobuf`` or ``json``."""
    return "json" if schema.encoding == "jsonschema" else schema.encoding


class ViewChannels:
    """The Foxglove channels of a run with n robots and their messages for each state."""

    def __init__(self, scenario: Scenario) -> None:
        self.scenario = scenario
        self.schemas: dict[str, foxglove.Schema] = {SCENE_TOPIC: SCENE_SCHEMA, TF_TOPIC: TF_SCHEMA}
        self.schemas |= {plot_topic(i): PLOT_CHANNEL_SCHEMA for i in range(1, scenario.n + 1)}

    def messages(
        self,
        state: WorldState,
        telemetry: Mapping[int, Telemetry],
        missed: Mapping[int, int],
    ) -> list[ViewMessage]:
        """``/tf``, ``/scene`` and each robot's ``/robot/<i>/plot`` (robots 1..n only) at
        ``state``; raises ValueError on a non-finite number (decoded states have none)."""
        out = [
            ViewMessage(TF_TOPIC, frame_transforms(state).encode()),
            ViewMessage(SCENE_TOPIC, scene_update(state, self.scenario, telemetry).encode()),
        ]
        for robot in sorted(state.robots, key=lambda r: r.id):
            topic = plot_topic(robot.id)
            if topic in self.schemas:
                row = robot_plot(state, robot, telemetry.get(robot.id), missed.get(robot.id, 0))
                out.append(ViewMessage(topic, json.dumps(row, allow_nan=False).encode()))
        return out
