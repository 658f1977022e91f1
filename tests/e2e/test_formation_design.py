"""Designed formations on real runs: eq. (23)'s fixed formation vectors for a wanted shape,
written as a TOML scenario and run with the real runtime (world, recorder, 8 robot processes),
end where eq. (20) puts them."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from swarm.analysis.averaging import DET_M_HAT_MAX, det_m_hat_series
from swarm.analysis.formation import circle, clearances, design_scenario, line
from swarm.analysis.theory import FloatArray
from swarm.logs.runlog import read_run
from swarm.protocol.scenario import BUILTIN, load_scenario
from swarm.testing import run_scenario

TOLERANCE_M = 0.05


@pytest.mark.parametrize(
    ("name", "make"),
    [
        ("line", line),  # 0.5 m above TARGET, 0.5 m apart: straight down from the start line
        ("circle", circle),  # radius 1.0 m, 0.77 m apart, open gap at the bottom
    ],
)
def test_designed_shape_is_reached(
    tmp_path: Path, name: str, make: Callable[[int], FloatArray]
) -> None:
    wanted = make(8)
    pair_m, _, target_m, _ = clearances(wanted)
    assert pair_m > 0.35 and target_m > 0.35  # outside D = 0.3 m at the end: linear theory
    scenario, predicted = design_scenario(wanted, BUILTIN["fig7"], f"{name}8")
    np.testing.assert_allclose(predicted, wanted, atol=1e-12)
    path = tmp_path / f"{name}8.toml"
    path.write_text(scenario.to_toml(), encoding="utf-8")
    loaded = load_scenario(str(path))
    assert loaded == scenario

    report = run_scenario(loaded, workdir=tmp_path)

    final = np.array([report["final"]["relative_positions"][f"R{i}"] for i in range(1, 9)])
    error = np.hypot(*(final - wanted).T)
    print(f"{name}: per-robot error (m) {np.round(error, 4).tolist()}")
    print(f"{name}: min pair {report['min_pair_distance_m']} m {report['min_pair']}")
    assert error.max() < TOLERANCE_M, (final, wanted)
    # the robots turned d into their frames with odometry: it stayed the designed vector
    formation = np.array([report["final"]["formation_vectors"][f"R{i}"] for i in range(1, 9)])
    d = np.array(scenario.control.fixed_formation_vectors)
    assert np.max(np.abs(formation - d)) < 1e-3
    assert report["predicted"]["max_error_m"] < TOLERANCE_M
    assert report["converged"]
    assert report["missed_commands"] == 0
    # bodies (radius 0.05 m) never touch; on the way to the circle the repulsion does engage
    # for a moment (pairs come to ~0.24 m < D), see the docstring of swarm.analysis.formation
    assert report["min_pair_distance_m"] > 2 * scenario.body.radius_m
    # every robot kept turning (ccw): det M^ is a quarter in every heading period
    log = read_run([Path(p) for p in report["record_paths"]])
    series = det_m_hat_series(log, 2.5)
    assert series.shape == (8, 12)
    np.testing.assert_allclose(series, DET_M_HAT_MAX, atol=1e-3)
