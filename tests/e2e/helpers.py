"""Running real ``swarm up`` runs from tests."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import zenoh
from typer.testing import CliRunner

from swarm.bus.session import BusConfig, BusError, open_session
from swarm.cli import app
from swarm.launch.spec import RunSpec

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


def join_when_up(config: BusConfig, timeout_s: float = 30.0) -> zenoh.Session:
    """A session to a run whose hub may still be starting (a secured session that finds no
    one to sign in with fails at once, so it is tried again)."""
    deadline = time.monotonic() + timeout_s
    while True:
        try:
            return open_session(replace(config, extra_json5={"connect/timeout_ms": "500"}))
        except BusError:
            if time.monotonic() > deadline:
                raise
            time.sleep(0.1)


def join_run(spec: RunSpec, identity: str = "viewer") -> zenoh.Session:
    """A test's own session to a run started with make_spec, signed in as ``identity`` with
    the run's certificate when the run has them (the default)."""
    return join_when_up(spec.tool_bus(identity))


def tool_args(spec: RunSpec) -> list[str]:
    """``--connect`` (and ``--tls``, on a secured run) for ``swarm ls|echo|view``."""
    args = ["--connect", spec.tool_bus().connect[0]]
    if spec.secrets is not None:
        args += ["--tls", str(spec.secrets.tls_dir)]
    return args
