"""Wanted troop shapes around TARGET, and the fixed formation vectors that make them (eq. 23).

A shape is an n x 2 array of positions relative to TARGET in the static frame, row i for
robot R(i+1): R1 and Rn are the ends of the open chain, so consecutive rows are chain
neighbours. :func:`design_scenario` turns a shape into a scenario whose fixed formation
vectors make the troop settle exactly there (by the linear theory, eq. 20).

The linear theory holds only while no repulsion is active, so every robot must end more than
D = 0.3 m from every other robot and from TARGET: the built-in shapes keep at least
:data:`MIN_CLEARANCE_M` (0.35 m) and their default sizes at least :data:`DEFAULT_CLEARANCE_M`.

That is a condition on where the troop ends, not on its way there. From fig7's start line the
way to a shape that wraps round TARGET (circle, triangle, arc) crosses itself: the end robots'
vectors point across the open gap (an end robot has one chain neighbour, so its d must do the
other's pull), R8 cuts across R7 and R6 in the first second and passes 0.25 m from TARGET,
and the rotating heading adds loops of about |v~| / (4 omega). Repulsion then acts for a
moment (pairs come to ~0.24 m < D, bodies never touch); the averaged system without repulsion
would bring pairs to 0.16 m. No circle radius (0.8 ... 2 m) or gap direction avoids it
reliably; the final shape is unaffected (the repulsion is off again long before the end). The
default line comes straight down and never enters D.
"""

from __future__ import annotations

import csv
import io
import math
import tomllib
from collections.abc import Callable
from dataclasses import replace
from itertools import pairwise
from pathlib import Path
from typing import Any

import numpy as np

from swarm.analysis.theory import FloatArray, chain_matrix, predicted_relative_positions
from swarm.errors import ScenarioError
from swarm.protocol.scenario import Scenario, start_line

MIN_CLEARANCE_M = 0.35
"""A designed shape keeps every pair of robots, and every robot and TARGET, this far apart
(the repulsion distance D is 0.3 m; inside it the linear theory no longer holds)."""

DEFAULT_CLEARANCE_M = 0.4
"""Default shape sizes are the nominal ones, enlarged where n needs it to keep this clearance."""


class FormationError(ScenarioError):
    """A wanted shape is malformed, unreadable or too tight for the linear theory."""


# -- checks ----------------------------------------------------------------------------------


def clearances(positions: FloatArray) -> tuple[float, tuple[int, int], float, int]:
    """(smallest robot-robot distance, its robots (1-based), smallest robot-TARGET distance,
    its robot) of a shape relative to TARGET."""
    p = np.asarray(positions, dtype=np.float64)
    n = p.shape[0]
    gaps = np.hypot(*(p[:, None, :] - p[None, :, :]).transpose(2, 0, 1))
    gaps[np.diag_indices(n)] = math.inf
    i, j = np.unravel_index(int(np.argmin(gaps)), gaps.shape)
    to_target = np.hypot(p[:, 0], p[:, 1])
    k = int(np.argmin(to_target))
    pair = (int(min(i, j)) + 1, int(max(i, j)) + 1)
    return float(gaps[i, j]), pair, float(to_target[k]), k + 1


def check_shape(positions: FloatArray, min_clearance_m: float = MIN_CLEARANCE_M) -> FloatArray:
    """``positions`` as a float n x 2 array, or FormationError if it is not one, has fewer
    than 2 robots, or puts two robots (or a robot and TARGET) closer than ``min_clearance_m``."""
    p = np.asarray(positions, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 2:
        raise FormationError(f"a shape is n rows of [x, y], got an array of shape {p.shape}")
    if p.shape[0] < 2:
        raise FormationError(f"a shape needs at least 2 robots, got {p.shape[0]}")
    if not np.all(np.isfinite(p)):
        raise FormationError("a shape's positions must be finite numbers")
    pair_m, (i, j), target_m, k = clearances(p)
    if pair_m < min_clearance_m:
        raise FormationError(
            f"R{i} and R{j} would end {pair_m:.3f} m apart (< {min_clearance_m} m): "
            "inside the repulsion distance the linear theory does not hold"
        )
    if target_m < min_clearance_m:
        raise FormationError(f"R{k} would end {target_m:.3f} m from TARGET (< {min_clearance_m} m)")
    return p


def _fit(unit: FloatArray, size: float | None, nominal: float) -> FloatArray:
    """``unit`` (a shape of size 1) scaled to ``size``, or by default to ``nominal`` enlarged
    as far as needed for DEFAULT_CLEARANCE_M."""
    if size is None:
        pair_m, _, target_m, _ = clearances(unit)
        size = max(nominal, DEFAULT_CLEARANCE_M / min(pair_m, target_m))
    if not (size > 0 and math.isfinite(size)):
        raise FormationError(f"a shape's size must be a positive number of metres, got {size}")
    return check_shape(unit * size)


def _need_robots(n: int) -> None:
    if n < 2:
        raise FormationError(f"n = {n}: the chain needs at least 2 robots")


# -- built-in shapes -------------------------------------------------------------------------


def line(
    n: int,
    length_m: float | None = None,
    offset_m: float = 0.5,
    angle_rad: float = 0.0,
) -> FloatArray:
    """n robots evenly spaced on a segment of ``length_m`` (default 0.5 m per gap), R1 at its
    start, running along ``angle_rad`` and passing ``offset_m`` from TARGET on its left side.

    The default (angle 0) is a horizontal line 0.5 m above TARGET, on the start line's side,
    R1 on the left: every robot comes straight down to its place.
    """
    _need_robots(n)
    length = 0.5 * (n - 1) if length_m is None else length_m
    if not (length > 0 and math.isfinite(length)):
        raise FormationError(f"line: length_m must be a positive number, got {length_m}")
    along = np.array([math.cos(angle_rad), math.sin(angle_rad)])
    normal = np.array([-along[1], along[0]])
    s = np.linspace(-length / 2.0, length / 2.0, n)
    return check_shape(s[:, None] * along[None, :] + offset_m * normal[None, :])


def arc(
    n: int,
    radius_m: float | None = None,
    span_rad: float = math.pi,
    center_rad: float = math.pi / 2.0,
) -> FloatArray:
    """n robots evenly on an arc of ``span_rad`` about TARGET, centred on direction
    ``center_rad`` (default: the half circle facing the start line), R1 at its
    counter-clockwise end (the left one, seen from the start line).

    Default radius 1.0 m, larger for many robots.
    """
    _need_robots(n)
    if not (0.0 < span_rad <= 2.0 * math.pi):
        raise FormationError(f"arc: span_rad must be in (0, 2 pi], got {span_rad}")
    angles = center_rad + span_rad / 2.0 - span_rad * np.arange(n) / (n - 1)
    unit = np.column_stack((np.cos(angles), np.sin(angles)))
    return _fit(unit, radius_m, 1.0)


def circle(n: int, radius_m: float | None = None, start_rad: float | None = None) -> FloatArray:
    """n robots evenly on a circle about TARGET, 2 pi / n apart, R1 .. Rn clockwise from
    ``start_rad``. The default start puts the chain's open gap (between Rn and R1, which are
    not chain neighbours) at the bottom, the side away from the start line, R1 left of it.

    Default radius 1.0 m, larger for many robots.
    """
    _need_robots(n)
    start = -math.pi / 2.0 - math.pi / n if start_rad is None else start_rad
    angles = start - 2.0 * math.pi * np.arange(n) / n
    unit = np.column_stack((np.cos(angles), np.sin(angles)))
    return _fit(unit, radius_m, 1.0)


def triangle(n: int, side_m: float | None = None, rotation_rad: float = 0.0) -> FloatArray:
    """n robots evenly along the outline of an equilateral triangle centred on TARGET (one
    vertex up, then rotated by ``rotation_rad``), clockwise from the middle of its bottom side:
    the chain's open gap is there, R1 left of it.

    Default side 2.4 m (TARGET 0.69 m from every side), larger for many robots.
    """
    _need_robots(n)
    circumradius = 1.0 / math.sqrt(3.0)  # of a unit side
    top = np.array([0.0, circumradius])
    left = np.array([-0.5, -circumradius / 2.0])
    right = np.array([0.5, -circumradius / 2.0])
    bottom_mid = (left + right) / 2.0
    # clockwise walk: bottom middle -> left vertex -> top -> right vertex -> bottom middle
    corners = [bottom_mid, left, top, right, bottom_mid]
    lengths = [float(np.hypot(*(b - a))) for a, b in pairwise(corners)]
    perimeter = sum(lengths)
    unit = np.zeros((n, 2))
    for k in range(n):
        t = (k + 0.5) * perimeter / n
        for (a, b), length in zip(pairwise(corners), lengths, strict=True):
            if t <= length:
                unit[k] = a + (b - a) * (t / length)
                break
            t -= length
    c, s = math.cos(rotation_rad), math.sin(rotation_rad)
    unit = unit @ np.array([[c, s], [-s, c]])
    return _fit(unit, side_m, 2.4)


SHAPE_SIZE_PARAMETER = {
    "line": "length_m",
    "arc": "radius_m",
    "circle": "radius_m",
    "triangle": "side_m",
}
"""The keyword that sets each built-in shape's size (``swarm formation design --size``)."""

SHAPES: dict[str, Callable[[int], FloatArray]] = {
    "line": line,
    "arc": arc,
    "triangle": triangle,
    "circle": circle,
}
"""The built-in shapes by name, each called as ``SHAPES[name](n)`` with default sizes."""


def builtin_shape(name: str, n: int, **sizes: float) -> FloatArray:
    """A built-in shape by name for n robots; ``sizes`` are that shape's keyword parameters."""
    if name not in SHAPES:
        raise FormationError(f"shape {name!r}: not one of {', '.join(SHAPES)}")
    try:
        return SHAPES[name](n, **sizes)
    except TypeError as exc:
        raise FormationError(f"shape {name!r}: {exc}") from None


# -- shape files ------------------------------------------------------------------------------


def _pairs(rows: list[Any], source: str) -> FloatArray:
    out = []
    for k, row in enumerate(rows):
        ok = (
            isinstance(row, list)
            and len(row) == 2
            and all(isinstance(c, (int, float)) and not isinstance(c, bool) for c in row)
        )
        if not ok:
            raise FormationError(f"{source}: positions[{k}]: expected [x, y], got {row!r}")
        out.append((float(row[0]), float(row[1])))
    return np.array(out, dtype=np.float64).reshape(-1, 2)


def _csv_rows(text: str, source: str) -> FloatArray:
    out = []
    for number, fields in enumerate(csv.reader(io.StringIO(text)), start=1):
        cells = [f.strip() for f in fields]
        if not cells or not any(cells) or cells[0].startswith("#"):
            continue
        if len(cells) != 2:
            raise FormationError(f"{source}:{number}: expected 'x,y', got {','.join(cells)!r}")
        try:
            out.append((float(cells[0]), float(cells[1])))
        except ValueError:
            if not out and [c.lower() for c in cells] == ["x", "y"]:
                continue  # a header line
            raise FormationError(
                f"{source}:{number}: expected two numbers 'x,y', got {','.join(cells)!r}"
            ) from None
    return np.array(out, dtype=np.float64).reshape(-1, 2)


def load_shape_file(path: str | Path) -> FloatArray:
    """Wanted positions relative to TARGET (static frame, R1 first) from a file.

    ``*.toml``: ``positions = [[x, y], ...]``. Anything else is read as CSV: one ``x,y`` line
    per robot; blank lines, ``#`` comments and an ``x,y`` header are skipped. The shape is
    checked with :func:`check_shape`.
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise FormationError(f"{p}: cannot read: {exc}") from None
    if p.suffix == ".toml":
        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise FormationError(f"{p}: not valid TOML: {exc}") from None
        unknown = sorted(set(data) - {"positions"})
        if unknown:
            raise FormationError(f"{p}: {unknown[0]}: unknown field (expected only positions)")
        if not isinstance(data.get("positions"), list):
            raise FormationError(f"{p}: positions: missing, expected [[x, y], ...]")
        positions = _pairs(data["positions"], str(p))
    else:
        positions = _csv_rows(text, str(p))
    try:
        return check_shape(positions)
    except FormationError as exc:
        raise FormationError(f"{p}: {exc}") from None


# -- design ------------------------------------------------------------------------------------


def placement_offset(positions: FloatArray) -> tuple[float, float]:
    """Eq. (23)'s (h_x, h_y) that puts the troop at ``positions`` rather than at the same shape
    centred on TARGET: by eq. (24) the troop settles at (shape centred) - h 1, so h = -centroid."""
    centroid = np.asarray(positions, dtype=np.float64).mean(axis=0)
    return (-float(centroid[0]), -float(centroid[1]))


def formation_vectors_for(positions: FloatArray, tau_chain: float, tau_target: float) -> FloatArray:
    """The static-frame formation vectors (n x 2) for which eq. (20) gives exactly
    ``positions`` (relative to TARGET): d = -(B - tau I) theta, with theta the wanted positions.

    This is eq. (23) with phi = P theta and h = :func:`placement_offset` (= -mean theta):
    P^T (P P^T)^-1 P theta = theta - mean(theta) 1 (the projection off P's null space, span 1),
    and (B - tau I) 1 = -tau 1, so
        -(B - tau I)(theta - mean 1) - tau h 1 = -(B - tau I) theta - tau mean 1 + tau mean 1.
    tests/swarm/analysis/test_formation.py checks the two agree.
    """
    theta = np.asarray(positions, dtype=np.float64)
    n = theta.shape[0]
    a = chain_matrix(n, tau_chain) - tau_target * np.eye(n)
    return np.asarray(-a @ theta, dtype=np.float64)


def design_scenario(
    shape_positions: FloatArray,
    base: Scenario,
    name: str,
    description: str | None = None,
) -> tuple[Scenario, FloatArray]:
    """A scenario whose troop settles at ``shape_positions`` (n x 2, relative to TARGET), and
    the positions eq. (20) predicts for it (equal to the wanted ones up to rounding).

    The formation vectors are :func:`formation_vectors_for` the wanted positions, i.e. eq. (23)
    with phi = P theta and h = -mean(theta), given as ``formation = "fixed"`` (static frame);
    the heading is "ccw" (the averaged system needs a turning heading; a constant one stalls).
    Everything else comes from ``base`` (use fig7): its gains, TARGET, body and timing, and
    its start line, re-made for n robots 0.5 m apart centred on TARGET's x, at the base's y
    and initial heading. TARGET should be static: a moving one is trailed by an offset.
    """
    wanted = check_shape(shape_positions)
    n = wanted.shape[0]
    c = base.control
    d = formation_vectors_for(wanted, c.tau_chain, c.tau_target)
    predicted = predicted_relative_positions(d, c.tau_chain, c.tau_target)
    first = base.robots[0]
    control = replace(
        c,
        formation="fixed",
        fixed_formation_vectors=tuple((float(x), float(y)) for x, y in d),
        heading="ccw",
    )
    scenario = replace(
        base,
        name=name,
        description=description
        if description is not None
        else f"fixed formation vectors designed (eq. 23) for {n} robots around TARGET",
        robots=start_line(n, base.target.x, first.y, first.theta),
        control=control,
    )
    return scenario, predicted
