"""The paper's linear theory (eqs. 16-24) as numpy functions, for checking runs against it."""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]


def chain_matrix(n: int, tau_chain: float) -> FloatArray:
    """B of the open chain: b_ij = tau_ij for j in L_i, b_ii = -sum_j b_ij."""
    b = np.zeros((n, n))
    for i in range(n - 1):
        b[i, i + 1] = b[i + 1, i] = tau_chain
    b[np.diag_indices(n)] = -b.sum(axis=1)
    return b


def predicted_relative_positions(
    formation: FloatArray, tau_chain: float, tau_target: float
) -> FloatArray:
    """Eq. (20): theta = -(B - tau I)^-1 d per axis; d and theta are n x 2, static frame."""
    n = formation.shape[0]
    a = chain_matrix(n, tau_chain) - tau_target * np.eye(n)
    return np.asarray(-np.linalg.solve(a, formation), dtype=np.float64)


def best_rotation(measured: FloatArray, reference: FloatArray) -> float:
    """The angle (rad) about the origin (TARGET) that best maps ``reference`` onto ``measured``
    in the least-squares sense (2-D Kabsch)."""
    dot = float(np.sum(reference[:, 0] * measured[:, 0] + reference[:, 1] * measured[:, 1]))
    cross = float(np.sum(reference[:, 0] * measured[:, 1] - reference[:, 1] * measured[:, 0]))
    return math.atan2(cross, dot)


def rotate(points: FloatArray, angle_rad: float) -> FloatArray:
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    return np.asarray(points @ np.array([[c, s], [-s, c]]), dtype=np.float64)


def max_coordinate_error(a: FloatArray, b: FloatArray) -> float:
    return float(np.max(np.abs(a - b)))
