"""Hilare-type kinematics (eq. 5) and the Runge-Kutta-Gill integrator the paper uses.

State rows are ``[x, y, theta, phi1, phi2]`` per robot (m, m, rad, rad, rad), static frame;
wheel rows are ``[phi1_dot, phi2_dot]`` (rad/s), held constant over a step. Pure numpy.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]

_SQRT2 = math.sqrt(2.0)


def hilare_rates(
    state: FloatArray, wheels: FloatArray, wheel_radius_m: float, half_wheelbase_m: float
) -> FloatArray:
    """d/dt of every state row: eq. (5), plus the wheel angles themselves (the encoders)."""
    speed = 0.5 * wheel_radius_m * (wheels[:, 0] + wheels[:, 1])
    turn = wheel_radius_m / (2.0 * half_wheelbase_m) * (wheels[:, 0] - wheels[:, 1])
    rates = np.empty_like(state)
    rates[:, 0] = speed * np.cos(state[:, 2])
    rates[:, 1] = speed * np.sin(state[:, 2])
    rates[:, 2] = turn
    rates[:, 3] = wheels[:, 0]
    rates[:, 4] = wheels[:, 1]
    return rates


def rkg_step(
    state: FloatArray,
    wheels: FloatArray,
    dt_s: float,
    wheel_radius_m: float,
    half_wheelbase_m: float,
) -> FloatArray:
    """One Runge-Kutta-Gill step (4th order, Gill's coefficients) of ``hilare_rates``."""

    def f(s: FloatArray) -> FloatArray:
        return hilare_rates(s, wheels, wheel_radius_m, half_wheelbase_m)

    k1 = f(state)
    k2 = f(state + 0.5 * dt_s * k1)
    k3 = f(state + dt_s * ((_SQRT2 - 1.0) / 2.0 * k1 + (2.0 - _SQRT2) / 2.0 * k2))
    k4 = f(state + dt_s * (-_SQRT2 / 2.0 * k2 + (1.0 + _SQRT2 / 2.0) * k3))
    return state + dt_s / 6.0 * (k1 + (2.0 - _SQRT2) * k2 + (2.0 + _SQRT2) * k3 + k4)
