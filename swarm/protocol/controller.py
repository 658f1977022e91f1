"""The controller interface: what a robot's control law is given and what it must give back.

A control law is a class (or any callable) ``Law(setup: Setup) -> ControlLaw`` named in a
scenario's ``[controller]`` table as ``"module:Class"``. Each robot process imports it and
builds its own instance, so a law sees only what its robot sees: its observation in its own
frame Sigma_i, its odometry, its id and the parameters the scenario gives it. Every step it
returns a :class:`Decision`: the two wheel speeds and what it wants recorded as telemetry.

The built-in law of the paper (robot_agent/yamaguchi.py) is one implementation of it. Nothing
here imports Zenoh or a robot's code: a plug-in imports only this module (and whatever it likes).
"""

from __future__ import annotations

import re
from dataclasses import dataclass, replace
from typing import Protocol

from swarm.protocol.messages import Observation, Vec2
from swarm.protocol.scenario import BUILTIN_LAW, Control, Params, Scenario

__all__ = ["BUILTIN_LAW", "Control", "ControlLaw", "Decision", "Params", "Sensed", "Setup"]


@dataclass(frozen=True)
class Setup:
    """All a law is told before its first step. Not its position, nor anything in the static
    frame but its initial heading (its odometry's origin)."""

    robot_id: int
    """1..n along the chain."""
    n: int
    dt_s: float
    """the world's step; one observation arrives per step."""
    wheel_radius_m: float
    half_wheelbase_m: float
    theta0_rad: float
    """initial heading, static frame: odometry's origin."""
    control: Control
    """the scenario's ``[control]`` table (the paper's gains and rules), without the other
    robots' fixed formation vectors."""
    formation_vector_static: Vec2 | None
    """this robot's fixed formation vector (static frame, m/s) if the formation is fixed."""
    params: Params
    """the scenario's ``[controller] params`` with this robot's overrides applied."""
    class_path: str
    """the ``module:Class`` this law was loaded from."""

    @classmethod
    def from_scenario(cls, scenario: Scenario, robot_id: int) -> Setup:
        """What robot ``robot_id`` (1..n) of ``scenario`` is told; ValueError for another id."""
        if not 1 <= robot_id <= scenario.n:
            raise ValueError(f"robot id {robot_id} is not in 1..{scenario.n}")
        c = scenario.control
        law = scenario.controller.for_robot(robot_id)
        return cls(
            robot_id=robot_id,
            n=scenario.n,
            dt_s=scenario.dt_s,
            wheel_radius_m=scenario.body.wheel_radius_m,
            half_wheelbase_m=scenario.body.half_wheelbase_m,
            theta0_rad=scenario.robots[robot_id - 1].theta,
            control=replace(c, fixed_formation_vectors=()),
            formation_vector_static=(
                c.fixed_formation_vectors[robot_id - 1] if c.formation == "fixed" else None
            ),
            params=law.params,
            class_path=law.class_path,
        )


@dataclass(frozen=True, slots=True)
class Sensed:
    """What a law is given each step."""

    observation: Observation
    """positions in Sigma_i (m); ``t_s``, ``step`` and the wheel encoders (rad)."""
    theta_odom_rad: float
    """the robot's heading from its encoders, static frame (theta0 + R/(2W) (phi1 - phi2))."""


@dataclass(frozen=True, slots=True)
class Decision:
    """What a law returns each step: the wheel speeds, and what to record of its reasoning."""

    phi1_dot_rad_s: float
    phi2_dot_rad_s: float
    v_desired: Vec2 = (0.0, 0.0)
    """the velocity it wants, Sigma_i (m/s): telemetry only."""
    formation: Vec2 = (0.0, 0.0)
    """its formation vector, Sigma_i (m/s): telemetry only."""
    theta_dot_rad_s: float = 0.0
    """the heading rate it asked for (rad/s): telemetry only."""


class ControlLaw(Protocol):
    """One robot's law. ``step`` is called once per fresh observation, in step order."""

    def step(self, sensed: Sensed) -> Decision: ...


FAILURE_LINE = re.compile(r"robot \d+: controller \S+ failed: .*")
"""A robot's report of a broken law, found in its log so ``swarm up`` can repeat it."""


def failure_line(robot_id: int, class_path: str, why: str) -> str:
    """The one line a robot logs when its law cannot be loaded or misbehaves."""
    return f"robot {robot_id}: controller {class_path} failed: {why}; the robot holds still"
