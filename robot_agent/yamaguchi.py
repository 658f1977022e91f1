"""The paper's law as a plug-in like any other: eq. (1), Fig. 4, Section 5's heading policies
and eqs. (9)-(12), with the gains and rules of the scenario's ``[control]`` table.

Its ``params`` may override any of those fields for one robot (``[controller.robots.3]
params = { tau_chain = 6.0 }``); fixed formation vectors stay in ``[control]``.
"""

from __future__ import annotations

import math
from dataclasses import fields, replace
from typing import Any

from robot_agent.control import (
    Gains,
    desired_velocity,
    fixed_formation,
    reactive_formation,
    wheel_speeds,
)
from robot_agent.heading import HeadingPolicy
from swarm.protocol.controller import Control, Decision, Params, Sensed, Setup
from swarm.protocol.scenario import HEADING_POLICIES

_FIXED_PER_SCENARIO = ("formation", "fixed_formation_vectors")


class Yamaguchi:
    def __init__(self, setup: Setup) -> None:
        c = _with_params(setup.control, setup.params)
        self.gains = Gains(
            c.tau_chain, c.tau_target, c.delta, c.repulsion_distance_m, c.formation_norm
        )
        self.heading = HeadingPolicy(
            c.heading,
            c.omega_rad_s,
            c.osc_gain,
            c.osc_center_rad,
            c.osc_amplitude_rad,
            c.osc_decay_gain,
        )
        self.formation_static = setup.formation_vector_static
        self.wheel_radius_m = setup.wheel_radius_m
        self.half_wheelbase_m = setup.half_wheelbase_m

    def step(self, sensed: Sensed) -> Decision:
        obs, theta = sensed.observation, sensed.theta_odom_rad
        if self.formation_static is not None:
            formation = fixed_formation(self.formation_static, theta)
        else:
            formation = reactive_formation(obs.neighbors, obs.target, self.gains.formation_norm)
        v = desired_velocity(
            obs.neighbors, obs.others, obs.obstacles, obs.target, formation, self.gains
        )
        theta_dot = self.heading.rate(obs.t_s, theta, math.hypot(v[0], v[1]))
        phi1_dot, phi2_dot = wheel_speeds(v, theta_dot, self.wheel_radius_m, self.half_wheelbase_m)
        return Decision(phi1_dot, phi2_dot, v, formation, theta_dot)


def _with_params(control: Control, params: Params) -> Control:
    """``control`` with the fields ``params`` names replaced; ValueError for any other name
    or a value of the wrong type."""
    if not params:
        return control
    types = {f.name: type(getattr(control, f.name)) for f in fields(control)}
    changes: dict[str, Any] = {}
    for key, value in params.items():
        if key not in types or key in _FIXED_PER_SCENARIO:
            raise ValueError(f"params.{key}: not a gain or heading field of [control]")
        if key == "heading":
            if value not in HEADING_POLICIES:
                raise ValueError(f"params.heading: {value!r} is not one of {HEADING_POLICIES}")
        elif isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ValueError(f"params.{key}: expected a number, got {value!r}")
        changes[key] = value if key == "heading" else float(value)
    return replace(control, **changes)
