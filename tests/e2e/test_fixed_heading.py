"""A robot whose heading never varies does not converge (Section 3.5): docs/scenarios/
fixed-heading.toml is fig7 with heading = "constant", run with the real runtime."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np

from swarm.analysis.averaging import constant_heading_robots, det_m_hat_series
from swarm.analysis.check import relative_to_target
from swarm.analysis.theory import best_rotation, max_coordinate_error, rotate
from swarm.logs.runlog import read_run
from swarm.protocol.scenario import (
    BUILTIN,
    PAPER_FIG7_RELATIVE_X,
    PAPER_FIG7_RELATIVE_Y,
    load_scenario,
)
from swarm.testing import run_scenario

SCENARIO = Path(__file__).resolve().parents[2] / "docs" / "scenarios" / "fixed-heading.toml"


def test_scenario_file_is_fig7_with_a_constant_heading() -> None:
    scenario = load_scenario(str(SCENARIO))
    fig7 = BUILTIN["fig7"]
    assert scenario == replace(
        fig7,
        name="fixed-heading",
        description=scenario.description,
        control=replace(fig7.control, heading="constant"),
    )


def test_fixed_heading_troop_stalls_off_the_arc(tmp_path: Path) -> None:
    scenario = load_scenario(str(SCENARIO))
    report = run_scenario(scenario, workdir=tmp_path)
    log = read_run([Path(p) for p in report["record_paths"]])

    # det M^ = 0 in every heading period for every robot: the heading never moved
    series = det_m_hat_series(log, 2.5)
    assert series.shape == (8, 12)
    print(f"det M^ max over all robots and windows: {series.max():.3g}")
    assert series.max() < 1e-9
    assert constant_heading_robots(series) == list(range(1, 9))
    np.testing.assert_allclose(log.poses[:, :, 2], -math.pi / 2, atol=1e-9)

    # each robot can move only along its heading (y): x stays at the start line's
    relative = relative_to_target(log)
    np.testing.assert_allclose(relative[:, -1, 0], relative[:, 0, 0], atol=1e-9)

    # it stalls with v~ perpendicular to e_i (u = 0) but v~ itself far from zero
    for robot_id in range(1, 9):
        v = log.telemetry[robot_id][-1].v_desired
        assert abs(v[0]) < 1e-6, (robot_id, v)
    ends = [abs(log.telemetry[i][-1].v_desired[1]) for i in (1, 8)]
    assert min(ends) > 1.0, ends

    # and the troop is nowhere near eq. (27)'s arc, nor after the best rotation about TARGET
    final = np.array([report["final"]["relative_positions"][f"R{i}"] for i in range(1, 9)])
    paper = np.column_stack((PAPER_FIG7_RELATIVE_X, PAPER_FIG7_RELATIVE_Y))
    rotated = max_coordinate_error(final, rotate(paper, best_rotation(final, paper)))
    assert max_coordinate_error(final, paper) > 0.5
    assert rotated > 0.5
    # eq. (20) does not describe where it stopped either: the averaged system does not hold
    assert report["predicted"]["max_error_m"] > 0.5
    # the troop is still (its shape settled), yet the analysis does not call it converged:
    # det M^ flags every robot, and v~ is far from zero where they stopped
    assert report["shape_settled"]
    assert not report["converged"]
    assert report["cannot_converge"] == [f"R{i}" for i in range(1, 9)]
    assert all(value == 0.0 for value in report["det_m_hat"].values())
    assert report["residual_speed_mps"] > 0.4
