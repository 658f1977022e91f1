"""The testing API as a user's suite would call it (the README's example), and real time."""

from __future__ import annotations

from pathlib import Path

import pytest

from swarm.logs.runlog import read_run
from swarm.protocol.faults import FaultPlanError
from swarm.testing import run_scenario


def test_readme_example_capture_survives_loss(tmp_path: Path) -> None:
    report = run_scenario(
        "fig7",
        faults={"rules": [{"on": "robot/*/cmd", "drop": 0.1}]},
        seed=1,
        workdir=tmp_path,
    )
    assert report["converged"]
    assert report["min_pair_distance_m"] > 0.1
    assert report["paper"]["max_error_rotated_m"] < 0.03


def test_bad_plan_raises_before_anything_starts(tmp_path: Path) -> None:
    with pytest.raises(FaultPlanError, match=r"rules\[0\]\.drop"):
        run_scenario("fig7", faults={"rules": [{"on": "robot/**", "drop": 2.0}]}, workdir=tmp_path)
    assert not (tmp_path / "runs").exists()


def test_realtime_run_applies_wall_clock_delays(tmp_path: Path) -> None:
    report = run_scenario(
        "fig7",
        faults={"rules": [{"on": "robot/*/obs", "delay_ms": 20.0}]},
        duration_s=12.0,
        realtime=True,
        workdir=tmp_path,
    )
    log = read_run([Path(p) for p in report["record_paths"]])
    delays = [item.delay_s for f in log.faults for item in f.items if item.action == "delay"]
    assert delays and all(abs(d - 0.02) < 1e-9 for d in delays)
    started = next(e for e in log.events if e.kind == "started")
    assert "real time" in started.detail
    # No claim on the outcome here: in real time the result depends on how loaded the
    # machine is (late commands act as extra delay); `swarm bench` measures that.
