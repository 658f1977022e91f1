"""world.sensing on a hand-made layout of five robots, two obstacles and TARGET.

R1 (0, 0)   heading pi/2      R2 (3, 0)    heading pi
R3 (3, 0.5) heading 0         R4 (0.5, 0)  heading 0      R5 (3.5, 0.5) heading 0
TARGET (0, -3); O1 centre (0, -1.5) r 0.3; O2 centre (-1, -4) r 0.3; range 1 m.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import world.sensing
from world.sensing import sense

POS = np.array([[0.0, 0.0], [3.0, 0.0], [3.0, 0.5], [0.5, 0.0], [3.5, 0.5]])
HEAD = np.array([math.pi / 2, math.pi, 0.0, 0.0, 0.0])
TARGET = np.array([0.0, -3.0])
OBST = np.array([[0.0, -1.5, 0.3], [-1.0, -4.0, 0.3]])


@pytest.fixture
def senses():
    return sense(POS, HEAD, TARGET, OBST, 1.0)


def _seen(s, i: int, j: int) -> list[float]:
    """R_(j+1) seen from R_(i+1) (0-based rows), wherever the senses keep it."""
    if j == i - 1:
        return s.to_previous[j].tolist()
    if j == i + 1:
        return s.to_next[i].tolist()
    (p,) = np.flatnonzero((s.other_rows == i) & (s.other_ids == j))
    return s.others[p].tolist()


def test_frame_rotation(senses):
    # R1 heads pi/2: R4 at static +x (0.5, 0) is local (0, -0.5) (to its right)
    assert _seen(senses, 0, 3) == pytest.approx([0.0, -0.5], abs=1e-12)
    # R2 at static (3, 0) from R1: local (0, -3)
    assert _seen(senses, 0, 1) == pytest.approx([0.0, -3.0], abs=1e-12)
    # R2 heads pi: R1 at static (-3, 0) is local (3, 0) (ahead); R3 at (0, 0.5) is (0, -0.5)
    assert _seen(senses, 1, 0) == pytest.approx([3.0, 0.0], abs=1e-12)
    assert _seen(senses, 1, 2) == pytest.approx([0.0, -0.5], abs=1e-12)
    # R3 heads 0: static = local; R5 at (0.5, 0)
    assert _seen(senses, 2, 4) == pytest.approx([0.5, 0.0], abs=1e-12)
    # TARGET: R1 sees static (0, -3) as (-3, 0) (behind); R2 sees (-3, -3) as (3, 3)
    assert senses.target[0] == pytest.approx([-3.0, 0.0], abs=1e-12)
    assert senses.target[1] == pytest.approx([3.0, 3.0], abs=1e-12)


def test_others_within_range_never_chain_or_self(senses):
    # distances: R1-R4 0.5, R2-R5 0.707, R3-R5 0.5 (not chain);
    # R2-R3 0.5 and R1-R2 3 are chain pairs; everything else > 1 m
    pairs = list(zip(senses.other_rows.tolist(), senses.other_ids.tolist(), strict=True))
    assert pairs == [(0, 3), (1, 4), (2, 4), (3, 0), (4, 1), (4, 2)]


def _all_pairs_reference(positions, headings, range_m):
    """The all-pairs computation the grid replaced: (rows, ids, local offsets)."""
    n = len(positions)
    rel = positions[None, :, :] - positions[:, None, :]
    dist = np.hypot(rel[..., 0], rel[..., 1])
    index = np.arange(n)
    mask = (dist <= range_m) & (np.abs(index[:, None] - index[None, :]) > 1)
    rows, ids = np.nonzero(mask)
    c, s = np.cos(headings)[rows], np.sin(headings)[rows]
    x, y = rel[rows, ids, 0], rel[rows, ids, 1]
    return rows, ids, np.stack((c * x + s * y, -s * x + c * y), axis=-1)


def _crowd(n, side_m, seed):
    rng = np.random.default_rng(seed)
    return rng.uniform(-side_m / 2, side_m / 2, (n, 2)), rng.uniform(-math.pi, math.pi, n)


@pytest.mark.parametrize(
    "positions, headings",
    [
        _crowd(400, 6.0, 1),  # about twenty others each, across negative and positive cells
        _crowd(200, 60.0, 2),  # sparse: most robots see nobody
        # pairs exactly 1 m apart on a cell boundary, and a hair inside and outside it
        (
            np.array(
                [
                    [0.0, 0.0],
                    [9.0, 9.0],
                    [1.0, 0.0],
                    [8.0, 8.0],
                    [-1.0, 0.0],
                    [0.0, 1.0 - 1e-15],
                    [2.0, 0.0],
                    [0.0, -1.0000000000000002],
                ]
            ),
            np.zeros(8),
        ),
        # a robot gone far: the grid would need ~1e40 cells, so the troop is taken all-pairs
        (np.array([[0.0, 0.0], [5.0, 5.0], [0.5, 0.0], [1e20, -1e20], [0.2, 0.9]]), np.ones(5)),
    ],
)
@pytest.mark.parametrize("way", ["grid", "all pairs"])
def test_the_grid_finds_exactly_the_all_pairs_others_bit_for_bit(
    positions, headings, way, monkeypatch
):
    monkeypatch.setattr(world.sensing, "ALL_PAIRS_UP_TO", 0 if way == "grid" else len(positions))
    senses = sense(positions, headings, TARGET, OBST, 1.0)
    rows, ids, local = _all_pairs_reference(positions, headings, 1.0)
    assert senses.other_rows.tolist() == rows.tolist()
    assert senses.other_ids.tolist() == ids.tolist()
    assert senses.others.tobytes() == local.tobytes()


@pytest.mark.filterwarnings("ignore::RuntimeWarning")  # its own arithmetic meets inf and nan
def test_a_robot_at_a_non_finite_position_sees_and_is_seen_by_no_one(monkeypatch):
    monkeypatch.setattr(world.sensing, "ALL_PAIRS_UP_TO", 0)
    positions = np.array([[0.0, 0.0], [3.0, 0.0], [np.inf, 0.0], [0.3, 0.0], [np.nan, 1.0]])
    senses = sense(positions, np.zeros(5), TARGET, OBST, 1.0)
    pairs = list(zip(senses.other_rows.tolist(), senses.other_ids.tolist(), strict=True))
    assert pairs == [(0, 3), (3, 0)]


def test_obstacle_nearest_surface_point(senses):
    # R1 (0, 0), O1 (0, -1.5) r 0.3: nearest surface point static (0, -1.2), relative (0, -1.2);
    # R1 heads pi/2: local (c x + s y, -s x + c y) = (-1.2, 0)
    assert senses.obstacles[0, 0] == pytest.approx([-1.2, 0.0], abs=1e-12)
    # R4 (0.5, 0) heading 0, O1: out = (0.5, 1.5), |out| = sqrt(2.5);
    # surface - p = -out (1 - 0.3/|out|)
    out = np.array([0.5, 1.5])
    assert senses.obstacles[3, 0] == pytest.approx(-out * (1 - 0.3 / math.sqrt(2.5)), abs=1e-12)
    # R3 (3, 0.5) heading 0, O2 (-1, -4): out = (4, 4.5), |out| = sqrt(36.25)
    out = np.array([4.0, 4.5])
    assert senses.obstacles[2, 1] == pytest.approx(-out * (1 - 0.3 / math.sqrt(36.25)), abs=1e-12)
    # distance to the surface = distance to the centre - radius, for every pair
    for i in range(5):
        for k in range(2):
            centre_dist = math.hypot(*(OBST[k, :2] - POS[i]))
            assert math.hypot(*senses.obstacles[i, k]) == pytest.approx(centre_dist - 0.3)


def test_target_hidden_behind_disc_visible_when_segment_misses(senses):
    # R1 (0, 0) -> (0, -3) goes through O1's centre: hidden.
    # R4 (0.5, 0) -> (0, -3): closest point to O1 is 0.247 m from its centre < 0.3: hidden.
    # R2 (3, 0) -> (0, -3): the line continues to O2's centre (-1, -4), but the segment stops
    #   at TARGET, 1.41 m from it; O1 is 1.06 m off: visible.
    # R3 (3, 0.5): closest approach to O1 is 0.98 m: visible. R5 likewise.
    assert senses.target_visible.tolist() == [False, True, True, False, True]


def test_no_obstacles_everyone_sees_target():
    s = sense(POS, HEAD, TARGET, np.zeros((0, 3)), 1.0)
    assert s.target_visible.all()
    assert s.obstacles.shape == (5, 0, 2)


def test_segment_just_missing_a_disc():
    # robot (0, 0) heading 0, TARGET (2, 0); disc centre (1, 0.31) r 0.3: the segment passes
    # 0.31 m from the centre -> visible; at (1, 0.29) -> hidden
    pos, head, tgt = np.array([[0.0, 0.0], [5.0, 5.0]]), np.zeros(2), np.array([2.0, 0.0])
    assert sense(pos, head, tgt, np.array([[1.0, 0.31, 0.3]]), 1.0).target_visible[0]
    assert not sense(pos, head, tgt, np.array([[1.0, 0.29, 0.3]]), 1.0).target_visible[0]
