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


# -- formation design (eqs. 21-24) -----------------------------------------------------------


def incidence_matrix(n: int) -> FloatArray:
    """Eq. (21): the (n-1) x n incidence matrix P with row k = e_k - e_n (k = 1..n-1).

    phi = P theta are the troop's positions relative to R_n; P has full row rank and its null
    space is spanned by 1, so phi fixes the shape and leaves only a common shift free.
    """
    if n < 2:
        raise ValueError(f"n = {n}: the chain needs at least 2 robots")
    p = np.zeros((n - 1, n))
    p[:, : n - 1] = np.eye(n - 1)
    p[:, n - 1] = -1.0
    return p


def _formation_of(shape: FloatArray, positions: bool) -> FloatArray:
    """phi ((n-1) x 2) from ``shape``: phi itself, or n positions turned into P positions."""
    arr = np.asarray(shape, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise ValueError(f"expected an array of [x, y] rows, got shape {arr.shape}")
    if positions:
        return np.asarray(incidence_matrix(arr.shape[0]) @ arr, dtype=np.float64)
    if arr.shape[0] < 1:
        raise ValueError("phi needs at least one row (n >= 2 robots)")
    return arr


def design_formation_vectors(
    shape: FloatArray,
    tau_chain: float,
    tau_target: float,
    h: tuple[float, float] = (0.0, 0.0),
    *,
    positions: bool = False,
) -> FloatArray:
    """Eq. (23): the static-frame formation vectors (n x 2) that make the formation phi,
        d = -(B - tau I) P^T (P P^T)^-1 phi - tau h 1      (per axis, P = incidence_matrix(n)).

    ``shape`` is phi ((n-1) x 2, positions relative to R_n), or, with ``positions=True``, the
    wanted positions themselves (n x 2), turned into phi = P positions first. h = (h_x, h_y)
    are eq. (23)'s free scalars: by eq. (24) the troop settles at P^T (P P^T)^-1 phi - h 1,
    i.e. the shape centred on TARGET, shifted by -h (see :func:`predicted_placement`).
    """
    phi = _formation_of(shape, positions)
    n = phi.shape[0] + 1
    p = incidence_matrix(n)
    a = chain_matrix(n, tau_chain) - tau_target * np.eye(n)
    centred = p.T @ np.linalg.solve(p @ p.T, phi)  # n x 2, the minimum-norm (mean-zero) solution
    shift = tau_target * np.outer(np.ones(n), np.asarray(h, dtype=np.float64))
    return np.asarray(-a @ centred - shift, dtype=np.float64)


def predicted_placement(
    shape: FloatArray,
    tau_chain: float,
    tau_target: float,
    h: tuple[float, float] = (0.0, 0.0),
    *,
    positions: bool = False,
) -> FloatArray:
    """Where the troop settles relative to TARGET (n x 2) with the formation vectors that
    :func:`design_formation_vectors` designs for (shape, h): eq. (20) of those d.

    By eq. (24) this equals P^T (P P^T)^-1 phi - h 1: the wanted shape with its centroid on
    TARGET, shifted by -h (since (B - tau I) 1 = -tau 1).
    """
    d = design_formation_vectors(shape, tau_chain, tau_target, h, positions=positions)
    return predicted_relative_positions(d, tau_chain, tau_target)
