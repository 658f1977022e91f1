"""Running real ``swarm up`` runs from tests."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

from typer.testing import CliRunner

from swarm.cli import app

RUNNER = CliRunner()


def swarm_up(tmp_path: Path, run_id: str, *args: str) -> tuple[int, str, Path]:
    """``swarm up`` in-process (its children are real processes); returns (exit, output, mcap)."""
    record = tmp_path / f"{run_id}.mcap"
    result = RUNNER.invoke(
        app,
        [
            "up",
            "--run-id",
            run_id,
            "--runs-dir",
            str(tmp_path / "runs"),
            "--record",
            str(record),
            "--quiet",
            *args,
        ],
    )
    return result.exit_code, result.output, record


def analyze_json(*paths: Path) -> dict[str, Any]:
    result = RUNNER.invoke(app, ["analyze", "--json", *map(str, paths)])
    assert result.exit_code == 0, result.output
    report: dict[str, Any] = json.loads(result.stdout)
    return report


def swarm_up_process(tmp_path: Path, run_id: str, *args: str) -> subprocess.Popen[str]:
    """``swarm up`` as its own process (for tests that kill its children from outside)."""
    record = tmp_path / f"{run_id}.mcap"
    return subprocess.Popen(
        [
            sys.executable,
            "-c",
            "from swarm.cli import app; app()",
            "up",
            "--run-id",
            run_id,
            "--runs-dir",
            str(tmp_path / "runs"),
            "--record",
            str(record),
            "--quiet",
            *args,
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
