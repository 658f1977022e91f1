"""robot_agent.control against hand-computed values (docs/MODEL.md §2: eq. 1, Fig. 4, eqs. 9-12).

Gains throughout: tau_ij = 4, tau = 2, delta = 200, D = 0.3, |d| = 3 (Section 5).
"""

from __future__ import annotations

import math

import pytest

from robot_agent.control import (
    Gains,
    desired_velocity,
    fixed_formation,
    reactive_formation,
    repulsion,
    role,
    wheel_speeds,
)

G = Gains(tau_chain=4.0, tau_target=2.0, delta=200.0, repulsion_distance_m=0.3, formation_norm=3.0)
ZERO = (0.0, 0.0)
SQRT5 = math.sqrt(5.0)


def approx(v, abs_=1e-12):
    return pytest.approx(v, abs=abs_)


# -- eq. (1), one term at a time ------------------------------------------------------------


def test_chain_attraction_sums_tau_ij_p_j():
    # neighbours (1, 0) and (0, 2), both farther than D:
    # 4*(1, 0) + 4*(0, 2) = (4, 8)
    v = desired_velocity([(1.0, 0.0), (0.0, 2.0)], [], [], None, ZERO, G)
    assert v == approx((4.0, 8.0))


def test_target_attraction_only_when_seen():
    # seen TARGET at (1.5, -2): 2*(1.5, -2) = (3, -4)
    assert desired_velocity([], [], [], (1.5, -2.0), ZERO, G) == approx((3.0, -4.0))
    # not seen: tau_i = 0, nothing else present
    assert desired_velocity([], [], [], None, ZERO, G) == approx((0.0, 0.0))


def test_formation_vector_is_added_as_is():
    # d = (0.5, -0.25) alone
    assert desired_velocity([], [], [], None, (0.5, -0.25), G) == approx((0.5, -0.25))
    # with a neighbour at (1, 1): 4*(1, 1) + (0.5, -0.25) = (4.5, 3.75)
    v = desired_velocity([(1.0, 1.0)], [], [], None, (0.5, -0.25), G)
    assert v == approx((4.5, 3.75))


def test_repulsion_inside_d_hand_computed():
    # p = (0.1, 0): 200*((0.1, 0) - 0.3*(1, 0)) = 200*(-0.2, 0) = (-40, 0)
    assert repulsion((0.1, 0.0), 200.0, 0.3) == approx((-40.0, 0.0), 1e-9)
    # p = (0.12, 0.16), |p| = 0.2, p/|p| = (0.6, 0.8):
    # 200*((0.12, 0.16) - (0.18, 0.24)) = 200*(-0.06, -0.08) = (-12, -16)
    assert repulsion((0.12, 0.16), 200.0, 0.3) == approx((-12.0, -16.0), 1e-9)
    # p = (0, -0.2): 200*((0, -0.2) - 0.3*(0, -1)) = 200*(0, 0.1) = (0, 20)
    assert repulsion((0.0, -0.2), 200.0, 0.3) == approx((0.0, 20.0), 1e-9)


def test_repulsion_zero_outside_d():
    assert repulsion((0.31, 0.0), 200.0, 0.3) == (0.0, 0.0)
    assert repulsion((0.3000001, 0.0), 200.0, 0.3) == (0.0, 0.0)
    assert repulsion((5.0, -7.0), 200.0, 0.3) == (0.0, 0.0)


def test_repulsion_continuous_zero_at_d():
    # |p| = D exactly: 200*(1 - 0.3/0.3)*p = 0
    assert repulsion((0.3, 0.0), 200.0, 0.3) == approx((0.0, 0.0))
    assert repulsion((0.0, -0.3), 200.0, 0.3) == approx((0.0, 0.0))
    # just inside: p = (0.2999999, 0): 200*(0.2999999 - 0.3) = -2e-5 (tends to 0)
    assert repulsion((0.2999999, 0.0), 200.0, 0.3) == approx((-2e-5, 0.0), 1e-9)


def test_repulsion_from_a_neighbour_adds_to_its_attraction():
    # neighbour (0.2, 0): attraction 4*(0.2, 0) = (0.8, 0);
    # repulsion 200*(0.2 - 0.3) = -20; total (-19.2, 0)
    v = desired_velocity([(0.2, 0.0)], [], [], None, ZERO, G)
    assert v == approx((-19.2, 0.0), 1e-9)


def test_repulsion_from_other_robots_without_attraction():
    # other (0.1, 0): (-40, 0); other (0.5, 0.5) beyond D: nothing, and M_i is not attracted
    v = desired_velocity([], [(0.1, 0.0), (0.5, 0.5)], [], None, ZERO, G)
    assert v == approx((-40.0, 0.0), 1e-9)
    assert desired_velocity([], [(0.5, 0.5)], [], None, ZERO, G) == approx((0.0, 0.0))


def test_repulsion_from_obstacle_points():
    # obstacle surface point (0, 0.25): 200*((0, 0.25) - 0.3*(0, 1)) = (0, -10)
    v = desired_velocity([], [], [(0.0, 0.25)], None, ZERO, G)
    assert v == approx((0.0, -10.0), 1e-9)
    # beyond D: nothing (and obstacles are never attractive)
    assert desired_velocity([], [], [(0.0, 0.5)], None, ZERO, G) == approx((0.0, 0.0))


def test_repulsion_from_target():
    # TARGET (-0.1, 0), seen: attraction 2*(-0.1, 0) = (-0.2, 0);
    # repulsion 200*((-0.1, 0) - 0.3*(-1, 0)) = 200*(0.2, 0) = (40, 0); total (39.8, 0)
    v = desired_velocity([], [], [], (-0.1, 0.0), ZERO, G)
    assert v == approx((39.8, 0.0), 1e-9)


def test_desired_velocity_combined():
    neighbors = [(1.0, 0.5), (0.0, -0.25)]
    others = [(0.1, 0.0), (0.5, 0.5)]
    obstacles = [(-0.15, 0.2)]
    target = (2.0, -1.0)
    formation = (1.5, -0.5)
    # chain: 4*(1, 0.5) + 4*(0, -0.25) = (4, 2) + (0, -1) = (4, 1)
    # TARGET: 2*(2, -1) = (4, -2) (|p_t| > D: no repulsion)
    # d: (1.5, -0.5)
    # repulsion, neighbour (0, -0.25): 200*((0, -0.25) - 0.3*(0, -1)) = (0, 10)
    # repulsion, other (0.1, 0): (-40, 0); other (0.5, 0.5): none
    # repulsion, obstacle (-0.15, 0.2): |p| = 0.25, unit (-0.6, 0.8),
    #   200*((-0.15, 0.2) - (-0.18, 0.24)) = 200*(0.03, -0.04) = (6, -8)
    # x: 4 + 4 + 1.5 + 0 - 40 + 6 = -24.5 ; y: 1 - 2 - 0.5 + 10 + 0 - 8 = 0.5
    v = desired_velocity(neighbors, others, obstacles, target, formation, G)
    assert v == approx((-24.5, 0.5), 1e-9)


# -- Fig. 4: reactive formation vectors ----------------------------------------------------


def test_reactive_non_end_points_from_target_through_robot():
    neighbors = [(1.0, 0.0), (-1.0, 0.0)]
    # p_t = (3, 4), |p_t| = 5: d = 3*(-3, -4)/5 = (-1.8, -2.4)
    assert reactive_formation(neighbors, (3.0, 4.0), 3.0) == approx((-1.8, -2.4))
    # p_t = (-1, 0): d = 3*(1, 0) = (3, 0)
    assert reactive_formation(neighbors, (-1.0, 0.0), 3.0) == approx((3.0, 0.0))
    # the norm is |d|
    assert reactive_formation(neighbors, (3.0, 4.0), 1.0) == approx((-0.6, -0.8))


def test_reactive_end_one_side():
    # p_j = (1, 0), p_t = (0, -2): p_j - p_t = (1, 2); perpendiculars +-(-2, 1)/sqrt5;
    # -p_t = (0, 2): (-2, 1).(0, 2) = 2 > 0, so n = (-2, 1)/sqrt5, d = (-6/sqrt5, 3/sqrt5)
    d = reactive_formation([(1.0, 0.0)], (0.0, -2.0), 3.0)
    assert d == approx((-6.0 / SQRT5, 3.0 / SQRT5))
    assert d[0] * 1.0 + d[1] * 2.0 == approx(0.0)  # perpendicular to p_j - p_t
    assert d[0] * 0.0 + d[1] * 2.0 > 0.0  # n . (-p_t) > 0
    assert math.hypot(*d) == approx(3.0)


def test_reactive_end_other_side():
    # p_j = (-1, 0), p_t = (0, -2): p_j - p_t = (-1, 2); perpendiculars +-(2, 1)/sqrt5;
    # (2, 1).(0, 2) = 2 > 0, so d = (6/sqrt5, 3/sqrt5)
    d = reactive_formation([(-1.0, 0.0)], (0.0, -2.0), 3.0)
    assert d == approx((6.0 / SQRT5, 3.0 / SQRT5))
    assert d[0] * -1.0 + d[1] * 2.0 == approx(0.0)
    assert d[1] * 2.0 > 0.0
    assert math.hypot(*d) == approx(3.0)


def test_reactive_end_generic_geometry():
    # p_j = (2, 1), p_t = (1, 3): p_j - p_t = (1, -2); perpendiculars +-(2, 1)/sqrt5;
    # -p_t = (-1, -3): (2, 1).(-1, -3) = -5 < 0, so n = (-2, -1)/sqrt5
    d = reactive_formation([(2.0, 1.0)], (1.0, 3.0), 3.0)
    assert d == approx((-6.0 / SQRT5, -3.0 / SQRT5))


def test_reactive_zero_when_target_unseen():
    assert reactive_formation([(1.0, 0.0)], None, 3.0) == (0.0, 0.0)
    assert reactive_formation([(1.0, 0.0), (-1.0, 0.0)], None, 3.0) == (0.0, 0.0)


# -- fixed formation vectors (Fig. 14) -------------------------------------------------------


def test_fixed_formation_rotates_into_sigma_i():
    # heading 0: unchanged
    assert fixed_formation((-2.2, -1.6), 0.0) == approx((-2.2, -1.6))
    # heading pi/2: static +x is the robot's -y: (1, 0) -> (0, -1)
    assert fixed_formation((1.0, 0.0), math.pi / 2) == approx((0.0, -1.0))
    # heading pi/2: (x, y) -> (y, -x): (-2.2, -1.6) -> (-1.6, 2.2)
    assert fixed_formation((-2.2, -1.6), math.pi / 2) == approx((-1.6, 2.2))
    # heading pi: (x, y) -> (-x, -y)
    assert fixed_formation((-2.2, -1.6), math.pi) == approx((2.2, 1.6))
    # heading pi/6: (2, 0) -> (2 cos 30deg, -2 sin 30deg) = (sqrt3, -1)
    assert fixed_formation((2.0, 0.0), math.pi / 6) == approx((math.sqrt(3.0), -1.0))
    # heading -pi/2 (the start heading): (0, 4) -> (-4, 0)
    assert fixed_formation((0.0, 4.0), -math.pi / 2) == approx((-4.0, 0.0))


# -- eqs. (9)-(12): wheel speeds ---------------------------------------------------------------


def test_wheel_speeds_hand_computed():
    # v~ = (0.3, 5), theta_dot = 2, R = 0.02, W = 0.05: u = 0.3 (y ignored), W*theta_dot = 0.1
    # phi1 = (0.3 + 0.1)/0.02 = 20, phi2 = (0.3 - 0.1)/0.02 = 10
    phi1, phi2 = wheel_speeds((0.3, 5.0), 2.0, 0.02, 0.05)
    assert (phi1, phi2) == approx((20.0, 10.0), 1e-9)
    # forward speed R/2 (phi1 + phi2) = 0.01*30 = 0.3 = x component of v~
    assert 0.02 / 2 * (phi1 + phi2) == approx(0.3)
    # turn rate R/(2W) (phi1 - phi2) = 0.2*10 = 2 = theta_dot
    assert 0.02 / (2 * 0.05) * (phi1 - phi2) == approx(2.0)


@pytest.mark.parametrize(
    "v, theta_dot, r, w",
    [
        ((-1.3, 0.7), -2.513, 0.02, 0.05),
        ((0.0, 4.0), 0.0, 0.05, 0.2),
        ((2.5, -1.0), 6.0, 0.1, 0.15),
    ],
)
def test_wheel_speeds_reproduce_u_and_theta_dot(v, theta_dot, r, w):
    phi1, phi2 = wheel_speeds(v, theta_dot, r, w)
    assert r / 2 * (phi1 + phi2) == approx(v[0], 1e-12)
    assert r / (2 * w) * (phi1 - phi2) == approx(theta_dot, 1e-12)


def test_role():
    assert role([(1.0, 0.0)]) == "end"
    assert role([(1.0, 0.0), (-1.0, 0.0)]) == "non-end"
    assert role([]) == "isolated"
