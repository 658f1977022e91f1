"""A run's messages as ROS 2 messages (rosbags' classes of the Humble store): pure, no I/O.

Every stamp is simulated time: ``t_s`` of the world step (or of the step a command answers),
as ``builtin_interfaces/Time``, so a bag played with ``use_sim_time`` follows ``/clock``. The
frames are ``world`` (the static frame, z up) and ``robot_<i>`` (x ahead along the heading,
origin at the wheel axle's centre). Wheel 1 is the right wheel (docs/MODEL.md): the robot
moves at v = R (φ̇1 + φ̇2) / 2 and turns at ω = R (φ̇1 − φ̇2) / (2 W), eq. (5), with R the
wheel radius and W half the wheelbase.

Humble's definitions are the wire format of every later distribution too: these types' RIHS01
hashes are the same in Humble, Iron, Jazzy and Kilted (only constants and comments differ).
"""

from __future__ import annotations

import math
from typing import Any, cast

import numpy as np
from rosbags.typesys.stores import ros2_humble as humble

from swarm.protocol.messages import Command, EventKind, RobotPose, WorldEvent, WorldState
from swarm.protocol.scenario import Body, Scenario

Duration = humble.builtin_interfaces__msg__Duration
Time = humble.builtin_interfaces__msg__Time
Point = humble.geometry_msgs__msg__Point
Pose = humble.geometry_msgs__msg__Pose
PoseWithCovariance = humble.geometry_msgs__msg__PoseWithCovariance
Quaternion = humble.geometry_msgs__msg__Quaternion
Transform = humble.geometry_msgs__msg__Transform
TransformStamped = humble.geometry_msgs__msg__TransformStamped
Twist = humble.geometry_msgs__msg__Twist
TwistStamped = humble.geometry_msgs__msg__TwistStamped
TwistWithCovariance = humble.geometry_msgs__msg__TwistWithCovariance
Vector3 = humble.geometry_msgs__msg__Vector3
Odometry = humble.nav_msgs__msg__Odometry
Log = humble.rcl_interfaces__msg__Log
Clock = humble.rosgraph_msgs__msg__Clock
CompressedImage = humble.sensor_msgs__msg__CompressedImage
JointState = humble.sensor_msgs__msg__JointState
ColorRGBA = humble.std_msgs__msg__ColorRGBA
Header = humble.std_msgs__msg__Header
TFMessage = humble.tf2_msgs__msg__TFMessage
Marker = humble.visualization_msgs__msg__Marker
MarkerArray = humble.visualization_msgs__msg__MarkerArray
MeshFile = humble.visualization_msgs__msg__MeshFile

WORLD_FRAME = "world"
WHEEL_NAMES = ["right_wheel", "left_wheel"]
"""The joints of ``wheel_cmd``, in the order of φ̇1, φ̇2."""

CLOCK_TOPIC = "/clock"
TF_TOPIC = "/tf"
MARKERS_TOPIC = "/markers"
ROSOUT_TOPIC = "/rosout"

ROBOT_HEIGHT_M = 0.05
OBSTACLE_HEIGHT_M = 0.2
TARGET_DIAMETER_M = 0.1
LABEL_HEIGHT_M = 0.06
CHAIN_WIDTH_M = 0.01
RGBA = tuple[float, float, float, float]
ROBOT_RGBA: RGBA = (0.15, 0.45, 0.95, 1.0)
LOST_ROBOT_RGBA: RGBA = (0.45, 0.45, 0.45, 0.6)
HEADING_RGBA: RGBA = (1.0, 0.85, 0.1, 1.0)
CHAIN_RGBA: RGBA = (0.2, 0.8, 0.3, 0.9)
TARGET_RGBA: RGBA = (1.0, 0.0, 0.0, 1.0)
OBSTACLE_RGBA: RGBA = (0.5, 0.5, 0.5, 0.8)
LABEL_RGBA: RGBA = (1.0, 1.0, 1.0, 1.0)

_NS = 1_000_000_000
MAX_TIME_NS = (2**31 - 1) * _NS + _NS - 1
"""builtin_interfaces/Time has an int32 ``sec``: simulated time is clamped to it."""

_EVENT_LEVELS = {
    EventKind.HELD_COMMAND.value: Log.WARN,
    EventKind.ROBOT_LOST.value: Log.WARN,
    EventKind.ROBOT_STOPPED.value: Log.WARN,
}
"""A world event's level on /rosout; the others are INFO."""
EVENT_LOGGER = "world.event"

_NO_COVARIANCE = np.zeros(36)
_NONE = np.zeros(0)
_NO_BYTES = np.zeros(0, dtype=np.uint8)


def robot_frame(robot_id: int) -> str:
    return f"robot_{robot_id}"


def odom_topic(robot_id: int) -> str:
    return f"/robot_{robot_id}/odom"


def cmd_vel_topic(robot_id: int) -> str:
    return f"/robot_{robot_id}/cmd_vel"


def wheel_cmd_topic(robot_id: int) -> str:
    return f"/robot_{robot_id}/wheel_cmd"


def time_ns(t_s: float) -> int:
    """Simulated seconds as the nanoseconds of a bag's log time and of a stamp (clamped to
    what a stamp holds: 0 .. int32 seconds)."""
    if not t_s > 0.0:  # also NaN
        return 0
    return min(round(t_s * _NS), MAX_TIME_NS)


def stamp(ns: int) -> Time:
    return Time(sec=ns // _NS, nanosec=ns % _NS)


def _header(ns: int, frame: str) -> Header:
    return Header(stamp=stamp(ns), frame_id=frame)


def _vector(x: float = 0.0, y: float = 0.0, z: float = 0.0) -> Vector3:
    return Vector3(x=x, y=y, z=z)


def _yaw(theta: float) -> Quaternion:
    half = 0.5 * theta
    return Quaternion(x=0.0, y=0.0, z=math.sin(half), w=math.cos(half))


def _pose(x: float, y: float, z: float, theta: float = 0.0) -> Pose:
    return Pose(position=Point(x=x, y=y, z=z), orientation=_yaw(theta))


def _color(rgba: RGBA) -> ColorRGBA:
    r, g, b, a = rgba
    return ColorRGBA(r=r, g=g, b=b, a=a)


def wheel_twist(body: Body, phi1_dot: float, phi2_dot: float) -> Twist:
    """v along the robot's x and ω about its z from its wheel speeds (eq. 5)."""
    r = body.wheel_radius_m
    speed_mps = 0.5 * r * (phi1_dot + phi2_dot)
    turn_rad_s = r / (2.0 * body.half_wheelbase_m) * (phi1_dot - phi2_dot)
    return Twist(linear=_vector(x=speed_mps), angular=_vector(z=turn_rad_s))


def clock(ns: int) -> Clock:
    return Clock(clock=stamp(ns))


def odometry(robot: RobotPose, ns: int, body: Body) -> Odometry:
    """Robot ``robot``'s ground truth: pose in ``world``, twist (from the wheel speeds applied
    over the step) in its own frame, as nav_msgs wants it; no covariance (it is exact)."""
    return Odometry(
        header=_header(ns, WORLD_FRAME),
        child_frame_id=robot_frame(robot.id),
        pose=PoseWithCovariance(
            pose=_pose(robot.x, robot.y, 0.0, robot.theta), covariance=_NO_COVARIANCE
        ),
        twist=TwistWithCovariance(
            twist=wheel_twist(body, robot.phi1_dot, robot.phi2_dot), covariance=_NO_COVARIANCE
        ),
    )


def transforms(state: WorldState, ns: int) -> TFMessage:
    """``world`` -> ``robot_<i>`` for every robot of ``state``."""
    return TFMessage(
        transforms=[
            TransformStamped(
                header=_header(ns, WORLD_FRAME),
                child_frame_id=robot_frame(r.id),
                transform=Transform(translation=_vector(r.x, r.y), rotation=_yaw(r.theta)),
            )
            for r in sorted(state.robots, key=lambda r: r.id)
        ]
    )


def command_twist(command: Command, robot_id: int, ns: int, body: Body) -> TwistStamped:
    """The wheel speeds robot ``robot_id`` asked for, as v and ω in its own frame."""
    return TwistStamped(
        header=_header(ns, robot_frame(robot_id)),
        twist=wheel_twist(body, command.phi1_dot, command.phi2_dot),
    )


def command_wheels(command: Command, robot_id: int, ns: int) -> JointState:
    """The same command as it was sent: the wheel speeds (rad/s) of ``WHEEL_NAMES``."""
    return JointState(
        header=_header(ns, robot_frame(robot_id)),
        name=list(WHEEL_NAMES),
        position=_NONE,
        velocity=np.array([command.phi1_dot, command.phi2_dot]),
        effort=_NONE,
    )


def log(ns: int, level: int, name: str, text: str, file: str = "", line: int = 0) -> Log:
    return Log(stamp=stamp(ns), level=level, name=name, msg=text, file=file, function="", line=line)


def event_log(event: WorldEvent, ns: int) -> Log:
    """A world event as a line of the world's log: ``robot_lost R4: ...``."""
    who = f" R{event.robot}" if event.robot else ""
    text = f"{event.kind}{who}: {event.detail}" if event.detail else f"{event.kind}{who}"
    return log(ns, _EVENT_LEVELS.get(event.kind, Log.INFO), EVENT_LOGGER, text)


def _marker(
    ns: int,
    frame: str,
    namespace: str,
    marker_id: int,
    kind: int,
    pose: Pose,
    scale: Vector3,
    rgba: RGBA,
    *,
    points: list[Point] | None = None,
    text: str = "",
) -> Marker:
    return Marker(
        header=_header(ns, frame),
        ns=namespace,
        id=marker_id,
        type=kind,
        action=Marker.ADD,
        pose=pose,
        scale=scale,
        color=_color(rgba),
        lifetime=Duration(sec=0, nanosec=0),
        # a robot's markers ride on its frame: RViz moves them with every /tf in between
        frame_locked=frame != WORLD_FRAME,
        points=points or [],
        colors=[],
        texture_resource="",
        texture=CompressedImage(header=_header(0, ""), format="", data=_NO_BYTES),
        uv_coordinates=[],
        text=text,
        mesh_resource="",
        mesh_file=MeshFile(filename="", data=_NO_BYTES),
        mesh_use_embedded_materials=False,
    )


def _robot_markers(robot: RobotPose, ns: int, radius_m: float) -> list[Marker]:
    frame = robot_frame(robot.id)
    diameter = 2.0 * radius_m
    return [
        _marker(
            ns,
            frame,
            "robots",
            robot.id,
            Marker.CYLINDER,
            _pose(0.0, 0.0, 0.5 * ROBOT_HEIGHT_M),
            _vector(diameter, diameter, ROBOT_HEIGHT_M),
            ROBOT_RGBA if robot.live else LOST_ROBOT_RGBA,
        ),
        _marker(
            ns,
            frame,
            "headings",
            robot.id,
            Marker.ARROW,
            _pose(0.0, 0.0, ROBOT_HEIGHT_M + 0.005),
            _vector(diameter, 0.25 * radius_m, 0.25 * radius_m),
            HEADING_RGBA,
        ),
        _marker(
            ns,
            frame,
            "labels",
            robot.id,
            Marker.TEXT_VIEW_FACING,
            _pose(0.0, 0.0, ROBOT_HEIGHT_M + diameter),
            _vector(z=LABEL_HEIGHT_M),
            LABEL_RGBA,
            text=f"R{robot.id}",
        ),
    ]


def markers(state: WorldState, ns: int, scenario: Scenario) -> MarkerArray:
    """The troop, TARGET and the obstacles at ``state``: each robot's body, heading arrow and
    label in its own frame (ids = robot ids), the chain R1..Rn, TARGET and each obstacle
    (ids 1, 2, ... in scenario order) in ``world``. Every update replaces the last (same
    namespace and id); none expires."""
    robots = sorted(state.robots, key=lambda r: r.id)
    out = [m for r in robots for m in _robot_markers(r, ns, scenario.body.radius_m)]
    chain = [Point(x=r.x, y=r.y, z=0.5 * ROBOT_HEIGHT_M) for r in robots]
    out.append(
        _marker(
            ns,
            WORLD_FRAME,
            "chain",
            0,
            Marker.LINE_STRIP,
            _pose(0.0, 0.0, 0.0),
            _vector(x=CHAIN_WIDTH_M),
            CHAIN_RGBA,
            points=chain,
        )
    )
    tx, ty = state.target
    out.append(
        _marker(
            ns,
            WORLD_FRAME,
            "target",
            0,
            Marker.SPHERE,
            _pose(tx, ty, 0.5 * TARGET_DIAMETER_M),
            _vector(TARGET_DIAMETER_M, TARGET_DIAMETER_M, TARGET_DIAMETER_M),
            TARGET_RGBA,
        )
    )
    out.append(
        _marker(
            ns,
            WORLD_FRAME,
            "labels",
            0,
            Marker.TEXT_VIEW_FACING,
            _pose(tx, ty, 1.5 * TARGET_DIAMETER_M + 0.05),
            _vector(z=LABEL_HEIGHT_M),
            LABEL_RGBA,
            text="TARGET",
        )
    )
    for k, obstacle in enumerate(scenario.obstacles, start=1):
        diameter = 2.0 * obstacle.radius_m
        out.append(
            _marker(
                ns,
                WORLD_FRAME,
                "obstacles",
                k,
                Marker.CYLINDER,
                _pose(obstacle.x, obstacle.y, 0.5 * OBSTACLE_HEIGHT_M),
                _vector(diameter, diameter, OBSTACLE_HEIGHT_M),
                OBSTACLE_RGBA,
            )
        )
    # Humble's MarkerArray is rosbags' class of an older store (its Marker gained fields since);
    # it is serialized by the Humble store's definitions, which list Humble's Marker
    return MarkerArray(markers=cast("list[Any]", out))
