"""analysis.theory: the paper's linear theory (eqs. 16-24), checked by hand and against Fig. 7."""

from __future__ import annotations

import math

import numpy as np
import pytest

from swarm.analysis.theory import (
    best_rotation,
    chain_matrix,
    max_coordinate_error,
    predicted_relative_positions,
    rotate,
)
from swarm.protocol.scenario import (
    PAPER_FIG7_FORMATION_X,
    PAPER_FIG7_FORMATION_Y,
    PAPER_FIG7_RELATIVE_X,
    PAPER_FIG7_RELATIVE_Y,
)

FIG7_D = np.column_stack([PAPER_FIG7_FORMATION_X, PAPER_FIG7_FORMATION_Y])
FIG7_THETA = np.column_stack([PAPER_FIG7_RELATIVE_X, PAPER_FIG7_RELATIVE_Y])

# An asymmetric point set, so a rotation is identifiable.
POINTS = np.array([[1.0, 0.0], [0.5, 2.0], [-1.5, 0.7], [-0.2, -1.1], [2.0, 1.0]])


# -- chain_matrix ----------------------------------------------------------------------------


def test_chain_matrix_n3_by_hand():
    expected = np.array([[-4.0, 4.0, 0.0], [4.0, -8.0, 4.0], [0.0, 4.0, -4.0]])
    np.testing.assert_array_equal(chain_matrix(3, 4.0), expected)


def test_chain_matrix_n2_and_n1():
    np.testing.assert_array_equal(chain_matrix(2, 1.5), [[-1.5, 1.5], [1.5, -1.5]])
    np.testing.assert_array_equal(chain_matrix(1, 4.0), [[0.0]])


@pytest.mark.parametrize("n", [2, 3, 5, 8])
def test_chain_matrix_structure(n):
    b = chain_matrix(n, 4.0)
    assert b.shape == (n, n)
    np.testing.assert_array_equal(b, b.T)
    np.testing.assert_allclose(b.sum(axis=1), 0.0)
    for i in range(n):
        for j in range(n):
            if abs(i - j) == 1:
                assert b[i, j] == 4.0
            elif i != j:
                assert b[i, j] == 0.0
    assert b[0, 0] == b[-1, -1] == -4.0
    if n > 2:
        assert all(b[i, i] == -8.0 for i in range(1, n - 1))


# -- predicted_relative_positions (eq. 20) ---------------------------------------------------


def test_reproduces_paper_fig7():
    theta = predicted_relative_positions(FIG7_D, 4.0, 2.0)
    assert theta.shape == (8, 2)
    assert max_coordinate_error(theta, FIG7_THETA) <= 0.015


def test_paper_fig7_needs_tau_2():
    """docs/MODEL.md §8.1: the reported theta follows from the reported d only with tau = 2.0."""
    theta = predicted_relative_positions(FIG7_D, 4.0, 1.0)
    assert max_coordinate_error(theta, FIG7_THETA) > 0.1


def test_prediction_solves_equilibrium():
    """At theta the desired velocity B theta - tau theta + d vanishes, per axis."""
    rng = np.random.default_rng(0)
    d = rng.normal(size=(6, 2))
    theta = predicted_relative_positions(d, 3.0, 1.5)
    residual = (chain_matrix(6, 3.0) - 1.5 * np.eye(6)) @ theta + d
    np.testing.assert_allclose(residual, 0.0, atol=1e-12)


def test_prediction_by_hand_n2():
    # (B - tau I) = [[-3, 1], [1, -3]], inverse = -1/8 [[3, 1], [1, 3]]; theta = -(.)^-1 d.
    d = np.array([[1.0, 0.0], [0.0, 2.0]])
    theta = predicted_relative_positions(d, 1.0, 2.0)
    np.testing.assert_allclose(theta, np.array([[3.0, 2.0], [1.0, 6.0]]) / 8.0)


def test_prediction_is_linear_and_rotation_equivariant():
    theta = predicted_relative_positions(FIG7_D, 4.0, 2.0)
    np.testing.assert_allclose(predicted_relative_positions(2.0 * FIG7_D, 4.0, 2.0), 2.0 * theta)
    angle = math.radians(40.0)
    np.testing.assert_allclose(
        predicted_relative_positions(rotate(FIG7_D, angle), 4.0, 2.0),
        rotate(theta, angle),
        atol=1e-12,
    )


def test_zero_formation_gives_target():
    theta = predicted_relative_positions(np.zeros((5, 2)), 4.0, 2.0)
    np.testing.assert_array_equal(theta, np.zeros((5, 2)))


# -- rotate / best_rotation ------------------------------------------------------------------


def test_rotate_by_hand():
    np.testing.assert_allclose(
        rotate(np.array([[1.0, 0.0], [0.0, 2.0]]), math.pi / 2),
        [[0.0, 1.0], [-2.0, 0.0]],
        atol=1e-15,
    )
    c, s = math.cos(math.radians(30)), math.sin(math.radians(30))
    np.testing.assert_allclose(
        rotate(np.array([[2.0, 1.0]]), math.radians(30)), [[2 * c - s, 2 * s + c]]
    )


def test_rotate_preserves_norms_and_composes():
    r = rotate(POINTS, 0.7)
    np.testing.assert_allclose(np.linalg.norm(r, axis=1), np.linalg.norm(POINTS, axis=1))
    np.testing.assert_allclose(rotate(rotate(POINTS, 0.3), 0.4), r)
    np.testing.assert_allclose(rotate(r, -0.7), POINTS, atol=1e-15)
    np.testing.assert_allclose(rotate(POINTS, 0.0), POINTS)


@pytest.mark.parametrize("degrees", [30.0, -30.0, 0.0, 90.0, 135.0, -170.0])
def test_best_rotation_recovers_known_rotation(degrees):
    angle = math.radians(degrees)
    measured = rotate(POINTS, angle)
    found = best_rotation(measured, POINTS)
    assert found == pytest.approx(angle, abs=1e-12)
    # Rotating the reference by it lands on the measurement; undoing it recovers the reference.
    np.testing.assert_allclose(rotate(POINTS, found), measured, atol=1e-12)
    np.testing.assert_allclose(rotate(measured, -found), POINTS, atol=1e-12)


def test_best_rotation_direction():
    """Reference onto measured, not the other way round."""
    measured = rotate(POINTS, math.radians(30.0))
    assert best_rotation(POINTS, measured) == pytest.approx(math.radians(-30.0))


def test_best_rotation_with_noise_and_scale():
    rng = np.random.default_rng(1)
    angle = math.radians(30.0)
    measured = 1.3 * rotate(FIG7_THETA, angle) + rng.normal(scale=0.01, size=FIG7_THETA.shape)
    assert best_rotation(measured, FIG7_THETA) == pytest.approx(angle, abs=math.radians(1.0))


def test_best_rotation_minimises_least_squares():
    rng = np.random.default_rng(2)
    measured = rotate(POINTS, 1.1) + rng.normal(scale=0.2, size=POINTS.shape)
    best = best_rotation(measured, POINTS)

    def cost(a: float) -> float:
        return float(np.sum((rotate(POINTS, a) - measured) ** 2))

    grid = np.linspace(-math.pi, math.pi, 3601)
    assert cost(best) <= min(cost(a) for a in grid) + 1e-12


def test_best_rotation_aligns_rotated_fig7():
    measured = rotate(FIG7_THETA, math.radians(-25.0))
    aligned = rotate(FIG7_THETA, best_rotation(measured, FIG7_THETA))
    assert max_coordinate_error(aligned, measured) < 1e-12


# -- max_coordinate_error --------------------------------------------------------------------


def test_max_coordinate_error():
    a = np.array([[0.0, 0.0], [1.0, 1.0]])
    b = np.array([[0.1, -0.05], [1.0, 0.7]])
    assert max_coordinate_error(a, b) == pytest.approx(0.3)
    assert max_coordinate_error(b, a) == pytest.approx(0.3)
    assert max_coordinate_error(a, a) == 0.0
    assert isinstance(max_coordinate_error(a, b), float)


def test_max_coordinate_error_is_per_coordinate_not_euclidean():
    a = np.zeros((1, 2))
    b = np.array([[0.3, 0.4]])
    assert max_coordinate_error(a, b) == pytest.approx(0.4)
