"""robot_agent.heading: the heading policies of Section 5 and odometry (docs/MODEL.md §2.4-2.5)."""

from __future__ import annotations

import math

import pytest

from robot_agent.heading import HeadingPolicy, odometry_heading

PI = math.pi
OMEGA = 2 * PI / 2.5  # 2.513274... rad/s
QUARTER = 0.625  # omega * 0.625 = pi/2: sin = 1
THREE_QUARTERS = 1.875  # omega * 1.875 = 3pi/2: sin = -1


def test_defaults_are_section_5():
    p = HeadingPolicy("osc")
    assert p.omega_rad_s == pytest.approx(OMEGA)
    assert (p.gain, p.center_rad, p.amplitude_rad, p.decay_gain) == pytest.approx(
        (4.0, -PI / 2, PI, 10.0)
    )


@pytest.mark.parametrize("t, theta", [(0.0, 0.0), (1.3, -2.0), (17.0, 40.0)])
def test_ccw_cw_constant(t, theta):
    assert HeadingPolicy("ccw").rate(t, theta, 1.0) == pytest.approx(OMEGA)
    assert HeadingPolicy("cw").rate(t, theta, 1.0) == pytest.approx(-OMEGA)
    assert HeadingPolicy("constant").rate(t, theta, 1.0) == 0.0


def test_osc_hand_computed():
    p = HeadingPolicy("osc")
    # t = 0: sin 0 = 0, wanted = -pi/2; theta = -pi/2 -> 4*0 = 0
    assert p.rate(0.0, -PI / 2, 1.0) == pytest.approx(0.0, abs=1e-12)
    # t = 0, theta = 0: 4*(-pi/2 - 0) = -2 pi
    assert p.rate(0.0, 0.0, 1.0) == pytest.approx(-2 * PI)
    # t = 0.625: wanted = -pi/2 + pi = pi/2; theta = 0 -> 4*(pi/2) = 2 pi
    assert p.rate(QUARTER, 0.0, 1.0) == pytest.approx(2 * PI)
    # t = 1.875: wanted = -pi/2 - pi = -3pi/2; theta = 0 -> -6 pi
    assert p.rate(THREE_QUARTERS, 0.0, 1.0) == pytest.approx(-6 * PI)
    # t = 0.625, theta = 1: 4*(pi/2 - 1) = 2pi - 4
    assert p.rate(QUARTER, 1.0, 1.0) == pytest.approx(2 * PI - 4.0)
    # osc ignores |v~|
    assert p.rate(QUARTER, 0.0, 0.0) == pytest.approx(2 * PI)


def test_osc_decay_amplitude_min_pi_g_v():
    p = HeadingPolicy("osc_decay")
    # |v~| = 0: A = 0, wanted = -pi/2 at every t; theta = 0 -> 4*(-pi/2) = -2 pi
    for t in (0.0, QUARTER, THREE_QUARTERS, 3.7):
        assert p.rate(t, 0.0, 0.0) == pytest.approx(-2 * PI)
    # ... and at theta = -pi/2 it stays put
    assert p.rate(QUARTER, -PI / 2, 0.0) == pytest.approx(0.0, abs=1e-12)
    # |v~| = 0.1: A = min(pi, 10*0.1) = 1; t = 0.625: wanted = -pi/2 + 1 -> 4*(1 - pi/2)
    assert p.rate(QUARTER, 0.0, 0.1) == pytest.approx(4.0 - 2 * PI)
    # |v~| = 5: A = min(pi, 50) = pi, same as osc: 2 pi
    assert p.rate(QUARTER, 0.0, 5.0) == pytest.approx(2 * PI)


def test_unknown_policy_raises():
    with pytest.raises(ValueError, match="spin"):
        HeadingPolicy("spin").rate(0.0, 0.0, 0.0)


def test_odometry_heading():
    # R/(2W) = 0.02/0.1 = 0.2; encoders (10, 5): 0.2*(10 - 5) = 1 -> theta = -pi/2 + 1
    assert odometry_heading(-PI / 2, (10.0, 5.0), 0.02, 0.05) == pytest.approx(-PI / 2 + 1.0)
    # equal wheel angles: no turn
    assert odometry_heading(0.3, (7.0, 7.0), 0.02, 0.05) == pytest.approx(0.3)
    # (phi1 - phi2) = 2.5 pi -> 0.2*2.5 pi = pi/2
    assert odometry_heading(0.0, (1.25 * PI, -1.25 * PI), 0.02, 0.05) == pytest.approx(PI / 2)
    # not wrapped: a full turn and a half stays 3 pi
    assert odometry_heading(0.0, (7.5 * PI, -7.5 * PI), 0.02, 0.05) == pytest.approx(3 * PI)
