"""Formation design: eqs. (21)-(24) in swarm.analysis.theory, the shapes and design_scenario."""

from __future__ import annotations

import math
import tomllib
from pathlib import Path

import numpy as np
import pytest

from swarm.analysis.formation import (
    DEFAULT_CLEARANCE_M,
    MIN_CLEARANCE_M,
    SHAPES,
    FormationError,
    arc,
    builtin_shape,
    check_shape,
    circle,
    clearances,
    design_scenario,
    formation_vectors_for,
    line,
    load_shape_file,
    placement_offset,
    triangle,
)
from swarm.analysis.theory import (
    chain_matrix,
    design_formation_vectors,
    incidence_matrix,
    predicted_placement,
    predicted_relative_positions,
)
from swarm.protocol.scenario import BUILTIN, FIG14_FORMATION_VECTORS, scenario_from_dict

TAU_CHAIN, TAU = 4.0, 2.0
FIG7 = BUILTIN["fig7"]
# An asymmetric wanted shape, relative to TARGET, not centred on it.
WANTED = np.array([[-1.0, 0.5], [-0.4, 1.1], [0.3, 1.4], [1.2, 0.9], [1.5, -0.2]])


def _centred(p: np.ndarray) -> np.ndarray:
    return p - p.mean(axis=0)


# -- incidence_matrix (eq. 21) ---------------------------------------------------------------


def test_incidence_matrix_by_hand():
    np.testing.assert_array_equal(incidence_matrix(3), [[1.0, 0.0, -1.0], [0.0, 1.0, -1.0]])
    np.testing.assert_array_equal(incidence_matrix(2), [[1.0, -1.0]])
    with pytest.raises(ValueError):
        incidence_matrix(1)


@pytest.mark.parametrize("n", [2, 3, 8])
def test_incidence_matrix_rows_and_null_space(n):
    p = incidence_matrix(n)
    assert p.shape == (n - 1, n)
    for k in range(n - 1):
        expected = np.zeros(n)
        expected[k], expected[n - 1] = 1.0, -1.0
        np.testing.assert_array_equal(p[k], expected)
    np.testing.assert_array_equal(p @ np.ones(n), 0.0)  # a common shift is not a formation
    assert np.linalg.matrix_rank(p) == n - 1


# -- design_formation_vectors / predicted_placement (eqs. 23, 24, 20) ------------------------


def test_designed_d_reproduces_the_wanted_shape_exactly():
    """Eq. (20) of eq. (23)'s d gives back the formation phi = P theta, exactly."""
    phi = incidence_matrix(5) @ WANTED
    d = design_formation_vectors(phi, TAU_CHAIN, TAU)
    theta = predicted_relative_positions(d, TAU_CHAIN, TAU)
    np.testing.assert_allclose(incidence_matrix(5) @ theta, phi, atol=1e-12)
    # h = 0: the shape centred on TARGET
    np.testing.assert_allclose(theta, _centred(WANTED), atol=1e-12)
    np.testing.assert_allclose(predicted_placement(phi, TAU_CHAIN, TAU), theta, atol=1e-12)


def test_positions_or_phi_give_the_same_design():
    phi = incidence_matrix(5) @ WANTED
    np.testing.assert_allclose(
        design_formation_vectors(WANTED, TAU_CHAIN, TAU, (0.3, -0.2), positions=True),
        design_formation_vectors(phi, TAU_CHAIN, TAU, (0.3, -0.2)),
        atol=1e-12,
    )


@pytest.mark.parametrize("h", [(0.5, 0.0), (0.0, -1.2), (0.7, 0.4)])
def test_h_shifts_the_troop_by_minus_h(h):
    """Eq. (24): theta = P^T (P P^T)^-1 phi - h 1 -- h moves the troop, not its shape."""
    placed = predicted_placement(WANTED, TAU_CHAIN, TAU, h, positions=True)
    np.testing.assert_allclose(placed, _centred(WANTED) - np.array(h), atol=1e-12)
    np.testing.assert_allclose(placed.mean(axis=0), -np.array(h), atol=1e-12)
    np.testing.assert_allclose(
        incidence_matrix(5) @ placed, incidence_matrix(5) @ WANTED, atol=1e-12
    )


def test_eq24_closed_form_equals_eq20_of_the_design():
    rng = np.random.default_rng(3)
    n = 7
    phi = rng.normal(size=(n - 1, 2))
    h = (0.25, -0.6)
    p = incidence_matrix(n)
    eq24 = p.T @ np.linalg.solve(p @ p.T, phi) - np.array(h)
    np.testing.assert_allclose(predicted_placement(phi, 3.0, 1.5, h), eq24, atol=1e-12)


def test_designed_d_with_h_minus_centroid_is_minus_a_theta():
    """design_scenario's shortcut: eq. (23) with phi = P theta, h = -mean theta is
    d = -(B - tau I) theta."""
    h = placement_offset(WANTED)
    np.testing.assert_allclose(h, -WANTED.mean(axis=0))
    d23 = design_formation_vectors(WANTED, TAU_CHAIN, TAU, h, positions=True)
    a = chain_matrix(5, TAU_CHAIN) - TAU * np.eye(5)
    np.testing.assert_allclose(d23, -a @ WANTED, atol=1e-12)
    np.testing.assert_allclose(formation_vectors_for(WANTED, TAU_CHAIN, TAU), d23, atol=1e-12)
    np.testing.assert_allclose(
        predicted_relative_positions(d23, TAU_CHAIN, TAU), WANTED, atol=1e-12
    )


def test_fig14_vectors_are_a_design():
    """The paper's Fig. 14 vectors are eq. (23) of the triangle eq. (20) gives for them."""
    d = np.array(FIG14_FORMATION_VECTORS)
    theta = predicted_relative_positions(d, TAU_CHAIN, TAU)
    np.testing.assert_allclose(formation_vectors_for(theta, TAU_CHAIN, TAU), d, atol=1e-12)


def test_design_rejects_bad_arrays():
    with pytest.raises(ValueError):
        design_formation_vectors(np.zeros((3, 3)), TAU_CHAIN, TAU)
    with pytest.raises(ValueError):
        design_formation_vectors(np.zeros((0, 2)), TAU_CHAIN, TAU)


# -- shapes ------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", list(SHAPES))
@pytest.mark.parametrize("n", [2, 3, 5, 8, 12, 20])
def test_default_shapes_keep_clear_of_repulsion(name, n):
    shape = SHAPES[name](n)
    assert shape.shape == (n, 2)
    pair_m, _, target_m, _ = clearances(shape)
    assert pair_m > MIN_CLEARANCE_M
    assert target_m > MIN_CLEARANCE_M
    if name != "line":
        assert min(pair_m, target_m) >= DEFAULT_CLEARANCE_M - 1e-9


def test_line_geometry():
    p = line(8)
    np.testing.assert_allclose(p[:, 1], 0.5)  # 0.5 m above TARGET, horizontal
    np.testing.assert_allclose(np.diff(p[:, 0]), 0.5)  # R1 left, 0.5 m apart
    np.testing.assert_allclose(p[:, 0].mean(), 0.0, atol=1e-12)
    q = line(4, length_m=1.5, offset_m=1.0, angle_rad=math.pi / 2)  # upwards, left of TARGET
    np.testing.assert_allclose(q[:, 0], -1.0, atol=1e-12)
    np.testing.assert_allclose(q[:, 1], [-0.75, -0.25, 0.25, 0.75], atol=1e-12)


def test_circle_geometry():
    p = circle(8, radius_m=1.2)
    np.testing.assert_allclose(np.hypot(p[:, 0], p[:, 1]), 1.2)
    angles = np.unwrap(np.arctan2(p[:, 1], p[:, 0]))
    np.testing.assert_allclose(np.diff(angles), -2 * math.pi / 8)  # evenly, clockwise
    # the open gap (R8 -> R1) is at the bottom, R1 left of it
    gap = np.arctan2(*(p[0] + p[-1])[::-1])
    assert gap == pytest.approx(-math.pi / 2)
    assert p[0, 0] < 0 < p[-1, 0]
    assert circle(8)[0] == pytest.approx(circle(8, 1.0)[0])


def test_arc_geometry():
    p = arc(8, radius_m=1.5)
    np.testing.assert_allclose(np.hypot(p[:, 0], p[:, 1]), 1.5)
    np.testing.assert_allclose(p[0], [-1.5, 0.0], atol=1e-12)  # left end
    np.testing.assert_allclose(p[-1], [1.5, 0.0], atol=1e-12)
    assert np.all(p[:, 1] >= -1e-12)  # the half circle facing the start line
    links = np.hypot(*np.diff(p, axis=0).T)
    np.testing.assert_allclose(links, links[0])


def test_triangle_geometry():
    side = 3.0
    p = triangle(8, side_m=side)
    perimeter_step = 3 * side / 8
    assert np.all(np.hypot(p[:, 0], p[:, 1]) >= side / (2 * math.sqrt(3)) - 1e-12)  # inradius
    assert np.all(np.hypot(p[:, 0], p[:, 1]) <= side / math.sqrt(3) + 1e-12)  # circumradius
    links = np.hypot(*np.diff(p, axis=0).T)
    assert np.all(links <= perimeter_step + 1e-12)  # on the outline, cut only at corners
    np.testing.assert_allclose(p[:, 0], -p[::-1, 0], atol=1e-12)  # mirror symmetric


def test_too_tight_shapes_are_refused():
    with pytest.raises(FormationError, match=r"R\d and R\d would end 0\.286 m apart"):
        line(8, length_m=2.0)  # 0.29 m apart
    with pytest.raises(FormationError, match="TARGET"):
        line(3, offset_m=0.2)
    with pytest.raises(FormationError):
        circle(8, radius_m=0.4)
    with pytest.raises(FormationError):
        circle(1)
    with pytest.raises(FormationError, match="shape 'star'"):
        builtin_shape("star", 8)
    with pytest.raises(FormationError, match="shape 'line'"):
        builtin_shape("line", 8, radius_m=1.0)
    np.testing.assert_allclose(builtin_shape("circle", 6, radius_m=1.3), circle(6, 1.3))


def test_check_shape():
    with pytest.raises(FormationError, match="shape"):
        check_shape(np.zeros((3, 3)))
    with pytest.raises(FormationError, match="at least 2"):
        check_shape(np.array([[1.0, 1.0]]))
    with pytest.raises(FormationError, match="finite"):
        check_shape(np.array([[1.0, 1.0], [math.nan, 2.0]]))
    ok = check_shape(np.array([[1.0, 0.0], [0.0, 1.0]]))
    assert ok.dtype == np.float64


# -- shape files ------------------------------------------------------------------------------


def test_load_csv(tmp_path: Path):
    path = tmp_path / "shape.csv"
    path.write_text("# my shape\nx,y\n-1.0, 0.5\n\n0.0,1.0\n1.0,0.5\n", encoding="utf-8")
    np.testing.assert_allclose(load_shape_file(path), [[-1.0, 0.5], [0.0, 1.0], [1.0, 0.5]])


def test_load_toml(tmp_path: Path):
    path = tmp_path / "shape.toml"
    path.write_text("positions = [[-1.0, 0.5], [0, 1], [1.0, 0.5]]\n", encoding="utf-8")
    np.testing.assert_allclose(load_shape_file(path), [[-1.0, 0.5], [0.0, 1.0], [1.0, 0.5]])


@pytest.mark.parametrize(
    ("name", "text", "match"),
    [
        ("a.csv", "1,2\n3\n", r"a\.csv:2"),
        ("b.csv", "1,2\nx,4\n", r"b\.csv:2: expected two numbers"),
        ("c.csv", "1,0\n1.1,0\n", "R1 and R2"),
        ("d.toml", "positions = [[1, 2], [3]]\n", r"positions\[1\]"),
        ("e.toml", "points = [[1, 2]]\n", "unknown field"),
        ("f.toml", "positions = [[1, 2]\n", "not valid TOML"),
        ("g.toml", "", "positions: missing"),
    ],
)
def test_bad_shape_files(tmp_path: Path, name, text, match):
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    with pytest.raises(FormationError, match=match):
        load_shape_file(path)


def test_missing_shape_file(tmp_path: Path):
    with pytest.raises(FormationError, match="cannot read"):
        load_shape_file(tmp_path / "nope.csv")


# -- design_scenario -----------------------------------------------------------------------


@pytest.mark.parametrize("name", list(SHAPES))
def test_design_scenario(name):
    wanted = SHAPES[name](8)
    scenario, predicted = design_scenario(wanted, FIG7, f"{name}8")
    np.testing.assert_allclose(predicted, wanted, atol=1e-12)
    c = scenario.control
    assert c.formation == "fixed"
    assert c.heading == "ccw"
    d = np.array(c.fixed_formation_vectors)
    np.testing.assert_allclose(
        d, design_formation_vectors(wanted, 4.0, 2.0, placement_offset(wanted), positions=True)
    )
    assert scenario.name == f"{name}8"
    assert scenario.target == FIG7.target
    assert scenario.robots == FIG7.robots  # fig7's start line for its 8 robots
    assert (c.tau_chain, c.tau_target, c.delta) == (4.0, 2.0, 200.0)


def test_design_scenario_for_other_n_and_toml_round_trip():
    wanted = circle(5)
    scenario, predicted = design_scenario(wanted, FIG7, "circle5", "five round TARGET")
    assert scenario.n == 5
    xs = [r.x for r in scenario.robots]
    np.testing.assert_allclose(xs, [2.0, 2.5, 3.0, 3.5, 4.0])
    assert all(r.y == 5.0 and r.theta == -math.pi / 2 for r in scenario.robots)
    again = scenario_from_dict(tomllib.loads(scenario.to_toml()), "round trip")
    assert again == scenario
    assert again.description == "five round TARGET"
    np.testing.assert_allclose(
        predicted_relative_positions(np.array(again.control.fixed_formation_vectors), 4.0, 2.0),
        wanted,
        atol=1e-12,
    )
    np.testing.assert_allclose(predicted, wanted, atol=1e-12)


def test_design_scenario_refuses_tight_shapes():
    with pytest.raises(FormationError):
        design_scenario(np.array([[0.1, 0.0], [1.0, 0.0]]), FIG7, "bad")
