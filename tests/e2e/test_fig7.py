"""Issue 2's acceptance: fig7 with 10 separate processes reproduces the paper's eqs. (25)-(27)."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from swarm.protocol.scenario import (
    PAPER_FIG7_FORMATION_X,
    PAPER_FIG7_FORMATION_Y,
    PAPER_FIG7_RELATIVE_X,
    PAPER_FIG7_RELATIVE_Y,
)
from tests.conftest import processes_of_run
from tests.e2e.helpers import analyze_json, swarm_up_process


def test_fig7_reproduces_the_paper_with_ten_processes(tmp_path: Path, run_id: str) -> None:
    up = swarm_up_process(tmp_path, run_id, "-n", "8", "--scenario", "fig7")
    seen: set[int] = set()
    try:
        while up.poll() is None:
            seen.update(processes_of_run(run_id))
            time.sleep(0.2)
        out, errors = up.communicate(timeout=30)
    finally:
        if up.poll() is None:
            up.kill()
    assert up.returncode == 0, errors
    assert "wall time" in out
    # swarm up itself + world + recorder + 8 robots, each its own OS process
    assert len(seen) >= 11, seen

    report = analyze_json(tmp_path / f"{run_id}.mcap")
    final = np.array([report["final"]["relative_positions"][f"R{i}"] for i in range(1, 9)])
    paper = np.column_stack((PAPER_FIG7_RELATIVE_X, PAPER_FIG7_RELATIVE_Y))
    assert np.max(np.abs(final - paper)) < 0.02, final
    formation = np.array([report["final"]["formation_vectors"][f"R{i}"] for i in range(1, 9)])
    paper_d = np.column_stack((PAPER_FIG7_FORMATION_X, PAPER_FIG7_FORMATION_Y))
    assert np.max(np.abs(formation - paper_d)) < 0.05, formation
    assert report["n"] == 8
    assert report["missed_commands"] == 0
    assert report["predicted"]["max_error_m"] < 0.01
    assert report["messages"]["world/state"] == 6001
    for i in range(1, 9):
        assert report["messages"][f"robot/{i}/obs"] == 6000
        assert report["messages"][f"robot/{i}/cmd"] == 6000
