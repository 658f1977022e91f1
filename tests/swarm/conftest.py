"""Run logs written once per session (tests/swarm/runlog_fixture.py), for the tests that read
MCAP files: plotting, export and info. Tests must not modify these files; copy them first."""

from __future__ import annotations

import pytest

from tests.swarm.runlog_fixture import FixtureRun, write_run_log


@pytest.fixture(scope="session")
def fig7_run(tmp_path_factory: pytest.TempPathFactory) -> FixtureRun:
    """fig7, 400 steps (2 s), every kind of message plus one malformed command."""
    path = tmp_path_factory.mktemp("fig7-run") / "fig7.mcap"
    return write_run_log(path, "fig7", 400, malformed=True)
