"""An analysis that never overstates (issue 15, hole 11): fig7 with a longer chain for 30 s.

At n = 16 the arc is still bending at 30 s (R1-R16 0.648, 0.546, 0.475 m at 20, 25, 30 s,
about 0.013 m/s), so it is not converged; at n = 9 every distance has settled to a few mm/s.
"""

from __future__ import annotations

from pathlib import Path

from swarm.analysis.check import convergence_line
from tests.e2e.helpers import analyze_json, swarm_up


def test_fig7_with_16_robots_for_30_s_is_not_converged(tmp_path: Path, run_id: str) -> None:
    code, output, record = swarm_up(tmp_path, run_id, "-n", "16", "--duration", "30")
    assert code == 0, output
    report = analyze_json(record)
    drift = report["drift"]
    assert not report["converged"], drift
    assert not report["shape_settled"]
    assert drift["max_mps"] > drift["tolerance_mps"]
    assert drift["distance"] == "R1-R16" and drift["signed_mps"] < 0  # the arc still closing
    assert report["convergence_time_s"] is None and report["settled_time_s"] is None
    line = convergence_line(report)
    assert line.startswith("converged: False (not settled: R1-R16 changing")
    assert "settled at" not in line


def test_fig7_with_9_robots_for_30_s_is_converged(tmp_path: Path, run_id: str) -> None:
    code, output, record = swarm_up(tmp_path, run_id, "-n", "9", "--duration", "30")
    assert code == 0, output
    report = analyze_json(record)
    drift = report["drift"]
    assert report["converged"], drift
    assert drift["max_mps"] <= drift["tolerance_mps"]
    assert report["convergence_time_s"] is not None
    assert convergence_line(report).startswith("converged: True (settled at")
