"""The analysis of a 30 s fig7 run, simulated in-process, is the golden one of a real run
(tests/golden.py): what `swarm analyze` reports does not change when how it reads does."""

from __future__ import annotations

import pytest
from typer.testing import CliRunner

from swarm.analysis.check import analyze
from swarm.cli import app
from swarm.logs.runlog import read_run
from tests.golden import golden_markdown, golden_report
from tests.swarm.runlog_fixture import RUN_ID, FixtureRun, write_run_log

RECORDED_BY_THE_RUN = ("run", "latency_ms", "world_counts", "faults_injected", "messages")
"""What the real run's world, recorder and wall clock decided (events, log lines, counts) and
the in-process simulation does not make; its message counts are compared per topic below."""


@pytest.fixture(scope="module")
def fig7_30s(tmp_path_factory: pytest.TempPathFactory) -> FixtureRun:
    path = tmp_path_factory.mktemp("fig7-30s") / "fig7.mcap"
    return write_run_log(path, "fig7", 6000, extra=False)


def test_thirty_seconds_of_fig7_analyse_to_the_golden_report(fig7_30s: FixtureRun) -> None:
    report = analyze(read_run(fig7_30s.path))
    golden = golden_report()
    for key, value in golden.items():
        if key not in RECORDED_BY_THE_RUN:
            assert report[key] == value, key
    bus = {t: c for t, c in golden["messages"].items() if t not in ("log", "world/event")}
    assert report["messages"] == bus


def test_the_markdown_report_is_the_golden_one(fig7_30s: FixtureRun) -> None:
    result = CliRunner().invoke(app, ["analyze", "--markdown", str(fig7_30s.path)])
    assert result.exit_code == 0, result.output
    assert result.stdout == golden_markdown(RUN_ID)


def test_the_golden_run_is_the_papers_fig7() -> None:
    golden = golden_report()
    assert golden["n"] == 8 and golden["steps"] == 6000 and golden["converged"]
    assert golden["paper"]["max_error_rotated_m"] < 0.01
