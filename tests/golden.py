"""The golden analysis of a 30 s fig7 run of 8 robots (``tests/data/fig7-analysis.*``).

Recorded with ``swarm up --scenario fig7 --insecure --record fig7.mcap --run-id tools-fig7-a``
(lockstep) and written by ``swarm analyze --json`` and ``--markdown`` of that file (12 MB, too
large to keep). A lockstep run is the same bit for bit every time, so a fresh run, or the same
steps simulated in-process (tests/swarm/runlog_fixture.py), must analyse to the same report,
apart from what the wall clock and the run's id decide: :func:`comparable` leaves those out.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

DATA = Path(__file__).parent / "data"
GOLDEN_JSON = DATA / "fig7-analysis.json"
GOLDEN_MARKDOWN = DATA / "fig7-analysis.md"
GOLDEN_RUN = "tools-fig7-a"

WALL_CLOCK = ("latency_ms",)
"""Send-to-record latencies: the wall clock's."""


def golden_report() -> dict[str, Any]:
    report: dict[str, Any] = json.loads(GOLDEN_JSON.read_text(encoding="utf-8"))
    return report


def golden_markdown(run: str) -> str:
    """The golden Markdown report, as for a run named ``run``."""
    text = GOLDEN_MARKDOWN.read_text(encoding="utf-8")
    return text.replace(f"run {GOLDEN_RUN}\n", f"run {run}\n", 1)


def comparable(report: dict[str, Any]) -> dict[str, Any]:
    """``report`` without what the wall clock decides (latencies, the world's stepping time,
    how many log lines its processes wrote) or the run's id; the latencies' kinds are kept."""
    out = {k: v for k, v in report.items() if k not in (*WALL_CLOCK, "run")}
    out["latency_kinds"] = sorted(report["latency_ms"])
    out["world_counts"] = {k: v for k, v in report["world_counts"].items() if k != "stepping_us"}
    out["messages"] = {k: v for k, v in report["messages"].items() if k != "log"}
    return out
