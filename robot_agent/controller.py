"""One robot's decision loop without I/O: observation in, wheel command (with telemetry) out."""

from __future__ import annotations

import math
from dataclasses import dataclass

from robot_agent.control import (
    Gains,
    desired_velocity,
    fixed_formation,
    reactive_formation,
    role,
    wheel_speeds,
)
from robot_agent.heading import HeadingPolicy, odometry_heading
from swarm.protocol.limits import OBSERVATION_RESYNC_COUNT, OBSERVATION_STEP_WINDOW_S
from swarm.protocol.messages import Command, Observation, Telemetry, Vec2, wall_ns
from swarm.protocol.scenario import Scenario

# OBSERVATION_STEP_WINDOW_S at the default step of 5 ms
DEFAULT_STEP_WINDOW = 12_000


@dataclass(frozen=True)
class RobotConfig:
    """All a robot is told before it starts: its gains, its rules, its wheels, its initial heading.

    It is not told its position, nor anything in the static frame except its own initial
    heading (odometry's origin) and, for fixed formation vectors, its vector in that frame.
    """

    gains: Gains
    heading: HeadingPolicy
    fixed_formation_static: Vec2 | None
    wheel_radius_m: float
    half_wheelbase_m: float
    theta0_rad: float
    step_window: int = DEFAULT_STEP_WINDOW

    @classmethod
    def from_scenario(cls, scenario: Scenario, robot_id: int) -> RobotConfig:
        if not 1 <= robot_id <= scenario.n:
            raise ValueError(f"robot id {robot_id} is not in 1..{scenario.n}")
        c = scenario.control
        fixed = c.fixed_formation_vectors[robot_id - 1] if c.formation == "fixed" else None
        return cls(
            gains=Gains(
                c.tau_chain, c.tau_target, c.delta, c.repulsion_distance_m, c.formation_norm
            ),
            heading=HeadingPolicy(
                c.heading,
                c.omega_rad_s,
                c.osc_gain,
                c.osc_center_rad,
                c.osc_amplitude_rad,
                c.osc_decay_gain,
            ),
            fixed_formation_static=fixed,
            wheel_radius_m=scenario.body.wheel_radius_m,
            half_wheelbase_m=scenario.body.half_wheelbase_m,
            theta0_rad=scenario.robots[robot_id - 1].theta,
            step_window=round(OBSERVATION_STEP_WINDOW_S / scenario.dt_s),
        )


class Controller:
    """Turns each fresh observation into a command; older or repeated ones are counted, not used.

    An observation whose step is more than ``step_window`` away from the last one used is far
    (a forgery, or a world the robot lost track of): counted, and used only when it is the
    last of ``OBSERVATION_RESYNC_COUNT`` far ones in a row, each a little after the one before;
    so one forged step of 10**9 never makes the real observations look stale.
    """

    def __init__(self, config: RobotConfig) -> None:
        self.config = config
        self.last_step = -1
        self.last_seq = 0
        self.rx_stale = 0
        self.rx_duplicate = 0
        self.rx_malformed = 0
        self.rx_far = 0
        self._far_run = 0
        self._far_step = 0
        self._seq = 0

    def step(self, obs: Observation) -> Command | None:
        """The command (with its telemetry) for a fresh observation; None (counted) for a
        repeated or older one."""
        if not self._fresh(obs):
            return None
        self.last_step = obs.step
        self.last_seq = obs.seq
        cfg = self.config
        theta = odometry_heading(
            cfg.theta0_rad, obs.encoders_rad, cfg.wheel_radius_m, cfg.half_wheelbase_m
        )
        if cfg.fixed_formation_static is not None:
            formation = fixed_formation(cfg.fixed_formation_static, theta)
        else:
            formation = reactive_formation(obs.neighbors, obs.target, cfg.gains.formation_norm)
        v = desired_velocity(
            obs.neighbors, obs.others, obs.obstacles, obs.target, formation, cfg.gains
        )
        theta_dot = cfg.heading.rate(obs.t_s, theta, math.hypot(v[0], v[1]))
        phi1_dot, phi2_dot = wheel_speeds(v, theta_dot, cfg.wheel_radius_m, cfg.half_wheelbase_m)
        self._seq += 1
        now = wall_ns()
        telemetry = Telemetry(
            seq=self._seq,
            step=obs.step,
            t_s=obs.t_s,
            v_desired=v,
            formation=formation,
            role=role(obs.neighbors),
            target_seen=obs.target is not None,
            theta_odom_rad=theta,
            theta_dot_rad_s=theta_dot,
            rx_malformed=self.rx_malformed,
            rx_stale=self.rx_stale,
            rx_duplicate=self.rx_duplicate,
            wall_ns=now,
        )
        return Command(
            seq=self._seq,
            step=obs.step,
            t_s=obs.t_s,
            phi1_dot=phi1_dot,
            phi2_dot=phi2_dot,
            wall_ns=now,
            telemetry=telemetry,
        )

    def _fresh(self, obs: Observation) -> bool:
        if obs.seq == self.last_seq:
            self.rx_duplicate += 1
            return False
        if self.last_step >= 0 and abs(obs.step - self.last_step) > self.config.step_window:
            return self._far(obs)
        if obs.step <= self.last_step:
            self.rx_stale += 1
            return False
        self._far_run = 0
        return True

    def _far(self, obs: Observation) -> bool:
        self.rx_far += 1
        follows = 0 < obs.step - self._far_step <= self.config.step_window
        self._far_run = self._far_run + 1 if self._far_run and follows else 1
        self._far_step = obs.step
        if self._far_run < OBSERVATION_RESYNC_COUNT:
            return False
        self._far_run = 0
        return True

    def stop_command(self) -> Command:
        """Zero wheel speed, for when observations stopped coming (a real robot's watchdog)."""
        self._seq += 1
        return Command(
            seq=self._seq,
            step=self.last_step,
            t_s=0.0,
            phi1_dot=0.0,
            phi2_dot=0.0,
            wall_ns=wall_ns(),
        )
