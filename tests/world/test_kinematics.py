"""world.kinematics: eq. (5) integrated by Runge-Kutta-Gill, against closed forms."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from world.kinematics import hilare_rates, rkg_step

R, W = 0.02, 0.05  # R/2 = 0.01, R/(2W) = 0.2


def integrate(state, wheels, dt, steps):
    s = np.array(state, dtype=float)
    wh = np.array(wheels, dtype=float)
    for _ in range(steps):
        s = rkg_step(s, wh, dt, R, W)
    return s


def arc(x0, y0, th0, v, w, t):
    return (
        x0 + v / w * (math.sin(th0 + w * t) - math.sin(th0)),
        y0 - v / w * (math.cos(th0 + w * t) - math.cos(th0)),
        th0 + w * t,
    )


def test_rates_are_eq_5():
    # phi = (30, 20): speed 0.01*50 = 0.5, turn 0.2*10 = 2; theta = pi/3
    rates = hilare_rates(
        np.array([[0.0, 0.0, math.pi / 3, 0.0, 0.0]]), np.array([[30.0, 20.0]]), R, W
    )
    assert rates[0] == pytest.approx([0.25, 0.5 * math.sqrt(3) / 2, 2.0, 30.0, 20.0])


def test_constant_wheels_follow_circular_arc():
    # phi = (30, 20): v = 0.5 m/s, w = 2 rad/s; 1000 steps of 0.005 s = 5 s
    x0, y0, th0 = 1.0, -2.0, 0.3
    s = integrate([[x0, y0, th0, 0.0, 0.0]], [[30.0, 20.0]], 0.005, 1000)
    x, y, th = arc(x0, y0, th0, 0.5, 2.0, 5.0)
    assert abs(s[0, 0] - x) < 1e-9
    assert abs(s[0, 1] - y) < 1e-9
    assert abs(s[0, 2] - th) < 1e-9


def test_clockwise_arc_and_rows_are_independent():
    # row 0: phi = (10, 40): v = 0.5, w = 0.2*(-30) = -6 rad/s; row 1 straight; row 2 rotation
    start = [
        [0.5, 0.5, -math.pi / 2, 0.0, 0.0],
        [2.0, 1.0, 0.7, 0.0, 0.0],
        [-1.0, 3.0, 1.0, 0.0, 0.0],
    ]
    wheels = [[10.0, 40.0], [25.0, 25.0], [10.0, -10.0]]
    s = integrate(start, wheels, 0.005, 600)  # 3 s
    x, y, th = arc(0.5, 0.5, -math.pi / 2, 0.5, -6.0, 3.0)
    assert np.abs(s[0, :3] - [x, y, th]).max() < 1e-9
    # straight line: phi1 = phi2 = 25 -> v = 0.5, w = 0: (2 + 1.5 cos 0.7, 1 + 1.5 sin 0.7)
    assert (
        np.abs(s[1, :3] - [2.0 + 1.5 * math.cos(0.7), 1.0 + 1.5 * math.sin(0.7), 0.7]).max() < 1e-9
    )
    # pure rotation: phi1 = -phi2 = 10 -> v = 0, w = 0.2*20 = 4: position fixed, theta 1 + 12
    assert np.abs(s[2, :3] - [-1.0, 3.0, 13.0]).max() < 1e-9


def test_encoders_advance_by_phi_dot_dt():
    s = integrate([[0.0, 0.0, 0.0, 1.0, -2.0]], [[30.0, -12.5]], 0.005, 1)
    # one step: 1 + 30*0.005 = 1.15, -2 - 12.5*0.005 = -2.0625
    assert s[0, 3:] == pytest.approx([1.15, -2.0625], abs=1e-12)
    s = integrate([[0.0, 0.0, 0.0, 0.0, 0.0]], [[30.0, -12.5]], 0.005, 400)
    # 400 steps = 2 s: (60, -25)
    assert s[0, 3:] == pytest.approx([60.0, -25.0], abs=1e-9)


def test_fourth_order_convergence():
    # phi = (60, 40): v = 1 m/s, w = 4 rad/s (theta varies); global error at T = 2 s
    x, y, _ = arc(1.0, -2.0, 0.3, 1.0, 4.0, 2.0)

    def error(dt):
        s = integrate([[1.0, -2.0, 0.3, 0.0, 0.0]], [[60.0, 40.0]], dt, round(2.0 / dt))
        return math.hypot(s[0, 0] - x, s[0, 1] - y)

    errors = [error(dt) for dt in (0.2, 0.1, 0.05)]
    for coarse, fine in itertools.pairwise(errors):
        assert 13.0 < coarse / fine < 19.0


def test_step_does_not_mutate_input():
    s = np.array([[0.0, 0.0, 0.0, 0.0, 0.0]])
    rkg_step(s, np.array([[1.0, 2.0]]), 0.005, R, W)
    assert s.tolist() == [[0.0, 0.0, 0.0, 0.0, 0.0]]
