"""Heading policies theta_i(t) of Section 5: the time-varying part of the feedback."""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class HeadingPolicy:
    """``kind`` is ccw, cw, osc, osc_decay or constant (theta_dot = 0, the case that stalls)."""

    kind: str
    omega_rad_s: float = 2.0 * math.pi / 2.5
    gain: float = 4.0
    center_rad: float = -math.pi / 2.0
    amplitude_rad: float = math.pi
    decay_gain: float = 10.0

    def rate(self, t_s: float, theta_rad: float, v_desired_norm: float) -> float:
        """theta_dot (rad/s) at time t_s, given the robot's own (odometry) heading theta_rad."""
        if self.kind == "ccw":
            return self.omega_rad_s
        if self.kind == "cw":
            return -self.omega_rad_s
        if self.kind == "constant":
            return 0.0
        amplitude = self.amplitude_rad
        if self.kind == "osc_decay":
            amplitude = min(self.amplitude_rad, self.decay_gain * v_desired_norm)
        elif self.kind != "osc":
            raise ValueError(f"unknown heading policy {self.kind!r}")
        wanted = self.center_rad + amplitude * math.sin(self.omega_rad_s * t_s)
        return self.gain * (wanted - theta_rad)


def odometry_heading(
    theta0_rad: float,
    encoders_rad: tuple[float, float],
    wheel_radius_m: float,
    half_wheelbase_m: float,
) -> float:
    """Heading from wheel encoders: theta = theta0 + R/(2W) (phi1 - phi2), eq. (5) integrated."""
    phi1, phi2 = encoders_rad
    return theta0_rad + wheel_radius_m / (2.0 * half_wheelbase_m) * (phi1 - phi2)
