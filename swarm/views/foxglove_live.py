"""``swarm up --foxglove``: the live scene served to Foxglove over the foxglove-sdk WebSocket
server (loopback by default).

The scene is the recorder's (:mod:`swarm.foxglove.scene`: robots with heading arrows, TARGET,
obstacles, the chain) plus, per robot, its desired velocity v~ and its formation vector d as
arrows, turned into the static frame with the robot's true heading. It is sent on ``/scene``
as JSON with the SceneUpdate JSON schema, at most ``rate_hz`` times a second of wall time.
"""

from __future__ import annotations

import json
import math
import time
from typing import Any

import foxglove

from swarm.foxglove.scene import FRAME_ID, scene_update, sim_time
from swarm.foxglove.scene_schema import schema_bytes
from swarm.protocol.messages import Telemetry, WorldState
from swarm.protocol.scenario import Scenario
from swarm.views.dashboard import DashboardFeed

VELOCITY_SCALE_S = 0.2
"""A v~ arrow is this many seconds of v~ long (m)."""
FORMATION_SCALE = 0.1
"""A formation-vector arrow is this fraction of d long (m): |d| = 3 draws 0.3 m."""

VELOCITY_COLOR = {"r": 1.0, "g": 0.3, "b": 0.9, "a": 1.0}
FORMATION_COLOR = {"r": 0.1, "g": 0.9, "b": 0.9, "a": 1.0}

CLIENTS_NOTE = (
    "only clients offering the WebSocket subprotocol foxglove.sdk.v1 can connect (the Foxglove "
    "app); clients offering only foxglove.websocket.v1 (older Foxglove Studio, "
    "@foxglove/ws-protocol 0.8) are refused with HTTP 400: foxglove-sdk 0.30 accepts no other name"
)
"""Said when the server starts: the SDK's server has no option for the older subprotocol."""


def _arrow(
    x: float, y: float, vector: tuple[float, float], scale: float, color: dict[str, float]
) -> dict[str, Any]:
    length = scale * math.hypot(*vector)
    yaw = math.atan2(vector[1], vector[0])
    return {
        "pose": {
            "position": {"x": x, "y": y, "z": 0.08},
            "orientation": {"x": 0.0, "y": 0.0, "z": math.sin(yaw / 2), "w": math.cos(yaw / 2)},
        },
        "shaft_length": max(length - 0.03, 0.0),
        "shaft_diameter": 0.012,
        "head_length": min(0.03, length),
        "head_diameter": 0.03,
        "color": color,
    }


def _to_static(vector: tuple[float, float], theta: float) -> tuple[float, float]:
    c, s = math.cos(theta), math.sin(theta)
    return (c * vector[0] - s * vector[1], s * vector[0] + c * vector[1])


def live_scene(
    state: WorldState, telemetry: dict[int, Telemetry], scenario: Scenario
) -> dict[str, Any]:
    """The recorder's scene of ``state`` plus each robot's v~ and d arrows."""
    update = scene_update(state, scenario)
    stamp = sim_time(state.t_s)
    for robot in state.robots:
        tm = telemetry.get(robot.id)
        if tm is None:
            continue
        arrows = [
            _arrow(
                robot.x,
                robot.y,
                _to_static(tm.v_desired, robot.theta),
                VELOCITY_SCALE_S,
                VELOCITY_COLOR,
            ),
            _arrow(
                robot.x,
                robot.y,
                _to_static(tm.formation, robot.theta),
                FORMATION_SCALE,
                FORMATION_COLOR,
            ),
        ]
        update["entities"].append(
            {
                "timestamp": stamp,
                "frame_id": FRAME_ID,
                "id": f"vectors/{robot.id}",
                "lifetime": {"sec": 0, "nsec": 0},
                "frame_locked": False,
                "metadata": [
                    {"key": "role", "value": tm.role},
                    {"key": "target_seen", "value": str(tm.target_seen).lower()},
                ],
                "arrows": arrows,
                "cubes": [],
                "spheres": [],
                "cylinders": [],
                "lines": [],
                "triangles": [],
                "texts": [],
                "models": [],
            }
        )
    return update


class FoxgloveLive:
    """The WebSocket server and its ``/scene`` channel; ``tick`` sends the newest scene."""

    def __init__(
        self,
        feed: DashboardFeed,
        scenario: Scenario,
        port: int,
        host: str = "127.0.0.1",
        rate_hz: float = 20.0,
    ) -> None:
        self.feed = feed
        self.scenario = scenario
        self.period_s = 1.0 / rate_hz
        self._last = 0.0
        self._last_step = -1
        self.server = foxglove.start_server(name="swarm", host=host, port=port)
        self.channel = foxglove.Channel(
            "/scene",
            schema=foxglove.Schema(
                name="foxglove.SceneUpdate", encoding="jsonschema", data=schema_bytes()
            ),
            message_encoding="json",
        )

    @property
    def url(self) -> str:
        port = self.server.port
        return (
            f"ws://127.0.0.1:{port}  (Foxglove: Open connection > Foxglove WebSocket; or "
            f"https://app.foxglove.dev/~/view?ds=foxglove-websocket&ds.url=ws://127.0.0.1:{port})"
        )

    def tick(self) -> None:
        now = time.monotonic()
        if now - self._last < self.period_s:
            return
        self._last = now
        self.feed.refresh()
        state = self.feed.latest_state
        if state is None or state.step == self._last_step:
            return
        self._last_step = state.step
        scene = live_scene(state, self.feed.latest_telemetry, self.scenario)
        self.channel.log(json.dumps(scene).encode(), log_time=time.time_ns())

    def stop(self) -> None:
        self.channel.close()
        self.server.stop()
