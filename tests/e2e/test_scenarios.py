"""Every other built-in scenario runs to the end without collision, and the troop converges."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.e2e.helpers import analyze_json, swarm_up


@pytest.mark.parametrize("name", ["fig8", "fig9", "fig10", "fig11", "fig12", "fig13", "fig14"])
def test_builtin_scenario_converges_without_collision(
    tmp_path: Path, run_id: str, name: str
) -> None:
    code, output, record = swarm_up(tmp_path, run_id, "--scenario", name)
    assert code == 0, output
    report = analyze_json(record)
    assert report["min_pair_distance_m"] > 0.1
    assert report["converged"], report["convergence_time_s"]
    assert report["missed_commands"] == 0


def test_other_n_on_a_reactive_scenario(tmp_path: Path, run_id: str) -> None:
    # n = 10: the paper's gains settle for n >= 8 within 30 s; a chain of 4-6 keeps turning
    # about TARGET (see the issue notes), so this test takes a longer chain.
    code, output, record = swarm_up(tmp_path, run_id, "-n", "10")
    assert code == 0, output
    report = analyze_json(record)
    assert report["n"] == 10
    assert report["min_pair_distance_m"] > 0.1
    assert report["converged"]
    assert report["predicted"]["max_error_m"] < 0.02
