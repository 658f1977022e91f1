"""A fresh 30 s fig7 run of 8 robot processes analyses to the golden report (tests/golden.py):
lockstep runs are the same bit for bit, so only the wall clock's fields may differ."""

from __future__ import annotations

from pathlib import Path

from typer.testing import CliRunner

from swarm.cli import app
from tests.e2e.helpers import analyze_json, swarm_up
from tests.golden import comparable, golden_markdown, golden_report


def test_a_fresh_fig7_run_analyses_to_the_golden_report(tmp_path: Path, run_id: str) -> None:
    code, output, record = swarm_up(tmp_path, run_id, "--scenario", "fig7", "--insecure")
    assert code == 0, output
    report = analyze_json(record)
    assert report["run"] == run_id
    assert comparable(report) == comparable(golden_report())
    markdown = CliRunner().invoke(app, ["analyze", "--markdown", str(record)])
    assert markdown.exit_code == 0, markdown.output
    assert markdown.stdout == golden_markdown(run_id)
