"""The hunting law a robot computes in its own frame Sigma_i: eq. (1), Fig. 4 and eqs. (9)-(12).

Pure functions on plain floats (a robot senses a handful of points; numpy would only add
overhead). No I/O, no Zenoh: robot_agent.agent is the edge that feeds them.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

Vec2 = tuple[float, float]
ZERO: Vec2 = (0.0, 0.0)


@dataclass(frozen=True)
class Gains:
    """tau_ij (chain), tau (TARGET), delta and D of eq. (1); |d| of Section 5."""

    tau_chain: float
    tau_target: float
    delta: float
    repulsion_distance_m: float
    formation_norm: float


def repulsion(p: Vec2, delta: float, distance_m: float) -> Vec2:
    """delta (p - D p/|p|) inside distance D, zero outside: a push away from the point p."""
    r = math.hypot(p[0], p[1])
    if r > distance_m or r == 0.0:
        return ZERO
    scale = delta * (1.0 - distance_m / r)
    return (scale * p[0], scale * p[1])


def desired_velocity(
    neighbors: Sequence[Vec2],
    others: Iterable[Vec2],
    obstacles: Iterable[Vec2],
    target: Vec2 | None,
    formation: Vec2,
    gains: Gains,
) -> Vec2:
    """v~ of eq. (1): chain attraction + TARGET attraction (if seen) + d + repulsion from OBJ."""
    vx, vy = formation
    for p in neighbors:
        vx += gains.tau_chain * p[0]
        vy += gains.tau_chain * p[1]
    if target is not None:
        vx += gains.tau_target * target[0]
        vy += gains.tau_target * target[1]
    repelled: list[Vec2] = [*neighbors, *others, *obstacles]
    if target is not None:
        repelled.append(target)
    for p in repelled:
        rx, ry = repulsion(p, gains.delta, gains.repulsion_distance_m)
        vx += rx
        vy += ry
    return (vx, vy)


def role(neighbors: Sequence[Vec2]) -> str:
    """An end robot senses one chain neighbour, a non-end robot two (Section 5)."""
    if len(neighbors) == 1:
        return "end"
    if len(neighbors) >= 2:
        return "non-end"
    return "isolated"


def reactive_formation(neighbors: Sequence[Vec2], target: Vec2 | None, norm: float) -> Vec2:
    """Fig. 4: zero without TARGET; an end robot perpendicular to (p_j - p_t) on its own side;
    any other robot along the line from TARGET through itself."""
    if target is None:
        return ZERO
    away = (-target[0], -target[1])
    if len(neighbors) == 1:
        jx, jy = neighbors[0][0] - target[0], neighbors[0][1] - target[1]
        nx, ny = -jy, jx
        if nx * away[0] + ny * away[1] < 0.0:
            nx, ny = -nx, -ny
        length = math.hypot(nx, ny)
    else:
        nx, ny = away
        length = math.hypot(nx, ny)
    if length == 0.0:
        return ZERO
    return (norm * nx / length, norm * ny / length)


def fixed_formation(static_vector: Vec2, heading_rad: float) -> Vec2:
    """A formation vector given in the static frame, seen from a robot heading ``heading_rad``."""
    c, s = math.cos(heading_rad), math.sin(heading_rad)
    x, y = static_vector
    return (c * x + s * y, -s * x + c * y)


def wheel_speeds(
    v_desired: Vec2, theta_dot_rad_s: float, wheel_radius_m: float, half_wheelbase_m: float
) -> Vec2:
    """Eqs. (9)-(12): u = e_i . v~ (the x component in Sigma_i), split over the two wheels."""
    u = v_desired[0]
    turn = half_wheelbase_m * theta_dot_rad_s
    return ((u + turn) / wheel_radius_m, (u - turn) / wheel_radius_m)
