"""A plain baseline: each robot drives straight at TARGET and stops short of it, ignoring the
chain, the others and the obstacles; while TARGET is out of sight it turns on the spot.

    [controller]
    class = "robot_agent.examples.go_to_target:GoToTarget"
    params = { speed_mps = 0.3, turn_gain = 4.0, stop_distance_m = 0.5 }
"""

from __future__ import annotations

import math

from swarm.protocol.controller import Decision, Sensed, Setup


class GoToTarget:
    def __init__(self, setup: Setup) -> None:
        unknown = set(setup.params) - {"speed_mps", "turn_gain", "stop_distance_m"}
        if unknown:
            raise ValueError(f"unknown params {sorted(unknown)}")
        self.speed_mps = float(setup.params.get("speed_mps", 0.3))
        self.turn_gain = float(setup.params.get("turn_gain", 4.0))  # 1/s
        self.stop_distance_m = float(setup.params.get("stop_distance_m", 0.5))
        self.r, self.w = setup.wheel_radius_m, setup.half_wheelbase_m

    def step(self, sensed: Sensed) -> Decision:
        target = sensed.observation.target  # in the robot's own frame: x ahead, y to the left
        if target is None:
            u, theta_dot = 0.0, 1.0  # look around
        else:
            bearing_rad = math.atan2(target[1], target[0])
            ahead = math.hypot(*target) > self.stop_distance_m and abs(bearing_rad) < 1.0
            u = self.speed_mps * math.cos(bearing_rad) if ahead else 0.0
            theta_dot = self.turn_gain * bearing_rad
        phi1, phi2 = (u + self.w * theta_dot) / self.r, (u - self.w * theta_dot) / self.r
        return Decision(phi1, phi2, v_desired=(u, 0.0), theta_dot_rad_s=theta_dot)
